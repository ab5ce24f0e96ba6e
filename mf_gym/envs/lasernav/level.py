"""A LaserNav level in an arena of its own: what places, checks and draws the robot there.

[`LaserNavBase`][mf_gym.envs.lasernav.base.LaserNavBase] checks poses and draws in the default
arena; `ArenaLevel` takes the arena as an argument and uses its geometry instead, so that one
process can hold chains in different arenas (``mf_gym/LaserNav-v0`` and
``mf_gym/LaserNavOpen-v0``). Every shipped level derives from it and simulates in
``self.arena``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mf_gym.envs.lasernav.arena import DEFAULT_ARENA, ROBOT_RADIUS, Arena, get_arena
from mf_gym.envs.lasernav.base import LaserNavBase

__all__ = ["POSE_TOLERANCE", "ArenaLevel"]

#: How far [m] a placed robot may overlap an edge and still count as free. The physics levels
#: report a collision only past their contact slop, so a pose they reach without colliding can
#: lie a fraction of a millimetre inside the robot's radius from an edge (measured: 0.3 mm
#: against a box on LaserNav's pybullet level); switching carries it to the next level, which
#: must accept it.
POSE_TOLERANCE = 5e-3


class ArenaLevel(LaserNavBase):
    """A LaserNav level whose room and obstacles are ``arena``.

    Args:
        arena: An `Arena` (`mf_gym.envs.lasernav.arena`) or the name of a shipped one
            (``"cluttered"``, the default, or ``"open"``).
        **kwargs: Those of [`LaserNavBase`][mf_gym.envs.lasernav.base.LaserNavBase].

    A pose is free when the robot's disc overlaps no edge by more than `POSE_TOLERANCE`.

    Raises:
        ValueError: For an unknown arena name, or a start pose blocked in the arena.
    """

    def __init__(self, arena: str | Arena = DEFAULT_ARENA, **kwargs: Any) -> None:
        self.arena = get_arena(arena)  # before the base checks the start pose in it
        super().__init__(**kwargs)

    def _check_pose(self, pose: NDArray[np.float64]) -> None:  # type: ignore[override]
        blocker = self.arena.blocking_obstacle(
            float(pose[0]), float(pose[1]), ROBOT_RADIUS - POSE_TOLERANCE
        )
        if blocker is not None:
            raise ValueError(
                f"LaserNav pose ({pose[0]:.3f}, {pose[1]:.3f}) is blocked by {blocker}"
            )

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        return self.arena.render(self._pose(), self._obs.astype(np.float64), self.beam_offsets)
