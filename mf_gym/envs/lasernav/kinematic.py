"""LaserNav, lowest fidelity: an exact unicycle with numpy ray casting.

Each step moves the pose along the arc of constant speed and angular velocity for one control
period, in closed form; the robot collides when its disc touches a wall or an obstacle at the end
of the step (one step moves it 0.1 m, half its radius, so it cannot pass through an edge).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mf_gym.envs.lasernav.base import CONTROL_PERIOD, LINEAR_SPEED, LaserNavBase, wrap_angle

__all__ = ["LaserNavKinematic"]


class LaserNavKinematic(LaserNavBase):
    """LaserNav on an ideal unicycle: no dynamics, no noise, exact ranges.

    Args are those of [`LaserNavBase`][mf_gym.envs.lasernav.base.LaserNavBase].

    Example:
        >>> env = LaserNavKinematic()
        >>> obs, _ = env.reset(seed=0)
        >>> obs.shape, env.get_state().shape
        ((7,), (3,))
        >>> obs, reward, terminated, truncated, info = env.step(9)  # straight ahead
        >>> bool(abs(reward - float(obs.sum(dtype=float))) < 1e-9)
        True
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._place(self.start)

    def _place(self, pose: NDArray[np.float64]) -> None:
        self._x, self._y, self._theta = (float(v) for v in pose)

    def _advance(self, omega: float) -> bool:
        v, dt, th = LINEAR_SPEED, CONTROL_PERIOD, self._theta
        if abs(omega) < 1e-9:
            self._x += v * dt * np.cos(th)
            self._y += v * dt * np.sin(th)
        else:
            th_next = th + omega * dt
            self._x += v / omega * (np.sin(th_next) - np.sin(th))
            self._y -= v / omega * (np.cos(th_next) - np.cos(th))
        self._theta = wrap_angle(th + omega * dt)
        return self.arena.collides(self._x, self._y)

    def _pose(self) -> NDArray[np.float64]:
        return np.array([self._x, self._y, self._theta])

    def _ranges(self) -> NDArray[np.float64]:
        return self.arena.cast_rays(self._x, self._y, self._theta, self.beam_offsets)
