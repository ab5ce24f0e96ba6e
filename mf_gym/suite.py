"""A benchmark suite of chains built from Gymnasium environments with `mf_gym.shift`.

Each entry of `SUITE` is a chain of shifted versions of one Gymnasium environment, lowest
fidelity first, registered as ``mf_gym/<Name>-v0``: the shifts are of the size the
off-dynamics literature uses (gravity, friction, mass, length or time step changed by 50–100 %,
a forgiving simulator's wider failure limits), sized by ``benchmarks/suite_gaps.py`` so that the
cheap level's policy is wrong at the top (the measured gaps are in
docs/chains-from-gymnasium.md); the three-level versions put a smaller shift in the middle.
Costs are ``(1, 100)`` for two levels and ``(1, 10, 100)`` for three.

Example:
    >>> import gymnasium as gym
    >>> import mf_gym
    >>> env = gym.make("mf_gym/CartPoleMF-v0")
    >>> env.unwrapped.n_fidelities, env.unwrapped.costs.tolist()
    (2, [1.0, 100.0])
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from mf_gym.core import MultiFidelityEnv
from mf_gym.shift import shifted_chain
from mf_gym.spaces import CellIndexMap, Grid

__all__ = [
    "MOUNTAIN_CAR_CELLS",
    "SUITE",
    "SuiteChain",
    "make_mountain_car_coarse",
    "make_suite_chain",
    "mountain_car_planner",
]


class SuiteChain(NamedTuple):
    """One chain of the suite.

    Attributes:
        env_id: The Gymnasium environment every level is made from (the top level unchanged).
        levels: One shift per level (see `mf_gym.shift.Shift.of`), lowest fidelity first.
        description: What the lower levels change.
        reward_range: The bounds of one step's reward at every level, from the environment's
            reward function (``None`` where it has no finite bounds); learners derive their
            scales from it instead of probing the chain with random actions.
        planner: ``planner()`` returns the chain's ``reward_fn``, ``terminal_fn`` and ``grid``
            (keyword arguments of `MultiFidelityEnv`) for the model-based learners, which plan
            on a grid over the observation; ``None`` where no grid fits (see
            `mountain_car_planner`).
    """

    env_id: str
    levels: tuple[dict[str, Any], ...]
    description: str
    reward_range: tuple[float, float] | None = None
    planner: Callable[[], dict[str, Any]] | None = None


#: The cheap cart-pole: other physics and wider failure limits (CartPole's limits are attributes
#: read at every step; the observation space keeps the top's bounds, 4.8 and 0.42, which the
#: last observation of an episode stays inside: it overshoots a limit by one step at most).
_CARTPOLE_SIM = {
    "length": 1.0,
    "force_mag": 15.0,
    "x_threshold": 4.0,
    "theta_threshold_radians": 0.35,
}
#: The cheap acrobot: Acrobot integrates each step over ``dt`` (0.2 s).
_ACROBOT_SIM = {"dt": 0.4, "LINK_MASS_2": 0.5}
#: The cheap pendulum: gravity torque below the motor's (3g/2l = 6 against 3u/ml² = 12).
_PENDULUM_SIM = {"g": 4.0, "m": 0.5}

#: Pendulum's step reward ``-(θ² + 0.1 θ̇² + 0.001 u²)``, ``|θ| <= π``, ``|θ̇| <= 8``, ``|u| <= 2``.
_PENDULUM_REWARDS = (-(np.pi**2 + 0.1 * 8.0**2 + 0.001 * 2.0**2), 0.0)

#: MountainCar's goal: the car at ``x >= 0.5`` moving right (``goal_velocity`` 0).
_MOUNTAIN_CAR_GOAL = 0.5
#: Cells of MountainCar's planner grid per dimension (position, velocity).
MOUNTAIN_CAR_CELLS = (20, 20)


def _mountain_car_reward(s: Any, a: Any, s_next: Any) -> float:
    """MountainCar's reward: -1 for every step, the one into the goal included."""
    return -1.0


def _mountain_car_terminal(s: Any) -> bool:
    """Whether observation ``s = (x, v)`` ends MountainCar's episode (the car at the flag)."""
    return bool(float(s[0]) >= _MOUNTAIN_CAR_GOAL and float(s[1]) >= 0.0)


def mountain_car_planner() -> dict[str, Any]:
    """What GP-VI-MFRL plans MountainCar with: its reward, its goal and a grid over its whole
    observation space, position ``[-1.2, 0.6]`` by velocity ``[-0.07, 0.07]`` in
    `MOUNTAIN_CAR_CELLS` (cells of 0.09 and 0.007: a step moves the car by at most 0.8 and
    0.5 of a cell).

    The other suite chains get no grid: Pendulum, HalfCheetah and Hopper act with ``Box``
    actions (the planner enumerates a discrete action set); CartPole (4 dimensions, two of
    them unbounded velocities), Acrobot (6) and LunarLander (8, two of them contact flags)
    would need ``n**d`` cells, 20 a dimension being 160 000, 6.4e7 and 2.6e10 cells, each
    replanned after every sample.
    """
    import gymnasium as gym

    space = gym.make("MountainCar-v0").observation_space
    assert isinstance(space, gym.spaces.Box)
    return {
        "reward_fn": _mountain_car_reward,
        "terminal_fn": _mountain_car_terminal,
        "grid": Grid(space.low, space.high, MOUNTAIN_CAR_CELLS),
    }


