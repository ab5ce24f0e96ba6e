"""GridNav's 3-D level: a pybullet robot on a floor among the same four walls.

A headless pybullet world (``p.DIRECT``, one physics client per env, ``physicsClientId`` on every
call) with gravity, a floor, the four walls and the border as boxes 1 m high, and the robot: a low
cylinder (radius 0.3 m, 1 kg) that slides on the floor. It adds what the pymunk level lacks:

* **ground friction**: Coulomb friction between robot and floor (``ground_friction``) brakes the
  robot, so that it covers less than the commanded cell;
* **actuation lag**: the velocity set-point follows the command through a first-order lag
  (time constant ``lag``), and a force-limited proportional controller tracks the set-point;
* **sensor noise**: the observation is the position plus ``N(0, sensor_noise²)`` per axis, drawn
  from ``self.np_random`` (clipped to the arena). ``get_state()`` is the true position, which the
  reward and state transfer use.

One action lasts ``action_time`` seconds of ``dt`` steps; the command is zero for the last
``brake_time`` seconds and the robot ends the action at rest, so its ``(x, y)`` is the whole state.
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from mf_gym.envs.gridnav.base import GridNavLevel
from mf_gym.envs.gridnav.layout import ALL_WALLS, ARENA_SIZE, ROBOT_RADIUS, GridNavLayout, Rect

__all__ = ["GridNavBullet"]

_ROBOT_HEIGHT = 0.1
_WALL_HEIGHT = 1.0


class GridNavBullet(GridNavLevel):
    """A pybullet cylinder driven by velocity commands with ground friction, lag and sensor noise.

    With the defaults a free move covers about 0.93 m (the pymunk level: 1 m). Pickling
    reconnects to a fresh physics client, rebuilds the world and puts the robot back where it was;
    `close` disconnects.

    Args:
        walls: Wall rectangles ``(x0, y0, x1, y1)`` on whole cells (default: the paper's four).
        start: Start cell ``(i, j)``.
        goal: Goal cell ``(i, j)``.
        diagonals: Add the four diagonal moves (``Discrete(8)``).
        mass: Mass of the robot, kg.
        max_force: Largest drive force, N.
        gain: Proportional gain of the velocity controller, 1/s (force = mass · gain · error).
        speed: Commanded speed along a compass direction, m/s.
        lag: Time constant of the first-order actuation lag, s.
        ground_friction: Friction coefficient between robot and floor.
        wall_friction: Friction coefficient of the walls.
        sensor_noise: Standard deviation of the position sensor's noise, m.
        action_time: Duration of one action, s.
        brake_time: Final part of an action with a zero command, s.
        dt: Physics time step, s.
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
        max_force: float = 30.0,
        gain: float = 30.0,
        speed: float = 2.5,
        lag: float = 0.05,
        ground_friction: float = 0.2,
        wall_friction: float = 0.5,
        sensor_noise: float = 0.02,
        action_time: float = 0.5,
        brake_time: float = 0.1,
        dt: float = 1.0 / 60.0,
        render_mode: str | None = None,
    ) -> None:
        positive = {"mass": mass, "max_force": max_force, "gain": gain, "speed": speed, "lag": lag}
        for name, value in positive.items():
            if not value > 0.0:
                raise ValueError(f"GridNavBullet {name} must be positive, got {value}")
        if not (ground_friction >= 0.0 and wall_friction >= 0.0 and sensor_noise >= 0.0):
            raise ValueError("GridNavBullet frictions and sensor_noise must be >= 0")
        if not 0.0 < dt <= action_time or not 0.0 <= brake_time < action_time:
            raise ValueError(
                "GridNavBullet needs 0 < dt <= action_time and 0 <= brake_time < action_time, "
                f"got dt={dt}, action_time={action_time}, brake_time={brake_time}"
            )
        super().__init__(GridNavLayout(walls, start, goal, diagonals), render_mode)
        self.mass, self.max_force, self.gain = float(mass), float(max_force), float(gain)
        self.speed, self.lag = float(speed), float(lag)
        self.ground_friction, self.wall_friction = float(ground_friction), float(wall_friction)
        self.sensor_noise = float(sensor_noise)
        self.dt = float(dt)
        self.n_substeps = max(1, round(action_time / dt))
        self.n_drive = self.n_substeps - round(brake_time / dt)
        self.client = -1
        self._connect()
        self._place(self.layout.start_position)

    # ------------------------------------------------------------------ world
    def _connect(self) -> None:
        cid = p.connect(p.DIRECT)
        if cid < 0:
            raise RuntimeError("GridNavBullet could not connect to a pybullet physics server")
        self.client = cid
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
        p.setTimeStep(self.dt, physicsClientId=cid)
        floor = p.createMultiBody(
            0.0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid), physicsClientId=cid
        )
        p.changeDynamics(floor, -1, lateralFriction=1.0, physicsClientId=cid)
        n, t = ARENA_SIZE, 0.5
        boxes = [(-t, -t, n + t, 0.0), (-t, n, n + t, n + t), (-t, 0.0, 0.0, n), (n, 0.0, n + t, n)]
        self._walls = []
        for x0, y0, x1, y1 in boxes + list(self.layout.walls):
            half = [(x1 - x0) / 2, (y1 - y0) / 2, _WALL_HEIGHT / 2]
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
            centre = [(x0 + x1) / 2, (y0 + y1) / 2, _WALL_HEIGHT / 2]
            wall = p.createMultiBody(0.0, shape, basePosition=centre, physicsClientId=cid)
            p.changeDynamics(wall, -1, lateralFriction=self.wall_friction, physicsClientId=cid)
            self._walls.append(wall)
        shape = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=ROBOT_RADIUS, height=_ROBOT_HEIGHT, physicsClientId=cid
        )
        self._robot = p.createMultiBody(
            self.mass, shape, basePosition=[0.0, 0.0, _ROBOT_HEIGHT / 2], physicsClientId=cid
        )
        # The floor contact sets the friction (pybullet multiplies the two coefficients); a large
        # inertia keeps the cylinder upright without constraining its translation.
        p.changeDynamics(
            self._robot,
            -1,
            lateralFriction=self.ground_friction,
            rollingFriction=0.0,
            spinningFriction=0.0,
            restitution=0.0,
            linearDamping=0.0,
            angularDamping=0.0,
            localInertiaDiagonal=[1e3, 1e3, 1e3],
            physicsClientId=cid,
        )

    def close(self) -> None:
        """Disconnect from the physics server (safe to call twice)."""
        if self.client >= 0:
            with contextlib.suppress(p.error):
                p.disconnect(physicsClientId=self.client)
            self.client = -1
        super().close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # at shutdown pybullet may be torn down already
            self.close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_position"] = self.get_state() if self.client >= 0 else None
        for key in ("client", "_robot", "_walls"):
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        position = state.pop("_position")
        self.__dict__.update(state)
        self.client = -1
        self._connect()
        self._place(self.layout.start_position if position is None else position)

    # ------------------------------------------------------------------ level
    def get_state(self) -> NDArray[np.float64]:
        """The true position ``(x, y)`` of the robot, shape ``(2,)``."""
        pos, _ = p.getBasePositionAndOrientation(self._robot, physicsClientId=self.client)
        return np.array(pos[:2], dtype=np.float64)

    def _observation(self) -> NDArray[np.float32]:
        obs = self.get_state()
        if self.sensor_noise > 0.0:
            obs = obs + self.sensor_noise * self.np_random.standard_normal(2)
        return np.clip(obs, 0.0, ARENA_SIZE).astype(np.float32)

    def _place(self, position: NDArray[np.float64]) -> None:
        p.resetBasePositionAndOrientation(
            self._robot,
            [float(position[0]), float(position[1]), _ROBOT_HEIGHT / 2],
            [0.0, 0.0, 0.0, 1.0],
            physicsClientId=self.client,
        )
        p.resetBaseVelocity(self._robot, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], self.client)

    def _touching(self) -> bool:
        cid = self.client
        return any(
            p.getContactPoints(self._robot, wall, physicsClientId=cid) for wall in self._walls
        )

    def _move(self, displacement: NDArray[np.float64]) -> dict[str, Any]:
        cid, robot = self.client, self._robot
        command = np.asarray(displacement, dtype=np.float64) * self.speed
        setpoint = np.zeros(2)
        alpha = self.dt / (self.lag + self.dt)
        for k in range(self.n_substeps):
            target = command if k < self.n_drive else np.zeros(2)
            setpoint += alpha * (target - setpoint)
            velocity, _ = p.getBaseVelocity(robot, physicsClientId=cid)
            force = self.mass * self.gain * (setpoint - np.asarray(velocity[:2]))
            norm = float(np.hypot(*force))
            if norm > self.max_force:
                force *= self.max_force / norm
            pos, _ = p.getBasePositionAndOrientation(robot, physicsClientId=cid)
            p.applyExternalForce(
                robot, -1, [force[0], force[1], 0.0], pos, p.WORLD_FRAME, physicsClientId=cid
            )
            p.stepSimulation(physicsClientId=cid)
        contact = self._touching()
        pos, _ = p.getBasePositionAndOrientation(robot, physicsClientId=cid)
        self._place(np.asarray(pos[:2]))  # at rest and upright: (x, y) is the whole state
        return {"contact": contact}
