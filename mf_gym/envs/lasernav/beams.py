"""A cheap laser of few beams under a laser of many: LaserNav's 7 beams under its 180.

A cheap simulator often has fewer sensors than the robot. `BeamMap` joins a level that reads
``n_low`` beams to one that reads ``n_high`` over the same fan: the low level's beams are the
high level's beams nearest to an even spread of ``n_low`` (for 7 of 180: beams 0, 30, 60, 90,
119, 149 and 179, at most 0.13° from the 7-beam laser's π/8 spacing), so ``down`` picks the
matching readings exactly, and ``up`` interpolates the others between them (linearly in angle).
`LaserNavKinematicBeams` is the kinematic level reading those beams; it pays the reward the
high level pays, the sum of the readings, on its readings mapped up (so a cheap sample pays what
the top would for what the cheap laser sees). ``make_lasernav(n_beams=180, cheap_beams=7)``
(``mf_gym/LaserNav7Under180-v0``) puts it under the 180-beam pymunk and pybullet levels.

Example:
    >>> m = BeamMap(7, 180)
    >>> m.indices.tolist()
    [0, 30, 60, 90, 119, 149, 179]
    >>> readings = np.linspace(1.0, 2.0, 180, dtype=np.float32)
    >>> bool(np.array_equal(m.down(m.up(m.down(readings))), m.down(readings)))
    True
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import numpy as np
from numpy.typing import NDArray

from mf_gym.envs.lasernav.arena import DEFAULT_FAN, MAX_RANGE, beam_angles
from mf_gym.envs.lasernav.base import COLLISION_REWARD
from mf_gym.envs.lasernav.kinematic import LaserNavKinematic

__all__ = ["BeamMap", "LaserNavKinematicBeams"]


class BeamMap:
    """Observation map between a laser of ``n_low`` beams (below) and one of ``n_high`` (above).

    Args:
        n_low: Beams of the lower level (at least 2, at most ``n_high``).
        n_high: Beams of the upper level.
        fan: Width of both fans [rad].

    Attributes:
        indices: The upper level's beams the lower level reads, shape ``(n_low,)``, increasing.
        angles: Their directions relative to the heading (the lower level's beam offsets).

    Raises:
        ValueError: When ``n_low`` is below 2 or above ``n_high``.
    """

    def __init__(self, n_low: int, n_high: int, fan: float = DEFAULT_FAN) -> None:
        if not 2 <= int(n_low) <= int(n_high):
            raise ValueError(f"BeamMap needs 2 <= n_low <= n_high, got {n_low} and {n_high}")
        self.n_low, self.n_high, self.fan = int(n_low), int(n_high), float(fan)
        self.high_angles = beam_angles(self.n_high, self.fan)
        spread = beam_angles(self.n_low, self.fan)
        self.indices = np.abs(self.high_angles[None, :] - spread[:, None]).argmin(axis=1)
        self.angles = self.high_angles[self.indices]

    def down(self, value: Any) -> NDArray[np.float32]:
        """The readings of the matching beams."""
        return np.asarray(value, dtype=np.float32).reshape(-1)[self.indices]

    def up(self, value: Any) -> NDArray[np.float32]:
        """Every beam of the upper laser: the lower readings at their beams, interpolated
        linearly in angle between them."""
        low = np.asarray(value, dtype=np.float64).reshape(-1)
        return np.interp(self.high_angles, self.angles, low).astype(np.float32)

    def __repr__(self) -> str:
        return f"BeamMap({self.n_low}, {self.n_high})"


class LaserNavKinematicBeams(LaserNavKinematic):
    """The kinematic level reading only the beams of a `BeamMap` of the upper laser.

    Its observation is ``n_low`` readings at the angles of the upper laser's matching beams; its
    reward is the sum of those readings mapped up (``beams.up``), what the upper laser's level
    would pay for them, or `COLLISION_REWARD` on a collision.

    Args:
        beams: The map to the upper laser (its fan is the level's).
        **kwargs: Those of [`LaserNavBase`][mf_gym.envs.lasernav.base.LaserNavBase] but
            ``n_beams`` and ``fan``.
    """

    def __init__(self, beams: BeamMap, **kwargs: Any) -> None:
        super().__init__(n_beams=beams.n_low, fan=beams.fan, **kwargs)
        self.beams = beams
        self.beam_offsets = beams.angles.copy()
        self.reward_range = (COLLISION_REWARD, beams.n_high * MAX_RANGE)
        self._place(self.start)

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        if not info["collision"]:
            reward = float(self.beams.up(obs).sum(dtype=np.float64))
        return obs, reward, terminated, truncated, info
