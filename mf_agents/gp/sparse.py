"""Sparse GP: SGPR / VFE (Titsias, 2009) with an inducing set grown incrementally."""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from mf_agents.gp.cholesky import CholeskyError, jitter_sequence, safe_cholesky
from mf_agents.gp.kernel import SEKernel
from mf_agents.gp.persistence import PicklesByStateDict
from mf_agents.gp.posterior import grow_rows
from mf_agents.gp.validation import as_inputs, as_targets

FloatArray = NDArray[np.float64]

#: Rows per block when a cache is rebuilt over all samples or query points (bounds temporaries).
_CHUNK = 8192


def _grow_cols(arr: FloatArray, needed: int) -> FloatArray:
    """``arr`` or a copy with at least ``needed`` columns (×1.25 geometric growth)."""
    if arr.shape[1] >= needed:
        return arr
    cap = max(needed, int(arr.shape[1] * 1.25) + 16)
    out = np.zeros((arr.shape[0], cap), dtype=arr.dtype)
    out[:, : arr.shape[1]] = arr
    return out


def _grow_square(arr: FloatArray, needed: int) -> FloatArray:
    if arr.shape[0] >= needed:
        return arr
    cap = max(needed, int(arr.shape[0] * 1.25) + 16)
    out = np.zeros((cap, cap), dtype=arr.dtype)
    out[: arr.shape[0], : arr.shape[1]] = arr
    return out


@dataclass
class _SparseQuerySet:
    Xq: FloatArray  # (mcap, d), rows [:m] used
    m: int = 0
    W: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))  # (mcap, ucap): Lu⁻¹ k_u(x)
    sumsq: FloatArray = field(default_factory=lambda: np.zeros(0))  # (mcap,) Σ w²
    quad: FloatArray = field(default_factory=lambda: np.zeros(0))  # (mcap,) wᵀ B⁻¹ w


