"""State and observation maps between fidelity levels, and the planner's discretisation.

A chain's levels may describe the world at different resolutions (a 21×21 grid below a continuous
physics simulator). A `StateMap` moves a simulator state between two consecutive levels:
``down`` is the paper's many-to-one ρ_i, ``up`` returns one representative of ρ_i⁻¹. An
`ObservationMap` does the same for what the levels show (and, as an action map, for what they
take): `CellIndexMap` between a level that observes a grid cell (``Discrete``) and one that
observes a position (``Box``), `SubsetMap` between a level that observes some components of
the other's observation and that one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, DTypeLike, NDArray

__all__ = [
    "CellCenterMap",
    "CellIndexMap",
    "Grid",
    "IdentityMap",
    "ObservationMap",
    "StateMap",
    "SubsetMap",
]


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


@runtime_checkable
class ObservationMap(Protocol):
    """Maps observations (or, as an action map, actions) between level ``i`` (higher) and level
    ``i - 1`` (lower) of a chain: ``observation_maps[i - 1]`` connects them.

    ``down`` takes a value of level ``i``'s space into level ``i - 1``'s (many-to-one: what the
    cheaper level would see, the paper's ρ_i on observations); ``up`` takes a value of level
    ``i - 1``'s space into level ``i``'s (one representative). The chain checks both at
    construction with samples of each space. A map used in a ``Shift`` (`mf_gym.shift`) also
    names the lower space it maps down into, ``down_space(space)``.
    """

    def down(self, value: Any) -> Any:
        """A value of level ``i``'s space as one of level ``i - 1``'s."""
        ...

    def up(self, value: Any) -> Any:
        """A value of level ``i - 1``'s space as one of level ``i``'s."""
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
    _strides: NDArray[np.int64] | None = field(init=False, repr=False, compare=False)
    _sizes: NDArray[np.int64] = field(init=False, repr=False, compare=False)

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
        # cells between neighbours along each dimension (C order), for cell_of and center
        strides, step = [], 1
        for n in reversed(shp):
            strides.append(step)
            step *= n
        # a grid of 2^63 cells or more (3 bins over 180 readings) has no int64 cell index
        fits = step < 2**63
        object.__setattr__(
            self, "_strides", np.asarray(strides[::-1], dtype=np.int64) if fits else None
        )
        object.__setattr__(self, "_sizes", np.asarray(shp, dtype=np.int64))

    @property
    def ndim(self) -> int:
        """Dimension ``d`` of the states the grid covers."""
        return len(self.shape)

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return math.prod(self.shape)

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
        # truncation, then clipping below at 0, is flooring then clipping
        idx = np.minimum(
            np.maximum(((s - self.low) / self.width).astype(np.int64), 0), self._sizes - 1
        )
        # C order, as np.ravel_multi_index (which takes at most 64 dimensions: a grid over 180
        # laser readings that bins a few of them has more)
        flat: NDArray[np.int64] = (idx * self._indexable()).sum(axis=-1)
        return flat if flat.ndim else np.int64(flat)  # type: ignore[return-value]

    def center(self, cells: ArrayLike) -> NDArray[np.float64]:
        """Centre of each cell: shape ``(d,)`` for one index, ``(n, d)`` for several."""
        strides = self._indexable()
        c = np.asarray(cells, dtype=np.int64)
        if c.min(initial=0) < 0 or c.max(initial=0) >= strides[0] * self._sizes[0]:
            raise ValueError(f"Grid: cell indices must be in [0, {self.n_cells}), got {c.tolist()}")
        multi = (c[..., None] // strides) % self._sizes
        return self.low + (multi + 0.5) * self.width

    def _indexable(self) -> NDArray[np.int64]:
        """The strides of the flat cell index, or a ``ValueError`` for a grid too large to
        number its cells in int64."""
        if self._strides is None:
            raise ValueError(f"Grid: {self.n_cells} cells are too many to number (more than 2^63)")
        return self._strides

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


class CellIndexMap:
    """Between a level that observes a grid cell and one that observes a point of the grid.

    Down: the flat index of the grid cell holding the point (a point outside the grid goes to
    the border cell, as [`Grid.cell_of`][mf_gym.spaces.Grid.cell_of] does); up: the centre of
    the cell. The lower level's observation space is ``Discrete(grid.n_cells)``
    (`down_space`); a coarser quantisation of a ``Box`` observation is such a grid.

    Args:
        grid: The cells, over the upper level's observations.
        dtype: The dtype of the centres ``up`` returns (the upper level's ``Box`` dtype).

    Example:
        >>> m = CellIndexMap(Grid([0.0, 0.0], [2.0, 2.0], (2, 2)))
        >>> int(m.down([1.5, 0.5])), m.up(2).tolist()
        (2, [1.5, 0.5])
    """

    def __init__(self, grid: Grid, dtype: DTypeLike = np.float32) -> None:
        if not isinstance(grid, Grid):
            raise TypeError(f"CellIndexMap needs a mf_gym.Grid, got {type(grid).__name__}")
        self.grid = grid
        self.dtype = np.dtype(dtype)

    def down(self, value: Any) -> np.int64:
        return np.int64(self.grid.cell_of(np.asarray(value, dtype=np.float64).reshape(-1)))

    def up(self, value: Any) -> NDArray[Any]:
        return self.grid.center(int(np.asarray(value).reshape(()))).astype(self.dtype)

    def down_space(self, space: spaces.Space[Any]) -> spaces.Discrete:
        """``Discrete(n_cells)``: the cells, whatever the upper space (a ``Box`` of the grid's
        dimension)."""
        return spaces.Discrete(self.grid.n_cells)

    def __repr__(self) -> str:
        return f"CellIndexMap({self.grid!r})"


class SubsetMap:
    """Between a level that observes some components of a vector and one that observes it all.

    Down: the components ``indices`` of the upper observation; up: the full vector with those
    components set and every other one at ``fill`` (what the lower level cannot see).

    Args:
        indices: Positions of the lower level's components in the upper observation.
        size: Length of the upper observation.
        fill: The value of the components the lower level does not observe: one number, or one
            per component (shape ``(size,)``); it must lie in the upper level's space.
        dtype: The dtype of both observations (the levels' ``Box`` dtype).

    Raises:
        ValueError: When ``indices`` are not distinct positions in ``[0, size)`` or ``fill``
            has another shape.

    Example:
        >>> m = SubsetMap([0, 2], size=4)
        >>> m.down([1.0, 2.0, 3.0, 4.0]).tolist(), m.up([1.0, 3.0]).tolist()
        ([1.0, 3.0], [1.0, 0.0, 3.0, 0.0])
    """

    def __init__(
        self,
        indices: Sequence[int],
        size: int,
        fill: float | ArrayLike = 0.0,
        dtype: DTypeLike = np.float32,
    ) -> None:
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        n = int(size)
        if idx.size == 0 or len(set(idx.tolist())) != idx.size or idx.min() < 0 or idx.max() >= n:
            raise ValueError(
                f"SubsetMap: indices must be distinct positions in [0, {n}), got {idx.tolist()}"
            )
        full = np.broadcast_to(np.asarray(fill, dtype=np.float64), (n,)).copy()
        self.indices, self.size, self.dtype = idx, n, np.dtype(dtype)
        self.fill = full

    def down(self, value: Any) -> NDArray[Any]:
        return np.asarray(value).reshape(-1)[self.indices].astype(self.dtype)

    def up(self, value: Any) -> NDArray[Any]:
        out = self.fill.astype(self.dtype)
        out[self.indices] = np.asarray(value).reshape(-1)
        return out

    def down_space(self, space: spaces.Space[Any]) -> spaces.Box:
        """The upper ``Box``'s bounds on ``indices``."""
        if not isinstance(space, spaces.Box):
            raise TypeError(f"SubsetMap needs a Box observation space, got {space}")
        low, high = space.low.reshape(-1), space.high.reshape(-1)
        return spaces.Box(low[self.indices], high[self.indices], dtype=self.dtype.type)  # type: ignore[arg-type]

    def __repr__(self) -> str:
        return f"SubsetMap({self.indices.tolist()}, size={self.size})"
