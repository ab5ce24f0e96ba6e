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

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.special import ndtr

from mf_gym import Grid

__all__ = [
    "DEFAULT_PLANNER",
    "PLANNERS",
    "MultiFidelityValueIteration",
    "PrioritisedSweeping",
    "gaussian_cell_probabilities",
    "planner_class",
]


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
    s = np.maximum(np.asarray(std, dtype=np.float64), 1e-9)
    s = np.broadcast_to(s[:, None] if s.ndim == 1 else s, (m, d))
    # the CDF at every inner edge of every dimension, in one call
    inner = [
        grid.low[k] + grid.width[k] * np.arange(1, n, dtype=np.float64)
        for k, n in enumerate(grid.shape)
    ]
    z = np.concatenate(
        [(inner[k][None, :] - mean[:, k : k + 1]) / s[:, k : k + 1] for k in range(d)], axis=1
    )
    cdf = ndtr(z)
    probs, at = [], 0
    for n in grid.shape:
        p = np.empty((m, n))
        c = cdf[:, at : at + n - 1]
        p[:, 0] = c[:, 0] if n > 1 else 1.0
        if n > 1:
            np.subtract(c[:, 1:], c[:, :-1], out=p[:, 1:-1])
            p[:, -1] = 1.0 - c[:, -1]
        probs.append(p)
        at += n - 1
    if out is None:
        out = np.empty((m, grid.n_cells))
    if d == 1:
        out[:] = probs[0]
        return out
    # the product over dimensions: the last one runs fastest (cell order)
    head = probs[0]
    for p in probs[1:-1]:
        head = (head[:, :, None] * p[:, None, :]).reshape(m, -1)
    last = probs[-1]
    if out.flags.c_contiguous and out.dtype == np.float64:
        np.einsum("mi,mj->mij", head, last, out=out.reshape(m, head.shape[1], last.shape[1]))
    else:
        out[:] = np.einsum("mi,mj->mij", head, last).reshape(m, -1)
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
        return self.Q[level].max(axis=1) * (~self.terminal)


def _segments(starts: NDArray[np.int64], lengths: NDArray[np.int64]) -> NDArray[np.int64]:
    """Positions ``starts[j], …, starts[j] + lengths[j] - 1`` for every ``j``, concatenated."""
    if lengths.size == 0:
        return np.empty(0, dtype=np.int64)
    offsets = np.cumsum(lengths) - lengths
    return np.repeat(starts - offsets, lengths) + np.arange(int(offsets[-1] + lengths[-1]))


