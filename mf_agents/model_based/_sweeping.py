"""The compiled loops of `PrioritisedSweeping` and of GP-VI-MFRL's doubt test (numba).

A level's compiled model is kept in pair order: row ``p = c·A + a`` of a CSR matrix over next
cells (``ptr``, ``col``, ``val``), its expected reward ``R[p]``, and the transpose of the same
matrix (``tptr``, ``tpair``, ``tval``: for each next cell, the pairs that reach it and with what
probability) so that a change of ``V`` at a cell reaches exactly the backups that read it.
``watch`` rows (``wptr``, ``wcol``) are the next cells each row watches (see the planner).
`doubts` is `GPVIMFRL`'s test of the pairs known only from their neighbours, one pass over
every pair in place of the numpy bookkeeping around the planner.

Every function is compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def recompile(
    P: Any,
    A: int,
    redo: Any,
    now: Any,
    compiled: Any,
    normalised: Any,
    ptr: Any,
    col: Any,
    val: Any,
    wptr: Any,
    wcol: Any,
    R: Any,
    reward: Any,
    reward_per_cell: bool,
    sparsity: float,
    watch: float,
) -> Any:
    """Level rows after the actions ``redo`` (bool, ``(A,)``) moved, from ``P (n, A, n)``.

    Rows of other actions are copied. A row of a moved action that was compiled, summed to one
    at its last full read and still is known is read at its watched cells only, while the mass
    outside them stays below ``sparsity / 2``; any other known row is read in full (and its
    watch pattern and ``normalised`` flag renewed). Kept entries are those at or above
    ``sparsity``, renormalised. Updates ``compiled``, ``normalised`` and ``R`` in place.

    Returns:
        ``(ptr, col, val, wptr, wcol, rows_read)``, the new rows and watch patterns.
    """
    n = P.shape[0]
    pairs = n * A
    s = sparsity
    mode = np.zeros(pairs, dtype=np.int8)  # 0 copy, 1 empty, 2 watched, 3 full
    klen = np.zeros(pairs, dtype=np.int64)
    wlen = np.zeros(pairs, dtype=np.int64)
    rows_read = 0
    for p in range(pairs):
        c, a = p // A, p % A
        if not redo[a]:
            klen[p] = ptr[p + 1] - ptr[p]
            wlen[p] = wptr[p + 1] - wptr[p]
            continue
        if not now[p]:
            mode[p] = 1
            continue
        w0, w1 = wptr[p], wptr[p + 1]
        if compiled[p] and normalised[p] and w1 > w0:
            inside = 0.0
            kept = 0
            for j in range(w0, w1):
                x = np.float64(P[c, a, wcol[j]])
                inside += x
                if x >= s:
                    kept += 1
            if 1.0 - inside < 0.5 * s:
                mode[p] = 2
                klen[p] = kept
                wlen[p] = w1 - w0
                continue
        mode[p] = 3
        rows_read += 1
        kept = 0
        watched = 0
        for j in range(n):
            x = np.float64(P[c, a, j])
            if x >= s:
                kept += 1
            if x >= s * watch:
                watched += 1
        klen[p] = kept
        wlen[p] = watched
    new_ptr = np.zeros(pairs + 1, dtype=np.int64)
    new_wptr = np.zeros(pairs + 1, dtype=np.int64)
    for p in range(pairs):
        new_ptr[p + 1] = new_ptr[p] + klen[p]
        new_wptr[p + 1] = new_wptr[p] + wlen[p]
    new_col = np.empty(new_ptr[pairs], dtype=np.int32)
    new_val = np.empty(new_ptr[pairs], dtype=np.float64)
    new_wcol = np.empty(new_wptr[pairs], dtype=np.int32)
    for p in range(pairs):
        c, a = p // A, p % A
        at, wat = new_ptr[p], new_wptr[p]
        m = mode[p]
        if m == 0:
            for j in range(ptr[p], ptr[p + 1]):
                new_col[at] = col[j]
                new_val[at] = val[j]
                at += 1
            for j in range(wptr[p], wptr[p + 1]):
                new_wcol[wat] = wcol[j]
                wat += 1
            continue
        compiled[p] = now[p]
        if m == 1:
            R[p] = 0.0
            continue
        total = 0.0
        start = at
        if m == 2:
            for j in range(wptr[p], wptr[p + 1]):
                cc = wcol[j]
                new_wcol[wat] = cc
                wat += 1
                x = np.float64(P[c, a, cc])
                if x >= s:
                    new_col[at] = cc
                    new_val[at] = x
                    total += x
                    at += 1
        else:
            whole = 0.0
            for cc in range(n):
                x = np.float64(P[c, a, cc])
                whole += x
                if x >= s * watch:
                    new_wcol[wat] = cc
                    wat += 1
                if x >= s:
                    new_col[at] = cc
                    new_val[at] = x
                    total += x
                    at += 1
            normalised[p] = abs(whole - 1.0) <= 0.25 * s
        r = 0.0
        for j in range(start, at):
            new_val[j] /= total
            if reward_per_cell:
                r += new_val[j] * reward[new_col[j]]
            else:
                r += new_val[j] * reward[p * n + new_col[j]]
        R[p] = r
    return new_ptr, new_col, new_val, new_wptr, new_wcol, rows_read


@numba.njit(cache=True, nogil=True)
def transpose(n_cells: int, ptr: Any, col: Any, val: Any) -> Any:
    """The pair-order rows as columns: ``(tptr, tpair, tval)``, for each next cell the pairs
    whose row holds it, in pair order."""
    count = np.zeros(n_cells + 1, dtype=np.int64)
    for j in range(col.shape[0]):
        count[col[j] + 1] += 1
    for c in range(n_cells):
        count[c + 1] += count[c]
    tptr = count.copy()
    tpair = np.empty(col.shape[0], dtype=np.int32)
    tval = np.empty(col.shape[0], dtype=np.float64)
    for p in range(ptr.shape[0] - 1):
        for j in range(ptr[p], ptr[p + 1]):
            at = count[col[j]]
            tpair[at] = p
            tval[at] = val[j]
            count[col[j]] += 1
    return tptr, tpair, tval


@numba.njit(cache=True, nogil=True)
def backup(
    pairs: Any,
    src: Any,
    b: Any,
    V: Any,
    gamma: float,
    ptrs: Any,
    cols: Any,
    vals: Any,
    Rs: Any,
) -> None:
    """``b[p] = R_k(p) + γ Σ_c' P_k(c' | p) V(c')`` for each pair, ``k = src[p] >= 0``."""
    for j in range(pairs.shape[0]):
        p = pairs[j]
        k = src[p]
        ptr, col, val = ptrs[k], cols[k], vals[k]
        acc = 0.0
        for e in range(ptr[p], ptr[p + 1]):
            acc += val[e] * V[col[e]]
        b[p] = Rs[k][p] + gamma * acc


@numba.njit(cache=True, nogil=True)
def _set_to_backup(
    act: Any,
    m: int,
    level: int,
    q: Any,
    b: Any,
    V: Any,
    src: Any,
    alive: Any,
    A: int,
    gamma: float,
    tptrs: Any,
    tpairs: Any,
    tvals: Any,
    touched: Any,
    cells: Any,
) -> None:
    """``q[p] = b[p]`` for the ``m`` pairs of ``act``; then, at every cell whose ``V`` moved,
    ``γ P(c' | p) ΔV(c')`` is added to the backup of each pair reaching it with its source
    level's model."""
    nc = 0
    for j in range(m):
        p = act[j]
        q[p] = b[p]
        c = p // A
        if not touched[c]:
            touched[c] = True
            cells[nc] = c
            nc += 1
    for j in range(nc):
        c = cells[j]
        touched[c] = False
        new = q[c * A]
        for a in range(1, A):
            if q[c * A + a] > new:
                new = q[c * A + a]
        if not alive[c]:
            new = 0.0
        delta = new - V[c]
        if delta == 0.0:
            continue
        V[c] = new
        delta *= gamma
        for k in range(level, len(tptrs)):
            tptr, tpair, tval = tptrs[k], tpairs[k], tvals[k]
            for e in range(tptr[c], tptr[c + 1]):
                p2 = tpair[e]
                if src[p2] == k:
                    b[p2] += tval[e] * delta


@numba.njit(cache=True, nogil=True)
def settle(
    level: int,
    q: Any,
    b: Any,
    V: Any,
    src: Any,
    alive: Any,
    A: int,
    gamma: float,
    thr: float,
    max_rounds: int,
    tptrs: Any,
    tpairs: Any,
    tvals: Any,
) -> Any:
    """Bring one level within tolerance: the unknown pairs (``src < 0``) take their prior
    ``b`` exactly, then, in rounds, every pair whose residual ``|b - q|`` exceeds ``thr`` is
    set to its backup (`_set_to_backup`), until none does or ``max_rounds`` rounds ran.

    Returns:
        ``(rounds, backups)``: rounds run and pairs set in them.
    """
    pairs = q.shape[0]
    n = V.shape[0]
    touched = np.zeros(n, dtype=np.bool_)
    cells = np.empty(n, dtype=np.int64)
    act = np.empty(pairs, dtype=np.int64)
    m = 0
    for p in range(pairs):
        if src[p] < 0 and q[p] != b[p]:
            act[m] = p
            m += 1
    if m:
        _set_to_backup(
            act, m, level, q, b, V, src, alive, A, gamma, tptrs, tpairs, tvals, touched, cells
        )
    rounds = 0
    backups = 0
    while rounds < max_rounds:
        m = 0
        for p in range(pairs):
            if abs(b[p] - q[p]) > thr:
                act[m] = p
                m += 1
        if m == 0:
            break
        _set_to_backup(
            act, m, level, q, b, V, src, alive, A, gamma, tptrs, tpairs, tvals, touched, cells
        )
        rounds += 1
        backups += m
    return rounds, backups


@numba.njit(cache=True, nogil=True)
def _edge_index(x: float, n: int) -> int:
    """``x`` (a whole number, possibly huge) clamped to ``[-2, n + 1]`` as an int."""
    return int(min(max(x, -2.0), n + 1.0))


@numba.njit(cache=True, nogil=True)
def cell_probabilities(low: Any, width: Any, shape: Any, mean: Any, std: Any, out: Any) -> None:
    """``out[r, cell] = Π_k (Φ((e_k⁺ - μ_rk) / σ_rk) - Φ((e_k⁻ - μ_rk) / σ_rk))`` over the
    dimensions ``k`` of the cell (C order), ``e⁻, e⁺`` its edges, the outer edges at ±∞;
    ``std`` is ``(m, d)``, already floored.

    Φ is evaluated only at the edges within `TAIL` standard deviations of the mean: beyond
    them it is taken as exactly 0 or 1 (an error below Φ(-TAIL) = 5e-17 per cell).
    """
    m, d = mean.shape
    longest = 1
    total = 1
    for k in range(d):
        longest = max(longest, shape[k])
        total *= shape[k]
    probs = np.zeros((d, longest))
    head = np.empty(total)
    grown = np.empty(total)
    for r in range(m):
        for k in range(d):
            probs[k, : shape[k]] = 0.0
            _window(mean[r, k], std[r, k], low[k], width[k], shape[k], probs[k])
        size = 1
        head[0] = 1.0
        for k in range(d - 1):
            n = shape[k]
            for j in range(size):
                h = head[j]
                for i in range(n):
                    grown[j * n + i] = h * probs[k, i]
            size *= n
            head[:size] = grown[:size]
        n = shape[d - 1]
        for j in range(size):
            h = head[j]
            if h == 0.0:
                for i in range(n):
                    out[r, j * n + i] = 0.0
            else:
                for i in range(n):
                    out[r, j * n + i] = h * probs[d - 1, i]


@numba.njit(cache=True, nogil=True)
def cell_probabilities_over(
    low: Any, width: Any, shape: Any, mean: Any, std: Any, out: Any, span: Any
) -> None:
    """`cell_probabilities` written over rows that hold an earlier result: ``span (m, 2)``
    is each row's flat ``[start, stop)`` outside which it is zero (empty for a zero row),
    updated in place. Only the old span and the new row's box of nonzero cells are stored,
    each cell the product of its dimensions' probabilities in order: the numbers of a full
    write with a fraction of its stores (a GP model's table column is rows ``n_cells · A``
    numbers apart, and the full rows were most of a refresh)."""
    m, d = mean.shape
    longest = 1
    for k in range(d):
        longest = max(longest, shape[k])
    probs = np.zeros((d, longest))
    lo_cell = np.zeros(d, dtype=np.int64)
    hi_cell = np.zeros(d, dtype=np.int64)
    at = np.zeros(d, dtype=np.int64)
    for r in range(m):
        for k in range(d):
            first, stop = _window(mean[r, k], std[r, k], low[k], width[k], shape[k], probs[k])
            lo_cell[k] = first
            hi_cell[k] = stop - 1
        start = 0
        stop = 0
        for k in range(d):
            start = start * shape[k] + lo_cell[k]
            stop = stop * shape[k] + hi_cell[k]
        stop += 1
        # clear the old and new spans (one range: between two disjoint ones all is zero)
        for j in range(min(span[r, 0], start), max(span[r, 1], stop)):
            out[r, j] = 0.0
        span[r, 0] = start
        span[r, 1] = stop
        for k in range(d - 1):
            at[k] = lo_cell[k]
        last = d - 1
        while True:  # the box in C order, a run of the last dimension at a time
            h = 1.0
            cell = 0
            for k in range(last):
                h = h * probs[k, at[k]]
                cell = (cell + at[k]) * shape[k + 1]
            if h != 0.0:
                for i in range(lo_cell[last], hi_cell[last] + 1):
                    out[r, cell + i] = h * probs[last, i]
            k = last - 1
            while k >= 0:
                at[k] += 1
                if at[k] <= hi_cell[k]:
                    break
                at[k] = lo_cell[k]
                k -= 1
            if k < 0:
                break
        for k in range(d):
            for j in range(lo_cell[k], hi_cell[k] + 1):
                probs[k, j] = 0.0


@numba.njit(cache=True, nogil=True)
def _window(mu: float, sd: float, lo: float, w: float, n: int, out: Any) -> Any:
    """One dimension's cell probabilities of ``N(mu, sd²)`` into ``out[:n]``, nonzero only in
    the returned cells ``[start, stop)`` (Φ within `TAIL` std of ``mu``, 0 or 1 beyond)."""
    root = 1.0 / np.sqrt(2.0)
    first = max(_edge_index(np.ceil((mu - TAIL * sd - lo) / w) - 1.0, n), 0)
    last = min(_edge_index(np.floor((mu + TAIL * sd - lo) / w) - 1.0, n), n - 2)
    if first > last:
        cell = min(max(_edge_index(np.floor((mu - lo) / w), n), 0), n - 1)
        out[cell] = 1.0
        return cell, cell + 1
    before = 0.0
    for j in range(first, last + 1):
        cdf = 0.5 * math.erfc(-(lo + w * (j + 1) - mu) / sd * root)
        out[j] = cdf - before
        before = cdf
    out[last + 1] = 1.0 - before
    return first, last + 2


@numba.njit(cache=True, nogil=True)
def cell_expectation(
    low: Any, width: Any, shape: Any, mean: Any, std: Any, values: Any, per_row: bool
) -> Any:
    """``Σ_cell P_r(cell) values[r', cell]`` for each row ``r`` of `cell_probabilities`, ``r' =
    r`` with ``per_row`` (``values (m, n_cells)``) or 0 (``values (1, n_cells)``), summing
    only over the cells within `TAIL` std of the mean (the others' probabilities are exactly
    0 there). Grids of one or two dimensions."""
    m, d = mean.shape
    out = np.zeros(m)
    longest = 1
    for k in range(d):
        longest = max(longest, shape[k])
    probs = np.zeros((d, longest))
    for r in range(m):
        v = r if per_row else 0
        start0, stop0 = _window(mean[r, 0], std[r, 0], low[0], width[0], shape[0], probs[0])
        if d == 1:
            acc = 0.0
            for i in range(start0, stop0):
                acc += probs[0, i] * values[v, i]
            out[r] = acc
        else:
            start1, stop1 = _window(mean[r, 1], std[r, 1], low[1], width[1], shape[1], probs[1])
            n1 = shape[1]
            acc = 0.0
            for i in range(start0, stop0):
                row = 0.0
                for j in range(start1, stop1):
                    cell = i * n1 + j
                    row += probs[1, j] * values[v, cell]
                acc += probs[0, i] * row
            out[r] = acc
            probs[1, start1:stop1] = 0.0
        probs[0, start0:stop0] = 0.0
    return out


#: Standard deviations beyond which `cell_probabilities` takes Φ as exactly 0 or 1.
TAIL = 8.3


@numba.njit(cache=True, nogil=True)
def plan_level(
    level: int,
    q: Any,
    b: Any,
    V: Any,
    src: Any,
    old_src: Any,
    moved: Any,
    fresh: bool,
    q_below: Any,
    cell_map: Any,
    beta: float,
    v_max: float,
    alive: Any,
    A: int,
    gamma: float,
    thr: float,
    max_rounds: int,
    ptrs: Any,
    cols: Any,
    vals: Any,
    Rs: Any,
    tptrs: Any,
    tpairs: Any,
    tvals: Any,
) -> Any:
    """One level of a planning call: the backups of the pairs whose source level changed or
    whose source row moved (``moved[k, a]``; every known pair when ``fresh``, which also
    recomputes ``V`` from ``q``), the unknown pairs' prior (``v_max`` at the lowest level, else
    ``Q_{level-1}(ρ(c), a) + β`` from ``q_below`` and ``cell_map``), then `settle`.

    Returns:
        ``(rounds, backups)``.
    """
    pairs = q.shape[0]
    n = V.shape[0]
    if fresh:
        for c in range(n):
            best = q[c * A]
            for a in range(1, A):
                best = max(best, q[c * A + a])
            V[c] = best if alive[c] else 0.0
    redo = np.empty(pairs, dtype=np.int64)
    m = 0
    for p in range(pairs):
        k = src[p]
        if k >= 0 and (fresh or k != old_src[p] or moved[k, p % A]):
            redo[m] = p
            m += 1
    backup(redo[:m], src, b, V, gamma, ptrs, cols, vals, Rs)
    for p in range(pairs):
        if src[p] < 0:
            if level == 0:
                b[p] = v_max
            else:
                b[p] = q_below[cell_map[p // A] * A + p % A] + beta
    rounds, backups = settle(
        level, q, b, V, src, alive, A, gamma, thr, max_rounds, tptrs, tpairs, tvals
    )
    return rounds, backups + m


@numba.njit(cache=True, nogil=True)
def sources(known: Any) -> Any:
    """``src[i, p]``: the highest level ``k >= i`` that knows pair ``p`` (``known (d, pairs)``),
    -1 where none does."""
    d, pairs = known.shape
    src = np.full((d, pairs), -1, dtype=np.int64)
    for p in range(pairs):
        best = -1
        for i in range(d - 1, -1, -1):
            if best < 0 and known[i, p]:
                best = i
            src[i, p] = best
    return src


@numba.njit(cache=True, nogil=True)
def _gaussian_backup(
    mean: Any,
    sd: Any,
    low: Any,
    width: Any,
    shape: Any,
    stride: Any,
    reward: Any,
    row: int,
    future: Any,
    probs: Any,
    start: Any,
    stop: Any,
    at: Any,
    head: Any,
) -> float:
    """``Σ_cell P(cell) (reward[row, cell] + future[cell])`` for the cell probabilities of
    ``N(mean, diag(sd²))`` (``(d,)`` each, ``sd`` floored), each built as `cell_probabilities`
    builds it (the product of its dimensions' in order), summed in C order over the product of
    the dimensions' windows; ``probs (d, longest)`` must be zero and is left so."""
    d = mean.shape[0]
    for k in range(d):
        start[k], stop[k] = _window(mean[k], sd[k], low[k], width[k], shape[k], probs[k])
        at[k] = start[k]
    acc = 0.0
    while True:
        for k in range(d):
            head[k + 1] = head[k] * probs[k, at[k]]
        if head[d] != 0.0:
            cell = 0
            for k in range(d):
                cell += at[k] * stride[k]
            acc += head[d] * (reward[row, cell] + future[cell])
        k = d - 1
        while k >= 0:
            at[k] += 1
            if at[k] < stop[k]:
                break
            at[k] = start[k]
            k -= 1
        if k < 0:
            break
    for k in range(d):
        probs[k, start[k] : stop[k]] = 0.0
    return acc


@numba.njit(cache=True, nogil=True)
def doubts(
    std: Any,
    own: Any,
    means: Any,
    moves: Any,
    P: Any,
    row_std: Any,
    gaussian_rows: bool,
    reward: Any,
    reward_per_cell: bool,
    future: Any,
    centers: Any,
    low: Any,
    width: Any,
    shape: Any,
    sigma_th: float,
    plan_noise: float,
    margin: float,
    out: Any,
) -> int:
    """GP-VI-MFRL's doubted pairs of one level into ``out (n_cells, n_actions)``; returns how
    many.

    A pair is doubted when it is known (``std <= sigma_th``) without a sample of its own
    (``own == 0``), its predicted mean move ``means[c, a]`` (``(n, A, d)``, cells) is more than
    ``sigma_th`` from the action's typical move ``moves[a]`` in some dimension, and its backup
    with its own row ``P[c, a]`` is below ``margin`` under the backup it would have with the
    typical move: the Gaussian of mean ``centers[c] + moves[a]·width`` and std
    ``sqrt(std² + plan_noise)·width`` projected on the grid as `cell_probabilities` does. A
    backup is ``Σ_c' P(c') (reward(c, a, c') + future(c'))``; ``reward`` is ``(1, n)`` with
    ``reward_per_cell`` (a reward per next cell), else ``(n·A, n)`` in pair order.

    With ``gaussian_rows`` the rows of ``P`` are known to be `cell_probabilities` of mean
    ``centers[c] + means[c, a]·width`` and std ``row_std[c, a]·width`` (a GP model's): the own
    backup then sums the same products over the Gaussian's window instead of reading the row.
    """
    n, A = std.shape
    d = moves.shape[1]
    longest = 1
    for k in range(d):
        longest = max(longest, shape[k])
    probs = np.zeros((d, longest))
    start = np.zeros(d, dtype=np.int64)
    stop = np.zeros(d, dtype=np.int64)
    at = np.zeros(d, dtype=np.int64)
    head = np.ones(d + 1)
    stride = np.ones(d, dtype=np.int64)
    for k in range(d - 2, -1, -1):
        stride[k] = stride[k + 1] * shape[k + 1]
    mu = np.empty(d)
    sd = np.empty(d)
    count = 0
    for c in range(n):
        for a in range(A):
            out[c, a] = False
            if not std[c, a] <= sigma_th or own[c, a] != 0:
                continue
            apart = False
            for k in range(d):
                gap = abs(means[c, a, k] - moves[a, k])
                if gap != gap:  # a NaN mean is never apart (as numpy's max would say)
                    apart = False
                    break
                if gap > sigma_th:
                    apart = True
            if not apart:
                continue
            row = 0 if reward_per_cell else c * A + a
            if gaussian_rows:
                for k in range(d):
                    mu[k] = centers[c, k] + means[c, a, k] * width[k]
                    sd[k] = max(row_std[c, a] * width[k], 1e-9)
                predicted = _gaussian_backup(
                    mu,
                    sd,
                    low,
                    width,
                    shape,
                    stride,
                    reward,
                    row,
                    future,
                    probs,
                    start,
                    stop,
                    at,
                    head,
                )
            else:
                predicted = 0.0
                for j in range(n):
                    x = np.float64(P[c, a, j])
                    if x != 0.0:
                        predicted += x * (reward[row, j] + future[j])
            spread = np.sqrt(std[c, a] * std[c, a] + plan_noise)
            for k in range(d):
                mu[k] = centers[c, k] + moves[a, k] * width[k]
                sd[k] = max(spread * width[k], 1e-9)
            typical = _gaussian_backup(
                mu, sd, low, width, shape, stride, reward, row, future, probs, start, stop, at, head
            )
            if predicted < typical - margin:
                out[c, a] = True
                count += 1
    return count


@numba.njit(cache=True, nogil=True)
def changed_columns(new: Any, old: Any) -> Any:
    """Which columns of two ``(n, A)`` tables differ somewhere, ``(A,)`` bool (numpy's
    ``(new != old).any(axis=0)`` without its cost on small tables)."""
    out = np.zeros(new.shape[1], dtype=np.bool_)
    for c in range(new.shape[0]):
        for a in range(new.shape[1]):
            if new[c, a] != old[c, a]:
                out[a] = True
    return out
