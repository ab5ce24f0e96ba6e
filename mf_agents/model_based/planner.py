"""Multi-fidelity value iteration over a grid (the planner of Algorithm 1, DESIGN.md §3).

Each level ``i`` has a transition distribution over grid cells for every (cell, action) pair,
``P_i`` of shape ``(n_cells, n_actions, n_cells)``, and a mask of the pairs it *knows*. For level
``i`` and pair ``(c, a)``:

* if some level ``k >= i`` knows ``(c, a)``, back up with the highest such level's model:
  ``Q_i(c, a) = Σ_c' P_k(c' | c, a) [R(c, a, c') + γ (1 - T(c')) V_i(c')]``;
* otherwise the pair is unknown: ``Q_i(c, a) = Q_{i-1}(ρ_i(c), a) + β_i``, and at the lowest
  level the optimistic ``v_max`` (RMax's optimism).

``V_i(c) = max_a Q_i(c, a)``, and ``V_i = 0`` at terminal cells. Every level is planned on the
chain's one grid; ``cell_maps[i-1]`` sends a cell of level ``i`` to its cell at level ``i - 1``
(``ρ_i`` applied to cell centres).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.special import ndtr

from mf_gym import Grid

__all__ = ["MultiFidelityValueIteration", "gaussian_cell_probabilities"]


def gaussian_cell_probabilities(
    grid: Grid, mean: NDArray[np.float64], std: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Project independent Gaussians on the grid's cells.

    The outer cells extend to infinity, so each row sums to one (states beyond the box count in
    the border cells).

    Args:
        grid: The grid.
        mean: Means of the next states, shape ``(m, d)``.
        std: Standard deviations in the states' units: one per row, shape ``(m,)`` (the
            dimensions share it), or one per row and dimension, shape ``(m, d)``.

    Returns:
        Shape ``(m, n_cells)``, rows summing to one.
    """
    m = mean.shape[0]
    s = np.maximum(np.asarray(std, dtype=np.float64), 1e-9)
    if s.ndim == 1:
        s = s[:, None]
    out = np.ones((m, 1))
    for dim, n in enumerate(grid.shape):
        edges = grid.low[dim] + grid.width[dim] * np.arange(n + 1, dtype=np.float64)
        sd = s[:, dim : dim + 1] if s.shape[1] > 1 else s
        cdf = ndtr((edges[None, :] - mean[:, dim : dim + 1]) / sd)
        cdf[:, 0], cdf[:, -1] = 0.0, 1.0
        p = np.diff(cdf, axis=1)
        out = (out[:, :, None] * p[:, None, :]).reshape(m, -1)
    return out


