"""RandomControl: drive a cart over a hilly track to a goal, chains drawn at random.

A cart on a track ``[0, L]`` with a hilly profile ``h(x) = A sin(2π f x / L + φ)`` pushes left,
coasts or pushes right (three actions); gravity pulls it along the slope, friction slows it. It
starts at rest in the first part of the track and must reach ``x ≥ x_goal`` near the right end.
The push is weaker than the steepest slope's pull and every chain is drawn so that the cart
has to swing back and forth first (a drawn mountain car): a seed redraws its world until, on the
top's physics without noise, pushing right throughout does not arrive and pumping energy
(pushing along the speed) does, so no constant action solves a chain. What the seed draws: the
track's length, the hills, the push, friction, the time step, the goal; the reward's shape
(``"goal"``, ``"cost"``, ``"mixed"`` as in RandomNav, with a cost per push in some chains), its
scale (log-uniform over ``[0.1, 100]``) and whether the range is declared; the top's noise; and
per lower level a gap (other gravity, friction, push, less noise), in some chains a level that
misleads (a push strong enough to climb straight up where the real cart cannot).

The state and the observation are ``(x, v)``; the chain's planner grid has 12 × 12 cells.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_gym.envs.random.nav import draw_reward_shape

#: Draws a seed may take to find a chain that needs swinging (see `draw_control`).
MAX_DRAWS = 200

__all__ = ["ControlLevel", "ControlLevelSpec", "ControlReward", "ControlTask", "draw_control"]

#: Planner cells per dimension.
GRID_CELLS = 12


@dataclass(frozen=True)
class ControlReward:
    """The reward of a step from ``s`` with action ``a`` to ``s_next`` (batched over rows).

    Attributes:
        x_goal: The goal: ``x >= x_goal``.
        r_step: Reward of a step that does not reach the goal.
        r_goal: Reward of the step that reaches it.
        r_push: Added for a push (actions 0 and 2).
    """

    x_goal: float
    r_step: float
    r_goal: float
    r_push: float

    next_state_only = False

    def __call__(self, s: Any, a: Any, s_next: Any) -> Any:
        S2 = np.atleast_2d(np.asarray(s_next, dtype=np.float64))
        A = np.atleast_1d(np.asarray(a))
        r = np.where(S2[:, 0] >= self.x_goal, self.r_goal, self.r_step)
        r = r + np.where(A.astype(np.int64) != 1, self.r_push, 0.0)
        return float(r[0]) if np.ndim(s_next) == 1 else r

    def bounds(self) -> tuple[float, float]:
        """``(r_min, r_max)`` over every step."""
        values = [self.r_goal, self.r_step, self.r_goal + self.r_push, self.r_step + self.r_push]
        return float(min(values)), float(max(values))


@dataclass(frozen=True)
class ControlTerminal:
    """Whether the cart is at the goal."""

    x_goal: float

    def __call__(self, s: Any) -> bool:
        return bool(float(s[0]) >= self.x_goal)


@dataclass(frozen=True)
class ControlLevelSpec:
    """One level's physics (SI units).

    Attributes:
        gravity: Acceleration along a slope of 1.
        push: Acceleration of a push.
        friction: Linear drag coefficient (1/s).
        noise: Std of the Gaussian noise on the velocity after a step (m/s).
        gaps: What differs from the level above, in words.
    """

    gravity: float
    push: float
    friction: float
    noise: float
    gaps: tuple[str, ...] = ()


@dataclass(frozen=True)
class ControlTask:
    """Everything a seed draws for a RandomControl chain (levels lowest fidelity first)."""

    seed: int
    length: float
    amplitude: float
    frequency: float
    phase: float
    v_max: float
    dt: float
    x_start: float
    reward: ControlReward
    reward_shape: str
    reward_scale: float
    declare_range: bool
    levels: tuple[ControlLevelSpec, ...]
    max_steps: int

    def slope(self, x: float) -> float:
        """``h'(x)``."""
        w = 2.0 * np.pi * self.frequency / self.length
        return float(self.amplitude * w * np.cos(w * x + self.phase))

    def max_slope(self) -> float:
        """The steepest slope of the track."""
        return float(self.amplitude * 2.0 * np.pi * self.frequency / self.length)

    def advance(
        self, spec: ControlLevelSpec, x: float, v: float, action: int, kick: float = 0.0
    ) -> tuple[float, float]:
        """One time step of a level's physics from ``(x, v)``: the new ``(x, v)`` (``kick`` is
        the noise added to the speed)."""
        acc = spec.push * (action - 1) - spec.gravity * self.slope(x) - spec.friction * v
        v = float(np.clip(v + self.dt * acc + kick, -self.v_max, self.v_max))
        x = x + self.dt * v
        if x <= 0.0:  # the left end stops the cart
            x, v = 0.0, 0.0
        return min(x, self.length), v

    def arrives(self, policy: Any) -> bool:
        """Whether ``policy(x, v) -> action`` takes the top level's cart, without noise, from
        the start to the goal within the time limit."""
        x, v = self.x_start, 0.0
        for _ in range(self.max_steps):
            x, v = self.advance(self.levels[-1], x, v, int(policy(x, v)))
            if x >= self.reward.x_goal:
                return True
        return False

    def describe(self) -> str:
        """A one-line summary."""
        top = self.levels[-1]
        gaps = "; ".join(
            f"L{k}: {', '.join(lv.gaps) or 'as above'}" for k, lv in enumerate(self.levels[:-1])
        )
        return (
            f"control track {self.length:.2f} m, push/slope force "
            f"{top.push / (top.gravity * self.max_slope()):.2f}, reward {self.reward_shape} "
            f"x{self.reward_scale:.3g}, range {'' if self.declare_range else 'not '}declared, "
            f"top noise {top.noise:.3f}; {gaps}"
        )


