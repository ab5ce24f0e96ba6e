"""Multi-fidelity value iteration over a grid (the planner of Algorithm 1, docs/algorithms.md).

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

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from mf_agents.model_based import _sweeping
from mf_gym import Grid

__all__ = [
    "DEFAULT_PLANNER",
    "PLANNERS",
    "MultiFidelityValueIteration",
    "PrioritisedSweeping",
    "gaussian_cell_expectation",
    "gaussian_cell_probabilities",
    "planner_class",
]


def cell_index(grid: Grid, state: NDArray[np.float64]) -> int:
    """``int(grid.cell_of(state))`` for one state ``(d,)``: the same floor, clip to the box and
    C-order index, without the batch machinery that made it a visible part of a learner's
    step (any other grid type, or shape, goes to its own ``cell_of``)."""
    s = np.asarray(state, dtype=np.float64)
    if type(grid) is not Grid or s.shape != (len(grid.shape),):
        return int(grid.cell_of(s))
    flat = 0
    index = np.floor((s - grid.low) / grid.width).astype(np.int64).tolist()
    for i, n in zip(index, grid.shape, strict=True):
        flat = flat * n + min(max(i, 0), n - 1)
    return flat


def _checked_std(mean: NDArray[Any], std: NDArray[Any], d: int) -> NDArray[np.float64]:
    """The std as ``(m, d)`` floored at 1e-9, after checking both are finite."""
    m = mean.shape[0]
    s = np.asarray(std, dtype=np.float64)
    if mean.shape != (m, d) or s.shape not in ((m,), (m, d)):
        raise ValueError(
            f"mean must have shape (m, {d}) and std (m,) or (m, {d}), got {mean.shape} and "
            f"{s.shape}"
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(s))):
        raise ValueError("mean and std of the next states must be finite (NaN or inf given)")
    s = np.maximum(s, 1e-9)
    return np.ascontiguousarray(np.broadcast_to(s[:, None] if s.ndim == 1 else s, (m, d)))


def gaussian_cell_probabilities(
    grid: Grid,
    mean: NDArray[np.float64],
    std: NDArray[np.float64],
    out: NDArray[Any] | None = None,
) -> NDArray[np.float64]:
    """Project independent Gaussians on the grid's cells.

    The outer cells extend to infinity, so each row sums to one (states beyond the box count in
    the border cells).

    Args:
        grid: The grid.
        mean: Means of the next states, shape ``(m, d)``.
        std: Standard deviations in the states' units: one per row, shape ``(m,)`` (the
            dimensions share it), or one per row and dimension, shape ``(m, d)``.
        out: Where to write the result, shape ``(m, n_cells)`` with unit stride along the
            cells (e.g. ``P[:, a, :]`` of a next-cell table), float64 or float32.

    Returns:
        Shape ``(m, n_cells)``, rows summing to one (``out`` when given).
    """
    m, d = mean.shape[0], len(grid.shape)
    s = _checked_std(mean, std, d)
    if out is None:
        out = np.empty((m, grid.n_cells))
    _sweeping.cell_probabilities(
        np.asarray(grid.low, dtype=np.float64),
        np.asarray(grid.width, dtype=np.float64),
        np.asarray(grid.shape, dtype=np.int64),
        np.ascontiguousarray(mean, dtype=np.float64),
        s,
        out,
    )
    return out


def gaussian_cell_expectation(
    grid: Grid,
    mean: NDArray[np.float64],
    std: NDArray[np.float64],
    values: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``Σ_c' P(c') values(c')`` for each row's `gaussian_cell_probabilities`, without building
    the rows: only the cells within 8.3 std of the mean are summed (the others' probabilities
    are below 5e-17), so a row costs its Gaussian's footprint, not the grid.

    Args:
        grid: The grid, of one or two dimensions.
        mean: Means of the next states, shape ``(m, d)``.
        std: Standard deviations as in `gaussian_cell_probabilities`, ``(m,)`` or ``(m, d)``.
        values: A value per cell, ``(n_cells,)`` (the same for every row, e.g. ``R(c') +
            γ V(c')``) or ``(m, n_cells)``.

    Returns:
        Shape ``(m,)``.

    Raises:
        ValueError: On a grid of more than two dimensions or ``values`` of the wrong shape.
    """
    m, d = mean.shape[0], len(grid.shape)
    if d > 2:
        raise ValueError(f"gaussian_cell_expectation takes grids of 1 or 2 dimensions, got {d}")
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.shape not in ((grid.n_cells,), (m, grid.n_cells)):
        raise ValueError(
            f"values must have shape {(grid.n_cells,)} or {(m, grid.n_cells)}, got {values.shape}"
        )
    s = _checked_std(mean, std, d)
    out: NDArray[np.float64] = _sweeping.cell_expectation(
        np.asarray(grid.low, dtype=np.float64),
        np.asarray(grid.width, dtype=np.float64),
        np.asarray(grid.shape, dtype=np.int64),
        np.ascontiguousarray(mean, dtype=np.float64),
        s,
        values.reshape(-1, grid.n_cells),
        values.ndim == 2,
    )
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
        # Per level, (cell, action): the expected reward
        self._R = np.zeros((self.d, n, n_actions))
        self._init_rows()
        self.sweeps = 0

    def _init_rows(self) -> None:
        """Empty compiled models: per level and action a sparse next-cell matrix ``(n, n)``."""
        n = self.grid.n_cells
        self._T: list[list[sparse.csr_matrix]] = [
            [sparse.csr_matrix((n, n)) for _ in range(self.n_actions)] for _ in range(self.d)
        ]

    def rows(self, level: int, action: int) -> sparse.csr_matrix:
        """Level ``level``'s compiled next-cell rows for ``action``, ``(n_cells, n_cells)``
        (empty rows where the level does not know the pair)."""
        return self._T[level][action]

    def nbytes(self) -> int:
        """Bytes of the compiled rows of every level."""
        return sum(T.data.nbytes + T.indices.nbytes + T.indptr.nbytes for Ts in self._T for T in Ts)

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
        P: Sequence[NDArray[np.float64]],
        known: Sequence[NDArray[np.bool_]],
        changed: Mapping[int, list[int] | None] | None = None,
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
        todo: Mapping[int, list[int] | None]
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
        Q = self.Q[level]
        # column by column: numpy's max over a short last axis cost several times more
        V = np.array(Q[:, 0], dtype=np.float64)
        for a in range(1, Q.shape[1]):
            np.maximum(V, Q[:, a], out=V)
        return V * (~self.terminal)