def _row_max(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """``q.max(axis=1)`` for a table of few columns, a column at a time (numpy reduces a short
    last axis about ten times slower)."""
    out = q[:, 0].copy()
    for a in range(1, q.shape[1]):
        np.maximum(out, q[:, a], out=out)
    return out


def _ranks(lengths: NDArray[np.int64]) -> NDArray[np.int64]:
    """``0, …, lengths[j] - 1`` for every ``j``, concatenated."""
    if lengths.size == 0:
        return np.empty(0, dtype=np.int64)
    offsets = np.cumsum(lengths) - lengths
    return np.arange(int(offsets[-1] + lengths[-1])) - np.repeat(offsets, lengths)


#: Grids of at most this many (cell, action) pairs keep every action's rows in one matrix.
STACK_PAIRS = 10**4


class PrioritisedSweeping(MultiFidelityValueIteration):
    """Multi-fidelity value iteration that backs up only the pairs whose backup moved.

    Prioritised sweeping (Moore & Atkeson, 1993) over every level of the chain: the planner
    keeps, per level ``i``, the backup ``B_i Q_i`` of every pair beside ``Q_i``, so each pair's
    priority is its Bellman residual ``|B_i Q_i - Q_i|``. After a sample it recompiles only the
    rows of the (level, action) whose model moved, backs those pairs up exactly, and then, in
    rounds, sets every pair whose residual exceeds ``γ · tol`` to its backup and adds
    ``γ Σ_c' P(c' | c, a) ΔV(c')`` to every backup, ``ΔV`` the change of ``V`` at the cells of
    those pairs (one sparse product per level whose model is used: non-zero only at the
    predecessors of the cells whose value moved). Levels are planned lowest first: the pairs
    that no level ``k >= i`` knows take ``Q_{i-1}(ρ_i(c), a) + β_i`` exactly, so a change at
    level ``i - 1`` reaches level ``i`` through the cells where ``Q_{i-1}`` moved.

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
        self._alive = ~self.terminal
        self._reward_flat = np.asarray(reward, dtype=np.float64).reshape(-1)
        # per level: the rows compiled, and whether each summed to one at its last full read
        self._compiled = [np.zeros((n, A), dtype=bool) for _ in range(d)]
        self._normalised = [np.zeros((n, A), dtype=bool) for _ in range(d)]
        # per level and action: the watched next cells of every row (CSR pattern over cells)
        self._watch_ptr = [[np.zeros(n + 1, dtype=np.int64) for _ in range(A)] for _ in range(d)]
        self._watch_cols = [[np.empty(0, dtype=np.int32) for _ in range(A)] for _ in range(d)]
        # per level: every action's rows stacked, row c·A + a (one product updates every pair)
        self._stack = n * A <= STACK_PAIRS
        self._stacked = [sparse.csr_matrix((A * n, n)) for _ in range(d)]
        # per planned level: the source of every pair, its backup, V, and the Q last returned
        self._src = [np.full(n * A, -1, dtype=np.int64) for _ in range(d)]
        self._b = [np.full(n * A, v_max, dtype=np.float64) for _ in range(d)]
        self._V = [self.values(i) for i in range(d)]
        self._seen = [q.copy() for q in self.Q]
        self._calls = 0
        self.backups = self.rows_read = 0

    # ------------------------------------------------------------------ compiling rows
    def _recompile(self, k: int, a: int, P: NDArray[Any], known: NDArray[np.bool_]) -> None:
        """Recompile level ``k``'s rows for action ``a`` from ``P`` (shape ``(n, A, n)``),
        reading in full only the rows whose watched cells no longer bound the row."""
        n, A, s = self._n, self.n_actions, self.sparsity
        now, before = known[:, a], self._compiled[k][:, a]
        if not now.any() and not before.any():
            return
        flat = P.reshape(-1)
        ptr, wcols = self._watch_ptr[k][a], self._watch_cols[k][a]
        # rows that can be read through their watched cells
        rows = np.flatnonzero(now & before & self._normalised[k][:, a])
        lens = ptr[rows + 1] - ptr[rows]
        rows, lens = rows[lens > 0], lens[lens > 0]
        if rows.size:
            idx = _segments(ptr[rows], lens)
            cols = wcols[idx]
            seg = np.repeat(np.arange(rows.size), lens)
            raw = flat[(np.repeat(rows, lens) * A + a) * n + cols].astype(np.float64)
            outside = 1.0 - np.bincount(seg, weights=raw, minlength=rows.size)
            bounded = outside < 0.5 * s
            ok = bounded[seg]
            rows, lens, cols, raw = rows[bounded], lens[bounded], cols[ok], raw[ok]
            seg = np.repeat(np.arange(rows.size), lens)
        else:
            cols, seg = np.empty(0, dtype=np.int32), np.empty(0, dtype=np.int64)
            raw = np.empty(0)
        unread = now.copy()
        unread[rows] = False
        full = np.flatnonzero(unread)
        self.rows_read += full.size
        block = np.asarray(P[full, a, :], dtype=np.float64)
        totals = block.sum(axis=1)
        self._normalised[k][full, a] = np.abs(totals - 1.0) <= 0.25 * s
        # the new watch pattern: kept rows keep theirs, rows read in full get a new one
        if full.size or rows.size < np.count_nonzero(np.diff(ptr)):
            wmask = block >= s * self.watch
            wlen = np.zeros(n, dtype=np.int64)
            wlen[rows], wlen[full] = lens, wmask.sum(axis=1)
            new_ptr = np.concatenate(([0], np.cumsum(wlen)))
            new_cols = np.empty(int(new_ptr[-1]), dtype=np.int32)
            new_cols[np.repeat(new_ptr[rows], lens) + _ranks(lens)] = cols
            fc = np.nonzero(wmask)[1]
            flen = wlen[full]
            new_cols[np.repeat(new_ptr[full], flen) + _ranks(flen)] = fc
            self._watch_ptr[k][a], self._watch_cols[k][a] = new_ptr, new_cols
        # the compiled rows: entries at or above the sparsity, renormalised
        keep = raw >= s
        kseg, kcols, kval = seg[keep], cols[keep], raw[keep]
        klen = np.bincount(kseg, minlength=rows.size)
        kval = kval / np.bincount(kseg, weights=kval, minlength=rows.size)[kseg]
        cmask = block >= s
        cr, cc = np.nonzero(cmask)
        cval = block[cmask]
        clen = cmask.sum(axis=1)
        csum = np.bincount(cr, weights=cval, minlength=full.size)
        cval = cval / csum[cr]
        tlen = np.zeros(n, dtype=np.int64)
        tlen[rows], tlen[full] = klen, clen
        indptr = np.concatenate(([0], np.cumsum(tlen))).astype(np.int32)
        indices = np.empty(int(indptr[-1]), dtype=np.int32)
        data = np.empty(int(indptr[-1]))
        at = np.repeat(indptr[rows], klen) + _ranks(klen)
        indices[at], data[at] = kcols, kval
        at = np.repeat(indptr[full], clen) + _ranks(clen)
        indices[at], data[at] = cc, cval
        self._T[k][a] = sparse.csr_matrix((data, indices, indptr), shape=(n, n))
        # expected immediate reward of every compiled row
        owner = np.repeat(np.arange(n), tlen)
        if self.reward.ndim == 1:
            r = self._reward_flat[indices]
        else:
            r = self._reward_flat[(owner * A + a) * n + indices]
        self._R[k, :, a] = np.bincount(owner, weights=data * r, minlength=n)
        self._compiled[k][:, a] = now

    def _concatenate(self, k: int) -> None:
        """Stack level ``k``'s rows of every action, row ``c·A + a`` (small grids only: on a
        large one copying every action's rows after each sample costs more than a product per
        action)."""
        if not self._stack:
            return
        n, A = self._n, self.n_actions
        rows = self._T[k]
        sizes = np.cumsum([0] + [T.nnz for T in rows])
        starts = np.stack([T.indptr for T in rows]).astype(np.int64)  # (A, n + 1)
        lens = np.diff(starts, axis=1)
        ptr = np.concatenate(([0], np.cumsum(lens.T.reshape(-1))))  # rows in pair order
        shift = ptr[:-1].reshape(n, A).T - (sizes[:-1, None] + starts[:, :-1])
        at = np.repeat(shift.reshape(-1), lens.reshape(-1)) + np.arange(sizes[-1])
        cols = np.empty(sizes[-1], dtype=np.int32)
        data = np.empty(sizes[-1])
        cols[at] = np.concatenate([T.indices for T in rows])
        data[at] = np.concatenate([T.data for T in rows])
        self._stacked[k] = sparse.csr_matrix((data, cols, ptr), shape=(n * A, n))

    # ------------------------------------------------------------------ backups
    def _backup(
        self,
        i: int,
        pairs: NDArray[np.int64],
        src: NDArray[np.int64],
        b: NDArray[np.float64],
        V: NDArray[np.float64],
    ) -> None:
        """``b[p] = R(p) + γ Σ P(c' | p) V(c')`` at level ``i`` for the known ``pairs``."""
        A = self.n_actions
        for k in range(i, self.d):
            sel = pairs[src[pairs] == k]
            if not sel.size:
                continue
            c, a = np.divmod(sel, A)
            if self._stack:
                parts = [(self._stacked[k], sel, sel)]
            else:
                parts = [(self._T[k][j], sel[a == j], c[a == j]) for j in np.unique(a)]
            for M, these, row in parts:
                starts = M.indptr[row]
                lens = M.indptr[row + 1] - starts
                at = _segments(starts, lens)
                owner = np.repeat(np.arange(these.size), lens)
                values = M.data[at] * V[M.indices[at]]
                expected = np.bincount(owner, weights=values, minlength=these.size)
                b[these] = self._R[k].reshape(-1)[these] + self.gamma * expected

    def _propagate(
        self,
        i: int,
        sources: list[NDArray[np.bool_] | None],
        q: NDArray[np.float64],
        b: NDArray[np.float64],
        V: NDArray[np.float64],
    ) -> bool:
        """After some of ``q`` moved: bring ``V`` up to date and add ``γ Σ_c' P(c' | p) ΔV(c')``
        to every backup (``sources[k]``: the pairs whose source at level ``i`` is level ``k``,
        ``None`` for all the rows level ``k`` has). False when no value moved."""
        n, A = self._n, self.n_actions
        new = _row_max(q.reshape(n, A)) * self._alive
        change = new - V
        if not change.any():
            return False
        V[:] = new
        change *= self.gamma
        for k in range(i, self.d):
            if self._stack:
                if self._stacked[k].nnz == 0:
                    continue
                moved = self._stacked[k] @ change
            else:
                moved = np.zeros(n * A)
                for a, T in enumerate(self._T[k]):
                    if T.nnz:
                        moved[a::A] = T @ change
            mine = sources[k]
            b += moved if mine is None else moved * mine
        return True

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
        n, A, d = self._n, self.n_actions, self.d
        self._calls += 1
        self.rows_read = 0
        todo: Mapping[int, list[int] | None]
        todo = {k: None for k in range(d)} if changed is None else changed
        moved_rows = [np.zeros((n, A), dtype=bool) for _ in range(d)]
        touched = [False] * d
        for k, actions in todo.items():
            acts = list(range(A)) if actions is None else [int(a) for a in actions]
            for a in acts:
                self._recompile(k, a, P[k], known[k])
                moved_rows[k][:, a] = True
            if acts:
                self._concatenate(k)
                touched[k] = True
        fresh = changed is None or self._calls % self.refresh_every == 0
        source = np.full(n * A, -1, dtype=np.int64)
        sources: list[NDArray[np.int64]] = [source] * d
        for i in range(d - 1, -1, -1):
            source = np.where((source < 0) & known[i].reshape(-1), i, source)
            sources[i] = source
        # a top-level row is its pair's source at every level when the rows are the known ones
        exact = [k == d - 1 and np.array_equal(self._compiled[k], known[k]) for k in range(d)]
        thr = self.gamma * self.tol
        self.sweeps = self.backups = 0
        for i in range(d):
            if self.Q[i].dtype != np.float64 or not self.Q[i].flags.c_contiguous:
                self.Q[i] = np.ascontiguousarray(self.Q[i], dtype=np.float64)
            q, b, V, src = self.Q[i].reshape(-1), self._b[i], self._V[i], sources[i]
            if fresh or not np.array_equal(self.Q[i], self._seen[i]):
                # first call, a refresh, or values set from outside: back every pair up afresh
                V[:] = _row_max(self.Q[i]) * self._alive
                redo = np.flatnonzero(src >= 0)
            else:
                stale = src != self._src[i]
                for k in range(i, d):
                    if touched[k]:
                        stale |= (src == k) & moved_rows[k].reshape(-1)
                redo = np.flatnonzero(stale & (src >= 0))
            if redo.size:
                self._backup(i, redo, src, b, V)
                self.backups += redo.size
            unknown = src < 0
            if i == 0:
                b[unknown] = self.v_max
            else:
                prior = (self.Q[i - 1][self.cell_maps[i - 1]] + self.beta[i]).reshape(-1)
                b[unknown] = prior[unknown]
            # unknown pairs take their prior exactly, known ones their backup within γ·tol
            jump = np.flatnonzero(unknown & (q != b))
            mine = [None if exact[k] else src == k for k in range(d)]
            if jump.size:
                q[jump] = b[jump]
                self._propagate(i, mine, q, b, V)
            for _ in range(self.max_iter):
                act = np.flatnonzero(np.abs(b - q) > thr)
                if not act.size:
                    break
                q[act] = b[act]
                self.sweeps += 1
                self.backups += act.size
                self._propagate(i, mine, q, b, V)
            self._src[i] = src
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