class MultiFidelityValueIteration:
    """Value iteration across the levels of a chain, warm-started between calls.

    Each level's model is kept as a sparse matrix (probabilities below ``sparsity`` dropped, rows
    renormalised) with its expected immediate reward, rebuilt only for the levels whose model
    changed; a sweep is then one sparse product per level that knows something. Only the rows of
    the pairs a level knows are kept: a backup uses level ``k``'s model only where ``k`` knows
    the pair, and a model's ``known`` rows for an action change only with that action's data,
    when the action is rebuilt anyway.

    Args:
        grid: The discretisation shared by every level.
        n_actions: Number of discrete actions.
        reward: ``R(c, a, c')``, shape ``(n_cells, n_actions, n_cells)``, or ``R(c')``, shape
            ``(n_cells,)``, for a reward paid on entering a cell whatever the pair.
        terminal: ``T(c')``, shape ``(n_cells,)``, true where an episode ends.
        gamma: Discount γ.
        beta: β_i per level (``beta[0]`` unused), length ``d``.
        v_max: Optimistic value of a pair no level knows, at the lowest level.
        cell_maps: ``cell_maps[i-1][c]`` is the level-``i-1`` cell of level-``i`` cell ``c``.
        tol: Stop iterating when no value moves by more than this.
        max_iter: At most this many sweeps per level per call.
        sparsity: Transition probabilities below this are dropped.
    """

    def __init__(
        self,
        grid: Grid,
        n_actions: int,
        reward: NDArray[np.float64],
        terminal: NDArray[np.bool_],
        gamma: float,
        beta: NDArray[np.float64],
        v_max: float,
        cell_maps: list[NDArray[np.int64]] | None = None,
        tol: float = 1e-3,
        max_iter: int = 1000,
        sparsity: float = 1e-6,
    ) -> None:
        n = grid.n_cells
        if reward.shape not in ((n, n_actions, n), (n,)):
            raise ValueError(
                f"reward must have shape {(n, n_actions, n)} or {(n,)}, got {reward.shape}"
            )
        self.grid, self.n_actions = grid, n_actions
        self.reward, self.terminal = reward, np.asarray(terminal, dtype=bool)
        self.gamma, self.beta, self.v_max = gamma, np.asarray(beta, dtype=np.float64), v_max
        self.d = len(self.beta)
        ident = np.arange(n)
        self.cell_maps = cell_maps if cell_maps is not None else [ident] * (self.d - 1)
        self.tol, self.max_iter, self.sparsity = tol, max_iter, sparsity
        self.Q = [np.full((n, n_actions), v_max, dtype=np.float64) for _ in range(self.d)]
        # Per level and action: the sparse next-cell matrix (n, n) and the expected reward (n,).
        self._T: list[list[sparse.csr_matrix]] = [
            [sparse.csr_matrix((n, n)) for _ in range(n_actions)] for _ in range(self.d)
        ]
        self._R = np.zeros((self.d, n, n_actions))
        self.sweeps = 0

    def _compile(self, k: int, a: int, P: NDArray[np.float64], known: NDArray[np.bool_]) -> None:
        n = self.grid.n_cells
        idx = np.flatnonzero(known[:, a])
        rows = np.asarray(P[idx, a, :])
        kept = np.where(rows >= self.sparsity, rows, 0.0)
        total = kept.sum(axis=1, keepdims=True)
        kept = np.divide(kept, total, out=np.zeros_like(kept), where=total > 0)
        block = sparse.csr_matrix(kept)
        # the known rows in place, the others empty
        indptr = np.zeros(n + 1, dtype=block.indptr.dtype)
        indptr[idx + 1] = np.diff(block.indptr)
        self._T[k][a] = sparse.csr_matrix(
            (block.data, block.indices, np.cumsum(indptr)), shape=(n, n)
        )
        self._R[k, :, a] = 0.0
        if self.reward.ndim == 1:
            self._R[k, idx, a] = kept @ self.reward
        else:
            self._R[k, idx, a] = np.einsum("mc,mc->m", kept, self.reward[idx, a, :])

    def plan(
        self,
        P: list[NDArray[np.float64]],
        known: list[NDArray[np.bool_]],
        changed: dict[int, list[int] | None] | None = None,
    ) -> list[NDArray[np.float64]]:
        """Recompute ``Q_i`` for every level from the levels' models.

        Args:
            P: Per level, shape ``(n_cells, n_actions, n_cells)``.
            known: Per level, shape ``(n_cells, n_actions)``.
            changed: The levels whose ``P`` changed since the last call, each with the actions
                whose rows changed (``None``: all actions); default every level.

        Returns:
            ``Q_i`` per level, shape ``(n_cells, n_actions)``.
        """
        n, A = self.grid.n_cells, self.n_actions
        todo = {k: None for k in range(self.d)} if changed is None else changed
        for k, actions in todo.items():
            for a in range(A) if actions is None else actions:
                self._compile(k, a, P[k], known[k])
        alive = (~self.terminal).astype(np.float64)
        # sources[i][c, a]: the highest level >= i that knows (c, a); -1 where none does.
        sources: list[NDArray[np.int64]] = [np.empty(0, dtype=np.int64)] * self.d
        source = np.full(n * A, -1, dtype=np.int64)
        for i in range(self.d - 1, -1, -1):
            source = np.where((source < 0) & known[i].reshape(-1), i, source)
            sources[i] = source
        self.sweeps = 0
        for i in range(self.d):
            if i == 0:
                prior = np.full(n * A, self.v_max)
            else:
                prior = (self.Q[i - 1][self.cell_maps[i - 1]] + self.beta[i]).reshape(-1)
            src = sources[i]
            q = np.where(src >= 0, self.Q[i].reshape(-1), prior)
            used = [(k, src == k) for k in range(i, self.d) if np.any(src == k)]
            for _ in range(self.max_iter if used else 0):
                V = q.reshape(n, A).max(axis=1) * alive
                delta = 0.0
                for k, rows in used:
                    backup = np.stack([T @ V for T in self._T[k]], axis=1)
                    new = (self._R[k] + self.gamma * backup).reshape(-1)[rows]
                    delta = max(delta, float(np.max(np.abs(new - q[rows]))))
                    q[rows] = new
                self.sweeps += 1
                if delta <= self.tol:
                    break
            self.Q[i] = q.reshape(n, A)
        return self.Q

    def values(self, level: int) -> NDArray[np.float64]:
        """``V_level(c)`` for every cell, shape ``(n_cells,)`` (zero at terminal cells)."""
        return self.Q[level].max(axis=1) * (~self.terminal)
