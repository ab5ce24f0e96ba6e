"""GridNav's physics level (the paper's Σ2): a pymunk rigid body among four walls.

The robot is a dynamic disc (radius 0.3 m, 1 kg) seen from above. A velocity controller drags it
towards the commanded velocity through a [`pymunk.PivotJoint`][pymunk.PivotJoint] to a kinematic
control body with ``max_bias = 0`` (pymunk's tank example): the joint's ``max_force`` is the
traction, so the robot accelerates and brakes at a finite rate. Walls and the border are static
segments with friction, so the robot stops against a wall and slides along it. One action lasts
``action_time`` seconds of ``dt`` substeps: the command for ``action_time - brake_time``, then zero
so that the robot ends each action at rest, and its ``(x, y)`` is the whole state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pymunk
from numpy.typing import NDArray

from mf_gym.envs.gridnav.base import GridNavLevel
from mf_gym.envs.gridnav.layout import ALL_WALLS, ARENA_SIZE, ROBOT_RADIUS, GridNavLayout, Rect

__all__ = ["GridNavPhysics"]


class GridNavPhysics(GridNavLevel):
    """A pymunk disc driven by velocity commands, with mass, traction limits and contacts.

    With the defaults a free move covers about 1 m (one cell). The state is the disc's continuous
    position; ``reset(options={"state": s})`` puts it there at rest (the nearest position clear of
    the walls when ``s`` is too close to one). ``info["contact"]`` says whether the disc touches a
    wall at the end of the move; the reward follows the state rule of
    `mf_gym.envs.gridnav.layout`. The level draws no random numbers.

    Args:
        walls: Wall rectangles ``(x0, y0, x1, y1)`` on whole cells (default: the paper's four).
        start: Start cell ``(i, j)``.
        goal: Goal cell ``(i, j)``.
        diagonals: Add the four diagonal moves (``Discrete(8)``).
        mass: Mass of the robot, kg.
        max_force: Traction of the velocity controller, N.
        speed: Commanded speed along a compass direction, m/s.
        wall_friction: Friction coefficient of the walls and the robot.
        action_time: Duration of one action, s.
        brake_time: Final part of an action with a zero command, s.
        dt: Physics substep, s.
        render_mode: ``None`` or ``"rgb_array"``.

    Raises:
        ValueError: For non-positive physical parameters or a bad layout.
    """

    placement_margin = ROBOT_RADIUS

    def __init__(
        self,
        walls: tuple[Rect, ...] = ALL_WALLS,
        start: tuple[int, int] = (1, 1),
        goal: tuple[int, int] = (19, 19),
        diagonals: bool = False,
        mass: float = 1.0,
        max_force: float = 25.0,
        speed: float = 2.5,
        wall_friction: float = 0.5,
        action_time: float = 0.5,
        brake_time: float = 0.1,
        dt: float = 1.0 / 60.0,
        render_mode: str | None = None,
    ) -> None:
        for name, value in (("mass", mass), ("max_force", max_force), ("speed", speed)):
            if not value > 0.0:
                raise ValueError(f"GridNavPhysics {name} must be positive, got {value}")
        if not 0.0 < dt <= action_time or not 0.0 <= brake_time < action_time:
            raise ValueError(
                "GridNavPhysics needs 0 < dt <= action_time and 0 <= brake_time < action_time, "
                f"got dt={dt}, action_time={action_time}, brake_time={brake_time}"
            )
        super().__init__(GridNavLayout(walls, start, goal, diagonals), render_mode)
        self.mass, self.max_force, self.speed = float(mass), float(max_force), float(speed)
        self.wall_friction = float(wall_friction)
        self.dt = float(dt)
        self.n_substeps = max(1, round(action_time / dt))
        self.n_drive = self.n_substeps - round(brake_time / dt)
        self._build()
        self._place(self.layout.start_position)

    def _build(self) -> None:
        space = pymunk.Space()
        # The engine's defaults are tuned for pixels; this world is in metres.
        space.collision_slop = 0.002
        space.iterations = 20
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        robot = pymunk.Body(self.mass, float("inf"))  # a disc that does not spin
        disc = pymunk.Circle(robot, ROBOT_RADIUS)
        disc.friction = self.wall_friction
        disc.elasticity = 0.0
        drive = pymunk.PivotJoint(control, robot, (0.0, 0.0), (0.0, 0.0))
        drive.max_bias = 0.0  # match velocities only: a velocity controller, not a spring
        drive.max_force = self.max_force
        space.add(control, robot, disc, drive)
        static = space.static_body
        n = ARENA_SIZE
        segments = [((0, 0), (n, 0)), ((n, 0), (n, n)), ((n, n), (0, n)), ((0, n), (0, 0))]
        for x0, y0, x1, y1 in self.layout.walls:
            corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
            segments += [(corners[k], corners[(k + 1) % 4]) for k in range(4)]
        for a, b in segments:
            seg = pymunk.Segment(static, a, b, 0.0)
            seg.friction = self.wall_friction
            seg.elasticity = 0.0
            space.add(seg)
        self.space, self._control, self._robot, self._disc = space, control, robot, disc

    def get_state(self) -> NDArray[np.float64]:
        """The disc's position ``(x, y)``, shape ``(2,)``."""
        x, y = self._robot.position
        return np.array([x, y], dtype=np.float64)

    def _place(self, position: NDArray[np.float64]) -> None:
        pos = (float(position[0]), float(position[1]))
        for body in (self._robot, self._control):
            body.position = pos
            body.velocity = (0.0, 0.0)
        self.space.reindex_shapes_for_body(self._robot)

    def _touching(self) -> bool:
        return bool(self.space.shape_query(self._disc))

    def _move(self, displacement: NDArray[np.float64]) -> dict[str, Any]:
        command = (float(displacement[0]) * self.speed, float(displacement[1]) * self.speed)
        for k in range(self.n_substeps):
            self._control.velocity = command if k < self.n_drive else (0.0, 0.0)
            self.space.step(self.dt)
        self._control.velocity = (0.0, 0.0)
        self._robot.velocity = (0.0, 0.0)
        return {"contact": self._touching()}
