"""State maps between fidelity levels and the planner's discretisation of the state.

A chain's levels may describe the world at different resolutions (a 21×21 grid below a continuous
physics simulator). A `StateMap` moves a simulator state between two consecutive levels:
``down`` is the paper's many-to-one ρ_i, ``up`` returns one representative of ρ_i⁻¹.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CellCenterMap", "Grid", "IdentityMap", "StateMap"]


@runtime_checkable
class StateMap(Protocol):
    """Maps simulator states between level ``i`` (higher) and level ``i - 1`` (lower).

    ``state_maps[i - 1]`` of a chain connects level ``i - 1`` and level ``i``.
    """

    def down(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """ρ_i: a state of level ``i`` as a state of level ``i - 1`` (many-to-one)."""
        ...

    def up(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """ρ_i⁻¹: one state of level ``i`` that maps down to ``state`` of level ``i - 1``."""
        ...


class IdentityMap:
    """Both levels use the same coordinates: the state crosses unchanged."""

    def down(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array(state, dtype=np.float64, copy=True)

    def up(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array(state, dtype=np.float64, copy=True)

    def __repr__(self) -> str:
        return "IdentityMap()"


@dataclass(frozen=True)
class Grid:
    """A regular grid over a box of the state space, used by planners and tabular learners.

    Cells are numbered in C order over ``shape``; cell ``(i, j)`` covers
    ``[low + (i, j) * width, low + (i + 1, j + 1) * width)``.

    Args:
        low: Lower corner of the box, shape ``(d,)``.
        high: Upper corner of the box, shape ``(d,)``.
        shape: Number of cells along each dimension, length ``d``.

    Raises:
        ValueError: When the lengths disagree, a bound is not finite, a side is empty or a count
            is not a positive whole number.

    Example:
        >>> g = Grid(low=[0.0, 0.0], high=[2.0, 2.0], shape=(2, 2))
        >>> int(g.cell_of([1.5, 0.5]))
        2
        >>> g.center(2).tolist()
        [1.5, 0.5]
    """

    low: NDArray[np.float64]
    high: NDArray[np.float64]
    shape: tuple[int, ...]
    width: NDArray[np.float64] = field(init=False, repr=False)

    def __init__(self, low: ArrayLike, high: ArrayLike, shape: ArrayLike) -> None:
        lo = np.atleast_1d(np.asarray(low, dtype=np.float64))
        hi = np.atleast_1d(np.asarray(high, dtype=np.float64))
        shp = tuple(int(n) for n in np.atleast_1d(np.asarray(shape)))
        if not (lo.shape == hi.shape == (len(shp),)):
            raise ValueError(
                f"Grid: low {lo.shape}, high {hi.shape} and shape (length {len(shp)}) must agree"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError(f"Grid: low {lo} and high {hi} must be finite")
        if np.any(hi <= lo):
            raise ValueError(f"Grid: high {hi} must exceed low {lo} in every dimension")
        raw = np.atleast_1d(np.asarray(shape))
        if raw.dtype.kind == "f" and np.any(raw != np.floor(raw)):
            raise ValueError(f"Grid: cell counts must be whole numbers, got {raw.tolist()}")
        if any(n < 1 for n in shp):
            raise ValueError(f"Grid: every cell count must be positive, got {shp}")
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)
        object.__setattr__(self, "shape", shp)
        object.__setattr__(self, "width", (hi - lo) / np.asarray(shp, dtype=np.float64))

    @property
    def ndim(self) -> int:
        """Dimension ``d`` of the states the grid covers."""
        return len(self.shape)

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return int(np.prod(self.shape))

    def cell_of(self, states: ArrayLike) -> NDArray[np.int64]:
        """Flat index of the cell holding each state; states outside are clipped to the box.

        Args:
            states: Shape ``(d,)`` or ``(n, d)``.

        Returns:
            A scalar array for one state, shape ``(n,)`` for several.
        """
        s = np.asarray(states, dtype=np.float64)
        if s.shape[-1] != self.ndim:
            raise ValueError(f"Grid: states of dimension {s.shape[-1]}, grid has {self.ndim}")
        idx = np.floor((s - self.low) / self.width).astype(np.int64)
        idx = np.clip(idx, 0, np.asarray(self.shape) - 1)
        return np.ravel_multi_index(tuple(np.moveaxis(idx, -1, 0)), self.shape)

    def center(self, cells: ArrayLike) -> NDArray[np.float64]:
        """Centre of each cell: shape ``(d,)`` for one index, ``(n, d)`` for several."""
        multi = np.stack(np.unravel_index(np.asarray(cells, dtype=np.int64), self.shape), axis=-1)
        return self.low + (multi + 0.5) * self.width

    def centers(self) -> NDArray[np.float64]:
        """Centres of all cells in index order, shape ``(n_cells, d)``."""
        return self.center(np.arange(self.n_cells))

    def snap(self, states: ArrayLike) -> NDArray[np.float64]:
        """The centre of the cell holding each state (same shape as ``states``)."""
        return self.center(self.cell_of(states))


class CellCenterMap:
    """Down to a gridded level: snap to the centre of the cell; up: the centre itself.

    Args:
        grid: The lower level's grid.
    """

    def __init__(self, grid: Grid) -> None:
        self.grid = grid

    def down(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.grid.snap(state)

    def up(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array(state, dtype=np.float64, copy=True)

    def __repr__(self) -> str:
        return f"CellCenterMap({self.grid!r})"
