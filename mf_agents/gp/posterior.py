"""Incremental exact GP posterior over any covariance: the per-step hot path.

Shared by [`ExactGP`][mf_agents.gp.ExactGP] and [`AR1GP`][mf_agents.gp.AR1GP]. With
``L Lᵀ = K + diag(noise + jitter)`` it keeps ``α = L⁻¹ Y`` and ``β = L⁻¹ 1`` and, for each
registered query set ``X*``, ``V = L⁻¹ K(X, X*)`` with the running sums ``Σ V²``, ``Vᵀα`` and
``Vᵀβ``. A new sample appends one row to ``L``, ``α``, ``β`` and every ``V`` (O(n² + n·m)), so
the registered posterior is read in O(m·p):

``mean = c + Vᵀα - c·Vᵀβ`` (``c`` the prior mean) and ``var = k** - Σ V²``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from mf_agents.gp.cholesky import BlockCholesky, CholeskyError, jitter_sequence, safe_cholesky

FloatArray = NDArray[np.float64]

_PREDICT_CHUNK = 4096


class Covariance(Protocol):
    """What the posterior needs from a covariance over (possibly augmented) inputs."""

    def cross(self, A: FloatArray, B: FloatArray) -> FloatArray:
        """Latent cross-covariance, shape ``(na, nb)``."""
        ...

    def prior_var(self, A: FloatArray) -> FloatArray:
        """Latent prior variance per row, shape ``(na,)``."""
        ...

    def noise_var(self, A: FloatArray) -> FloatArray:
        """Observation noise variance per row, shape ``(na,)``."""
        ...

    @property
    def scale(self) -> float:
        """Typical prior variance (sets the absolute pivot floor)."""
        ...


def grow_rows(arr: FloatArray, needed: int) -> FloatArray:
    """Return ``arr`` or a copy with at least ``needed`` rows (×1.5 geometric growth)."""
    if arr.shape[0] >= needed:
        return arr
    cap = max(needed, int(arr.shape[0] * 1.5) + 16)
    out = np.zeros((cap, *arr.shape[1:]), dtype=arr.dtype)
    out[: arr.shape[0]] = arr
    return out


class RowBuffer:
    """Equal-shaped rows in one array grown geometrically (`grow_rows`), in place of a Python
    list of small arrays or floats: no object per row, and one allocation per growth instead
    of a copy of everything per row (``np.concatenate``).

    ``buf[i]`` and ``buf[a:b]`` index the rows in use (views: rows are never changed once
    written, except by `replace`); ``np.asarray(buf)`` is a copy of them; ``len(buf)``, iteration
    over rows, `append`, `extend`.

    Args:
        row_shape: The shape of one row (``()`` for scalars).
        dtype: The rows' dtype.
        rows: Initial rows, ``(k, *row_shape)``.

    Example:
        >>> buf = RowBuffer((2,))
        >>> buf.append([1.0, 2.0]); buf.extend([[3.0, 4.0], [5.0, 6.0]])
        >>> len(buf), buf[1:].tolist()
        (3, [[3.0, 4.0], [5.0, 6.0]])
    """

    def __init__(self, row_shape: tuple[int, ...] = (), dtype: Any = np.float64, rows: Any = None):
        self.row_shape = tuple(int(s) for s in row_shape)
        self._data = np.zeros((0, *self.row_shape), dtype=dtype)
        self.n = 0
        if rows is not None:
            self.extend(rows)

    def view(self) -> NDArray[Any]:
        """The rows in use, ``(n, *row_shape)`` (a view)."""
        return self._data[: self.n]

    @property
    def nbytes(self) -> int:
        """Bytes allocated (capacity, not only the rows in use)."""
        return int(self._data.nbytes)

    def append(self, row: Any) -> None:
        """Add one row."""
        self._data = grow_rows(self._data, self.n + 1)
        self._data[self.n] = row
        self.n += 1

    def extend(self, rows: Any) -> None:
        """Add rows ``(k, *row_shape)``."""
        block = np.asarray(rows, dtype=self._data.dtype).reshape(-1, *self.row_shape)
        self._data = grow_rows(self._data, self.n + len(block))
        self._data[self.n : self.n + len(block)] = block
        self.n += len(block)

    def replace(self, rows: Any) -> None:
        """Replace every row by ``rows`` (in place when they fit)."""
        self.n = 0
        self.extend(rows)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, index: Any) -> Any:
        return self.view()[index]

    def __iter__(self) -> Iterator[Any]:
        return iter(self.view())

    def __array__(self, dtype: Any = None, copy: Any = None) -> NDArray[Any]:
        return np.array(self.view(), dtype=dtype)


@dataclass
class _QuerySet:
    Xq: FloatArray  # (mcap, D)
    m: int
    V: FloatArray  # (ncap, mcap)
    sumsq: FloatArray  # (mcap,)
    Vt_alpha: FloatArray  # (mcap, p)
    Vt_beta: FloatArray  # (mcap,)


class IncrementalPosterior:
    """Exact GP posterior with an incrementally extended Cholesky factor.

    Args:
        input_dim: columns of the (augmented) inputs ``D``.
        output_dim: number of outputs ``p`` sharing the covariance.
        cov: covariance (see `Covariance`).
        mean: ``"zero"``, ``"constant"`` (the per-output empirical mean of the targets, updated
            with the data) or a float.
        jitter: first jitter tried when a factorisation fails (0 disables escalation).
        max_jitter: largest jitter tried (jitter ×10 each try).
        refresh_every: refactorise from scratch every so many added samples (``None``: never).
        block_size: rows per factor panel.
    """

    def __init__(
        self,
        input_dim: int,
        output_dim: int,
        cov: Covariance,
        mean: str | float = "zero",
        jitter: float = 1e-8,
        max_jitter: float = 1e-2,
        refresh_every: int | None = 1000,
        block_size: int = 256,
    ) -> None:
        if not (mean in ("zero", "constant") or isinstance(mean, int | float)):
            raise ValueError(f"mean must be 'zero', 'constant' or a float, got {mean!r}")
        self.D = int(input_dim)
        self.p = int(output_dim)
        self.cov = cov
        self.mean = mean
        self.jitter = float(jitter)
        self.max_jitter = float(max_jitter)
        self.refresh_every = refresh_every
        self.factor = BlockCholesky(block_size)
        self.n = 0
        self._X = np.zeros((0, self.D))
        self._Y = np.zeros((0, self.p))
        self._jit = np.zeros(0)
        self._alpha = np.zeros((0, self.p))
        self._beta = np.zeros(0)
        self._queries: dict[int, _QuerySet] = {}
        self._next_qid = 0
        self._since_refresh = 0

    # ----------------------------------------------------------------- data
    @property
    def X(self) -> FloatArray:
        return self._X[: self.n].copy()

    @property
    def Y(self) -> FloatArray:
        return self._Y[: self.n].copy()

    @property
    def jitters(self) -> FloatArray:
        """Jitter added to each sample's diagonal entry, shape ``(n,)``."""
        return self._jit[: self.n].copy()

    def prior_mean(self) -> FloatArray:
        """Prior mean ``c`` per output, shape ``(p,)``."""
        if self.mean == "zero":
            return np.zeros(self.p)
        if self.mean == "constant":
            return self._Y[: self.n].mean(axis=0) if self.n else np.zeros(self.p)
        return np.full(self.p, float(self.mean))

    def add(self, X: FloatArray, Y: FloatArray) -> None:
        """Append samples ``X (k, D)``, ``Y (k, p)`` (validated by the caller).

        Raises:
            CholeskyError: if a factorisation fails; the posterior is then unchanged.
        """
        n0 = self.n
        bs = self.factor.block_size
        try:
            if X.shape[0] == 1:
                self._extend_one(X, Y)
            for s in range(0, X.shape[0] if X.shape[0] > 1 else 0, bs):
                self._extend(X[s : s + bs], Y[s : s + bs], np.zeros(min(bs, X.shape[0] - s)))
        except CholeskyError:
            if self.n != n0:
                self._truncate(n0)
            raise
        self._since_refresh += X.shape[0]
        if self.refresh_every is not None and self._since_refresh >= self.refresh_every:
            self.refactor()

    def _extend(self, Xc: FloatArray, Yc: FloatArray, jit_prev: FloatArray) -> None:
        n, k = self.n, Xc.shape[0]
        factor = self.factor
        if n:
            L21T = factor.solve(self.cov.cross(self._X[:n], Xc), n)  # (n, k)
            S = self.cov.cross(Xc, Xc) - L21T.T @ L21T
        else:
            L21T = np.zeros((0, k))
            S = self.cov.cross(Xc, Xc)
        what = f"sample{'s' if k > 1 else ''} {n}{f'..{n + k - 1}' if k > 1 else ''} (n={n + k})"
        L22, j = safe_cholesky(
            S,
            self.cov.noise_var(Xc) + jit_prev,
            jitter_sequence(self.jitter, self.max_jitter),
            self.cov.scale,
            what,
        )

        def tri(R: FloatArray) -> FloatArray:
            if k == 1:  # LAPACK trtrs is slow for one row with many right-hand sides
                out1: FloatArray = R / L22[0, 0]
                return out1
            out: FloatArray = scipy.linalg.solve_triangular(L22, R, lower=True, check_finite=False)
            return out

        a_new = tri(Yc - L21T.T @ self._alpha[:n])
        b_new = tri(np.ones(k) - L21T.T @ self._beta[:n])
        v_new = {}
        for qid, qs in self._queries.items():
            Kq = self.cov.cross(Xc, qs.Xq[: qs.m])
            v_new[qid] = tri(Kq - L21T.T @ qs.V[:n, : qs.m]) if n else tri(Kq)
        # commit (nothing above modified the posterior)
        self._X = grow_rows(self._X, n + k)
        self._Y = grow_rows(self._Y, n + k)
        self._jit = grow_rows(self._jit, n + k)
        self._alpha = grow_rows(self._alpha, n + k)
        self._beta = grow_rows(self._beta, n + k)
        self._X[n : n + k] = Xc
        self._Y[n : n + k] = Yc
        self._jit[n : n + k] = jit_prev + j
        self._alpha[n : n + k] = a_new
        self._beta[n : n + k] = b_new
        factor.append(L21T.T, L22)
        for qid, qs in self._queries.items():
            v, m = v_new[qid], qs.m
            qs.V = grow_rows(qs.V, n + k)
            qs.V[n : n + k, :m] = v
            qs.sumsq[:m] += np.einsum("ij,ij->j", v, v)
            qs.Vt_alpha[:m] += v.T @ a_new
            qs.Vt_beta[:m] += v.T @ b_new
        self.n = n + k

    def _extend_one(self, Xc: FloatArray, Yc: FloatArray) -> None:
        """`_extend` for one new sample (the per-step case), with vectors in place of
        one-row matrices: the same arithmetic in fewer numpy calls."""
        n = self.n
        cov = self.cov
        if n:
            row = self.factor.solve(cov.cross(self._X[:n], Xc)[:, 0], n)  # (n,)
            s = cov.cross(Xc, Xc)[0, 0] - row @ row
        else:
            row = np.zeros(0)
            s = cov.cross(Xc, Xc)[0, 0]
        L22, j = safe_cholesky(
            np.array([[s]]),
            cov.noise_var(Xc),
            jitter_sequence(self.jitter, self.max_jitter),
            cov.scale,
            f"sample {n} (n={n + 1})",
        )
        pivot = L22[0, 0]
        a_new = (Yc[0] - row @ self._alpha[:n]) / pivot
        b_new = (1.0 - row @ self._beta[:n]) / pivot
        v_new = {
            qid: (cov.cross(Xc, qs.Xq[: qs.m])[0] - row @ qs.V[:n, : qs.m]) / pivot
            for qid, qs in self._queries.items()
        }
        # commit (nothing above modified the posterior)
        if self._X.shape[0] <= n:
            self._X = grow_rows(self._X, n + 1)
            self._Y = grow_rows(self._Y, n + 1)
            self._jit = grow_rows(self._jit, n + 1)
            self._alpha = grow_rows(self._alpha, n + 1)
            self._beta = grow_rows(self._beta, n + 1)
        self._X[n] = Xc[0]
        self._Y[n] = Yc[0]
        self._jit[n] = j
        self._alpha[n] = a_new
        self._beta[n] = b_new
        self.factor.append(row[None, :], L22)
        for qid, qs in self._queries.items():
            v, m = v_new[qid], qs.m
            if qs.V.shape[0] <= n:
                qs.V = grow_rows(qs.V, n + 1)
            qs.V[n, :m] = v
            qs.sumsq[:m] += v * v
            qs.Vt_alpha[:m] += v[:, None] * a_new[None, :]
            qs.Vt_beta[:m] += v * b_new
        self.n = n + 1

    def _truncate(self, n0: int) -> None:
        """Drop samples past ``n0`` (after a failed multi-chunk add): refactorise."""
        self.n = n0
        self.refactor()

    def refactor(self) -> None:
        """Refactorise from scratch (same per-sample jitter), rebuilding all caches."""
        X, Y, jit = self.X, self.Y, self.jitters
        self.factor.reset()
        self.n = 0
        for qs in self._queries.values():
            qs.sumsq[:] = 0.0
            qs.Vt_alpha[:] = 0.0
            qs.Vt_beta[:] = 0.0
        bs = self.factor.block_size
        try:
            for s in range(0, X.shape[0], bs):
                self._extend(X[s : s + bs], Y[s : s + bs], jit[s : s + bs])
        except CholeskyError:
            # keep the data so the caller can refactorise again (e.g. with the old kernel)
            n = X.shape[0]
            self._X[:n], self._Y[:n], self._jit[:n] = X, Y, jit
            self.n = n
            raise
        self._since_refresh = 0

    def set_targets(self, Y: FloatArray) -> None:
        """Replace all targets ``Y (n, p)``: O(n²·p + n·m·p), no refactorisation."""
        n = self.n
        self._Y[:n] = Y
        self._alpha[:n] = self.factor.solve(Y, n)
        for qs in self._queries.values():
            qs.Vt_alpha[: qs.m] = qs.V[:n, : qs.m].T @ self._alpha[:n]

    def weights(self) -> FloatArray:
        """``w = (K + noise)⁻¹ (Y - c)``, shape ``(n, p)``: ``mean(x) = c + K(x, X) w``. O(n²·p)."""
        n = self.n
        rhs = self._alpha[:n] - np.outer(self._beta[:n], self.prior_mean())
        return self.factor.solve_transpose(rhs, n)

    # ---------------------------------------------------------- prediction
    def predict(self, Xs: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Posterior ``(mean (m, p), std (m,))`` of the latent function at ``Xs (m, D)``."""
        m, n = Xs.shape[0], self.n
        c = self.prior_mean()
        mean = np.empty((m, self.p))
        var = self.cov.prior_var(Xs).astype(np.float64, copy=True)
        mean[:] = c
        for s in range(0, m, _PREDICT_CHUNK):
            if not n:
                break
            e = min(s + _PREDICT_CHUNK, m)
            V = self.factor.solve(self.cov.cross(self._X[:n], Xs[s:e]), n)
            mean[s:e] += V.T @ self._alpha[:n] - np.outer(V.T @ self._beta[:n], c)
            var[s:e] -= np.einsum("ij,ij->j", V, V)
        return mean, np.sqrt(np.maximum(var, 0.0))

    def register_queries(self, Xq: FloatArray) -> int:
        """Cache ``V = L⁻¹ K(X, Xq)`` for ``Xq (m, D)``; returns the query-set id."""
        qid = self._next_qid
        self._next_qid += 1
        m = Xq.shape[0]
        self._queries[qid] = _QuerySet(
            Xq=np.zeros((0, self.D)),
            m=0,
            V=np.zeros((self._X.shape[0], 0)),
            sumsq=np.zeros(0),
            Vt_alpha=np.zeros((0, self.p)),
            Vt_beta=np.zeros(0),
        )
        if m:
            self.extend_queries(qid, Xq)
        return qid

    def _query(self, qid: int) -> _QuerySet:
        try:
            return self._queries[qid]
        except KeyError:
            raise KeyError(f"no registered query set with id {qid!r}") from None

    def extend_queries(self, qid: int, Xq_new: FloatArray) -> None:
        """Append ``Xq_new (k, D)`` to query set ``qid``: O(n²·k)."""
        qs = self._query(qid)
        n, m, k = self.n, qs.m, Xq_new.shape[0]
        if qs.Xq.shape[0] < m + k:
            cap = max(m + k, int(qs.Xq.shape[0] * 1.5) + 16)
            qs.Xq = grow_rows(qs.Xq, cap)
            V = np.zeros((max(qs.V.shape[0], self._X.shape[0]), cap))
            V[:n, :m] = qs.V[:n, :m]
            qs.V = V
            qs.sumsq = grow_rows(qs.sumsq, cap)
            qs.Vt_alpha = grow_rows(qs.Vt_alpha, cap)
            qs.Vt_beta = grow_rows(qs.Vt_beta, cap)
        qs.Xq[m : m + k] = Xq_new
        if n:
            Vn = self.factor.solve(self.cov.cross(self._X[:n], Xq_new), n)
            qs.V[:n, m : m + k] = Vn
            qs.sumsq[m : m + k] = np.einsum("ij,ij->j", Vn, Vn)
            qs.Vt_alpha[m : m + k] = Vn.T @ self._alpha[:n]
            qs.Vt_beta[m : m + k] = Vn.T @ self._beta[:n]
        else:
            qs.sumsq[m : m + k] = 0.0
            qs.Vt_alpha[m : m + k] = 0.0
            qs.Vt_beta[m : m + k] = 0.0
        qs.m = m + k

    def predict_registered(self, qid: int) -> tuple[FloatArray, FloatArray]:
        """Posterior ``(mean (m, p), std (m,))`` at a registered query set: O(m·p)."""
        qs = self._query(qid)
        m = qs.m
        c = self.prior_mean()
        mean = c + qs.Vt_alpha[:m] - np.outer(qs.Vt_beta[:m], c)
        var = self.cov.prior_var(qs.Xq[:m]) - qs.sumsq[:m]
        return mean, np.sqrt(np.maximum(var, 0.0))

    def query_points(self, qid: int) -> FloatArray:
        """The points of query set ``qid``, shape ``(m, D)``."""
        qs = self._query(qid)
        return qs.Xq[: qs.m].copy()

    def unregister_queries(self, qid: int) -> None:
        """Drop query set ``qid`` and its cache."""
        self._query(qid)
        del self._queries[qid]

    def query_ids(self) -> list[int]:
        """Ids of the registered query sets, in registration order."""
        return list(self._queries)

    def nbytes(self) -> int:
        """Approximate bytes held by the factor and caches."""
        total = self.factor.nbytes + self._X.nbytes + self._Y.nbytes + self._alpha.nbytes
        for qs in self._queries.values():
            total += qs.V.nbytes + qs.Xq.nbytes
        return total

    def restore(
        self,
        X: FloatArray,
        Y: FloatArray,
        jit: FloatArray,
        queries: list[tuple[int, FloatArray]],
        next_qid: int,
    ) -> None:
        """Load data with its per-sample jitter and query sets (for ``from_state_dict``)."""
        bs = self.factor.block_size
        X = np.asarray(X, dtype=np.float64).reshape(-1, self.D)
        Y = np.asarray(Y, dtype=np.float64).reshape(-1, self.p)
        jit = np.asarray(jit, dtype=np.float64).reshape(-1)
        for qid, Xq in queries:
            self._next_qid = int(qid)
            self.register_queries(np.asarray(Xq, dtype=np.float64).reshape(-1, self.D))
        self._next_qid = int(next_qid)
        for s in range(0, X.shape[0], bs):
            self._extend(X[s : s + bs], Y[s : s + bs], jit[s : s + bs])
