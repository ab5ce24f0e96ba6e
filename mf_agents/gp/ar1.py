"""Kennedy–O'Hagan autoregressive (AR1) cross-fidelity GP on the incremental engine."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mf_agents.gp.kernel import SEKernel
from mf_agents.gp.persistence import (
    PicklesByStateDict,
    posterior_options,
    posterior_state,
    restore_posterior,
)
from mf_agents.gp.posterior import IncrementalPosterior
from mf_agents.gp.validation import as_inputs, as_targets

FloatArray = NDArray[np.float64]


def default_delta_kernel(kernel: SEKernel, scale: float = 0.1) -> SEKernel:
    """The kernel of each discrepancy ``δ_k`` when none is given.

    ``kernel``'s length scales and noise with ``scale`` times its output scale: by default the
    levels are assumed to differ by about a third (``sqrt(0.1)``) of the signal's standard
    deviation, locally, over the same distances.

    Args:
        kernel: The kernel of the lowest level.
        scale: Ratio of the output scales (variances) ``δ_k : f_0``.

    Example:
        >>> default_delta_kernel(SEKernel(0.7, 1.0, 1e-2)).outputscale
        0.1
    """
    return kernel.copy(outputscale=kernel.outputscale * scale)


def check_cross_fidelity_options(
    n_levels: int, rho: float | Sequence[float], fit_every: int | None
) -> FloatArray:
    """Validate the cross-fidelity options; returns ``ρ_1 … ρ_{L-1}``, shape ``(L - 1,)``.

    Raises:
        ValueError: With fewer than two levels, a ``rho`` that is not one positive float or one
            per level above the lowest, or a ``fit_every`` below one.
    """
    if n_levels < 2:
        raise ValueError(
            f"cross_fidelity needs a chain of at least two levels to share data across, "
            f"got {n_levels} (and top_only learners plan one level)"
        )
    arr = np.atleast_1d(np.asarray(rho, dtype=np.float64))
    if arr.size == 1 and np.ndim(rho) == 0:
        arr = np.full(n_levels - 1, float(arr[0]))
    if arr.shape != (n_levels - 1,):
        raise ValueError(f"rho needs one entry per level above the lowest ({n_levels - 1})")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(f"rho must be finite and > 0, got {arr.tolist()}")
    if fit_every is not None and int(fit_every) < 1:
        raise ValueError(f"fit_every must be >= 1 or None, got {fit_every}")
    return arr


class AR1Covariance:
    """Joint covariance of all levels on inputs augmented with the level as last column.

    ``f_k = ρ_k f_{k-1} + δ_k`` gives
    ``cov(f_i(x), f_j(x')) = Σ_{l ≤ min(i, j)} c_{i,l} c_{j,l} k_l(x, x')`` with
    ``c_{i,l} = ρ_{l+1} ⋯ ρ_i`` (``c_{i,i} = 1``).

    Args:
        kernels: one `SEKernel` per level (its ``noise`` is that level's noise).
        rho: ``ρ_1 … ρ_{L-1}``, shape ``(L - 1,)``.
    """

    def __init__(self, kernels: list[SEKernel], rho: FloatArray) -> None:
        self.kernels = kernels
        self.rho = np.asarray(rho, dtype=np.float64).reshape(len(kernels) - 1)
        L = len(kernels)
        C = np.zeros((L, L))
        for i in range(L):
            for l_ in range(i + 1):
                C[i, l_] = np.prod(self.rho[l_:i])
        self.C = C

    @staticmethod
    def _split(A: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
        return A[:, :-1], A[:, -1].astype(np.int64)

    def cross(self, A: FloatArray, B: FloatArray) -> FloatArray:
        xa, la = self._split(A)
        xb, lb = self._split(B)
        out = np.zeros((A.shape[0], B.shape[0]))
        for level, k in enumerate(self.kernels):
            ca, cb = self.C[la, level], self.C[lb, level]
            if not (np.any(ca) and np.any(cb)):
                continue
            out += np.outer(ca, cb) * k(xa, xb)
        return out

    def prior_var(self, A: FloatArray) -> FloatArray:
        la = self._split(A)[1]
        var = np.array([k.outputscale for k in self.kernels])
        return (self.C[la] ** 2) @ var

    def noise_var(self, A: FloatArray) -> FloatArray:
        la = self._split(A)[1]
        return np.array([k.noise for k in self.kernels])[la]

    @property
    def scale(self) -> float:
        return float(min(k.outputscale for k in self.kernels))


class AR1GP(PicklesByStateDict):
    """Autoregressive cross-fidelity GP (Kennedy & O'Hagan, 2000).

    ``f_k(x) = ρ_k f_{k-1}(x) + δ_k(x)``, ``δ_k ~ GP(0, k_k)``, levels ``0 … L-1`` lowest
    fidelity first (Emukit's convention). All levels' samples share one incrementally extended
    Cholesky factor of the joint covariance (`AR1Covariance`), so a sample at any level
    costs O(N²) with ``N`` the total number of samples; every level borrows every cheaper
    sample. The prior mean is zero (or a float).

    Args:
        n_levels: number of fidelity levels ``L``.
        input_dim: input dimension ``d`` (without the level).
        output_dim: outputs ``p`` sharing the covariance.
        kernels: one `SEKernel` per level (default ``SEKernel()`` each).
        rho: ``ρ_1 … ρ_{L-1}``, shape ``(L - 1,)`` (default ones).
        mean: ``"zero"`` or a float.
        jitter: first jitter tried when a factorisation fails.
        max_jitter: largest jitter tried.
        refresh_every: refactorise from scratch every so many samples.

    Example:
        >>> gp = AR1GP(2, 1, kernels=[SEKernel(0.3), SEKernel(0.5, 0.1)], rho=[0.9])
        >>> gp.add([[0.1], [0.5]], [0.2, 0.3], level=0)
        >>> gp.add([0.5], 0.35, level=1)
        >>> gp.predict([[0.3]], level=1)[0].shape
        (1, 1)
    """

    def __init__(
        self,
        n_levels: int,
        input_dim: int,
        output_dim: int = 1,
        kernels: list[SEKernel] | None = None,
        rho: ArrayLike | None = None,
        mean: str | float = "zero",
        jitter: float = 1e-8,
        max_jitter: float = 1e-2,
        refresh_every: int | None = 1000,
    ) -> None:
        if n_levels < 1:
            raise ValueError("n_levels must be >= 1")
        if mean == "constant":
            raise ValueError("AR1GP supports mean='zero' or a float")
        self.n_levels = int(n_levels)
        self.input_dim = int(input_dim)
        self.output_dim = int(output_dim)
        kernels = list(kernels) if kernels is not None else [SEKernel() for _ in range(n_levels)]
        if len(kernels) != n_levels:
            raise ValueError(f"need {n_levels} kernels, got {len(kernels)}")
        rho_arr = np.ones(n_levels - 1) if rho is None else np.asarray(rho, dtype=np.float64)
        if rho_arr.shape != (n_levels - 1,):
            raise ValueError(f"rho must have shape ({n_levels - 1},), got {rho_arr.shape}")
        self._post = IncrementalPosterior(
            self.input_dim + 1,
            self.output_dim,
            AR1Covariance(kernels, rho_arr),
            mean=mean,
            jitter=jitter,
            max_jitter=max_jitter,
            refresh_every=refresh_every,
        )

    @property
    def kernels(self) -> list[SEKernel]:
        """Per-level kernels ``k_l`` (level ``l``'s noise in ``noise``)."""
        cov: AR1Covariance = self._post.cov  # type: ignore[assignment]
        return list(cov.kernels)

    @property
    def rho(self) -> FloatArray:
        """``ρ_1 … ρ_{L-1}``, shape ``(L - 1,)``."""
        cov: AR1Covariance = self._post.cov  # type: ignore[assignment]
        return cov.rho.copy()

    @property
    def n(self) -> int:
        """Total number of samples over all levels."""
        return self._post.n

    def n_at(self, level: int) -> int:
        """Number of samples at ``level``."""
        return int(np.sum(self._post.X[:, -1] == level))

    @property
    def X(self) -> FloatArray:
        """Inputs with the level as last column, shape ``(N, d + 1)``."""
        return self._post.X

    @property
    def Y(self) -> FloatArray:
        """Targets, shape ``(N, p)``."""
        return self._post.Y

    def _aug(self, x: ArrayLike, level: int, name: str) -> FloatArray:
        if not 0 <= int(level) < self.n_levels:
            raise ValueError(f"level must be in [0, {self.n_levels}), got {level}")
        X = as_inputs(x, self.input_dim, name)
        return np.hstack([X, np.full((X.shape[0], 1), float(level))])

    def add(self, x: ArrayLike, y: ArrayLike, level: int) -> None:
        """Add samples at ``level``: O(N²) each. Shapes as in
        [`mf_agents.gp.exact.ExactGP.add`][mf_agents.gp.exact.ExactGP.add].

        Raises:
            CholeskyError: if the factor cannot be extended; the GP is then unchanged.
        """
        A = self._aug(x, level, "x")
        self._post.add(A, as_targets(y, A.shape[0], self.output_dim, "y"))

    def predict(self, X: ArrayLike, level: int) -> tuple[FloatArray, FloatArray]:
        """Posterior of ``f_level`` at ``X (m, d)``: ``mean (m, p)``, latent ``std (m,)``."""
        return self._post.predict(self._aug(X, level, "X"))

    def register_queries(self, Xq: ArrayLike, level: int) -> int:
        """Register query points ``Xq (m, d)`` of ``f_level``; returns the id."""
        return self._post.register_queries(self._aug(Xq, level, "Xq"))

    def extend_queries(self, qid: int, Xq_new: ArrayLike) -> None:
        """Append points ``(k, d)`` to query set ``qid`` (same level as registered)."""
        level = int(self._post.query_points(qid)[0, -1]) if self._post._queries[qid].m else 0
        self._post.extend_queries(qid, self._aug(Xq_new, level, "Xq_new"))

    def predict_registered(self, qid: int) -> tuple[FloatArray, FloatArray]:
        """Posterior at registered query set ``qid``: O(m·p)."""
        return self._post.predict_registered(qid)

    def weights(self) -> FloatArray:
        """Representer weights ``w = (K + noise)⁻¹ (Y - c)`` over all levels' samples, ``(N, p)``.

        The posterior mean at level ``k`` is ``c + K_k(x, X) w`` (see `rho_products`).
        """
        return self._post.weights()

    @property
    def rho_products(self) -> FloatArray:
        """``C[k, l] = ρ_{l+1} ⋯ ρ_k`` (1 on the diagonal, 0 above it): level ``k``'s covariance
        with a level-``l`` sample is ``Σ_{j ≤ min(k, l)} C[k, j] C[l, j] k_j``, shape ``(L, L)``."""
        return np.array(self._post.cov.C)  # type: ignore[attr-defined]

    def set_targets(self, Y: ArrayLike) -> None:
        """Replace all targets ``(N, p)`` in insertion order (no refactorisation)."""
        self._post.set_targets(as_targets(Y, self.n, self.output_dim, "Y"))

    def set_hyperparameters(self, kernels: list[SEKernel], rho: ArrayLike) -> None:
        """New kernels and ``ρ``: refactorise once (the old ones are kept on failure)."""
        old = self._post.cov
        self._post.cov = AR1Covariance(list(kernels), np.asarray(rho, dtype=np.float64))
        try:
            self._post.refactor()
        except Exception:
            self._post.cov = old
            self._post.refactor()
            raise

    def fit_hyperparameters(self, max_iter: int = 200) -> tuple[list[SEKernel], FloatArray]:
        """Fit ``ρ`` and every level's kernel by maximising the joint marginal likelihood.

        See [`mf_agents.gp.fitting.fit_ar1`][mf_agents.gp.fitting.fit_ar1] (torch autograd + scipy
        L-BFGS-B on the exact joint likelihood; for ``p > 1`` the sum over outputs).

        Returns:
            ``(kernels, rho)``, also set on the GP.
        """
        from mf_agents.gp.fitting import fit_ar1

        if self.n == 0:
            raise ValueError("no data to fit hyperparameters on")
        Y = self.Y
        if self._post.mean != "zero":
            Y = Y - float(self._post.mean)
        kernels, rho = fit_ar1(self.X, Y, self.kernels, self.rho, max_iter=max_iter)
        self.set_hyperparameters(kernels, rho)
        return kernels, rho

    def state_dict(self) -> dict[str, Any]:
        """Data, hyperparameters, options and query sets as arrays and plain values."""
        return {
            "class": "AR1GP",
            "n_levels": self.n_levels,
            "input_dim": self.input_dim,
            "output_dim": self.output_dim,
            "kernels": [k.to_dict() for k in self.kernels],
            "rho": self.rho,
            **posterior_state(self._post),
        }

    @classmethod
    def from_state_dict(cls, d: dict[str, Any]) -> AR1GP:
        """Rebuild from `state_dict`."""
        gp = cls(
            d["n_levels"],
            d["input_dim"],
            d["output_dim"],
            kernels=[SEKernel.from_dict(k) for k in d["kernels"]],
            rho=d["rho"],
            **posterior_options(d),
        )
        restore_posterior(gp._post, d)
        return gp