class ControlLevel(gym.Env[NDArray[np.float32], np.int64]):
    """One level of a RandomControl chain; observation and state ``(x, v)``.

    Args:
        task: The drawn chain.
        level: Which of its levels.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, task: ControlTask, level: int) -> None:
        self.task = task
        self.level = int(level)
        self.spec_ = task.levels[self.level]
        self.action_space = spaces.Discrete(3)
        self.low = np.array([0.0, -task.v_max])
        self.high = np.array([task.length, task.v_max])
        self.observation_space = spaces.Box(
            self.low.astype(np.float32), self.high.astype(np.float32), dtype=np.float32
        )
        if task.declare_range:
            self.reward_range = task.reward.bounds()
        self._s = np.array([task.x_start, 0.0])
        self._t = 0

    def get_state(self) -> NDArray[np.float64]:
        """``(x, v)``."""
        return self._s.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if options and options.get("state") is not None:
            s = np.asarray(options["state"], dtype=np.float64).reshape(2)
            self._s = np.clip(s, self.low, self.high)
        else:
            x = self.task.x_start + self.np_random.uniform(-0.02, 0.02) * self.task.length
            self._s = np.array([x, 0.0])
        self._t = 0
        return self._s.astype(np.float32), {}

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not self.action_space.contains(a):
            raise ValueError(f"action must be 0, 1 or 2, got {action!r}")
        task, lv = self.task, self.spec_
        kick = float(self.np_random.normal(0.0, lv.noise)) if lv.noise > 0 else 0.0
        x, v = task.advance(lv, float(self._s[0]), float(self._s[1]), a, kick)
        s_next = np.array([x, v])
        reward = float(task.reward(self._s, a, s_next))
        self._s = s_next
        self._t += 1
        terminated = x >= task.reward.x_goal
        truncated = self._t >= task.max_steps and not terminated
        return self._s.astype(np.float32), reward, terminated, truncated, {}


def draw_control(
    seed: int, n_levels: int | None = None, declare_range: bool | None = None
) -> ControlTask:
    """Draw a RandomControl chain (arguments as `mf_gym.envs.random.nav.draw_nav`).

    Raises:
        ValueError: When ``n_levels`` is not 2, 3 or 4.
    """
    rng = np.random.default_rng([seed, 0x4354])
    # drawn whether or not given, so that a seed draws the same world either way
    drawn_levels = int(rng.integers(2, 4))
    n_levels = drawn_levels if n_levels is None else n_levels
    if n_levels not in (2, 3, 4):
        raise ValueError(f"n_levels must be 2, 3 or 4, got {n_levels!r}")
    # Redraw until the cart must swing and can: pushing right throughout does not arrive,
    # pumping energy (push along the speed) does, on the top's physics without noise.
    for _ in range(MAX_DRAWS):
        length = float(rng.uniform(1.0, 3.0))
        frequency = float(rng.choice([0.75, 1.0, 1.25]))
        phase = float(rng.uniform(0, 2 * np.pi))
        amplitude = float(rng.uniform(0.03, 0.12)) * length
        gravity = 9.8
        max_slope = amplitude * 2.0 * np.pi * frequency / length
        ratio = float(rng.uniform(0.4, 1.0))  # push over the steepest slope's pull
        push = ratio * gravity * max_slope
        friction = float(rng.uniform(0.0, 0.5))
        v_max = float(np.sqrt(2.0 * push * length)) * 0.8
        # a time step in which a push changes the speed by about one of the planner's cells (a
        # finer one leaves every step inside its cell, and no grid model can plan with that)
        dt = float(2.0 * v_max / GRID_CELLS / push * rng.uniform(0.8, 1.25))
        reward_shape, scale, r_step, r_goal = draw_reward_shape(rng)
        r_push = -float(rng.uniform(0.0, 0.3)) * max(abs(r_step), 0.05) * (rng.random() < 0.4)
        reward = ControlReward(
            float(length * rng.uniform(0.85, 0.93)), r_step * scale, r_goal * scale, r_push * scale
        )
        drawn_declare = bool(rng.random() < 0.5)
        declare_range = drawn_declare if declare_range is None else declare_range
        top = ControlLevelSpec(gravity, push, friction, float(rng.uniform(0.0, 0.05)) * v_max)
        levels = [top]
        misleads = rng.random() < 0.25
        mislead_level = int(rng.integers(0, n_levels - 1)) if misleads else -1
        for k in range(n_levels - 2, -1, -1):
            above = levels[0]
            distance = n_levels - 1 - k
            g = above.gravity * (1.0 + rng.uniform(-0.15, 0.15) * distance)
            p = above.push * (1.0 + rng.uniform(-0.1, 0.1) * distance)
            mu = above.friction * rng.uniform(0.5, 1.5)
            gaps = [f"gravity x{g / above.gravity:.2f}", f"push x{p / above.push:.2f}"]
            if k == mislead_level:
                p = max(p, 1.5 * g * max_slope)
                gaps.append("a misleading push")
            noise = above.noise * float(rng.uniform(0.0, 0.6))
            levels.insert(0, ControlLevelSpec(g, p, mu, noise, tuple(gaps)))
        task = ControlTask(
            seed=int(seed),
            length=length,
            amplitude=amplitude,
            frequency=frequency,
            phase=phase,
            v_max=v_max,
            dt=dt,
            x_start=float(length * rng.uniform(0.1, 0.4)),
            reward=reward,
            reward_shape=reward_shape,
            reward_scale=scale,
            declare_range=bool(declare_range),
            levels=tuple(levels),
            max_steps=60,
        )
        if not task.arrives(lambda x, v: 2) and task.arrives(lambda x, v: 2 if v >= 0 else 0):
            return task
    raise RuntimeError(f"RandomControl seed {seed}: no swinging chain in {MAX_DRAWS} draws")
