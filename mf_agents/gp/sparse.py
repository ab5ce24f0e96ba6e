"""Sparse GP: SGPR / VFE (Titsias, 2009) with inducing points refreshed from the data."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from mf_agents.gp.cholesky import CholeskyError, jitter_sequence, safe_cholesky
from mf_agents.gp.inducing import select_inducing
from mf_agents.gp.kernel import SEKernel
from mf_agents.gp.persistence import PicklesByStateDict
from mf_agents.gp.posterior import grow_rows
from mf_agents.gp.validation import as_inputs, as_targets

FloatArray = NDArray[np.float64]


@dataclass
class _SparseQuerySet:
    Xq: FloatArray  # (m, d)
    W: FloatArray  # (u, m) = Lu⁻¹ K(Z, Xq)
    sumsq: FloatArray  # (m,) Σ W²
    quad: FloatArray  # (m,) diag(Wᵀ B⁻¹ W)


class SparseGP(PicklesByStateDict):
    """Sparse variational GP regression (SGPR / VFE, Titsias 2009), in numpy.

    The inducing inputs ``Z`` are ``max(min_inducing, ⌈inducing_fraction·n⌉)`` of the training
    inputs, chosen by greedy pivoted Cholesky
    ([`select_inducing`][mf_agents.gp.inducing.select_inducing]), and re-chosen every
    ``refresh_every`` new samples (O(n·u²), ``u = |Z|``); optionally the hyperparameters are
    refitted then too. With ``Kuu = Lu Luᵀ``, ``A = Lu⁻¹ Kuf / ω`` and ``B = I + A Aᵀ``, the VFE
    posterior at ``x*`` with ``w = Lu⁻¹ k_u(x*)`` is

    ``mean = c + wᵀ B⁻¹ A (y - c) / ω``, ``var = k** - wᵀw + wᵀ B⁻¹ w``.

    Between refreshes ``Z`` is fixed and a new sample is a rank-one update of ``B⁻¹``
    (Sherman–Morrison), O(u² + u·m) with ``m`` registered query points, so the per-step cost is
    bounded by the inducing set, not by ``n``.

    Implementation choice: numpy, not GPyTorch's SGPR (``InducingPointKernel``), because
    GPyTorch rebuilds its predictive caches from scratch after every ``set_train_data`` while
    this class does a rank-one update. Measured per step (add one sample, then mean and variance
    at 1764 registered points; ``benchmarks/gp_engine.py``, 2-core machine), with the same
    inducing points: n = 1000 at 5/15/25 %: 3.6/9.6/18 ms here against 87/96/150 ms for
    GPyTorch's SGPR; n = 2000: 12/66/82 ms against 47/247/521 ms.

    Args:
        input_dim: input dimension ``d``.
        output_dim: outputs ``p`` sharing the kernel.
        kernel: kernel (``noise`` must be > 0).
        inducing_fraction: fraction of the data used as inducing points (paper: 5 %, 15 %, 25 %).
        refresh_every: re-choose the inducing points every so many new samples.
        min_inducing: lower bound on the number of inducing points.
        mean: ``"zero"``, ``"constant"`` (empirical mean of the targets) or a float.
        jitter: first jitter tried on ``Kuu``.
        max_jitter: largest jitter tried.
        refit_on_refresh: also refit the hyperparameters at each refresh (exact marginal
            likelihood on the inducing points' samples, at most ``fit_max_points``).
        fit_max_points: largest subset used for refitting.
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
        fit_max_points: int = 500,
    ) -> None:
        if not 0 < inducing_fraction <= 1:
            raise ValueError("inducing_fraction must be in (0, 1]")
        if not (mean in ("zero", "constant") or isinstance(mean, int | float)):
            raise ValueError(f"mean must be 'zero', 'constant' or a float, got {mean!r}")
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
        self.refit_on_refresh = refit_on_refresh
        self.fit_max_points = int(fit_max_points)
        self.n = 0
        self._X = np.zeros((0, self.input_dim))
        self._Y = np.zeros((0, self.output_dim))
        self._A = np.zeros((0, 0))  # (ncap, u) rows a_j = Lu⁻¹ k_u(x_j) / ω
        self._Z = np.zeros((0, self.input_dim))
        self._Lu = np.zeros((0, 0))
        self._Binv = np.zeros((0, 0))
        self._b = np.zeros((0, self.output_dim))  # Σ a_j y_jᵀ
        self._b1 = np.zeros(0)  # Σ a_j
        self._queries: dict[int, _SparseQuerySet] = {}
        self._next_qid = 0
        self._since_refresh = 0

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
        """Current inducing inputs, shape ``(u, d)``."""
        return self._Z.copy()

    @property
    def num_inducing(self) -> int:
        """Current number of inducing points ``u``."""
        return self._Z.shape[0]

    def prior_mean(self) -> FloatArray:
        """Prior mean per output, shape ``(p,)``."""
        if self.mean == "zero":
            return np.zeros(self.output_dim)
        if self.mean == "constant":
            return self._Y[: self.n].mean(axis=0) if self.n else np.zeros(self.output_dim)
        return np.full(self.output_dim, float(self.mean))

    def target_inducing(self, n: int | None = None) -> int:
        """Number of inducing points used for ``n`` samples."""
        n = self.n if n is None else n
        return min(n, max(self.min_inducing, math.ceil(self.inducing_fraction * n)))

    def add(self, x: ArrayLike, y: ArrayLike) -> None:
        """Add samples: O(u² + u·m) each, plus a refresh every ``refresh_every`` samples.

        Raises:
            ValueError: on wrong shapes or non-finite values.
            CholeskyError: if a refresh cannot factorise ``Kuu``; the GP is then unchanged.
        """
        X = as_inputs(x, self.input_dim, "x")
        Y = as_targets(y, X.shape[0], self.output_dim, "y")
        n, k = self.n, X.shape[0]
        self._X = grow_rows(self._X, n + k)
        self._Y = grow_rows(self._Y, n + k)
        self._X[n : n + k] = X
        self._Y[n : n + k] = Y
        self._since_refresh += k
        if self.num_inducing == 0 or self._since_refresh >= self.refresh_every:
            try:
                self._refresh(n + k)
            except CholeskyError:
                self._refresh(n)  # previous data
                raise
            return
        omega = math.sqrt(self.kernel.noise)
        Ku = self.kernel(self._Z, X)  # (u, k)
        Anew = scipy.linalg.solve_triangular(self._Lu, Ku, lower=True, check_finite=False).T
        Anew /= omega
        self._A = grow_rows(self._A, n + k)
        self._A[n : n + k] = Anew
        for a, yk in zip(Anew, Y, strict=True):
            u = self._Binv @ a
            denom = 1.0 + a @ u
            self._Binv -= np.outer(u, u) / denom
            self._b += np.outer(a, yk)
            self._b1 += a
            for qs in self._queries.values():
                g = qs.W.T @ u
                qs.quad -= g**2 / denom
        self.n = n + k

    def refresh(self) -> None:
        """Re-choose the inducing points now (and refit if ``refit_on_refresh``)."""
        self._refresh(self.n)

    def _refresh(self, n: int) -> None:
        kernel = self.kernel
        if n == 0:
            self.n = 0
            self._Z = np.zeros((0, self.input_dim))
            self._since_refresh = 0
            for qs in self._queries.values():
                qs.W = np.zeros((0, qs.Xq.shape[0]))
                qs.sumsq[:] = 0.0
                qs.quad[:] = 0.0
            return
        X, Y = self._X[:n], self._Y[:n]
        if self.refit_on_refresh and n >= 2:
            from mf_agents.gp.fitting import fit_se_kernel

            idx = select_inducing(X, min(n, self.fit_max_points), kernel)
            Yf = Y[idx] - self.prior_mean_of(Y)
            kernel = fit_se_kernel(X[idx], Yf, init=kernel, max_iter=50)
            self._check_kernel(kernel)
        idx = select_inducing(X, self.target_inducing(n), kernel)
        Z = X[idx]
        Lu, _ = safe_cholesky(
            kernel(Z, Z),
            np.zeros(len(idx)),
            jitter_sequence(self.jitter, self.max_jitter)[1:] or [0.0],
            kernel.outputscale,
            f"Kuu with {len(idx)} inducing points (n={n})",
        )
        omega = math.sqrt(kernel.noise)
        A = scipy.linalg.solve_triangular(Lu, kernel(Z, X), lower=True, check_finite=False).T
        A /= omega  # (n, u)
        B = A.T @ A
        B[np.diag_indices_from(B)] += 1.0
        LB = scipy.linalg.cholesky(B, lower=True, check_finite=False)
        Binv = scipy.linalg.cho_solve((LB, True), np.eye(B.shape[0]), check_finite=False)
        # commit
        self.kernel = kernel
        self.n = n
        self._Z, self._Lu, self._Binv = Z, Lu, Binv
        self._A = A
        self._b = A.T @ Y
        self._b1 = A.sum(axis=0)
        for qs in self._queries.values():
            self._fill_query(qs)
        self._since_refresh = 0

    def prior_mean_of(self, Y: FloatArray) -> FloatArray:
        if self.mean == "constant":
            return Y.mean(axis=0)
        if self.mean == "zero":
            return np.zeros(self.output_dim)
        return np.full(self.output_dim, float(self.mean))

    def _fill_query(self, qs: _SparseQuerySet) -> None:
        if self.num_inducing == 0:
            qs.W = np.zeros((0, qs.Xq.shape[0]))
            qs.sumsq = np.zeros(qs.Xq.shape[0])
            qs.quad = np.zeros(qs.Xq.shape[0])
            return
        qs.W = scipy.linalg.solve_triangular(
            self._Lu, self.kernel(self._Z, qs.Xq), lower=True, check_finite=False
        )
        qs.sumsq = np.einsum("ij,ij->j", qs.W, qs.W)
        qs.quad = np.einsum("ij,ij->j", qs.W, self._Binv @ qs.W)

    def set_targets(self, Y: ArrayLike) -> None:
        """Replace all targets ``(n, p)``: O(n·u·p)."""
        Yn = as_targets(Y, self.n, self.output_dim, "Y")
        self._Y[: self.n] = Yn
        self._b = self._A[: self.n].T @ Yn

    def set_kernel(self, kernel: SEKernel) -> None:
        """New hyperparameters: re-choose inducing points and rebuild (old kept on failure)."""
        self._check_kernel(kernel)
        old = self.kernel
        self.kernel = kernel
        try:
            self._refresh(self.n)
        except CholeskyError:
            self.kernel = old
            self._refresh(self.n)
            raise

    def fit_hyperparameters(
        self, X: ArrayLike | None = None, Y: ArrayLike | None = None, max_iter: int = 200
    ) -> SEKernel:
        """Fit the kernel by exact marginal likelihood on a batch (default: a pivoted subset of
        at most ``fit_max_points`` current samples), then refresh.
        """
        from mf_agents.gp.fitting import fit_se_kernel

        if X is None or Y is None:
            idx = select_inducing(self.X, min(self.n, self.fit_max_points), self.kernel)
            Xf, Yf = self.X[idx], self.Y[idx]
        else:
            Xf = as_inputs(X, self.input_dim, "X")
            Yf = as_targets(Y, Xf.shape[0], self.output_dim, "Y")
        kernel = fit_se_kernel(Xf, Yf - self.prior_mean_of(Yf), init=self.kernel, max_iter=max_iter)
        self.set_kernel(kernel)
        return kernel

    # ---------------------------------------------------------- prediction
    def _weights(self) -> FloatArray:
        c = self.prior_mean()
        w: FloatArray = self._Binv @ (self._b - np.outer(self._b1, c))
        return w / math.sqrt(self.kernel.noise)

    def _posterior(
        self, W: FloatArray, sumsq: FloatArray, quad: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        c = self.prior_mean()
        m = W.shape[1]
        if self.num_inducing == 0:
            return np.tile(c, (m, 1)), np.full(m, math.sqrt(self.kernel.outputscale))
        mean = c + W.T @ self._weights()
        var = self.kernel.outputscale - sumsq + quad
        return mean, np.sqrt(np.maximum(var, 0.0))

    def predict(self, X: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Posterior ``mean (m, p)`` and latent ``std (m,)`` at ``X (m, d)``: O(u²·m)."""
        Xs = as_inputs(X, self.input_dim, "X")
        qs = _SparseQuerySet(Xs, np.zeros((0, 0)), np.zeros(0), np.zeros(0))
        self._fill_query(qs)
        return self._posterior(qs.W, qs.sumsq, qs.quad)

    def register_queries(self, Xq: ArrayLike) -> int:
        """Register query points ``(m, d)``; returns the id."""
        qs = _SparseQuerySet(
            as_inputs(Xq, self.input_dim, "Xq"), np.zeros((0, 0)), np.zeros(0), np.zeros(0)
        )
        self._fill_query(qs)
        qid = self._next_qid
        self._next_qid += 1
        self._queries[qid] = qs
        return qid

    def extend_queries(self, qid: int, Xq_new: ArrayLike) -> None:
        """Append points ``(k, d)`` to query set ``qid``: O(u²·k)."""
        qs = self._queries[qid]
        new = _SparseQuerySet(
            as_inputs(Xq_new, self.input_dim, "Xq_new"), np.zeros((0, 0)), np.zeros(0), np.zeros(0)
        )
        self._fill_query(new)
        qs.Xq = np.vstack([qs.Xq, new.Xq])
        qs.W = np.hstack([qs.W, new.W])
        qs.sumsq = np.concatenate([qs.sumsq, new.sumsq])
        qs.quad = np.concatenate([qs.quad, new.quad])

    def predict_registered(self, qid: int) -> tuple[FloatArray, FloatArray]:
        """Posterior at registered query set ``qid``: O(u·m·p + u²·p)."""
        qs = self._queries[qid]
        return self._posterior(qs.W, qs.sumsq, qs.quad)

    # ----------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        """Data, kernel, options, inducing indices and query sets."""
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
            "X": self.X,
            "Y": self.Y,
            "Z": self.Z,
            "since_refresh": self._since_refresh,
            "queries": [(qid, qs.Xq.copy()) for qid, qs in self._queries.items()],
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
        )
        X = np.asarray(d["X"], dtype=np.float64).reshape(-1, gp.input_dim)
        Y = np.asarray(d["Y"], dtype=np.float64).reshape(-1, gp.output_dim)
        gp._X, gp._Y, gp.n = X.copy(), Y.copy(), X.shape[0]
        for qid, Xq in d["queries"]:
            gp._queries[int(qid)] = _SparseQuerySet(
                np.asarray(Xq, dtype=np.float64), np.zeros((0, 0)), np.zeros(0), np.zeros(0)
            )
        gp._next_qid = int(d["next_qid"])
        Z = np.asarray(d["Z"], dtype=np.float64).reshape(-1, gp.input_dim)
        if Z.shape[0]:
            gp._rebuild_with(Z)
        gp._since_refresh = int(d["since_refresh"])
        return gp

    def _rebuild_with(self, Z: FloatArray) -> None:
        kernel = self.kernel
        Lu, _ = safe_cholesky(
            kernel(Z, Z),
            np.zeros(len(Z)),
            jitter_sequence(self.jitter, self.max_jitter)[1:] or [0.0],
            kernel.outputscale,
            "Kuu",
        )
        A = scipy.linalg.solve_triangular(Lu, kernel(Z, self.X), lower=True, check_finite=False).T
        A /= math.sqrt(kernel.noise)
        B = A.T @ A
        B[np.diag_indices_from(B)] += 1.0
        LB = scipy.linalg.cholesky(B, lower=True, check_finite=False)
        self._Binv = scipy.linalg.cho_solve((LB, True), np.eye(B.shape[0]), check_finite=False)
        self._Z, self._Lu, self._A = Z, Lu, A
        self._b = A.T @ self.Y
        self._b1 = A.sum(axis=0)
        for qs in self._queries.values():
            self._fill_query(qs)
