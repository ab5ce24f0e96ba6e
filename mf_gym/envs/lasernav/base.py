"""What every LaserNav level shares: spaces, actions, reward, placing, rendering.

The robot drives at a constant `LINEAR_SPEED` and each action picks one of
`N_ACTIONS` angular velocities, evenly spaced in ``[-OMEGA_MAX, OMEGA_MAX]`` (action 9 drives
straight), held for `CONTROL_PERIOD`. The observation is ``n_beams`` laser ranges in
``[MIN_RANGE, MAX_RANGE]``; the reward is the sum of the readings, or `COLLISION_REWARD`
on a collision, which ends the episode (``terminated=True``). There is no goal.

The simulator state is the pose ``(x, y, θ)``, shape ``(3,)``, the same coordinates at every level.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_gym.envs.lasernav.arena import (
    DEFAULT_ARENA,
    DEFAULT_FAN,
    MAX_RANGE,
    MIN_RANGE,
    ROBOT_RADIUS,
    ROOM_SIZE,
    Arena,
    beam_angles,
    get_arena,
)

__all__ = [
    "COLLISION_REWARD",
    "CONTROL_PERIOD",
    "DEFAULT_START",
    "LINEAR_SPEED",
    "N_ACTIONS",
    "OMEGA_MAX",
    "POSE_TOLERANCE",
    "LaserNavBase",
]

#: Forward speed [m/s], constant (paper: 0.2 m/s).
LINEAR_SPEED = 0.2
#: Largest angular velocity [rad/s]; the actions span ``[-OMEGA_MAX, OMEGA_MAX]``.
OMEGA_MAX = 1.0
#: Number of angular-velocity actions (paper: 19).
N_ACTIONS = 19
#: How long one action is held [s]: one step moves the robot 0.1 m.
CONTROL_PERIOD = 0.5
#: Reward of a collision, which ends the episode.
COLLISION_REWARD = -50.0
#: Default start pose ``(x, y, θ)``: the middle of the room, facing east (+x).
DEFAULT_START = (5.0, 5.0, 0.0)
#: How far [m] a placed robot may overlap an edge and still count as free. The physics levels
#: report a collision only past their contact slop, so a pose they reach without colliding can
#: lie a fraction of a millimetre inside the robot's radius from an edge (measured: 0.3 mm
#: against a box on LaserNav's pybullet level); switching carries it to the next level, which
#: must accept it.
POSE_TOLERANCE = 5e-3


def wrap_angle(theta: float) -> float:
    """``theta`` wrapped into ``[-π, π)``."""
    return float((theta + np.pi) % (2.0 * np.pi) - np.pi)


class LaserNavBase(gym.Env[NDArray[np.float32], np.int64]):
    """Common part of the LaserNav levels; a level supplies the simulator.

    A subclass implements `_place` (put the robot at a pose, at rest), `_advance`
    (hold an angular velocity for one control period, return whether it collided), `_pose`
    and `_ranges`, simulating in ``self.arena`` (set before the subclass builds its simulator).
    Each level holds its own arena, so one process can hold chains in different arenas
    (``mf_gym/LaserNav-v0`` and ``mf_gym/LaserNavOpen-v0``). A pose is free when the robot's
    disc overlaps no edge by more than `POSE_TOLERANCE`.

    Args:
        arena: An `Arena` (`mf_gym.envs.lasernav.arena`) or the name of a shipped one
            (``"cluttered"``, the default, or ``"open"``).
        n_beams: Number of laser beams.
        fan: Angle between the first and the last beam [rad]; the beams are spread evenly over
            it, centred on the heading (default 6·π/8: 7 beams are π/8 apart).
        start: Default start pose ``(x, y, θ)``.
        start_noise: Half-width of the uniform noise added to the start pose on reset:
            ``(metres, radians)``, drawn from ``self.np_random``. ``(0, 0)`` starts exactly at
            ``start``.
        render_mode: ``None`` or ``"rgb_array"``.

    Raises:
        ValueError: When an argument is invalid (an unknown arena name among them) or the
            start pose is blocked in the arena.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 2}  # noqa: RUF012

    def __init__(
        self,
        arena: str | Arena = DEFAULT_ARENA,
        n_beams: int = 7,
        fan: float = DEFAULT_FAN,
        start: tuple[float, float, float] = DEFAULT_START,
        start_noise: tuple[float, float] = (0.1, 0.1),
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if not 0.0 <= fan <= 2.0 * np.pi:
            raise ValueError(f"fan must be in [0, 2π], got {fan}")
        if start_noise[0] < 0 or start_noise[1] < 0:
            raise ValueError(f"start_noise must be non-negative, got {start_noise}")
        self.arena = get_arena(arena)
        self.n_beams = int(n_beams)
        self.fan = float(fan)
        self.beam_offsets = beam_angles(self.n_beams, self.fan)
        self.start = np.asarray(start, dtype=np.float64)
        self.start_noise = (float(start_noise[0]), float(start_noise[1]))
        self._check_pose(self.start)
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.Box(
            MIN_RANGE, MAX_RANGE, shape=(self.n_beams,), dtype=np.float32
        )
        self.state_space = spaces.Box(
            np.array([0.0, 0.0, -np.pi]),
            np.array([ROOM_SIZE, ROOM_SIZE, np.pi]),
            dtype=np.float64,
        )
        #: Angular velocity of each action [rad/s], shape ``(N_ACTIONS,)``.
        self.omegas = np.linspace(-OMEGA_MAX, OMEGA_MAX, N_ACTIONS)
        #: Bounds of one step's reward: a collision, or every beam at its longest range.
        self.reward_range = (COLLISION_REWARD, self.n_beams * MAX_RANGE)
        self._obs = np.full(self.n_beams, MAX_RANGE, dtype=np.float32)
        self._crashed = False

    # ------------------------------------------------------------------ simulator hooks
    @abstractmethod
    def _place(self, pose: NDArray[np.float64]) -> None:
        """Put the robot at ``pose`` at rest (and clear any contact or actuator state)."""

    @abstractmethod
    def _advance(self, omega: float) -> bool:
        """Hold angular velocity ``omega`` for one control period; return whether it collided."""

    @abstractmethod
    def _pose(self) -> NDArray[np.float64]:
        """The current pose ``(x, y, θ)`` with θ in ``[-π, π)``."""

    @abstractmethod
    def _ranges(self) -> NDArray[np.float64]:
        """Laser readings at the current pose, shape ``(n_beams,)`` (not yet clipped)."""

    # ------------------------------------------------------------------ gymnasium API
    def get_state(self) -> NDArray[np.float64]:
        """The pose ``(x, y, θ)``, shape ``(3,)``, θ in ``[-π, π)``."""
        return self._pose()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode at the (noisy) default start or at ``options["state"]``.

        Raises:
            ValueError: When the given pose is not of shape ``(3,)``, not finite, or the robot
                would overlap a wall or an obstacle there (the message names it).
        """
        super().reset(seed=seed)
        state = (options or {}).get("state")
        if state is None:
            dxy, dth = self.start_noise
            noise = self.np_random.uniform(-1.0, 1.0, size=3) * np.array([dxy, dxy, dth])
            pose = self.start + noise
        else:
            pose = np.asarray(state, dtype=np.float64).reshape(-1)
            if pose.shape != (3,) or not np.all(np.isfinite(pose)):
                raise ValueError(f"LaserNav state must be a finite pose (x, y, θ), got {state}")
        pose = np.array([pose[0], pose[1], wrap_angle(pose[2])])
        self._check_pose(pose)
        self._place(pose)
        self._crashed = False
        self._obs = self._observe()
        return self._obs.copy(), {"pose": self._pose()}

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < N_ACTIONS:
            raise ValueError(f"LaserNav action must be in [0, {N_ACTIONS - 1}], got {action!r}")
        if self._crashed:
            raise RuntimeError("LaserNav: step() called after a collision; call reset()")
        collided = self._advance(float(self.omegas[a]))
        self._obs = self._observe()
        if collided:
            self._crashed = True
            reward = COLLISION_REWARD
        else:
            reward = float(self._obs.sum(dtype=np.float64))
        return self._obs.copy(), reward, collided, False, {"collision": collided}

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        return self.arena.render(self._pose(), self._obs.astype(np.float64), self.beam_offsets)

    # ------------------------------------------------------------------ helpers
    def _observe(self) -> NDArray[np.float32]:
        return np.clip(self._ranges(), MIN_RANGE, MAX_RANGE).astype(np.float32)

    def _check_pose(self, pose: NDArray[np.float64]) -> None:
        blocker = self.arena.blocking_obstacle(
            float(pose[0]), float(pose[1]), ROBOT_RADIUS - POSE_TOLERANCE
        )
        if blocker is not None:
            raise ValueError(
                f"LaserNav pose ({pose[0]:.3f}, {pose[1]:.3f}) is blocked by {blocker}"
            )
