"""GridNav's grid level (the paper's Σ1): a point robot on a 21 × 21 grid with two walls."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mf_gym.envs.gridnav.base import GridNavLevel
from mf_gym.envs.gridnav.layout import GRID_WALLS, GridNavLayout, Rect

__all__ = ["GridNavGrid"]


class GridNavGrid(GridNavLevel):
    """A point robot that jumps between cell centres of the 21 × 21 grid.

    A move goes one cell along the commanded direction. With ``noise > 0`` the displacement, in
    cells, is ``round(u + ε)`` with ``ε ~ N(0, noise² I)`` drawn from ``self.np_random``: the
    knob of the paper's fidelity experiment. A move whose straight path enters a wall or leaves
    the arena leaves the robot in place (a bump, ``-50``). A move that the noise cancels also
    leaves it in place and, the reward being a function of the states alone, pays ``-50`` too.

    The state is the centre of the robot's cell; a state placed with ``reset`` is snapped to its
    cell's centre (the nearest free cell's centre when that cell is a wall).

    Args:
        noise: Standard deviation of the displacement noise, in cells.
        walls: Wall rectangles ``(x0, y0, x1, y1)`` on whole cells (default: the paper's two).
        start: Start cell ``(i, j)``.
        goal: Goal cell ``(i, j)``.
        diagonals: Add the four diagonal moves (``Discrete(8)``).
        render_mode: ``None`` or ``"rgb_array"``.

    Raises:
        ValueError: For negative noise or a bad layout.

    Example:
        >>> env = GridNavGrid()
        >>> obs, _ = env.reset(seed=0, options={"state": [0.8, 0.3]})
        >>> obs.tolist()
        [0.5, 0.5]
        >>> obs, reward, terminated, truncated, info = env.step(2)  # south, into the border
        >>> obs.tolist(), reward
        ([0.5, 0.5], -50.0)
        >>> obs, reward, terminated, truncated, info = env.step(0)  # north
        >>> obs.tolist(), reward
        ([0.5, 1.5], 0.0)
    """

    def __init__(
        self,
        noise: float = 0.0,
        walls: tuple[Rect, ...] = GRID_WALLS,
        start: tuple[int, int] = (1, 1),
        goal: tuple[int, int] = (19, 19),
        diagonals: bool = False,
        render_mode: str | None = None,
    ) -> None:
        if not (np.isfinite(noise) and noise >= 0.0):
            raise ValueError(f"GridNavGrid noise must be finite and >= 0, got {noise}")
        super().__init__(GridNavLayout(walls, start, goal, diagonals), render_mode)
        self.noise = float(noise)
        self._cell = np.asarray(self.layout.start, dtype=np.int64)

    def get_state(self) -> NDArray[np.float64]:
        """Centre of the robot's cell, shape ``(2,)``."""
        return self._cell.astype(np.float64) + 0.5

    def _place(self, position: NDArray[np.float64]) -> None:
        cell = np.clip(np.floor(position), 0, self.layout.grid.shape[0] - 1).astype(np.int64)
        if self.layout.cell_blocked(cell):
            centers = self.layout.free_cell_centers()
            nearest = centers[int(np.argmin(np.linalg.norm(centers - position, axis=1)))]
            cell = np.floor(nearest).astype(np.int64)
        self._cell = cell

    def _path_clear(self, target: NDArray[np.int64]) -> bool:
        if np.abs(target - self._cell).max() <= 1 and 0 in (target - self._cell):
            return not self.layout.cell_blocked(target)  # a compass move to a neighbour
        start, end = self.get_state(), target.astype(np.float64) + 0.5
        n = max(2, int(np.ceil(np.linalg.norm(end - start) / 0.1)) + 1)
        points = start + np.linspace(0.0, 1.0, n)[1:, None] * (end - start)
        return not any(self.layout.cell_blocked(c) for c in np.unique(np.floor(points), axis=0))

    def _move(self, displacement: NDArray[np.float64]) -> dict[str, Any]:
        step = displacement
        if self.noise > 0.0:
            step = displacement + self.noise * self.np_random.standard_normal(2)
        target = self._cell + np.rint(step).astype(np.int64)
        bumped = not self._path_clear(target)
        if not bumped:
            self._cell = target
        return {"contact": bumped}