class SparseGP(PicklesByStateDict):
    """Sparse variational GP regression (SGPR / VFE, Titsias 2009), in numpy.

    The inducing inputs ``Z`` are training inputs chosen by greedy pivoted Cholesky of
    ``K(X, X)``, carried on as data arrive: every sample's residual prior variance
    ``r_j = k(x_j, x_j) - k_u(x_j)ᵀ Kuu⁻¹ k_u(x_j)`` (what the inducing set leaves unexplained) is
    kept, and after each new sample the worst-covered sample is promoted to an inducing point
    while ``u = |Z|`` is below the budget ``max(min_inducing, ⌈inducing_fraction·n⌉)`` (capped by
    ``max_inducing``) *and* its residual exceeds ``inducing_tol·noise``. The budget is the
    paper's fraction; the tolerance stops the set growing once the inputs are covered, so ``u``
    (and the per-step cost) stays bounded on a bounded input domain however large ``n`` grows.

    With ``Kuu = Lu Luᵀ``, ``a_j = Lu⁻¹ k_u(x_j) / ω`` (rows of ``A``, ``ω²`` the noise) and
    ``B = I + Aᵀ A``, the VFE posterior at ``x*`` with ``w = Lu⁻¹ k_u(x*)`` is

    ``mean = c + wᵀ B⁻¹ Aᵀ (y - c) / ω``, ``var = k** - wᵀw + wᵀ B⁻¹ w``.

    Every change is a low-rank update, none rebuilds:

    - a new sample is one row of ``A`` (O(u²)), a rank-one update of ``B`` and of ``B⁻¹``
      (Sherman–Morrison, O(u²)) and of every registered query point's ``wᵀ B⁻¹ w`` (O(u·m));
    - a new inducing point extends ``Lu`` by one row (its ``l = Lu⁻¹ k_u(z)`` is already a row
      of ``A``), ``A`` by one column and ``B`` by one row and column (O(n·u), the only step that
      touches all samples; it stops once the inputs are covered), ``B⁻¹`` by the block-inverse
      formula (O(u²)) and every query point's ``w`` by one entry (O(u·m));
    - `set_targets` (GPQ's batch retraining) recomputes ``Aᵀ Y``: O(n·u).

    Memory is O(n·u + m·u + u²); nothing is ``n × n``. Every ``refresh_every`` samples the
    hyperparameters are refitted when ``refit_on_refresh`` (exact marginal likelihood,
    warm-started from the current kernel, on at most ``fit_max_points`` samples: those of the
    inducing points, in pivot order, then the latest); only a change larger than ``refit_rtol``
    (relative, in any hyperparameter) is adopted, which rebuilds the caches with the same ``Z``
    (O(n·u²)). The time spent refitting and rebuilding is kept apart in `refit_seconds`.

    Implementation choice: numpy, not GPyTorch's SGPR (``InducingPointKernel``), because
    GPyTorch rebuilds its predictive caches from scratch after every ``set_train_data`` while
    this class does rank-one updates; both give the same posterior on the same inducing points
    (``tests/gp/test_sparse_gpytorch.py``). Per-step times against GPyTorch's SGPR and the exact
    GP: ``python benchmarks/gp_engine.py``.

    Args:
        input_dim: input dimension ``d``.
        output_dim: outputs ``p`` sharing the kernel.
        kernel: kernel (``noise`` must be > 0).
        inducing_fraction: the inducing budget as a fraction of the data (paper: 5 %, 15 %,
            25 %).
        refresh_every: refit the hyperparameters every so many new samples (when
            ``refit_on_refresh``).
        min_inducing: the budget is never below this (nor above ``n``).
        mean: ``"zero"``, ``"constant"`` (empirical mean of the targets) or a float.
        jitter: first jitter tried on ``Kuu`` when it is factorised from scratch.
        max_jitter: largest jitter tried.
        refit_on_refresh: refit the hyperparameters every ``refresh_every`` samples.
        fit_max_points: largest subset used for refitting.
        inducing_tol: a sample becomes an inducing point only if its residual variance exceeds
            ``inducing_tol`` times the noise variance (0: fill the budget regardless).
        max_inducing: hard cap on ``u`` (``None``: only the fraction and the tolerance).
        fit_max_iter: L-BFGS-B iterations of a refit (warm-started: a few move it far enough;
            a refit of 20 iterations on 200 samples of LaserNav180's 181 inputs took 0.16 s CPU).
        refit_rtol: a refitted kernel is adopted only if some hyperparameter moved by more than
            this relative amount (0: always).
    """

    def __init__(
        self,
        input_dim: int,
        output_dim: int = 1,
        kernel: SEKernel | None = None,
        inducing_fraction: float = 0.15,
        refresh_every: int = 10,
        min_inducing: int = 10,
        mean: str | float = "zero",
        jitter: float = 1e-8,
        max_jitter: float = 1e-2,
        refit_on_refresh: bool = False,
        fit_max_points: int = 200,
        inducing_tol: float = 1e-3,
        max_inducing: int | None = None,
        fit_max_iter: int = 20,
        refit_rtol: float = 0.05,
    ) -> None:
        if not 0 < inducing_fraction <= 1:
            raise ValueError(f"inducing_fraction must be in (0, 1], got {inducing_fraction!r}")
        if not (mean in ("zero", "constant") or isinstance(mean, int | float)):
            raise ValueError(f"mean must be 'zero', 'constant' or a float, got {mean!r}")
        if int(refresh_every) < 1:
            raise ValueError(f"refresh_every must be >= 1, got {refresh_every!r}")
        if int(min_inducing) < 1:
            raise ValueError(f"min_inducing must be >= 1, got {min_inducing!r}")
        if not (math.isfinite(inducing_tol) and inducing_tol >= 0):
            raise ValueError(f"inducing_tol must be finite and >= 0, got {inducing_tol!r}")
        if max_inducing is not None and int(max_inducing) < 1:
            raise ValueError(f"max_inducing must be >= 1 or None, got {max_inducing!r}")
        if int(fit_max_points) < 2:
            raise ValueError(f"fit_max_points must be >= 2, got {fit_max_points!r}")
        if not (math.isfinite(refit_rtol) and refit_rtol >= 0):
            raise ValueError(f"refit_rtol must be finite and >= 0, got {refit_rtol!r}")
        self.input_dim = int(input_dim)
        self.output_dim = int(output_dim)
        self.kernel = kernel if kernel is not None else SEKernel()
        self._check_kernel(self.kernel)
        self.inducing_fraction = float(inducing_fraction)
        self.refresh_every = int(refresh_every)
        self.min_inducing = int(min_inducing)
        self.mean = mean
        self.jitter = float(jitter)
        self.max_jitter = float(max_jitter)
        self.refit_on_refresh = bool(refit_on_refresh)
        self.fit_max_points = int(fit_max_points)
        self.inducing_tol = float(inducing_tol)
        self.max_inducing = None if max_inducing is None else int(max_inducing)
        self.fit_max_iter = int(fit_max_iter)
        self.refit_rtol = float(refit_rtol)
        #: Seconds spent refitting hyperparameters and rebuilding after a refit (or
        #: `set_kernel`, `refresh`), kept apart from the per-sample updates.
        self.refit_seconds = 0.0
        #: Refits run, and how many of them changed the kernel (each a rebuild).
        self.refits = 0
        self.rebuilds = 0
        self.n = 0
        self.u = 0
        self._X = np.zeros((0, self.input_dim))
        self._Y = np.zeros((0, self.output_dim))
        self._A = np.zeros((0, 0))  # (ncap, ucap) rows a_j
        self._res = np.zeros(0)  # (ncap,) residual prior variance; -inf at inducing points
        self._zidx = np.zeros(0, dtype=np.intp)  # (ucap,) sample index of each inducing point
        self._Lu = np.zeros((0, 0))  # (ucap, ucap) lower
        self._B = np.zeros((0, 0))  # I + AᵀA
        self._Binv = np.zeros((0, 0))
        self._b = np.zeros((0, self.output_dim))  # Σ a_j y_jᵀ
        self._b1 = np.zeros(0)  # Σ a_j
        self._queries: dict[int, _SparseQuerySet] = {}
        self._next_qid = 0
        self._since_refresh = 0
        self._coef: tuple[FloatArray, FloatArray] | None = None  # mean_coefficients, cached

    def _check_kernel(self, kernel: SEKernel) -> None:
        kernel.lengthscales(self.input_dim)
        if kernel.noise <= 0:
            raise ValueError("SparseGP needs kernel.noise > 0")

    # ----------------------------------------------------------------- data
    @property
    def X(self) -> FloatArray:
        """Inputs, shape ``(n, d)``."""
        return self._X[: self.n].copy()

    @property
    def Y(self) -> FloatArray:
        """Targets, shape ``(n, p)``."""
        return self._Y[: self.n].copy()

    @property
    def Z(self) -> FloatArray:
        """Current inducing inputs, shape ``(u, d)``, in the order they were chosen."""
        return self._X[self._zidx[: self.u]].copy()

    @property
    def inducing_index(self) -> NDArray[np.intp]:
        """Sample index of each inducing point, shape ``(u,)``."""
        return self._zidx[: self.u].copy()

    @property
    def num_inducing(self) -> int:
        """Current number of inducing points ``u``."""
        return self.u

    def prior_mean(self) -> FloatArray:
        """Prior mean per output, shape ``(p,)``."""
        return self.prior_mean_of(self._Y[: self.n])

    def prior_mean_of(self, Y: FloatArray) -> FloatArray:
        """The prior mean the GP would use for targets ``Y (k, p)``."""
        if self.mean == "constant":
            return Y.mean(axis=0) if len(Y) else np.zeros(self.output_dim)
        if self.mean == "zero":
            return np.zeros(self.output_dim)
        return np.full(self.output_dim, float(self.mean))

    def target_inducing(self, n: int | None = None) -> int:
        """The inducing budget for ``n`` samples (the tolerance may stop ``u`` below it)."""
        n = self.n if n is None else n
        budget = max(self.min_inducing, math.ceil(self.inducing_fraction * n))
        if self.max_inducing is not None:
            budget = min(budget, self.max_inducing)
        return min(n, budget)

    def memory_bytes(self) -> int:
        """Bytes held by the data, the factors and the query caches."""
        arrays = [self._X, self._Y, self._A, self._res, self._Lu, self._B, self._Binv, self._b]
        arrays += [self._b1]
        for qs in self._queries.values():
            arrays += [qs.Xq, qs.W, qs.sumsq, qs.quad]
        return int(sum(a.nbytes for a in arrays) + self._zidx.nbytes)

    # ------------------------------------------------------------ capacity
    def _reserve_n(self, n: int) -> None:
        if self._X.shape[0] >= n:
            return
        n += n // 4  # headroom: a batch followed by single samples does not copy at once
        self._X = grow_rows(self._X, n)
        self._Y = grow_rows(self._Y, n)
        self._res = grow_rows(self._res, n)
        if self._A.shape[0] < self._X.shape[0]:
            grown = np.zeros((self._X.shape[0], self._A.shape[1]))
            grown[: self._A.shape[0]] = self._A
            self._A = grown

    def _reserve_u(self, u: int) -> None:
        if self._A.shape[1] >= u:
            return
        self._A = _grow_cols(self._A, u)
        cap = self._A.shape[1]
        self._Lu = _grow_square(self._Lu, cap)
        self._B = _grow_square(self._B, cap)
        self._Binv = _grow_square(self._Binv, cap)
        self._b = grow_rows(self._b, cap)
        self._b1 = grow_rows(self._b1, cap)
        zidx = np.zeros(cap, dtype=np.intp)
        zidx[: self.u] = self._zidx[: self.u]
        self._zidx = zidx
        for qs in self._queries.values():
            qs.W = _grow_cols(qs.W, cap)

    # ----------------------------------------------------------------- add
    def add(self, x: ArrayLike, y: ArrayLike) -> None:
        """Add samples: O(u² + u·m) each, plus O(n·u) per new inducing point and a refit every
        ``refresh_every`` samples when ``refit_on_refresh``.

        Raises:
            ValueError: on wrong shapes or non-finite values.
        """
        X = as_inputs(x, self.input_dim, "x")
        Y = as_targets(y, X.shape[0], self.output_dim, "y")
        n, k = self.n, X.shape[0]
        if k == 0:
            return
        self._reserve_n(n + k)
        self._X[n : n + k] = X
        self._Y[n : n + k] = Y
        u, omega = self.u, math.sqrt(self.kernel.noise)
        Anew = np.zeros((k, u))
        if u:
            Ku = self.kernel(self._X[self._zidx[:u]], X)  # (u, k)
            Anew = scipy.linalg.solve_triangular(
                self._Lu[:u, :u], Ku, lower=True, check_finite=False
            ).T
            Anew /= omega
            self._A[n : n + k, :u] = Anew
        self._res[n : n + k] = self.kernel.diag(X) - self.kernel.noise * np.einsum(
            "ij,ij->i", Anew, Anew
        )
        self.n = n + k
        self._coef = None
        if u:
            self._absorb_rows(Anew, Y)
        self._grow_inducing()
        self._since_refresh += k
        if self.refit_on_refresh and self._since_refresh >= self.refresh_every and self.n >= 2:
            self._since_refresh = 0
            self._refit()

    def _absorb_rows(self, Anew: FloatArray, Y: FloatArray) -> None:
        """Rank-``k`` update of ``B``, ``b`` and (row by row, or refactorised) ``B⁻¹``."""
        u = self.u
        self._B[:u, :u] += Anew.T @ Anew
        self._b[:u] += Anew.T @ Y
        self._b1[:u] += Anew.sum(axis=0)
        if len(Anew) > max(8, u // 8):
            self._refactor_B()
            return
        Binv = self._Binv[:u, :u]
        for a in Anew:
            v = Binv @ a
            denom = 1.0 + a @ v
            Binv -= np.outer(v / denom, v)
            for qs in self._queries.values():
                if qs.m:
                    g = qs.W[: qs.m, :u] @ v
                    qs.quad[: qs.m] -= g**2 / denom

    def _refactor_B(self) -> None:
        u = self.u
        LB = scipy.linalg.cholesky(self._B[:u, :u], lower=True, check_finite=False)
        self._Binv[:u, :u] = scipy.linalg.cho_solve((LB, True), np.eye(u), check_finite=False)
        for qs in self._queries.values():
            self._fill_quad(qs)

    def _grow_inducing(self) -> None:
        """Promote the worst-covered samples while the budget and the tolerance allow."""
        target = self.target_inducing()
        threshold = max(self.inducing_tol * self.kernel.noise, 1e-10 * self.kernel.outputscale)
        n = self.n
        while self.u < target:
            i = int(np.argmax(self._res[:n]))
            if not self._res[i] > threshold:
                break
            self._add_inducing(i)

    def _add_inducing(self, i: int) -> None:
        """Make sample ``i`` an inducing point: O(n·u + m·u + u²)."""
        self._coef = None
        n, u = self.n, self.u
        kernel = self.kernel
        omega = math.sqrt(kernel.noise)
        self._reserve_u(u + 1)
        A = self._A[:n, :u]
        z = self._X[i : i + 1]
        d = math.sqrt(self._res[i])
        l_row = omega * self._A[i, :u]  # Lu⁻¹ k_u(z)
        col = kernel(self._X[:n], z)[:, 0] / omega
        if u:
            col -= A @ self._A[i, :u] * omega
        col /= d
        c = A.T @ col
        beta0 = 1.0 + col @ col
        self._A[:n, u] = col
        self._Lu[u, :u] = l_row
        self._Lu[u, u] = d
        self._B[:u, u] = c
        self._B[u, :u] = c
        self._B[u, u] = beta0
        self._b[u] = col @ self._Y[:n]
        self._b1[u] = col.sum()
        Binv = self._Binv[:u, :u]
        g = Binv @ c
        beta = 1.0 / max(float(beta0 - c @ g), 1.0)  # the Schur complement is ≥ 1 exactly
        Binv += beta * np.outer(g, g)
        self._Binv[:u, u] = -beta * g
        self._Binv[u, :u] = -beta * g
        self._Binv[u, u] = beta
        self._res[:n] -= kernel.noise * col**2
        self._res[i] = -np.inf
        self._zidx[u] = i
        for qs in self._queries.values():
            m = qs.m
            if not m:
                continue
            Wm = qs.W[:m, :u]
            wn = kernel(qs.Xq[:m], z)[:, 0]
            if u:
                wn -= Wm @ l_row
            wn /= d
            h = Wm @ g if u else np.zeros(m)
            qs.W[:m, u] = wn
            qs.sumsq[:m] += wn**2
            qs.quad[:m] += beta * (h - wn) ** 2
        self.u = u + 1

    # ------------------------------------------------------------- rebuild
    def _rebuild(self, zidx: NDArray[np.intp]) -> None:
        """Factorise ``Kuu`` for inducing points ``X[zidx]`` and rebuild every cache:
        O(n·u² + m·u² + u³), in blocks of rows.

        Raises:
            CholeskyError: if ``Kuu`` cannot be factorised; the GP is then unchanged.
        """
        self._coef = None
        kernel, n = self.kernel, self.n
        zidx = np.asarray(zidx, dtype=np.intp)
        u = len(zidx)
        Lu = np.zeros((0, 0))
        if u:
            Z = self._X[zidx]
            Lu, _ = safe_cholesky(
                kernel(Z, Z),
                np.zeros(u),
                jitter_sequence(self.jitter, self.max_jitter),
                kernel.outputscale,
                f"Kuu with {u} inducing points (n={n})",
            )
        # commit
        self.u = 0
        self._reserve_u(u)
        self.u = u
        self._zidx[:u] = zidx
        self._Lu[:u, :u] = Lu
        omega = math.sqrt(kernel.noise)
        B = np.eye(u)
        self._b[:u] = 0.0
        self._b1[:u] = 0.0
        for s in range(0, n, _CHUNK):
            e = min(n, s + _CHUNK)
            Xs = self._X[s:e]
            As = self._solve_Lu(Xs) / omega  # (rows, u)
            self._A[s:e, :u] = As
            B += As.T @ As
            self._b[:u] += As.T @ self._Y[s:e]
            self._b1[:u] += As.sum(axis=0)
            self._res[s:e] = kernel.diag(Xs) - kernel.noise * np.einsum("ij,ij->i", As, As)
        self._res[zidx] = -np.inf
        self._B[:u, :u] = B
        for qs in self._queries.values():
            self._fill_w(qs)
        if u:
            self._refactor_B()

    def _solve_Lu(self, X: FloatArray) -> FloatArray:
        """``(Lu⁻¹ K(Z, X))ᵀ``, shape ``(k, u)``."""
        u = self.u
        if not u:
            return np.zeros((len(X), 0))
        Kz = self.kernel(self._X[self._zidx[:u]], X)
        W: FloatArray = scipy.linalg.solve_triangular(
            self._Lu[:u, :u], Kz, lower=True, check_finite=False
        ).T
        return W

    def _fill_w(self, qs: _SparseQuerySet) -> None:
        u, m = self.u, qs.m
        for s in range(0, m, _CHUNK):
            e = min(m, s + _CHUNK)
            W = self._solve_Lu(qs.Xq[s:e])
            qs.W[s:e, :u] = W
            qs.sumsq[s:e] = np.einsum("ij,ij->i", W, W)
        self._fill_quad(qs)

    def _fill_quad(self, qs: _SparseQuerySet) -> None:
        u, m = self.u, qs.m
        Binv = self._Binv[:u, :u]
        for s in range(0, m, _CHUNK):
            e = min(m, s + _CHUNK)
            W = qs.W[s:e, :u]
            qs.quad[s:e] = np.einsum("ij,ij->i", W @ Binv, W)

    def refresh(self) -> None:
        """Re-choose the inducing points from scratch (pivoted Cholesky over all samples, as
        they would have been chosen had all data come at once): O(n·u²)."""
        t = time.perf_counter()
        self._rebuild(np.zeros(0, dtype=np.intp))
        self._grow_inducing()
        self.refit_seconds += time.perf_counter() - t

    def _refit_subset(self) -> NDArray[np.intp]:
        """At most ``fit_max_points`` sample indices: the inducing points', then the latest."""
        m = min(self.n, self.fit_max_points)
        idx = list(self._zidx[: min(self.u, m)])
        chosen = set(idx)
        j = self.n - 1
        while len(idx) < m and j >= 0:
            if j not in chosen:
                idx.append(j)
            j -= 1
        return np.asarray(idx, dtype=np.intp)

    def _refit(self) -> None:
        from mf_agents.gp.fitting import fit_se_kernel

        t = time.perf_counter()
        idx = self._refit_subset()
        Y = self._Y[idx]
        try:
            Yc = Y - self.prior_mean_of(Y)
            kernel = fit_se_kernel(self._X[idx], Yc, init=self.kernel, max_iter=self.fit_max_iter)
            self._check_kernel(kernel)
        except Exception as exc:  # fitting.FitError, a Cholesky failure
            warnings.warn(f"refitting the sparse GP's kernel failed ({exc}); kept it", stacklevel=3)
            kernel = self.kernel
        self.refits += 1
        if self._changed(kernel):
            try:
                self._adopt(kernel)
            except CholeskyError as exc:  # _adopt restored the old kernel and caches
                warnings.warn(
                    f"the refitted kernel's factorisation failed ({exc}); kept the old kernel",
                    stacklevel=3,
                )
        self.refit_seconds += time.perf_counter() - t

    def _changed(self, kernel: SEKernel) -> bool:
        old, new = self.kernel, kernel
        a = np.concatenate([old.lengthscales(self.input_dim), [old.outputscale, old.noise]])
        b = np.concatenate([new.lengthscales(self.input_dim), [new.outputscale, new.noise]])
        return bool(np.any(np.abs(b - a) > self.refit_rtol * np.abs(a)))

    def _adopt(self, kernel: SEKernel) -> None:
        """Use ``kernel`` with the same inducing points, then grow; old kept on failure."""
        old, zidx = self.kernel, self._zidx[: self.u].copy()
        self.kernel = kernel
        try:
            self._rebuild(zidx)
        except CholeskyError:
            self.kernel = old
            self._rebuild(zidx)
            raise
        self.rebuilds += 1
        self._grow_inducing()

    # -------------------------------------------------------- retraining
    def set_targets(self, Y: ArrayLike) -> None:
        """Replace all targets ``(n, p)``: O(n·u·p)."""
        Yn = as_targets(Y, self.n, self.output_dim, "Y")
        self._coef = None
        self._Y[: self.n] = Yn
        self._b[: self.u] = self._A[: self.n, : self.u].T @ Yn

    def update_targets(self, idx: ArrayLike, Y: ArrayLike) -> None:
        """Replace the targets of samples ``idx (k,)`` by ``Y (k, p)``: O(k·u·p), a low-rank
        change of ``Aᵀ Y`` (`set_targets` recomputes it over all samples).

        Raises:
            ValueError: on wrong shapes, non-finite values or indices out of range.
        """
        index = np.asarray(idx, dtype=np.intp).reshape(-1)
        if index.size and (index.min() < 0 or index.max() >= self.n):
            raise ValueError(f"idx must index the {self.n} samples, got {index.tolist()}")
        Yk = as_targets(Y, len(index), self.output_dim, "Y")
        u = self.u
        self._coef = None
        self._b[:u] += self._A[index, :u].T @ (Yk - self._Y[index])
        self._Y[index] = Yk

    def set_kernel(self, kernel: SEKernel) -> None:
        """New hyperparameters: rebuild with the same inducing points, O(n·u²), then grow the
        set if the new kernel leaves samples uncovered (old kernel kept on failure).

        Raises:
            CholeskyError: if ``Kuu`` cannot be factorised under ``kernel``.
        """
        self._check_kernel(kernel)
        t = time.perf_counter()
        self._adopt(kernel)
        self.refit_seconds += time.perf_counter() - t

    def fit_hyperparameters(
        self, X: ArrayLike | None = None, Y: ArrayLike | None = None, max_iter: int = 200
    ) -> SEKernel:
        """Fit the kernel by exact marginal likelihood on a batch (default: at most
        ``fit_max_points`` samples, the inducing points' first), then `set_kernel`.
        """
        from mf_agents.gp.fitting import fit_se_kernel

        if X is None or Y is None:
            idx = self._refit_subset()
            Xf, Yf = self._X[idx], self._Y[idx]
        else:
            Xf = as_inputs(X, self.input_dim, "X")
            Yf = as_targets(Y, Xf.shape[0], self.output_dim, "Y")
        kernel = fit_se_kernel(Xf, Yf - self.prior_mean_of(Yf), init=self.kernel, max_iter=max_iter)
        self.set_kernel(kernel)
        return kernel

    # ---------------------------------------------------------- prediction
    def _weights(self) -> FloatArray:
        u = self.u
        c = self.prior_mean()
        w: FloatArray = self._Binv[:u, :u] @ (self._b[:u] - np.outer(self._b1[:u], c))
        return w / math.sqrt(self.kernel.noise)

    def _posterior(
        self, W: FloatArray, sumsq: FloatArray, quad: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        c = self.prior_mean()
        m = W.shape[0]
        if self.u == 0:
            return np.tile(c, (m, 1)), np.full(m, math.sqrt(self.kernel.outputscale))
        mean = c + W @ self._weights()
        var = self.kernel.outputscale - sumsq + quad
        return mean, np.sqrt(np.maximum(var, 0.0))

    def mean_coefficients(self) -> tuple[FloatArray, FloatArray]:
        """``(c, α)`` with ``mean(x) = c + K(x, Z) α`` for every input ``x``: the prior mean
        ``c (p,)`` and ``α = Lu⁻ᵀ B⁻¹ Aᵀ (y - c) / ω``, shape ``(u, p)`` (O(u²·p)).

        A caller that keeps ``K(x, Z)`` for its own fixed points (or a factor of it, as GPQ's
        product kernel allows) reads the mean there in O(u·p) a point, without the query set's
        ``Lu⁻¹`` solve and variance terms. Kept until the data, targets or inducing set change
        (treat the arrays as read-only).
        """
        if self._coef is not None:
            return self._coef
        u = self.u
        c = self.prior_mean()
        if not u:
            return c, np.zeros((0, self.output_dim))
        alpha: FloatArray = scipy.linalg.solve_triangular(
            self._Lu[:u, :u], self._weights(), lower=True, trans="T", check_finite=False
        )
        self._coef = (c, alpha)
        return c, alpha

    def predict(self, X: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Posterior ``mean (m, p)`` and latent ``std (m,)`` at ``X (m, d)``: O(u²·m)."""
        Xs = as_inputs(X, self.input_dim, "X")
        qs = self._new_query_set(Xs)
        return self._posterior(qs.W[:, : self.u], qs.sumsq, qs.quad)

    def _new_query_set(self, Xq: FloatArray) -> _SparseQuerySet:
        m = Xq.shape[0]
        qs = _SparseQuerySet(
            Xq.copy(), m, np.zeros((m, max(self.u, self._A.shape[1]))), np.zeros(m), np.zeros(m)
        )
        self._fill_w(qs)
        return qs

    def register_queries(self, Xq: ArrayLike) -> int:
        """Register query points ``(m, d)``; returns the id."""
        qs = self._new_query_set(as_inputs(Xq, self.input_dim, "Xq"))
        qid = self._next_qid
        self._next_qid += 1
        self._queries[qid] = qs
        return qid

    def _query_set(self, qid: int) -> _SparseQuerySet:
        try:
            return self._queries[qid]
        except KeyError:
            raise KeyError(f"no registered query set {qid!r}") from None

    def extend_queries(self, qid: int, Xq_new: ArrayLike) -> None:
        """Append points ``(k, d)`` to query set ``qid``: O(u²·k) (amortised copy)."""
        qs = self._query_set(qid)
        new = self._new_query_set(as_inputs(Xq_new, self.input_dim, "Xq_new"))
        m, k = qs.m, new.m
        qs.Xq = grow_rows(qs.Xq, m + k)
        qs.sumsq = grow_rows(qs.sumsq, m + k)
        qs.quad = grow_rows(qs.quad, m + k)
        if qs.W.shape[0] < m + k or qs.W.shape[1] < self._A.shape[1]:
            W = np.zeros((qs.Xq.shape[0], max(qs.W.shape[1], self._A.shape[1])))
            W[:m, : self.u] = qs.W[:m, : self.u]
            qs.W = W
        qs.Xq[m : m + k] = new.Xq
        qs.W[m : m + k, : self.u] = new.W[:, : self.u]
        qs.sumsq[m : m + k] = new.sumsq
        qs.quad[m : m + k] = new.quad
        qs.m = m + k

    def predict_registered(self, qid: int) -> tuple[FloatArray, FloatArray]:
        """Posterior at registered query set ``qid``: O(u·m·p + u²·p)."""
        qs = self._query_set(qid)
        m, u = qs.m, self.u
        return self._posterior(qs.W[:m, :u], qs.sumsq[:m], qs.quad[:m])

    # ----------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        """Data, kernel, options, inducing points (indices into the data) and query sets."""
        return {
            "class": "SparseGP",
            "input_dim": self.input_dim,
            "output_dim": self.output_dim,
            "kernel": self.kernel.to_dict(),
            "inducing_fraction": self.inducing_fraction,
            "refresh_every": self.refresh_every,
            "min_inducing": self.min_inducing,
            "mean": self.mean,
            "jitter": self.jitter,
            "max_jitter": self.max_jitter,
            "refit_on_refresh": self.refit_on_refresh,
            "fit_max_points": self.fit_max_points,
            "inducing_tol": self.inducing_tol,
            "max_inducing": self.max_inducing,
            "fit_max_iter": self.fit_max_iter,
            "refit_rtol": self.refit_rtol,
            "X": self.X,
            "Y": self.Y,
            "Z": self.Z,
            "inducing_index": self.inducing_index,
            "since_refresh": self._since_refresh,
            "queries": [(qid, qs.Xq[: qs.m].copy()) for qid, qs in self._queries.items()],
            "next_qid": self._next_qid,
        }

    @classmethod
    def from_state_dict(cls, d: dict[str, Any]) -> SparseGP:
        """Rebuild from `state_dict` with the same inducing points (same predictions)."""
        gp = cls(
            d["input_dim"],
            d["output_dim"],
            kernel=SEKernel.from_dict(d["kernel"]),
            inducing_fraction=d["inducing_fraction"],
            refresh_every=d["refresh_every"],
            min_inducing=d["min_inducing"],
            mean=d["mean"],
            jitter=d["jitter"],
            max_jitter=d["max_jitter"],
            refit_on_refresh=d["refit_on_refresh"],
            fit_max_points=d["fit_max_points"],
            inducing_tol=d.get("inducing_tol", 1e-3),
            max_inducing=d.get("max_inducing"),
            fit_max_iter=d.get("fit_max_iter", 20),
            refit_rtol=d.get("refit_rtol", 0.05),
        )
        X = np.asarray(d["X"], dtype=np.float64).reshape(-1, gp.input_dim)
        Y = np.asarray(d["Y"], dtype=np.float64).reshape(-1, gp.output_dim)
        gp._reserve_n(X.shape[0])
        gp._X[: len(X)], gp._Y[: len(Y)], gp.n = X, Y, X.shape[0]
        for qid, Xq in d["queries"]:
            Xq = np.asarray(Xq, dtype=np.float64).reshape(-1, gp.input_dim)
            gp._queries[int(qid)] = _SparseQuerySet(
                Xq.copy(), len(Xq), np.zeros((len(Xq), 0)), np.zeros(len(Xq)), np.zeros(len(Xq))
            )
        gp._next_qid = int(d["next_qid"])
        if "inducing_index" in d:
            zidx = np.asarray(d["inducing_index"], dtype=np.intp).reshape(-1)
        else:  # written before the index was kept: find Z's rows among the data
            rows = {row.tobytes(): j for j, row in enumerate(X)}
            Z = np.asarray(d["Z"], dtype=np.float64).reshape(-1, gp.input_dim)
            zidx = np.asarray([rows[z.tobytes()] for z in Z], dtype=np.intp)
        gp._rebuild(zidx)
        gp._since_refresh = int(d["since_refresh"])
        return gp