def _segments(starts: NDArray[np.int64], lengths: NDArray[np.int64]) -> NDArray[np.int64]:
    """Positions ``starts[j], …, starts[j] + lengths[j] - 1`` for every ``j``, concatenated."""
    if lengths.size == 0:
        return np.empty(0, dtype=np.int64)
    offsets = np.cumsum(lengths) - lengths
    return np.repeat(starts - offsets, lengths) + np.arange(int(offsets[-1] + lengths[-1]))


class PrioritisedSweeping(MultiFidelityValueIteration):
    """Multi-fidelity value iteration that backs up only the pairs whose backup moved.

    Prioritised sweeping (Moore & Atkeson, 1993) over every level of the chain: the planner
    keeps, per level ``i``, the backup ``B_i Q_i`` of every pair beside ``Q_i``, so each pair's
    priority is its Bellman residual ``|B_i Q_i - Q_i|``. After a sample it recompiles only the
    rows of the (level, action) whose model moved, backs those pairs up exactly, and then, in
    rounds, sets every pair whose residual exceeds ``γ · tol`` to its backup and adds
    ``γ P(c' | c, a) ΔV(c')`` to the backup of every pair ``(c, a)`` whose model reaches a cell
    ``c'`` whose value moved (each level keeps its rows transposed, so a change reaches exactly
    its predecessors). Levels are planned lowest first: the pairs that no level ``k >= i``
    knows take ``Q_{i-1}(ρ_i(c), a) + β_i`` exactly, so a change at level ``i - 1`` reaches
    level ``i`` through the cells where ``Q_{i-1}`` moved. The loops over rows and pairs are
    compiled with numba (``mf_agents.model_based._sweeping``, cached on disk after the first
    call).

    **The same answer as value iteration.** On return every pair's residual is at most
    ``γ · tol``, as after a sweep of
    [`MultiFidelityValueIteration`][mf_agents.model_based.planner.MultiFidelityValueIteration]
    that moved no value by more than ``tol``, for the same compiled model (probabilities below
    ``sparsity`` dropped, rows renormalised): so ``|Q_i - Q_i*| <= γ · tol / (1 - γ)`` at every
    level, ``Q*`` the exact fixed point. A pair's row is recompiled exactly, not approximated:
    besides the compiled entries the planner watches, per row, the next cells whose
    probability was above ``sparsity · watch`` at the row's last full read; while the mass
    outside them stays below ``sparsity / 2`` no other next cell can reach ``sparsity``, so
    reading the watched cells gives the recompiled row, and the row is read in full again
    otherwise (or when its probabilities did not sum to one, or when the pair became known).
    With ``max_iter`` rounds spent (a large grid's few sweeps per step) the remaining residuals
    stay queued for the next call instead of being forgotten.

    ``Q`` may be replaced or edited from outside (a loaded learner restores its saved values):
    the next call notices and recomputes that level's backups from the new values.

    Args:
        grid: The discretisation shared by every level.
        n_actions: Number of discrete actions.
        reward: ``R(c, a, c')``, shape ``(n_cells, n_actions, n_cells)``, or ``R(c')``, shape
            ``(n_cells,)``.
        terminal: ``T(c')``, shape ``(n_cells,)``.
        gamma: Discount γ.
        beta: β_i per level (``beta[0]`` unused), length ``d``.
        v_max: Optimistic value of a pair no level knows, at the lowest level.
        cell_maps: ``cell_maps[i-1][c]`` is the level-``i-1`` cell of level-``i`` cell ``c``.
        tol: Every residual ends at most ``γ · tol`` (value iteration's stopping rule).
        max_iter: At most this many rounds of backups per level per call.
        sparsity: Transition probabilities below this are dropped.
        watch: Next cells above ``sparsity · watch`` are watched (see above), in ``(0, 1]``.
        refresh_every: Recompute every backup from scratch every so many calls, so rounding
            in the incremental updates cannot build up.

    Raises:
        ValueError: On a ``watch`` outside ``(0, 1]`` or a ``refresh_every`` below 1, or the
            shape errors of ``MultiFidelityValueIteration``.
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
        watch: float = 1e-3,
        refresh_every: int = 1000,
    ) -> None:
        super().__init__(
            grid,
            n_actions,
            reward,
            terminal,
            gamma,
            beta,
            v_max,
            cell_maps,
            tol,
            max_iter,
            sparsity,
        )
        if not 0.0 < watch <= 1.0:
            raise ValueError(f"watch must be in (0, 1], got {watch}")
        if refresh_every < 1:
            raise ValueError(f"refresh_every must be >= 1, got {refresh_every}")
        self.watch, self.refresh_every = float(watch), int(refresh_every)
        n, A, d = grid.n_cells, n_actions, self.d
        self._n = n
        self._alive = np.ascontiguousarray(~self.terminal)
        self._reward_flat = np.ascontiguousarray(reward, dtype=np.float64).reshape(-1)
        # per planned level: the source of every pair, its backup, V, and the Q last returned
        self._src = [np.full(n * A, -1, dtype=np.int64) for _ in range(d)]
        self._b = [np.full(n * A, v_max, dtype=np.float64) for _ in range(d)]
        self._V = [self.values(i) for i in range(d)]
        self._seen = [q.copy() for q in self.Q]
        self._calls = 0
        self.backups = self.rows_read = 0
        self._no_map = np.zeros(n, dtype=np.int64)
        self.cell_maps = [np.ascontiguousarray(m, dtype=np.int64) for m in self.cell_maps]

    def _init_rows(self) -> None:
        """Per level, in pair order ``p = c·A + a``: the compiled rows (CSR over next cells)
        and their transpose, the watched cells of every row, and whether each row was compiled
        and summed to one at its last full read."""
        n, A, d = self.grid.n_cells, self.n_actions, self.d
        pairs = n * A

        def empty_ptr() -> NDArray[np.int64]:
            return np.zeros(pairs + 1, dtype=np.int64)

        self._ptr = [empty_ptr() for _ in range(d)]
        self._col = [np.empty(0, dtype=np.int32) for _ in range(d)]
        self._val = [np.empty(0, dtype=np.float64) for _ in range(d)]
        self._wptr = [empty_ptr() for _ in range(d)]
        self._wcol = [np.empty(0, dtype=np.int32) for _ in range(d)]
        self._tptr = [np.zeros(n + 1, dtype=np.int64) for _ in range(d)]
        self._tpair = [np.empty(0, dtype=np.int32) for _ in range(d)]
        self._tval = [np.empty(0, dtype=np.float64) for _ in range(d)]
        self._compiled = [np.zeros(pairs, dtype=bool) for _ in range(d)]
        self._normalised = [np.zeros(pairs, dtype=bool) for _ in range(d)]

    def rows(self, level: int, action: int) -> sparse.csr_matrix:
        """Level ``level``'s compiled next-cell rows for ``action``, ``(n_cells, n_cells)``
        (empty rows where the level does not know the pair)."""
        n, A = self._n, self.n_actions
        ptr = self._ptr[level]
        pairs = np.arange(n) * A + action
        lens = ptr[pairs + 1] - ptr[pairs]
        at = _segments(ptr[pairs], lens)
        indptr = np.concatenate(([0], np.cumsum(lens)))
        return sparse.csr_matrix((self._val[level][at], self._col[level][at], indptr), shape=(n, n))

    @property
    def _T(self) -> list[list[sparse.csr_matrix]]:  # type: ignore[override]
        """Every level's and action's `rows` (built on each read, for inspection)."""
        return [[self.rows(k, a) for a in range(self.n_actions)] for k in range(self.d)]

    def nbytes(self) -> int:
        """Bytes of the compiled rows of every level, their transposes and watch patterns."""
        parts = (
            self._ptr,
            self._col,
            self._val,
            self._wptr,
            self._wcol,
            self._tptr,
            self._tpair,
            self._tval,
        )
        return sum(x.nbytes for arrays in parts for x in arrays)

    # ------------------------------------------------------------------ compiling rows
    def _recompile(self, k: int, actions: list[int], P: NDArray[Any], known: NDArray[Any]) -> None:
        """Recompile level ``k``'s rows of ``actions`` from ``P`` (shape ``(n, A, n)``),
        reading in full only the rows whose watched cells no longer bound the row, and
        rebuild the level's transpose."""
        redo = np.zeros(self.n_actions, dtype=bool)
        redo[actions] = True
        known = np.ascontiguousarray(known, dtype=bool)
        if not known[:, redo].any() and not self._compiled[k].reshape(self._n, -1)[:, redo].any():
            return  # nothing compiled nor to compile
        ptr, col, val, wptr, wcol, read = _sweeping.recompile(
            np.ascontiguousarray(P),
            self.n_actions,
            redo,
            known.reshape(-1),
            self._compiled[k],
            self._normalised[k],
            self._ptr[k],
            self._col[k],
            self._val[k],
            self._wptr[k],
            self._wcol[k],
            self._R[k].reshape(-1),
            self._reward_flat,
            self.reward.ndim == 1,
            self.sparsity,
            self.watch,
        )
        self._ptr[k], self._col[k], self._val[k] = ptr, col, val
        self._wptr[k], self._wcol[k] = wptr, wcol
        self._tptr[k], self._tpair[k], self._tval[k] = _sweeping.transpose(self._n, ptr, col, val)
        self.rows_read += int(read)

    # ------------------------------------------------------------------ planning
    def plan(
        self,
        P: Sequence[NDArray[np.float64]],
        known: Sequence[NDArray[np.bool_]],
        changed: Mapping[int, list[int] | None] | None = None,
    ) -> list[NDArray[np.float64]]:
        """Bring ``Q_i`` of every level back within tolerance after the models moved.

        Args:
            P: Per level, shape ``(n_cells, n_actions, n_cells)``; rows are next-cell
                distributions (a row that does not sum to one is read in full every time).
            known: Per level, shape ``(n_cells, n_actions)``.
            changed: The levels whose ``P`` changed since the last call, each with the actions
                whose rows changed (``None``: all actions); default every level.

        Returns:
            ``Q_i`` per level, shape ``(n_cells, n_actions)``.
        """
        A, d = self.n_actions, self.d
        self._calls += 1
        self.rows_read = 0
        todo: Mapping[int, list[int] | None]
        todo = {k: None for k in range(d)} if changed is None else changed
        moved = [np.zeros(A, dtype=bool) for _ in range(d)]
        for k, actions in todo.items():
            acts = list(range(A)) if actions is None else [int(a) for a in actions]
            if acts:
                self._recompile(k, acts, P[k], known[k])
                moved[k][acts] = True
        fresh = changed is None or self._calls % self.refresh_every == 0
        src = _sweeping.sources(np.stack([np.asarray(m, dtype=bool).reshape(-1) for m in known]))
        rows = (tuple(self._ptr), tuple(self._col), tuple(self._val), tuple(self._R.reshape(d, -1)))
        columns = (tuple(self._tptr), tuple(self._tpair), tuple(self._tval))
        moved_actions = np.stack(moved)
        self.sweeps = self.backups = 0
        for i in range(d):
            if self.Q[i].dtype != np.float64 or not self.Q[i].flags.c_contiguous:
                self.Q[i] = np.ascontiguousarray(self.Q[i], dtype=np.float64)
            # values set from outside: back every pair up afresh (as on a refresh)
            again = fresh or not np.array_equal(self.Q[i], self._seen[i])
            below = self.Q[i - 1].reshape(-1) if i else self.Q[i].reshape(-1)
            rounds, backups = _sweeping.plan_level(
                i,
                self.Q[i].reshape(-1),
                self._b[i],
                self._V[i],
                src[i],
                self._src[i],
                moved_actions,
                again,
                below,
                self.cell_maps[i - 1] if i else self._no_map,
                float(self.beta[i]),
                float(self.v_max),
                self._alive,
                A,
                self.gamma,
                self.gamma * self.tol,
                self.max_iter,
                *rows,
                *columns,
            )
            self.sweeps += int(rounds)
            self.backups += int(backups)
            self._src[i] = src[i]
        self._seen = [q.copy() for q in self.Q]
        return self.Q


#: The planners a model-based learner's ``planner=`` option can name.
PLANNERS: dict[str, type[MultiFidelityValueIteration]] = {
    "prioritised": PrioritisedSweeping,
    "value-iteration": MultiFidelityValueIteration,
}
#: The planner a model-based learner uses unless told otherwise.
DEFAULT_PLANNER = "prioritised"


def planner_class(name: str) -> type[MultiFidelityValueIteration]:
    """The planner class called ``name`` in `PLANNERS`.

    Raises:
        ValueError: When no planner has that name (the message lists the names).
    """
    if name not in PLANNERS:
        raise ValueError(f"unknown planner {name!r}: use one of {sorted(PLANNERS)}")
    return PLANNERS[name]
