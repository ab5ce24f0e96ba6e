"""GridNav's grid level as the paper has it: a tabular simulator that observes its cell.

`GridNavTabular` moves exactly as [`GridNavGrid`][mf_gym.envs.gridnav.GridNavGrid] (the same
cells, walls, noise and rewards) but observes the flat index of the robot's cell,
``Discrete(441)``, instead of the cell centre's position. A chain puts it under the pymunk level
with a [`CellIndexMap`][mf_gym.spaces.CellIndexMap]: up, a cell is its centre, the position the
physics level observes; down, a position is the cell holding it (``make_gridnav(tabular=True)``,
``mf_gym/GridNavTabular-v0``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from mf_gym.envs.gridnav.grid import GridNavGrid

__all__ = ["GridNavTabular"]


class GridNavTabular(GridNavGrid):
    """A point robot on the 21 × 21 grid that observes its cell: ``Discrete(441)``.

    Cells are numbered in C order over ``(column, row)`` as [`Grid`][mf_gym.spaces.Grid] numbers
    them: cell ``21 i + j`` is column ``i`` (``x`` in ``[i, i + 1)``), row ``j``. The start cell
    ``(1, 1)`` is 22, the goal ``(19, 19)`` is 418. The simulator state, for the chain's state
    maps, is still the cell centre ``(x, y)`` in metres, and the moves are the grid moves of
    `GridNavGrid` (``Discrete(4)``, or ``Discrete(8)`` with diagonals).

    Args are those of `GridNavGrid`.

    Example:
        >>> env = GridNavTabular()
        >>> obs, _ = env.reset(seed=0)
        >>> int(obs), env.observation_space
        (22, Discrete(441))
        >>> obs, reward, *_ = env.step(1)  # east: column 2, row 1
        >>> int(obs), reward
        (43, 0.0)
    """

    def __init__(self, noise: float = 0.0, **kwargs: Any) -> None:
        super().__init__(noise, **kwargs)
        self.observation_space = spaces.Discrete(self.layout.grid.n_cells)

    def _observation(self) -> Any:
        return np.int64(self.layout.grid.cell_of(self.get_state()))
