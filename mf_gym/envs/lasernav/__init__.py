"""LaserNav: the laser-navigation chain of the model-free experiments (paper §5.2).

Three levels over one arena (`mf_gym.envs.lasernav.arena`, a 10 m × 10 m room with box
obstacles: the cluttered arena by default, the open four-box arena of earlier releases with
``arena="open"``, ``mf_gym/LaserNavOpen-v0``), the same coordinates at each, so poses cross the
chain by identity:

* `LaserNavKinematic` (cost 1): exact unicycle, numpy ray casting.
* `LaserNavPhysics` (cost 10): pymunk rigid body with bounded traction and real contacts.
* `LaserNavBullet` (cost 100): pybullet with ground friction, actuation lag, range noise.

With ``cheap_beams`` (``mf_gym/LaserNav7Under180-v0``: 7 under 180) the kinematic level reads
fewer beams than the others (`mf_gym.envs.lasernav.beams`): a
[`BeamMap`][mf_gym.envs.lasernav.BeamMap] joins it to the pymunk level (down: the matching
beams; up: interpolated between them), the chain observes the top's beams at every level, and
``info["level_obs"]`` holds the level's own readings.

Constant speed 0.2 m/s; ``Discrete(19)`` angular velocities evenly spaced in [-1, 1] rad/s, each
held 0.5 s; observation ``n_beams`` ranges in [1e-3, 5] m spread evenly over a 6·π/8 fan centred
on the heading (7 beams: π/8 apart; 180 beams: 0.76° apart over the same fan); reward the sum of
the readings, −50 on a collision, which ends the episode. State: the pose ``(x, y, θ)``.

Planning inputs (docs/algorithms.md): every model-based learner treats the observation as the state,
so the chain offers them on the readings (`mf_gym.envs.lasernav.readings`): ``reward_fn`` is
`ReadingReward`, ``terminal_fn`` `reading_terminal` (the smallest reading within one step of
the robot's disc) and ``grid`` `reading_grid` (3 bins per beam: 3^7 = 2187 cells for 7 beams;
far too many for 180 beams, which a learner refuses). The same functions on poses
(`LaserNavReward`, `lasernav_terminal`, `lasernav_grid`) stay here for planners that get the
pose some other way.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mf_gym.core import MultiFidelityEnv
from mf_gym.envs.lasernav.arena import (
    DEFAULT_FAN,
    MAX_RANGE,
    MIN_RANGE,
    Arena,
    beam_angles,
    cast_rays,
    collides,
    get_arena,
)
from mf_gym.envs.lasernav.base import COLLISION_REWARD, LaserNavBase
from mf_gym.envs.lasernav.beams import BeamMap, LaserNavKinematicBeams
from mf_gym.envs.lasernav.bullet import LaserNavBullet
from mf_gym.envs.lasernav.kinematic import LaserNavKinematic
from mf_gym.envs.lasernav.physics import LaserNavPhysics
from mf_gym.envs.lasernav.readings import ReadingReward, reading_grid, reading_terminal
from mf_gym.spaces import Grid, IdentityMap

__all__ = [
    "LASERNAV_COSTS",
    "BeamMap",
    "LaserNavBase",
    "LaserNavBullet",
    "LaserNavKinematic",
    "LaserNavKinematicBeams",
    "LaserNavPhysics",
    "LaserNavReward",
    "ReadingReward",
    "lasernav_grid",
    "lasernav_terminal",
    "make_lasernav",
    "reading_grid",
    "reading_terminal",
]

#: Default cost of one sample per level (kinematic, physics, bullet).
LASERNAV_COSTS = (1.0, 10.0, 100.0)


class LaserNavReward:
    """``reward_fn(s, a, s_next)`` on poses, as the kinematic level pays it (for planners).

    Args:
        n_beams: Number of beams.
        fan: Width of the laser fan [rad].
    """

    def __init__(self, n_beams: int = 7, fan: float = DEFAULT_FAN) -> None:
        self.offsets = beam_angles(n_beams, fan)

    def __call__(self, s: NDArray[np.float64], a: Any, s_next: NDArray[np.float64]) -> float:
        x, y, theta = (float(v) for v in np.asarray(s_next).reshape(-1)[:3])
        if collides(x, y):
            return COLLISION_REWARD
        ranges = np.clip(cast_rays(x, y, theta, self.offsets), MIN_RANGE, MAX_RANGE)
        return float(ranges.astype(np.float32).sum(dtype=np.float64))


def lasernav_terminal(s: NDArray[np.float64]) -> bool:
    """A pose is terminal when the robot touches a wall or an obstacle there."""
    x, y = (float(v) for v in np.asarray(s).reshape(-1)[:2])
    return collides(x, y)


def lasernav_grid(shape: tuple[int, int, int] = (20, 20, 16)) -> Grid:
    """A grid over the poses: ``[0, 10]² × [-π, π)``, 0.5 m × 0.5 m × 22.5° cells by default."""
    return Grid(low=[0.0, 0.0, -np.pi], high=[10.0, 10.0, np.pi], shape=shape)


def make_lasernav(
    n_beams: int = 7,
    fan: float = DEFAULT_FAN,
    render_mode: str | None = None,
    arena: str | Arena = "cluttered",
    level_kwargs: dict[str, Any] | None = None,
    bullet_kwargs: dict[str, Any] | None = None,
    cheap_beams: int | None = None,
    **chain_kwargs: Any,
) -> MultiFidelityEnv:
    """The three-level LaserNav chain: kinematic → pymunk → pybullet, identity state maps.

    Args:
        n_beams: Number of laser beams (``mf_gym/LaserNav180-v0`` uses 180).
        fan: Width of the laser fan [rad].
        render_mode: ``None`` or ``"rgb_array"``.
        arena: The room every level simulates, an
            `Arena` (`mf_gym.envs.lasernav.arena`) or the name of a shipped one:
            ``"cluttered"`` (the default) or ``"open"`` (the four-box arena of earlier
            releases, ``mf_gym/LaserNavOpen-v0``).
        level_kwargs: Extra keyword arguments for every level (e.g. ``start_noise``).
        bullet_kwargs: Extra keyword arguments for the pybullet level (e.g. ``range_noise``).
        cheap_beams: Beams of the kinematic level when it reads fewer than ``n_beams``
            (`LaserNavKinematicBeams`, joined to the pymunk level by a `BeamMap`); the
            chain's ``grid`` then bins those beams only (3 bins each, one cell across every
            other beam: ``3**cheap_beams`` cells, which the model-based learners plan on).
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv] (default costs
            ``(1, 10, 100)``).

    Returns:
        The bare `MultiFidelityEnv`; ``gym.make`` of its id takes ``switching``, ``cost_penalty``,
        ``switch_penalty`` and ``max_consecutive_switches`` too (see
        [`make_chain`][mf_gym.wrappers.make_chain]).

    Example:
        >>> import gymnasium as gym
        >>> import mf_gym
        >>> env = gym.make("mf_gym/LaserNav-v0")
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, env.unwrapped.n_fidelities
        ((7,), 3)
    """
    common = {
        "n_beams": n_beams,
        "fan": fan,
        "render_mode": render_mode,
        "arena": get_arena(arena),
        **(level_kwargs or {}),
    }
    cheap: LaserNavKinematic = LaserNavKinematic(**common)
    if cheap_beams is not None:
        if (
            not isinstance(cheap_beams, int | np.integer)
            or isinstance(cheap_beams, bool | np.bool_)
            or not 2 <= cheap_beams <= n_beams
        ):
            raise ValueError(
                f"cheap_beams must be a whole number in [2, n_beams = {n_beams}] (or None), got "
                f"{cheap_beams!r}"
            )
        beams = BeamMap(cheap_beams, n_beams, fan)
        cheap = LaserNavKinematicBeams(
            beams, **{k: common[k] for k in common if k not in ("n_beams", "fan")}
        )
        chain_kwargs.setdefault("observation_maps", [beams, None])
        chain_kwargs.setdefault("grid", reading_grid(n_beams, beams=beams.indices))
    envs = [
        cheap,
        LaserNavPhysics(**common),
        LaserNavBullet(**common, **(bullet_kwargs or {})),
    ]
    chain_kwargs.setdefault("costs", LASERNAV_COSTS)
    chain_kwargs.setdefault("state_maps", [IdentityMap(), IdentityMap()])
    chain_kwargs.setdefault("reward_fn", ReadingReward())
    chain_kwargs.setdefault("terminal_fn", reading_terminal)
    chain_kwargs.setdefault("grid", reading_grid(n_beams))
    chain = MultiFidelityEnv(envs, **chain_kwargs)
    return chain
