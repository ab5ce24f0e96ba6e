"""Transition models of one level over the planner's grid: a GP one and a tabular one.

Both answer the planner's two questions for every (cell, action) pair — the distribution of the
next cell, ``probabilities()`` of shape ``(n_cells, n_actions, n_cells)``, and how uncertain the
model is, ``std()`` of shape ``(n_cells, n_actions)`` — and keep them cached, recomputing only the
action whose data changed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mf_agents.gp import ExactGP, SEKernel
from mf_agents.model_based.planner import gaussian_cell_probabilities
from mf_gym import Grid

__all__ = [
    "FLOAT64_ENTRIES",
    "GPTransitionModel",
    "TabularTransitionModel",
    "default_transition_kernel",
]

#: Largest next-cell table (``n_cells² × n_actions`` numbers) a GP model keeps in float64.
FLOAT64_ENTRIES = 2**25


def default_transition_kernel() -> SEKernel:
    """The transition GPs' default kernel, in cell units: length scale 2.5, output scale 1,
    noise 1e-2.

    With σ_th = 0.5 one sample makes the pairs one cell away known (posterior std 0.40 there),
    which is where a GP saves samples over a table. Measured on GridNav (5 seeds,
    `mfrl reproduce kernel`): top-level samples to the goal fall from 700 with length scale 0.7
    (σ_th = 0.3) to 245 with 2.5; at 5.0 the model smooths over walls and two of five runs never
    reach the goal (docs/results.md, "Choosing the kernel").
    """
    return SEKernel(2.5, 1.0, 1e-2)


class GPTransitionModel:
    """One GP per action over the state, learning the displacement ``s' - s``.

    Inputs and outputs are measured in cells (each dimension divided by its own cell width), so
    the kernel, ``std()`` and the thresholds compared with it are in cells whatever the grid's
    units: GridNav's 1 m cells and a laser grid's 2.35 m bins alike. The outputs (one per state
    dimension: one GP per beam on laser readings) share the inputs, the kernel and one Cholesky
    factor; the GP of each action keeps the cell centres as a registered query set, so an added
    sample costs O(n²) and refreshing that action's mean and std at every cell O(n·m).
    ``std()`` is the posterior standard deviation of the latent displacement; the next-cell
    distribution uses the predictive std (latent and noise), in each dimension's own width.

    The next-cell table holds ``n_cells² × n_actions`` numbers: float64 up to
    `FLOAT64_ENTRIES`, float32 above (3 bins over 7 laser beams, 19 actions: 363 MB).

    Args:
        grid: The planner's grid.
        n_actions: Number of discrete actions.
        kernel: Kernel in cell units (default: `default_transition_kernel`).
    """

    def __init__(self, grid: Grid, n_actions: int, kernel: SEKernel | None = None) -> None:
        self.grid, self.n_actions = grid, int(n_actions)
        self.kernel = kernel if kernel is not None else default_transition_kernel()
        d = grid.ndim
        self._centers = grid.centers()
        self._query = (self._centers - grid.low) / grid.width
        self.gps = [ExactGP(d, d, kernel=self.kernel) for _ in range(self.n_actions)]
        self._qids = [gp.register_queries(self._query) for gp in self.gps]
        n = grid.n_cells
        self._std = np.full((n, self.n_actions), np.sqrt(self.kernel.outputscale))
        dtype = np.float64 if n * self.n_actions * n <= FLOAT64_ENTRIES else np.float32
        self._P = np.zeros((n, self.n_actions, n), dtype=dtype)
        self._refresh_all()

    def _scaled(self, states: NDArray[np.float64]) -> NDArray[np.float64]:
        return (np.asarray(states, dtype=np.float64) - self.grid.low) / self.grid.width

    def add(self, state: NDArray[np.float64], action: int, next_state: NDArray[np.float64]) -> None:
        """Absorb one transition ``(s, a, s')``."""
        a = int(action)
        x = self._scaled(state)
        self.gps[a].add(x, self._scaled(next_state) - x)
        self._refresh(a)

    def _refresh(self, a: int) -> None:
        mean, std = self.gps[a].predict_registered(self._qids[a])
        self._std[:, a] = std
        predictive = np.sqrt(std**2 + self.kernel.noise)
        next_cells = self._centers + mean * self.grid.width
        scaled_std = predictive[:, None] * self.grid.width
        self._P[:, a, :] = gaussian_cell_probabilities(self.grid, next_cells, scaled_std)

    def probabilities(self) -> NDArray[np.float64]:
        """Next-cell distribution per pair, shape ``(n_cells, n_actions, n_cells)`` (float32
        for tables above `FLOAT64_ENTRIES`)."""
        return self._P

    def std(self) -> NDArray[np.float64]:
        """Posterior std of the displacement per pair (cell units), ``(n_cells, n_actions)``."""
        return self._std

    def state_dict(self) -> dict[str, Any]:
        """The data of every action's GP and the kernel."""
        return {
            "kernel": self.kernel.to_dict(),
            "X": [gp.X for gp in self.gps],
            "Y": [gp.Y for gp in self.gps],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Rebuild every GP from saved data (factors and caches recomputed)."""
        self.kernel = SEKernel.from_dict(state["kernel"])
        d = self.grid.ndim
        self.gps = [ExactGP(d, d, kernel=self.kernel) for _ in range(self.n_actions)]
        for a, (X, Y) in enumerate(zip(state["X"], state["Y"], strict=True)):
            if len(X):
                self.gps[a].add(X, Y)
        self._qids = [gp.register_queries(self._query) for gp in self.gps]
        self._refresh_all()

    def _refresh_all(self) -> None:
        """Refresh every action; the actions without data share the prior, computed once."""
        empty = [a for a in range(self.n_actions) if self.gps[a].n == 0]
        for a in range(self.n_actions):
            if a not in empty[1:]:
                self._refresh(a)
        for a in empty[1:]:
            self._std[:, a] = self._std[:, empty[0]]
            self._P[:, a, :] = self._P[:, empty[0], :]

    @property
    def n(self) -> int:
        """Samples absorbed, all actions together."""
        return sum(gp.n for gp in self.gps)


class TabularTransitionModel:
    """Counts of observed next cells per (cell, action): RMax's model.

    A pair is known after ``m`` visits; its ``std()`` is 0 then and 1 before, so the switching
    rules of the GP learners apply unchanged. Tables above `FLOAT64_ENTRIES` numbers keep
    int32 counts and float32 probabilities.

    Args:
        grid: The planner's grid.
        n_actions: Number of discrete actions.
        m: Visits after which a pair is known.
    """

    def __init__(self, grid: Grid, n_actions: int, m: int = 5) -> None:
        if m < 1:
            raise ValueError(f"m must be >= 1, got {m}")
        self.grid, self.n_actions, self.m = grid, int(n_actions), int(m)
        n = grid.n_cells
        large = n * self.n_actions * n > FLOAT64_ENTRIES
        # large grids (laser readings): half the memory, counts far below 2^31
        self.counts = np.zeros((n, self.n_actions, n), dtype=np.int32 if large else np.int64)
        self._visits = np.zeros((n, self.n_actions), dtype=np.int64)
        self._P = np.zeros((n, self.n_actions, n), dtype=np.float32 if large else np.float64)

    def add(self, state: NDArray[np.float64], action: int, next_state: NDArray[np.float64]) -> None:
        """Count one transition."""
        c, c2 = int(self.grid.cell_of(state)), int(self.grid.cell_of(next_state))
        self.counts[c, int(action), c2] += 1
        self._visits[c, int(action)] += 1
        row = self.counts[c, int(action)]
        self._P[c, int(action)] = row / row.sum()

    def visits(self) -> NDArray[np.int64]:
        """Visits per pair, shape ``(n_cells, n_actions)`` (kept up to date by `add`)."""
        return self._visits

    def probabilities(self) -> NDArray[np.float64]:
        """Empirical next-cell distribution per pair (zero rows for unvisited pairs)."""
        return self._P

    def std(self) -> NDArray[np.float64]:
        """0 for known pairs, 1 for unknown ones, shape ``(n_cells, n_actions)``."""
        return (self.visits() < self.m).astype(np.float64)

    def state_dict(self) -> dict[str, Any]:
        """The counts."""
        return {"counts": self.counts.copy(), "m": self.m}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the counts."""
        self.counts = np.asarray(state["counts"], dtype=self.counts.dtype).copy()
        self.m = int(state["m"])
        self._visits = self.counts.sum(axis=2, dtype=np.int64)
        totals = self.counts.sum(axis=2, keepdims=True)
        out = np.zeros(self.counts.shape, dtype=self._P.dtype)
        self._P = np.divide(self.counts, totals, out=out, where=totals > 0)

    @property
    def n(self) -> int:
        """Samples counted."""
        return int(self.counts.sum())
