"""GridNav's world, shared by every level: the arena, the walls, the actions, reward and goal.

Coordinates are metres in the arena ``[0, 21] × [0, 21]``, with ``x`` to the east and ``y`` to the
north. The planner's grid has 21 × 21 cells of 1 m: cell ``(i, j)`` covers
``[i, i + 1) × [j, j + 1)`` and its centre is ``(i + 0.5, j + 0.5)``. Walls are axis-aligned
rectangles made of whole cells. The default task starts in cell ``(1, 1)`` and ends in the goal
cell ``(19, 19)``.

Action ``k`` commands a displacement of one cell along ``directions[k]``: north, east, south and
west by default (``Discrete(4)``), and the four diagonals after them with ``diagonals=True``
(``Discrete(8)``).

**How a hit is recognised from the states alone.** The reward ``reward(s, a, s_next)`` must be
right on any level's transitions and on a planner's *predicted* states, so it cannot ask a
simulator whether there was a contact. A transition is a *hit* (``-50``) when either

* the move fell short: the progress ``(s_next - s) · u / |u|²`` along the commanded displacement
  ``u`` is below one half (a bump at the grid level makes no progress at all; a physics robot that
  runs into a wall stops short of it), or
* the move ended in contact after approaching an obstacle: the distance from ``s_next`` to some
  wall or border side is below `CONTACT_CLEARANCE` (the robot's radius, 0.3 m, plus 5 cm)
  and more than 2 cm smaller than it was from ``s``, so a robot that runs into a wall mid-move
  pays, while one that slides along a wall it already touches does not (as a grid robot moving
  along a wall does not).

Free cell centres are at least 0.5 m from every wall and from the border, so the contact test
never fires at the grid level, and one reward function (built on the top level's walls) is right at
every level of a chain. Reaching the goal cell pays ``+100`` and ends the episode; a hit does
not end it (as in the paper's grid world).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mf_gym.spaces import Grid

__all__ = [
    "ALL_WALLS",
    "ARENA_SIZE",
    "CONTACT_CLEARANCE",
    "GOAL_REWARD",
    "GRID_WALLS",
    "HIT_REWARD",
    "N_CELLS",
    "ROBOT_RADIUS",
    "STEP_REWARD",
    "GridNavLayout",
    "GridNavReward",
    "Rect",
]

#: Side of the square arena, metres.
ARENA_SIZE = 21.0
#: Cells along each side of the planner's grid (1 m cells).
N_CELLS = 21
#: Radius of the robot at the physics levels, metres.
ROBOT_RADIUS = 0.3
#: A state closer than this to a wall or the border counts as touching it (a hit).
CONTACT_CLEARANCE = ROBOT_RADIUS + 0.05
GOAL_REWARD = 100.0
HIT_REWARD = -50.0
STEP_REWARD = 0.0

#: A wall: the cells ``[x0, x1) × [y0, y1)``, as ``(x0, y0, x1, y1)`` in metres.
Rect = tuple[float, float, float, float]

#: The two walls of the grid level (the paper's Σ1): an S-shaped route from start to goal.
GRID_WALLS: tuple[Rect, ...] = (
    (6.0, 0.0, 7.0, 14.0),  # from the south border up to y = 14
    (14.0, 7.0, 15.0, 21.0),  # from the north border down to y = 7
)
#: The four walls of the physics levels (the paper's Σ2): the grid's two and two more.
ALL_WALLS: tuple[Rect, ...] = (
    *GRID_WALLS,
    (9.0, 0.0, 10.0, 10.0),  # narrows the way down between the first two walls
    (17.0, 4.0, 18.0, 21.0),  # forces a detour south before the goal
)

#: How much closer to an obstacle a move must end for a touch to count as a hit (not a slide).
_APPROACH = 0.02

_COMPASS = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))
_DIAGONALS = ((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))


@dataclass(frozen=True)
class GridNavLayout:
    """One GridNav world: walls, start and goal cells, and the action set.

    Its `reward` and `terminal` are the chain's ``reward_fn`` and ``terminal_fn``
    (see the module docstring for how a hit is recognised).

    Args:
        walls: Wall rectangles ``(x0, y0, x1, y1)`` on whole cells.
        start: Start cell ``(i, j)``.
        goal: Goal cell ``(i, j)``.
        diagonals: Add the four diagonal moves to the four compass moves.

    Raises:
        ValueError: When a wall is not on whole cells inside the arena, or start or goal is
            outside the arena or in a wall.

    Example:
        >>> lay = GridNavLayout(walls=GRID_WALLS)
        >>> lay.reward([0.5, 0.5], 2, [0.5, 0.5])  # south into the border: no progress
        -50.0
        >>> lay.reward([1.5, 1.5], 0, [1.5, 2.5])
        0.0
    """

    walls: tuple[Rect, ...] = ALL_WALLS
    start: tuple[int, int] = (1, 1)
    goal: tuple[int, int] = (19, 19)
    diagonals: bool = False

    def __post_init__(self) -> None:
        walls = tuple(tuple(float(v) for v in w) for w in self.walls)
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "start", (int(self.start[0]), int(self.start[1])))
        object.__setattr__(self, "goal", (int(self.goal[0]), int(self.goal[1])))
        for w in walls:
            if len(w) != 4 or any(v != round(v) for v in w):
                raise ValueError(f"GridNav wall {w} must be (x0, y0, x1, y1) on whole cells")
            x0, y0, x1, y1 = w
            if not (0 <= x0 < x1 <= ARENA_SIZE and 0 <= y0 < y1 <= ARENA_SIZE):
                raise ValueError(f"GridNav wall {w} must be a non-empty box inside the arena")
        for name, cell in (("start", self.start), ("goal", self.goal)):
            if not all(0 <= c < N_CELLS for c in cell):
                raise ValueError(f"GridNav {name} cell {cell} is outside the {N_CELLS}² grid")
            if self.cell_blocked(cell):
                raise ValueError(f"GridNav {name} cell {cell} is inside a wall")
        # Built once: reward() runs at every step and on every planner backup.
        grid = Grid(low=[0.0, 0.0], high=[ARENA_SIZE, ARENA_SIZE], shape=(N_CELLS, N_CELLS))
        directions = np.array(_COMPASS + (_DIAGONALS if self.diagonals else ()), dtype=np.float64)
        directions.setflags(write=False)
        object.__setattr__(self, "_grid", grid)
        object.__setattr__(self, "_directions", directions)

    # ------------------------------------------------------------------ geometry
    @property
    def grid(self) -> Grid:
        """The planner's 21 × 21 grid over the arena."""
        grid: Grid = self._grid  # type: ignore[attr-defined]
        return grid

    @property
    def directions(self) -> NDArray[np.float64]:
        """Commanded displacement of each action in metres, shape ``(n_actions, 2)`` (read-only)."""
        directions: NDArray[np.float64] = self._directions  # type: ignore[attr-defined]
        return directions

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return 8 if self.diagonals else 4

    @property
    def start_position(self) -> NDArray[np.float64]:
        """Centre of the start cell, shape ``(2,)``."""
        return np.asarray(self.start, dtype=np.float64) + 0.5

    def cell_blocked(self, cell: ArrayLike) -> bool:
        """Whether cell ``(i, j)`` is outside the arena or inside a wall."""
        i, j = (int(c) for c in np.asarray(cell).reshape(2))
        if not (0 <= i < N_CELLS and 0 <= j < N_CELLS):
            return True
        return any(x0 <= i < x1 and y0 <= j < y1 for x0, y0, x1, y1 in self.walls)

    def distances(self, position: ArrayLike) -> NDArray[np.float64]:
        """Distance from a point to each obstacle: the four border sides, then each wall.

        Negative inside a wall or outside the arena.

        Args:
            position: Shape ``(2,)``, or ``(N, 2)`` for a batch.

        Returns:
            Shape ``(4 + len(walls),)``, or ``(N, 4 + len(walls))``.
        """
        p = np.asarray(position, dtype=np.float64)
        x, y = p[..., 0], p[..., 1]
        out = [y, ARENA_SIZE - x, ARENA_SIZE - y, x]
        for x0, y0, x1, y1 in self.walls:
            dx = np.maximum(np.maximum(x0 - x, 0.0), x - x1)
            dy = np.maximum(np.maximum(y0 - y, 0.0), y - y1)
            inside = -np.minimum(np.minimum(x - x0, x1 - x), np.minimum(y - y0, y1 - y))
            out.append(np.where((dx == 0.0) & (dy == 0.0), inside, np.hypot(dx, dy)))
        return np.stack(out, axis=-1)

    def clearance(self, position: ArrayLike) -> float:
        """Distance from a point to the nearest wall or border; negative inside a wall or outside.

        Args:
            position: Shape ``(2,)``.
        """
        return float(self.distances(position).min())

    def free_cell_centers(self) -> NDArray[np.float64]:
        """Centres of the cells outside every wall, shape ``(n_free, 2)``."""
        centers = self.grid.centers()
        free = [not self.cell_blocked(np.floor(c)) for c in centers]
        return centers[np.asarray(free)]

    def nearest_free(self, position: ArrayLike, margin: float) -> NDArray[np.float64]:
        """The point nearest ``position`` whose clearance is at least ``margin``.

        A robot of radius ``margin`` placed there touches nothing. Points that are already clear
        come back unchanged.

        Args:
            position: Shape ``(2,)``.
            margin: Required clearance in metres (below 0.5).
        """
        p = np.asarray(position, dtype=np.float64).reshape(2).copy()
        if self.clearance(p) >= margin:
            return p
        for _ in range(8):
            p = np.clip(p, margin, ARENA_SIZE - margin)
            for x0, y0, x1, y1 in self.walls:
                lo = np.array([x0 - margin, y0 - margin])
                hi = np.array([x1 + margin, y1 + margin])
                if np.all(p > lo) and np.all(p < hi):
                    gaps = np.array([p[0] - lo[0], hi[0] - p[0], p[1] - lo[1], hi[1] - p[1]])
                    k = int(np.argmin(gaps))
                    p[k // 2] = lo[k // 2] if k % 2 == 0 else hi[k // 2]
            if self.clearance(p) >= margin - 1e-9:
                return p
        centers = self.free_cell_centers()
        return centers[int(np.argmin(np.linalg.norm(centers - p, axis=1)))].copy()

    # ------------------------------------------------------------------ task
    def at_goal(self, state: ArrayLike) -> Any:
        """Whether a state (``(2,)``, or a batch ``(N, 2)``) lies in the goal cell."""
        cell = np.clip(np.floor(np.asarray(state, dtype=np.float64)), 0, N_CELLS - 1)
        at = (cell[..., 0] == self.goal[0]) & (cell[..., 1] == self.goal[1])
        return bool(at) if np.ndim(at) == 0 else at

    def is_hit(self, s: ArrayLike, a: Any, s_next: ArrayLike) -> Any:
        """Whether the transition hit a wall or the border (see the module docstring).

        Takes one transition (states ``(2,)``) or a batch (states ``(N, 2)``, actions ``(N,)``).
        """
        u = self.directions[np.asarray(a, dtype=np.int64)]
        s0 = np.asarray(s, dtype=np.float64)
        step = np.asarray(s_next, dtype=np.float64) - s0
        short = np.sum(step * u, axis=-1) / np.sum(u * u, axis=-1) < 0.5
        before, after = self.distances(s0), self.distances(s_next)
        contact = np.any((after < CONTACT_CLEARANCE) & (after < before - _APPROACH), axis=-1)
        hit = short | contact
        return bool(hit) if np.ndim(hit) == 0 else hit

    def reward(self, s: ArrayLike, a: Any, s_next: ArrayLike) -> Any:
        """``+100`` for reaching the goal, ``-50`` for a hit, else ``0`` (the chain's reward_fn).

        Args:
            s: State before the move, shape ``(2,)`` (or ``(N, 2)`` for a batch).
            a: The action (an index into `directions`), or shape ``(N,)``.
            s_next: State after the move, shape ``(2,)`` (or ``(N, 2)``).

        Returns:
            A float, or shape ``(N,)`` for a batch.
        """
        r = np.where(
            self.at_goal(s_next),
            GOAL_REWARD,
            np.where(self.is_hit(s, a, s_next), HIT_REWARD, STEP_REWARD),
        )
        return float(r) if r.ndim == 0 else r

    def terminal(self, s: ArrayLike) -> Any:
        """The goal cell ends the episode (the chain's terminal_fn)."""
        return self.at_goal(s)


@dataclass(frozen=True)
class GridNavReward:
    """The chain's ``reward_fn``: `GridNavLayout.reward`, with the planners' whole table at once.

    A planner tabulates ``R(c, a, c')`` over every pair of cell centres (GridNav3's half-cell
    grid: 1764 × 4 × 1764 = 12 million entries). `table` computes each centre's wall distances
    once, not once per entry, and gives the same numbers as calling the reward on every entry
    (a test checks it), about fifty times faster.

    Args:
        layout: The arena.
    """

    layout: GridNavLayout

    def __call__(self, s: ArrayLike, a: Any, s_next: ArrayLike) -> Any:
        return self.layout.reward(s, a, s_next)

    def table(self, centers: ArrayLike, n_actions: int) -> NDArray[np.float64]:
        """``R(c, a, c')`` for every pair of ``centers`` (shape ``(n, 2)``) and action, shape
        ``(n, n_actions, n)``."""
        C = np.asarray(centers, dtype=np.float64)
        D = self.layout.distances(C)  # (n, K)
        # contact: the next centre is within reach of an obstacle it came closer to
        contact = np.zeros((len(C), len(C)), dtype=bool)
        for k in range(D.shape[1]):
            near = D[:, k] < CONTACT_CLEARANCE  # by the next state, (n,)
            contact |= near[None, :] & (D[None, :, k] < D[:, None, k] - _APPROACH)
        goal = np.asarray(self.layout.at_goal(C), dtype=bool)
        out = np.empty((len(C), n_actions, len(C)))
        step = C[None, :, :] - C[:, None, :]  # s_next - s, (n, n, 2)
        for a in range(n_actions):
            u = self.layout.directions[a]
            short = np.sum(step * u, axis=-1) / np.sum(u * u) < 0.5
            hit = short | contact
            out[:, a, :] = np.where(
                goal[None, :], GOAL_REWARD, np.where(hit, HIT_REWARD, STEP_REWARD)
            )
        return out


def render_arena(
    layout: GridNavLayout, position: ArrayLike, px_per_m: int = 10
) -> NDArray[np.uint8]:
    """Top-down RGB image of the arena with the robot, north up.

    Args:
        layout: Walls, start and goal to draw.
        position: Robot position, shape ``(2,)``.
        px_per_m: Pixels per metre.

    Returns:
        An image of shape ``(21 * px_per_m, 21 * px_per_m, 3)``.
    """
    size = int(ARENA_SIZE * px_per_m)
    img = np.full((size, size, 3), 255, dtype=np.uint8)
    light = np.arange(0, size, px_per_m)
    img[light, :] = (225, 225, 225)
    img[:, light] = (225, 225, 225)

    def box(x0: float, y0: float, x1: float, y1: float, color: tuple[int, int, int]) -> None:
        c0, c1 = round(x0 * px_per_m), round(x1 * px_per_m)
        r0, r1 = size - round(y1 * px_per_m), size - round(y0 * px_per_m)
        img[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)] = color

    gi, gj = layout.goal
    box(gi, gj, gi + 1, gj + 1, (120, 220, 120))
    si, sj = layout.start
    box(si, sj, si + 1, sj + 1, (200, 230, 200))
    for x0, y0, x1, y1 in layout.walls:
        box(x0, y0, x1, y1, (60, 60, 60))
    x, y = (float(v) for v in np.asarray(position, dtype=np.float64).reshape(2))
    rows, cols = np.mgrid[0:size, 0:size]
    px, py = (cols + 0.5) / px_per_m, (size - rows - 0.5) / px_per_m
    img[(px - x) ** 2 + (py - y) ** 2 <= ROBOT_RADIUS**2 + 0.5 / px_per_m**2] = (30, 90, 220)
    return img
