"""RandomNav: grid-world navigation chains drawn at random (`draw_nav`, `NavLevel`).

A point robot moves in a rectangular arena of ``nx × ny`` cells, one cell a step, with four
actions (north, east, south, west). What the seed draws:

* the arena: its size in metres (so the cell width differs from chain to chain), the cell
  counts, obstacle cells (straight walls and blocks; moving into one, or out of the arena,
  leaves the robot where it was), puddle cells, a start cell and a goal cell at least half the
  arena away, always reachable at the top;
* the reward: its shape (``"goal"``: a bonus at the goal and nothing else; ``"cost"``: a cost
  per step and none at the goal; ``"mixed"``: a small cost per step and a bonus), penalties
  for puddles and bumps, and its scale (one factor for every reward, log-uniform over
  ``[0.1, 100]``); whether the levels declare their reward range;
* the top level (the real world): moves a little short or long, a drift, Gaussian noise;
* each lower level: a gap to the level above it, larger the further down: missing or extra
  walls, other step lengths, less noise, other drift, and, in some chains, a level that
  *misleads*: it opens a gap in a wall of the top, a shortcut that is not there for real.

The reward is a function of the two positions alone (``NavReward``: the cell entered, and a
bump when the robot moved less than half a cell), the same at every level, and the chain
carries it with its terminal test and the planner's grid (one cell a step), so the
model-based learners plan with the real world's reward.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

__all__ = [
    "MOVES",
    "NavLevel",
    "NavLevelSpec",
    "NavReward",
    "NavTask",
    "draw_nav",
    "draw_reward_shape",
]

#: Unit moves of the four actions: north, east, south, west.
MOVES = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, -1.0], [-1.0, 0.0]])


@dataclass(frozen=True)
class NavReward:
    """The reward of a step from ``s`` to ``s_next`` (batched over rows), the same at every level.

    Attributes:
        cell: Cell width in metres (x, y).
        shape: ``(nx, ny)``.
        goal: The goal cell ``(i, j)``.
        puddles: Boolean ``(nx, ny)``, true in puddle cells.
        r_step: Reward of a step that ends in a free cell.
        r_goal: Reward of the step that enters the goal.
        r_puddle: Reward of a step that ends in a puddle.
        r_bump: Added when the robot moved less than half a cell (a wall or the arena's edge).
    """

    cell: tuple[float, float]
    shape: tuple[int, int]
    goal: tuple[int, int]
    puddles: NDArray[np.bool_] = field(repr=False)
    r_step: float
    r_goal: float
    r_puddle: float
    r_bump: float

    #: The reward depends on the action only through ``s_next`` and ``s``: planners may not
    #: tabulate it per next cell alone (the bump needs ``s``).
    next_state_only = False

    def cells(self, s: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The cell indices of positions ``s``, shape ``(N, 2)``."""
        i = np.clip((s[:, 0] / self.cell[0]).astype(np.int64), 0, self.shape[0] - 1)
        j = np.clip((s[:, 1] / self.cell[1]).astype(np.int64), 0, self.shape[1] - 1)
        return i, j

    def __call__(self, s: Any, a: Any, s_next: Any) -> Any:
        S = np.atleast_2d(np.asarray(s, dtype=np.float64))
        S2 = np.atleast_2d(np.asarray(s_next, dtype=np.float64))
        i, j = self.cells(S2)
        at_goal = (i == self.goal[0]) & (j == self.goal[1])
        r = np.where(at_goal, self.r_goal, np.where(self.puddles[i, j], self.r_puddle, self.r_step))
        moved = np.abs((S2 - S) / np.asarray(self.cell)).max(axis=1)
        r = r + np.where(moved < 0.5, self.r_bump, 0.0)
        return float(r[0]) if np.ndim(s) == 1 else r

    def bounds(self) -> tuple[float, float]:
        """``(r_min, r_max)`` over every step the chain can take."""
        values = [self.r_goal, self.r_step, self.r_step + self.r_bump]
        if self.puddles.any():
            values += [self.r_puddle, self.r_puddle + self.r_bump]
        return float(min(values)), float(max(values))


@dataclass(frozen=True)
class NavTerminal:
    """Whether a position lies in the goal cell."""

    cell: tuple[float, float]
    goal: tuple[int, int]

    def __call__(self, s: Any) -> bool:
        i, j = int(float(s[0]) // self.cell[0]), int(float(s[1]) // self.cell[1])
        return (i, j) == self.goal


@dataclass(frozen=True)
class NavLevelSpec:
    """One level's dynamics.

    Attributes:
        obstacles: Boolean ``(nx, ny)``, true in cells the robot cannot enter.
        step_scale: A move covers this many cells.
        drift: Added to every move, in cells ``(x, y)``.
        noise: Std of the Gaussian noise on every move, in cells.
        gaps: What this level leaves out or adds, in words (for `describe`).
    """

    obstacles: NDArray[np.bool_] = field(repr=False)
    step_scale: float
    drift: tuple[float, float]
    noise: float
    gaps: tuple[str, ...] = ()


@dataclass(frozen=True)
class NavTask:
    """Everything a seed draws for a RandomNav chain (levels lowest fidelity first)."""

    seed: int
    size: tuple[float, float]
    shape: tuple[int, int]
    start: tuple[int, int]
    reward: NavReward
    reward_shape: str
    reward_scale: float
    declare_range: bool
    levels: tuple[NavLevelSpec, ...]
    max_steps: int

    @property
    def cell(self) -> tuple[float, float]:
        """Cell width in metres."""
        return self.reward.cell

    def describe(self) -> str:
        """A one-line summary (for logs and the results table)."""
        gaps = "; ".join(
            f"L{k}: {', '.join(lv.gaps) or 'as above'}" for k, lv in enumerate(self.levels[:-1])
        )
        top = self.levels[-1]
        return (
            f"nav {self.shape[0]}x{self.shape[1]} cells of {self.cell[0]:.2f} m, "
            f"{int(top.obstacles.sum())} obstacle cells, "
            f"{int(self.reward.puddles.sum())} puddle cells, reward {self.reward_shape} "
            f"x{self.reward_scale:.3g}, range {'' if self.declare_range else 'not '}declared, "
            f"top: scale {top.step_scale:.2f}, drift {np.round(top.drift, 2).tolist()}, "
            f"noise {top.noise:.2f}; {gaps}"
        )


class NavLevel(gym.Env[NDArray[np.float32], np.int64]):
    """One level of a RandomNav chain: observation and state are the position in metres.

    Args:
        task: The drawn chain.
        level: Which of its levels.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, task: NavTask, level: int) -> None:
        self.task = task
        self.level = int(level)
        self.spec_ = task.levels[self.level]
        self.cell = np.asarray(task.cell, dtype=np.float64)
        self.size = np.asarray(task.size, dtype=np.float64)
        self.action_space = spaces.Discrete(4)
        self.observation_space = spaces.Box(
            np.zeros(2, dtype=np.float32), self.size.astype(np.float32), dtype=np.float32
        )
        if task.declare_range:
            self.reward_range = task.reward.bounds()
        self._pos = self._start_centre()
        self._t = 0

    def _start_centre(self) -> NDArray[np.float64]:
        return (np.asarray(self.task.start, dtype=np.float64) + 0.5) * self.cell

    def _clip(self, pos: NDArray[np.float64]) -> NDArray[np.float64]:
        # strictly inside the arena, so the observation stays inside its float32 box
        return np.clip(pos, 1e-6 * self.size, self.size * (1.0 - 1e-6))

    def get_state(self) -> NDArray[np.float64]:
        """The position in metres, shape ``(2,)``."""
        return self._pos.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if options and options.get("state") is not None:
            self._pos = self._clip(np.asarray(options["state"], dtype=np.float64).reshape(2))
        else:
            jitter = self.np_random.uniform(-0.2, 0.2, size=2) * self.cell
            self._pos = self._start_centre() + jitter
        self._t = 0
        return self._obs(), {}

    def _obs(self) -> NDArray[np.float32]:
        return self._pos.astype(np.float32)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not self.action_space.contains(a):
            raise ValueError(f"action must be in 0 … 3, got {action!r}")
        lv = self.spec_
        move = MOVES[a] * lv.step_scale + np.asarray(lv.drift)
        if lv.noise > 0:
            move = move + self.np_random.normal(0.0, lv.noise, size=2)
        target = self._pos + move * self.cell
        inside = bool(np.all(target > 0) and np.all(target < self.size))
        target = self._clip(target)
        i, j = (target / self.cell).astype(np.int64)
        i, j = min(int(i), self.task.shape[0] - 1), min(int(j), self.task.shape[1] - 1)
        if not inside or lv.obstacles[i, j]:
            target = self._pos.copy()  # a bump: the robot stays where it was
        reward = float(self.task.reward(self._pos, a, target))
        self._pos = target
        self._t += 1
        terminated = NavTerminal(self.task.cell, self.task.reward.goal)(self._pos)
        truncated = self._t >= self.task.max_steps and not terminated
        return self._obs(), reward, terminated, truncated, {}


# ---------------------------------------------------------------------- drawing
def draw_reward_shape(rng: np.random.Generator) -> tuple[str, float, float, float]:
    """The reward's shape and scale, as both families draw them: ``(shape, scale, r_step,
    r_goal)`` before scaling (``"goal"``: 0 a step, 1 at the goal; ``"cost"``: -1 a step, 0 at
    the goal; ``"mixed"``: a small cost and 1), the scale log-uniform over ``[0.1, 100]``."""
    shape = str(rng.choice(["goal", "cost", "mixed"]))
    scale = float(np.exp(rng.uniform(np.log(0.1), np.log(100.0))))
    if shape == "goal":
        return shape, scale, 0.0, 1.0
    if shape == "cost":
        return shape, scale, -1.0, 0.0
    return shape, scale, -float(rng.uniform(0.02, 0.2)), 1.0


def _reachable(blocked: NDArray[np.bool_], start: tuple[int, int]) -> NDArray[np.int64]:
    """Breadth-first step counts from ``start`` over the free cells (-1: unreachable)."""
    nx, ny = blocked.shape
    dist = np.full((nx, ny), -1, dtype=np.int64)
    dist[start] = 0
    queue = deque([start])
    while queue:
        i, j = queue.popleft()
        for di, dj in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            u, v = i + di, j + dj
            if 0 <= u < nx and 0 <= v < ny and not blocked[u, v] and dist[u, v] < 0:
                dist[u, v] = dist[i, j] + 1
                queue.append((u, v))
    return dist


def _walls(rng: np.random.Generator, shape: tuple[int, int], n: int) -> list[list[tuple[int, int]]]:
    """``n`` straight walls (lists of cells) of 2 to half the arena's side."""
    nx, ny = shape
    out = []
    for _ in range(n):
        if rng.random() < 0.5:  # horizontal
            length = int(rng.integers(2, max(3, nx // 2 + 1)))
            i0, j = int(rng.integers(0, nx - length + 1)), int(rng.integers(1, ny - 1))
            out.append([(i0 + t, j) for t in range(length)])
        else:
            length = int(rng.integers(2, max(3, ny // 2 + 1)))
            i, j0 = int(rng.integers(1, nx - 1)), int(rng.integers(0, ny - length + 1))
            out.append([(i, j0 + t) for t in range(length)])
    return out


def _mask(shape: tuple[int, int], groups: list[list[tuple[int, int]]]) -> NDArray[np.bool_]:
    m = np.zeros(shape, dtype=bool)
    for g in groups:
        for c in g:
            m[c] = True
    return m


def draw_nav(seed: int, n_levels: int | None = None, declare_range: bool | None = None) -> NavTask:
    """Draw a RandomNav chain.

    Args:
        seed: The chain's seed: the same seed gives the same chain.
        n_levels: 2 to 4 levels (default: drawn, 2 or 3).
        declare_range: Whether the levels declare their reward range (default: drawn).

    Raises:
        ValueError: When ``n_levels`` is not 2, 3 or 4.
    """
    rng = np.random.default_rng([seed, 0x4E41])
    # drawn whether or not given, so that a seed draws the same world either way
    drawn_levels = int(rng.integers(2, 4))
    n_levels = drawn_levels if n_levels is None else n_levels
    if n_levels not in (2, 3, 4):
        raise ValueError(f"n_levels must be 2, 3 or 4, got {n_levels!r}")
    nx, ny = int(rng.integers(7, 13)), int(rng.integers(7, 13))
    cell_m = float(rng.uniform(0.05, 0.5))
    aspect = float(rng.uniform(0.8, 1.25))
    cell = (cell_m, cell_m * aspect)
    shape = (nx, ny)
    for _ in range(200):
        walls = _walls(rng, shape, int(rng.integers(1, 4)))
        blocks = [
            [(int(rng.integers(nx)), int(rng.integers(ny)))] for _ in range(rng.integers(0, 4))
        ]
        groups = walls + blocks
        blocked = _mask(shape, groups)
        free = np.argwhere(~blocked)
        i0, j0 = (int(v) for v in free[rng.integers(len(free))])
        start = (i0, j0)
        dist = _reachable(blocked, start)
        far = np.argwhere(dist >= (nx + ny) // 2)
        if len(far):
            gi, gj = (int(v) for v in far[rng.integers(len(far))])
            goal = (gi, gj)
            break
    else:  # pragma: no cover - 200 failed layouts in a row do not happen in practice
        raise RuntimeError(f"seed {seed}: no layout with a reachable goal")
    # puddles: discs of cells away from start and goal, in some chains
    puddles = np.zeros(shape, dtype=bool)
    if rng.random() < 0.6:
        for _ in range(int(rng.integers(1, 3))):
            ci, cj = rng.uniform(0, nx), rng.uniform(0, ny)
            radius = rng.uniform(0.8, 2.0)
            ii, jj = np.meshgrid(np.arange(nx) + 0.5, np.arange(ny) + 0.5, indexing="ij")
            puddles |= np.hypot(ii - ci, jj - cj) < radius
        puddles &= ~blocked
        puddles[start] = puddles[goal] = False
    reward_shape, scale, r_step, r_goal = draw_reward_shape(rng)
    r_puddle = r_step - float(rng.uniform(0.5, 10.0)) * max(abs(r_step), 0.1)
    r_bump = -float(rng.uniform(0.0, 1.0)) * max(abs(r_step), 0.1) * (rng.random() < 0.5)
    reward = NavReward(
        cell,
        shape,
        goal,
        puddles,
        r_step * scale,
        r_goal * scale,
        r_puddle * scale if puddles.any() else r_step * scale,
        r_bump * scale,
    )
    drawn_declare = bool(rng.random() < 0.5)
    declare_range = drawn_declare if declare_range is None else declare_range
    # the top: the real world
    angle = rng.uniform(0, 2 * np.pi)
    drift_size = float(rng.uniform(0.0, 0.12))
    top = NavLevelSpec(
        blocked,
        float(rng.uniform(0.85, 1.1)),
        (drift_size * np.cos(angle), drift_size * np.sin(angle)),
        float(rng.uniform(0.0, 0.12)),
    )
    levels = [top]
    misleads = bool(rng.random() < (0.35 if n_levels > 2 else 0.2))
    mislead_level = int(rng.integers(0, n_levels - 1)) if misleads else -1
    for k in range(n_levels - 2, -1, -1):
        above = levels[0]
        distance = n_levels - 1 - k
        obstacles = above.obstacles.copy()
        gaps: list[str] = []
        if len(walls) and rng.random() < 0.5:  # a wall of the top the cheap level lacks
            w = walls[int(rng.integers(len(walls)))]
            for c in w:
                obstacles[c] = False
            gaps.append("a wall missing")
        if rng.random() < 0.3:  # an obstacle the top does not have
            extra = _walls(rng, shape, 1)[0]
            trial = obstacles.copy()
            for c in extra:
                if c not in (start, goal):
                    trial[c] = True
            if _reachable(trial, start)[goal] >= 0:
                obstacles = trial
                gaps.append("an extra wall")
        if k == mislead_level and len(walls):
            # a shortcut: a gap through the top's longest wall that the real world does not have
            w = max(walls, key=len)
            for c in w[len(w) // 2 - 1 : len(w) // 2 + 1]:
                obstacles[c] = False
            gaps.append("a misleading gap")
        step_scale = float(above.step_scale * (1.0 + rng.uniform(-0.08, 0.08) * distance))
        drift = tuple(float(v) for v in np.asarray(above.drift) * rng.uniform(0.0, 0.6))
        noise = float(above.noise * rng.uniform(0.0, 0.6))
        if abs(step_scale - above.step_scale) > 0.02:
            gaps.append(f"moves x{step_scale / above.step_scale:.2f}")
        levels.insert(0, NavLevelSpec(obstacles, step_scale, drift, noise, tuple(gaps)))  # type: ignore[arg-type]
    return NavTask(
        seed=int(seed),
        size=(nx * cell[0], ny * cell[1]),
        shape=shape,
        start=start,
        reward=reward,
        reward_shape=reward_shape,
        reward_scale=scale,
        declare_range=bool(declare_range),
        levels=tuple(levels),
        max_steps=3 * (nx + ny),
    )
