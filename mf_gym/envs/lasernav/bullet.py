"""LaserNav, highest fidelity ("the real world"): a pybullet robot with friction, lag and noise.

The robot is a flat cylinder resting on a ground plane with friction, among walls and obstacle
boxes that match the arena exactly. Each physics step the base velocity is commanded (constant
forward speed along the heading, the *lagged* angular velocity); friction with the ground and
contacts then act during the step. The angular velocity follows the command with a first-order
lag of time constant ``actuation_lag``. Ranges come from one ``rayTestBatch`` from the robot's
centre, plus Gaussian noise of std ``range_noise`` (drawn from ``self.np_random``) clipped into
the observation space. A collision is a contact point between the robot and a wall or obstacle.

Each env owns a headless ``p.DIRECT`` client and passes ``physicsClientId`` to every call. Each
reset rebuilds the world (``resetSimulation``), so an episode does not depend on the ones before.
It pickles by the robot's base state: unpickling connects a new client, rebuilds the world and
restores the robot's pose and velocities (bullet's contact caches are not carried over).
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from mf_gym.envs.lasernav.arena import MAX_RANGE, ROBOT_RADIUS, ROOM_SIZE
from mf_gym.envs.lasernav.base import CONTROL_PERIOD, LINEAR_SPEED, LaserNavBase, wrap_angle

__all__ = ["LaserNavBullet"]

_ROBOT_HEIGHT = 0.1
_WALL_HEIGHT = 0.5
_WALL_THICKNESS = 0.2
_CASTER_RADIUS = 0.02
#: Height of the robot's centre above the ground when it rests on its caster.
_BASE_Z = _CASTER_RADIUS + _ROBOT_HEIGHT / 2
_RAY_HEIGHT = _BASE_Z
#: The centre of mass sits at the caster's contact: ground friction then cannot tip the robot.
_COM_Z = 0.001
#: Collision groups: rays see walls and obstacles only.
_WORLD_GROUP = 0b01
_ROBOT_GROUP = 0b10
#: A contact closer than this [m] counts as a collision (bullet reports near misses too).
_CONTACT_DISTANCE = 1e-3


class LaserNavBullet(LaserNavBase):
    """LaserNav in pybullet: ground friction, actuation lag and range noise.

    Args:
        range_noise: Std of the Gaussian noise on each range [m]; 0 disables it.
        actuation_lag: Time constant of the first-order lag of the angular velocity [s];
            0 applies the command at once. The lag state starts at 0 after each reset.
        friction: Lateral friction coefficient of the ground and the robot.
        time_step: Physics step [s]; ``CONTROL_PERIOD`` must be a multiple of it.
        **kwargs: Those of [`LaserNavBase`][mf_gym.envs.lasernav.base.LaserNavBase].

    Raises:
        ValueError: When an argument is invalid.
    """

    def __init__(
        self,
        range_noise: float = 0.02,
        actuation_lag: float = 0.2,
        friction: float = 0.1,
        time_step: float = 1.0 / 60.0,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if range_noise < 0 or actuation_lag < 0 or friction < 0:
            raise ValueError("range_noise, actuation_lag and friction must be non-negative")
        substeps = CONTROL_PERIOD / time_step
        if time_step <= 0 or abs(substeps - round(substeps)) > 1e-6:
            raise ValueError(f"time_step must divide {CONTROL_PERIOD} s, got {time_step}")
        self.range_noise = float(range_noise)
        self.actuation_lag = float(actuation_lag)
        self.friction = float(friction)
        self.time_step = float(time_step)
        self.substeps = round(substeps)
        self._client = -1
        self._connect()
        self._place(self.start)

    # ------------------------------------------------------------------ world
    def _connect(self) -> None:
        self._client = p.connect(p.DIRECT)
        self._build()

    def _build(self) -> None:
        """A fresh world: solver caches from an earlier episode would break seeded determinism."""
        cid = self._client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
        p.setTimeStep(self.time_step, physicsClientId=cid)
        ground = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        self._ground = p.createMultiBody(0.0, ground, physicsClientId=cid)
        p.changeDynamics(self._ground, -1, lateralFriction=self.friction, physicsClientId=cid)
        s, t = ROOM_SIZE, _WALL_THICKNESS
        boxes = [  # (centre x, centre y, half x, half y): walls outside the room, then obstacles
            (s / 2, -t / 2, s / 2 + t, t / 2),
            (s / 2, s + t / 2, s / 2 + t, t / 2),
            (-t / 2, s / 2, t / 2, s / 2 + t),
            (s + t / 2, s / 2, t / 2, s / 2 + t),
        ]
        boxes += [(*b.center, *b.half_extents) for b in self.arena.obstacles]
        self._walls: list[int] = []
        for cx, cy, hx, hy in boxes:
            half = [hx, hy, _WALL_HEIGHT / 2]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
            body = p.createMultiBody(
                0.0, col, basePosition=[cx, cy, _WALL_HEIGHT / 2], physicsClientId=cid
            )
            p.setCollisionFilterGroupMask(body, -1, _WORLD_GROUP, -1, physicsClientId=cid)
            self._walls.append(body)
        # The disc hovers on a small caster sphere under its centre: friction with the ground acts
        # at one point, so it slows the robot without a spinning torque that would stop turns.
        col = p.createCollisionShapeArray(
            [p.GEOM_CYLINDER, p.GEOM_SPHERE],
            radii=[ROBOT_RADIUS, _CASTER_RADIUS],
            lengths=[_ROBOT_HEIGHT, 0.0],
            collisionFramePositions=[[0, 0, 0], [0, 0, -_ROBOT_HEIGHT / 2]],
            physicsClientId=cid,
        )
        self._robot = p.createMultiBody(
            1.0,
            col,
            basePosition=[*self.start[:2], _COM_Z],
            baseInertialFramePosition=[0.0, 0.0, _COM_Z - _BASE_Z],
            physicsClientId=cid,
        )
        p.changeDynamics(self._robot, -1, lateralFriction=self.friction, physicsClientId=cid)
        p.setCollisionFilterGroupMask(self._robot, -1, _ROBOT_GROUP, -1, physicsClientId=cid)
        self._omega = 0.0

    def close(self) -> None:
        if self._client >= 0 and p.isConnected(physicsClientId=self._client):
            p.disconnect(physicsClientId=self._client)
        self._client = -1
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_client"] = -1
        state["_pickled_body"] = self._body_state() if self._client >= 0 else None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        body = state.pop("_pickled_body")
        self.__dict__.update(state)
        omega = self._omega
        self._connect()
        self._place(self.start)
        if body is not None:
            cid = self._client
            pos, orn, lin, ang = body
            p.resetBasePositionAndOrientation(self._robot, pos, orn, physicsClientId=cid)
            p.resetBaseVelocity(self._robot, lin, ang, physicsClientId=cid)
        self._omega = omega

    def _body_state(self) -> tuple[Any, ...]:
        """Position, orientation, linear and angular velocity of the robot's base."""
        cid = self._client
        pos, orn = p.getBasePositionAndOrientation(self._robot, physicsClientId=cid)
        lin, ang = p.getBaseVelocity(self._robot, physicsClientId=cid)
        return (pos, orn, lin, ang)

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # at shutdown pybullet may be torn down already
            self.close()

    # ------------------------------------------------------------------ simulator hooks
    def _place(self, pose: NDArray[np.float64]) -> None:
        self._build()
        cid = self._client
        orn = p.getQuaternionFromEuler([0.0, 0.0, float(pose[2])])
        p.resetBasePositionAndOrientation(
            self._robot,
            [float(pose[0]), float(pose[1]), _COM_Z],
            orn,
            physicsClientId=cid,
        )
        p.resetBaseVelocity(self._robot, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        self._omega = 0.0

    def _advance(self, omega: float) -> bool:
        cid = self._client
        alpha = (
            1.0 if self.actuation_lag == 0 else 1.0 - np.exp(-self.time_step / self.actuation_lag)
        )
        for _ in range(self.substeps):
            self._omega += alpha * (omega - self._omega)
            theta = self._pose()[2]
            vz = p.getBaseVelocity(self._robot, physicsClientId=cid)[0][2]
            p.resetBaseVelocity(
                self._robot,
                [LINEAR_SPEED * np.cos(theta), LINEAR_SPEED * np.sin(theta), vz],
                [0.0, 0.0, self._omega],
                physicsClientId=cid,
            )
            p.stepSimulation(physicsClientId=cid)
            for c in p.getContactPoints(bodyA=self._robot, physicsClientId=cid):
                if c[2] != self._ground and c[8] < _CONTACT_DISTANCE:
                    return True
        return False

    def _pose(self) -> NDArray[np.float64]:
        pos, orn = p.getBasePositionAndOrientation(self._robot, physicsClientId=self._client)
        yaw = p.getEulerFromQuaternion(orn)[2]
        return np.array([pos[0], pos[1], wrap_angle(yaw)])

    def _ranges(self) -> NDArray[np.float64]:
        x, y, theta = self._pose()
        ang = theta + self.beam_offsets
        z = np.full_like(ang, _RAY_HEIGHT)
        start = np.stack([np.full_like(ang, x), np.full_like(ang, y), z], axis=1)
        end = np.stack([x + MAX_RANGE * np.cos(ang), y + MAX_RANGE * np.sin(ang), z], axis=1)
        hits = p.rayTestBatch(
            start.tolist(),
            end.tolist(),
            collisionFilterMask=_WORLD_GROUP,
            physicsClientId=self._client,
        )
        ranges = np.array([h[2] if h[0] >= 0 else 1.0 for h in hits]) * MAX_RANGE
        if self.range_noise > 0:
            ranges = ranges + self.np_random.normal(0.0, self.range_noise, size=ranges.shape)
        return ranges