#: The suite, by registered name (``mf_gym/<name>-v0``).
SUITE: dict[str, SuiteChain] = {
    "CartPoleMF": SuiteChain(
        "CartPole-v1",
        (_CARTPOLE_SIM, {}),
        "pole 2x longer, push 1.5x stronger, in a forgiving simulator: the track 1.7x longer, "
        "the pole may lean 20 degrees before the episode ends (12 at the top)",
        (1.0, 1.0),
    ),
    "CartPoleMF3": SuiteChain(
        "CartPole-v1",
        (_CARTPOLE_SIM, {"length": 0.75, "force_mag": 12.0}, {}),
        "as CartPoleMF; then the real limits with a pole 1.5x longer, push 1.2x stronger",
        (1.0, 1.0),
    ),
    "MountainCarMF": SuiteChain(
        "MountainCar-v0",
        ({"force": 0.002}, {}),
        "engine 2x stronger",
        (-1.0, -1.0),
        mountain_car_planner,
    ),
    "MountainCarMF3": SuiteChain(
        "MountainCar-v0",
        ({"force": 0.002}, {"force": 0.0015}, {}),
        "engine 2x stronger; then 1.5x stronger",
        (-1.0, -1.0),
        mountain_car_planner,
    ),
    "AcrobotMF": SuiteChain(
        "Acrobot-v1",
        (_ACROBOT_SIM, {}),
        "a 2x coarser time step (each action acts twice as long) and the second link half as heavy",
        (-1.0, 0.0),
    ),
    "AcrobotMF3": SuiteChain(
        "Acrobot-v1",
        (_ACROBOT_SIM, {"LINK_MASS_2": 0.75}, {}),
        "as AcrobotMF; then the real time step with the second link 25 % lighter",
        (-1.0, 0.0),
    ),
    "PendulumMF": SuiteChain(
        "Pendulum-v1",
        (_PENDULUM_SIM, {}),
        "gravity 60 % weaker and half the mass: the motor lifts the pendulum straight up, where "
        "at the top it must swing it up",
        _PENDULUM_REWARDS,
    ),
    "PendulumMF3": SuiteChain(
        "Pendulum-v1",
        (_PENDULUM_SIM, {"g": 7.0, "m": 0.75, "obs_noise": 0.02}, {}),
        "as PendulumMF; then gravity 30 % weaker, mass 25 % lower, sensor noise 0.02",
        _PENDULUM_REWARDS,
    ),
    "LunarLanderMF": SuiteChain(
        "LunarLander-v3",
        ({"gravity": -6.0}, {}),
        "gravity 40 % weaker",
    ),
    "HalfCheetahMF": SuiteChain(
        "HalfCheetah-v5",
        ({"friction": 0.5, "gravity": -4.905}, {}),
        "half the friction and half the gravity",
    ),
    "HopperMF": SuiteChain(
        "Hopper-v5",
        ({"gravity": -4.905}, {}),
        "half the gravity",
    ),
}


def make_suite_chain(suite_name: str, **chain_kwargs: Any) -> MultiFidelityEnv:
    """The suite's chain ``suite_name`` (a key of `SUITE`).

    Args:
        suite_name: E.g. ``"CartPoleMF"``.
        **chain_kwargs: Passed to [`shifted_chain`][mf_gym.shift.shifted_chain] (e.g. ``costs``).

    Raises:
        KeyError: For a name not in the suite (the message lists them).
    """
    if suite_name not in SUITE:
        raise KeyError(f"no suite chain {suite_name!r}; the suite has: {', '.join(SUITE)}")
    return _make(SUITE[suite_name], **chain_kwargs)


def make_mountain_car_coarse(**chain_kwargs: Any) -> MultiFidelityEnv:
    """``MountainCarMF`` whose cheap level observes less: only the car's cell of the planner's
    20 × 20 grid (``Discrete(400)``, a [`CellIndexMap`][mf_gym.spaces.CellIndexMap] in its
    `Shift`'s ``observe``), not the position and velocity (``mf_gym/MountainCarMFCoarse-v0``,
    outside the suite). The chain observes the top's ``Box`` at both levels: at the cheap one,
    the cell's centre; ``info["level_obs"]`` holds the cell.

    Args:
        **chain_kwargs: Passed to [`shifted_chain`][mf_gym.shift.shifted_chain].

    Example:
        >>> chain = make_mountain_car_coarse()
        >>> chain.level_observation_spaces[0], chain.observation_space.shape
        (Discrete(400), (2,))
    """
    entry = SUITE["MountainCarMF"]
    grid = mountain_car_planner()["grid"]
    cheap = {**entry.levels[0], "observe": CellIndexMap(grid)}
    return _make(entry._replace(levels=(cheap, *entry.levels[1:])), **chain_kwargs)


def _make(entry: SuiteChain, **chain_kwargs: Any) -> MultiFidelityEnv:
    """The chain of ``entry``, with its costs, reward range and planning inputs as defaults."""
    chain_kwargs.setdefault("costs", (1.0, 100.0) if len(entry.levels) == 2 else (1.0, 10.0, 100.0))
    if entry.reward_range is not None:
        chain_kwargs.setdefault("reward_range", entry.reward_range)
    if entry.planner is not None:
        for key, value in entry.planner().items():
            chain_kwargs.setdefault(key, value)
    return shifted_chain(entry.env_id, entry.levels, **chain_kwargs)
