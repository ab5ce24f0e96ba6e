"""LaserNav, middle fidelity: a pymunk 7 rigid body driven through joints.

The robot is a dynamic disc. As in pymunk's *tank* example, a kinematic *control body* carries the
commanded velocity and drags the robot along with a [`pymunk.PivotJoint`][pymunk.PivotJoint]
(linear) and a [`pymunk.GearJoint`][pymunk.GearJoint] (angular) whose ``max_force`` bounds the
traction, so the robot speeds up and turns with a short transient and is pushed back by what it
touches. Walls and obstacle edges (of the level's arena) are static segments; a collision is a
real contact reported by ``space.on_collision``. Ranges come from ``Space.segment_query_first``
(``alpha`` × range), skipping the robot by shape filter.

The space (callback included: a module-level function writing to a dict) pickles with the env.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pymunk
from numpy.typing import NDArray

from mf_gym.envs.lasernav.arena import MAX_RANGE, ROBOT_RADIUS
from mf_gym.envs.lasernav.base import CONTROL_PERIOD, LINEAR_SPEED, LaserNavBase, wrap_angle

__all__ = ["LaserNavPhysics"]

_ROBOT_TYPE = 1
_WALL_TYPE = 2
_ROBOT_CATEGORY = 0b10
_RAY_FILTER = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ _ROBOT_CATEGORY)


def _on_contact(arbiter: pymunk.Arbiter, space: pymunk.Space, data: dict[str, Any]) -> None:
    data["contact"] = True


class LaserNavPhysics(LaserNavBase):
    """LaserNav on a pymunk rigid body with bounded traction and real contacts.

    Args:
        substeps: Physics steps per control period (``dt = CONTROL_PERIOD / substeps``).
        mass: Mass of the robot [kg].
        max_force: Traction of the linear joint [N]; bounds the robot's acceleration.
        max_torque: Traction of the angular joint [N·m].
        **kwargs: Those of [`LaserNavBase`][mf_gym.envs.lasernav.base.LaserNavBase].
    """

    def __init__(
        self,
        substeps: int = 10,
        mass: float = 1.0,
        max_force: float = 2.0,
        max_torque: float = 0.2,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if substeps < 1:
            raise ValueError(f"substeps must be at least 1, got {substeps}")
        self.substeps = int(substeps)
        self.mass = float(mass)
        self.max_force = float(max_force)
        self.max_torque = float(max_torque)
        self._place(self.start)

    def _build(self) -> None:
        """A fresh space: static walls, the robot, its control body and joints."""
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = 1e-3
        for ax, ay, bx, by in self.arena.segments:
            seg = pymunk.Segment(space.static_body, (ax, ay), (bx, by), 0.0)
            seg.collision_type = _WALL_TYPE
            seg.friction = 0.5
            space.add(seg)
        moment = pymunk.moment_for_circle(self.mass, 0.0, ROBOT_RADIUS)
        robot = pymunk.Body(self.mass, moment)
        shape = pymunk.Circle(robot, ROBOT_RADIUS)
        shape.collision_type = _ROBOT_TYPE
        shape.friction = 0.5
        shape.filter = pymunk.ShapeFilter(categories=_ROBOT_CATEGORY)
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        pivot = pymunk.PivotJoint(control, robot, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0  # velocity coupling only: no position correction
        pivot.max_force = self.max_force
        gear = pymunk.GearJoint(control, robot, 0.0, 1.0)
        gear.error_bias = 0.0
        gear.max_bias = 0.0
        gear.max_force = self.max_torque
        space.add(robot, shape, control, pivot, gear)
        self._contact: dict[str, Any] = {"contact": False}
        space.on_collision(_ROBOT_TYPE, _WALL_TYPE, begin=_on_contact, data=self._contact)
        self.space, self._robot, self._control = space, robot, control

    def _place(self, pose: NDArray[np.float64]) -> None:
        self._build()
        self._robot.position = (float(pose[0]), float(pose[1]))
        self._robot.angle = float(pose[2])
        self._robot.velocity = (0.0, 0.0)
        self._robot.angular_velocity = 0.0
        self._control.position = self._robot.position
        self._control.angle = self._robot.angle
        self.space.reindex_shapes_for_body(self._robot)

    def _advance(self, omega: float) -> bool:
        dt = CONTROL_PERIOD / self.substeps
        self._contact["contact"] = False
        for _ in range(self.substeps):
            heading = self._robot.angle
            self._control.velocity = (
                LINEAR_SPEED * np.cos(heading),
                LINEAR_SPEED * np.sin(heading),
            )
            self._control.angular_velocity = omega
            self.space.step(dt)
            if self._contact["contact"]:
                return True
        return False

    def _pose(self) -> NDArray[np.float64]:
        x, y = self._robot.position
        return np.array([x, y, wrap_angle(self._robot.angle)])

    def _ranges(self) -> NDArray[np.float64]:
        x, y = self._robot.position
        angles = self._robot.angle + self.beam_offsets
        out = np.full(self.n_beams, MAX_RANGE)
        for i, a in enumerate(angles):
            end = (x + MAX_RANGE * np.cos(a), y + MAX_RANGE * np.sin(a))
            hit = self.space.segment_query_first((x, y), end, 0.0, _RAY_FILTER)
            if hit is not None:
                out[i] = hit.alpha * MAX_RANGE
        return out
