"""Every chain and every level, registered with Gymnasium as ``mf_gym/<Name>-v0``.

Entry points are strings, so registering imports no simulator: pymunk, pybullet and highway-env
load only when an environment that needs them is made.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym

from mf_gym.suite import SUITE

__all__ = ["CHAIN_IDS", "ENV_SPECS", "LEVEL_IDS", "register_all"]


class EnvSpec(NamedTuple):
    id: str
    entry_point: str
    max_episode_steps: int | None
    kwargs: dict[str, Any]
    is_chain: bool


def _chain(name: str, factory: str, steps: int | None, **kwargs: Any) -> EnvSpec:
    # one entry point for every chain: it builds the bare chain with the factory, then applies
    # the switching / cost-penalty wrappers that gym.make's keyword arguments ask for
    entry = "mf_gym.wrappers.make:make_chain"
    return EnvSpec(f"mf_gym/{name}-v0", entry, steps, {"factory": factory, **kwargs}, True)


def _level(name: str, entry: str, steps: int | None, **kwargs: Any) -> EnvSpec:
    return EnvSpec(f"mf_gym/{name}-v0", entry, steps, kwargs, False)


ENV_SPECS: tuple[EnvSpec, ...] = (
    # ChainWalk: the analytic test chain.
    _chain("ChainWalk", "mf_gym.envs.testing:make_chainwalk", 50),
    _chain("ChainWalk3", "mf_gym.envs.testing:make_chainwalk3", 50),
    _chain("ChainWalkTabular", "mf_gym.envs.testing:make_chainwalk", 50, tabular=True),
    _level("ChainWalk-Low", "mf_gym.envs.testing:ChainWalkLevel", 50),
    _level("ChainWalk-High", "mf_gym.envs.testing:ChainWalkLevel", 50, obstacle=5),
    _level("ChainWalk-Slippery", "mf_gym.envs.testing:ChainWalkLevel", 50, obstacle=5, slip=0.1),
    # GridNav: the model-based experiments (grid world -> pymunk -> pybullet).
    _chain("GridNav", "mf_gym.envs.gridnav:make_gridnav", 200),
    _chain("GridNav3", "mf_gym.envs.gridnav:make_gridnav3", 200),
    # ... with the paper's tabular grid level: it observes its cell, Discrete(441)
    _chain("GridNavTabular", "mf_gym.envs.gridnav:make_gridnav", 200, tabular=True),
    _chain("GridNav3Tabular", "mf_gym.envs.gridnav:make_gridnav3", 200, tabular=True),
    _level("GridNav-Grid", "mf_gym.envs.gridnav:GridNavGrid", 200),
    _level("GridNav-Physics", "mf_gym.envs.gridnav:GridNavPhysics", 200),
    _level("GridNav-Bullet", "mf_gym.envs.gridnav:GridNavBullet", 200),
    # LaserNav: the model-free experiments (kinematic -> pymunk -> pybullet), in the cluttered
    # arena; LaserNavOpen in the open four-box arena of earlier releases.
    _chain("LaserNav", "mf_gym.envs.lasernav:make_lasernav", 500),
    _chain("LaserNav180", "mf_gym.envs.lasernav:make_lasernav", 500, n_beams=180),
    # ... with a cheap kinematic laser of 7 beams under the 180-beam levels
    _chain(
        "LaserNav7Under180", "mf_gym.envs.lasernav:make_lasernav", 500, n_beams=180, cheap_beams=7
    ),
    _chain("LaserNavOpen", "mf_gym.envs.lasernav:make_lasernav", 500, arena="open"),
    _level("LaserNav-Kinematic", "mf_gym.envs.lasernav:LaserNavKinematic", 500),
    _level("LaserNav-Physics", "mf_gym.envs.lasernav:LaserNavPhysics", 500),
    _level("LaserNav-Bullet", "mf_gym.envs.lasernav:LaserNavBullet", 500),
    # Highway: deep-RL baselines on highway-env (levels cannot be placed; a switch resets).
    _chain("Highway", "mf_gym.envs.highway:make_highway", None),
    _level("Highway-Fast", "mf_gym.envs.highway:HighwayFast", None),
    _level("Highway-Full", "mf_gym.envs.highway:HighwayFull", None),
    # Chains drawn at random from a seed (mf_gym.envs.random): gym.make(id, seed=7, n_levels=3).
    _chain("RandomNav", "mf_gym.envs.random:make_random_nav", None),
    _chain("RandomControl", "mf_gym.envs.random:make_random_control", None),
    # The suite: shifted versions of Gymnasium environments (mf_gym.suite; levels truncate
    # episodes themselves, as the environments they are made from do).
    *(_chain(name, "mf_gym.suite:make_suite_chain", None, suite_name=name) for name in SUITE),
    # ... and MountainCarMF whose cheap level observes only its cell (outside the suite)
    _chain("MountainCarMFCoarse", "mf_gym.suite:make_mountain_car_coarse", None),
    # The solve-budget chains (mf_gym.solve): gym.make(id, task="CartPole", chain="mild")
    _chain("Solve", "mf_gym.solve:make_solve_chain", None),
)

CHAIN_IDS: tuple[str, ...] = tuple(s.id for s in ENV_SPECS if s.is_chain)
LEVEL_IDS: tuple[str, ...] = tuple(s.id for s in ENV_SPECS if not s.is_chain)


def register_all() -> None:
    """Register every spec that is not registered yet (safe to call more than once)."""
    for spec in ENV_SPECS:
        if spec.id in gym.registry:
            continue
        gym.register(
            id=spec.id,
            entry_point=spec.entry_point,
            max_episode_steps=spec.max_episode_steps,
            kwargs=dict(spec.kwargs),
        )
