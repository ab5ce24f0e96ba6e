"""Exact GP with O(n²) per-sample updates and cached query sets."""

from __future__ import annotations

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


class SECovariance:
    """Adapter giving `IncrementalPosterior` an `SEKernel`."""

    def __init__(self, kernel: SEKernel) -> None:
        self.kernel = kernel

    def cross(self, A: FloatArray, B: FloatArray) -> FloatArray:
        return self.kernel(A, B)

    def prior_var(self, A: FloatArray) -> FloatArray:
        return self.kernel.diag(A)

    def noise_var(self, A: FloatArray) -> FloatArray:
        return np.full(A.shape[0], self.kernel.noise)

    @property
    def scale(self) -> float:
        return self.kernel.outputscale


class ExactGP(PicklesByStateDict):
    """Exact GP regression, updated in O(n²) per sample (docs/algorithms.md, The GP engine's costs).

    All outputs share the inputs and the kernel, so they share one Cholesky factor
    ``L Lᵀ = K + (noise + jitter)·I``. Adding a sample appends a row to ``L`` (no
    refactorisation); each registered query set keeps ``V = L⁻¹ K(X, X*)`` up to date, so
    `predict_registered` costs O(m·p).

    Args:
        input_dim: input dimension ``d``.
        output_dim: number of outputs ``p``.
        kernel: kernel and noise (default ``SEKernel()``).
        mean: ``"zero"``, ``"constant"`` (per-output empirical mean of the targets, updated with
            the data) or a float.
        jitter: first jitter tried when a factorisation fails; escalated ×10 up to
            ``max_jitter``. ``0`` disables escalation. No jitter is added when not needed.
        max_jitter: largest jitter tried.
        refresh_every: refactorise from scratch every so many added samples to bound round-off
            drift (``None``: never).
        fit_every: refit the hyperparameters automatically every so many added samples.

    Example:
        >>> gp = ExactGP(2, kernel=SEKernel(0.5, 1.0, 1e-2))
        >>> gp.add(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.0, 1.0]))
        >>> mean, std = gp.predict(np.array([[0.5, 0.0]]))
        >>> mean.shape, std.shape
        ((1, 1), (1,))
    """

    def __init__(
        self,
        input_dim: int,
        output_dim: int = 1,
        kernel: SEKernel | None = None,
        mean: str | float = "zero",
        jitter: float = 1e-8,
        max_jitter: float = 1e-2,
        refresh_every: int | None = 1000,
        fit_every: int | None = None,
    ) -> None:
        self.input_dim = int(input_dim)
        self.output_dim = int(output_dim)
        self.kernel = kernel if kernel is not None else SEKernel()
        self.kernel.lengthscales(self.input_dim)
        self._post = IncrementalPosterior(
            self.input_dim,
            self.output_dim,
            SECovariance(self.kernel),
            mean=mean,
            jitter=jitter,
            max_jitter=max_jitter,
            refresh_every=refresh_every,
        )
        self.fit_every = fit_every
        self._fit_max_iter = 200
        self._since_fit = 0

    # ----------------------------------------------------------------- data
    @property
    def n(self) -> int:
        """Number of samples."""
        return self._post.n

    @property
    def X(self) -> FloatArray:
        """Inputs, shape ``(n, input_dim)`` (a copy)."""
        return self._post.X

    @property
    def Y(self) -> FloatArray:
        """Targets, shape ``(n, output_dim)`` (a copy)."""
        return self._post.Y

    @property
    def mean(self) -> str | float:
        """The prior-mean option."""
        return self._post.mean

    def add(self, x: ArrayLike, y: ArrayLike) -> None:
        """Add samples: O(n²) each.

        Args:
            x: inputs, shape ``(d,)`` or ``(k, d)``.
            y: targets, shape ``(p,)``, ``(k, p)``, ``(k,)`` or a scalar when ``p == 1``.

        Raises:
            ValueError: on wrong shapes or non-finite values.
            CholeskyError: if the factor cannot be extended even with ``max_jitter``; the GP
                is then unchanged.
        """
        X = as_inputs(x, self.input_dim, "x")
        Y = as_targets(y, X.shape[0], self.output_dim, "y")
        self._post.add(X, Y)
        self._since_fit += X.shape[0]
        if self.fit_every is not None and self._since_fit >= self.fit_every:
            self.fit_hyperparameters(max_iter=self._fit_max_iter, every=self.fit_every)

    def set_targets(self, Y: ArrayLike) -> None:
        """Replace all targets (inputs unchanged): O(n²·p + n·m·p), no refactorisation.

        Args:
            Y: shape ``(n, p)`` (or ``(n,)`` when ``p == 1``).
        """
        self._post.set_targets(as_targets(Y, self.n, self.output_dim, "Y"))

    def weights(self) -> FloatArray:
        """Representer weights ``w = (K + ω² I)⁻¹ (Y - c)``, shape ``(n, p)``.

        The posterior mean anywhere is ``c + K(x, X) w``; callers that can form ``K(x, X)``
        cheaply (say, from a product structure of the kernel) get means without O(n²) work per
        point. O(n²·p), from the cached factor.
        """
        return self._post.weights()

    def memory_bytes(self) -> int:
        """Bytes held by the data, the Cholesky factor and the query caches."""
        return int(self._post.nbytes())

    def set_kernel(self, kernel: SEKernel) -> None:
        """Use new hyperparameters: refactorise once and rebuild the query caches.

        Raises:
            CholeskyError: if the new kernel cannot be factorised; the old one is kept.
        """
        kernel.lengthscales(self.input_dim)
        old = self.kernel
        self.kernel = kernel
        self._post.cov = SECovariance(kernel)
        try:
            self._post.refactor()
        except Exception:
            self.kernel = old
            self._post.cov = SECovariance(old)
            self._post.refactor()
            raise

    # ---------------------------------------------------------- prediction
    def predict(self, X: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Posterior of the latent function at new points: O(n²·m).

        Args:
            X: shape ``(m, d)`` or ``(d,)``.

        Returns:
            ``mean (m, p)`` and ``std (m,)`` (latent ``f``, without noise; shared by outputs).
            With no data, the prior.
        """
        return self._post.predict(as_inputs(X, self.input_dim, "X"))

    def register_queries(self, Xq: ArrayLike) -> int:
        """Register query points ``Xq (m, d)`` whose posterior is kept up to date.

        Returns:
            An id for `predict_registered` and `extend_queries`.
        """
        return self._post.register_queries(as_inputs(Xq, self.input_dim, "Xq"))

    def extend_queries(self, qid: int, Xq_new: ArrayLike) -> None:
        """Append points ``Xq_new (k, d)`` to query set ``qid``: O(n²·k)."""
        self._post.extend_queries(qid, as_inputs(Xq_new, self.input_dim, "Xq_new"))

    def predict_registered(self, qid: int) -> tuple[FloatArray, FloatArray]:
        """Posterior ``mean (m, p)``, ``std (m,)`` at registered query set ``qid``: O(m·p)."""
        return self._post.predict_registered(qid)

    def query_points(self, qid: int) -> FloatArray:
        """Points of query set ``qid``, shape ``(m, d)``."""
        return self._post.query_points(qid)

    def unregister_queries(self, qid: int) -> None:
        """Drop query set ``qid``."""
        self._post.unregister_queries(qid)

    # -------------------------------------------------------------- fitting
    def fit_hyperparameters(
        self,
        X: ArrayLike | None = None,
        Y: ArrayLike | None = None,
        max_iter: int = 200,
        every: int | None = None,
    ) -> SEKernel:
        """Maximise the exact marginal likelihood and use the result.

        GPyTorch's exact marginal likelihood for ``ScaleKernel(RBFKernel(ard))`` with a
        ``GaussianLikelihood``, optimised by L-BFGS-B as BoTorch's ``fit_gpytorch_mll`` does
        (in numpy, with closed-form gradients), see
        [`mf_agents.gp.fitting.fit_se_kernel`][mf_agents.gp.fitting.fit_se_kernel]. With ``p > 1``
        outputs the objective is the sum of their log-likelihoods under the one shared kernel (a
        batched model whose hyperparameters are not batched).

        Args:
            X: inputs ``(k, d)`` to fit on (default: the current data).
            Y: targets ``(k, p)`` (default: the current data).
            max_iter: optimiser iterations.
            every: if given, refit automatically every ``every`` added samples from now on.

        Returns:
            The fitted kernel (also set on the GP).
        """
        from mf_agents.gp.fitting import fit_se_kernel

        if (X is None) != (Y is None):
            raise ValueError("give both X and Y, or neither")
        if X is None or Y is None:
            Xf, Yf = self.X, self.Y
        else:
            Xf = as_inputs(X, self.input_dim, "X")
            Yf = as_targets(Y, Xf.shape[0], self.output_dim, "Y")
        if Xf.shape[0] == 0:
            raise ValueError("no data to fit hyperparameters on")
        if self.mean == "constant":
            Yf = Yf - Yf.mean(axis=0)
        elif self.mean != "zero":
            Yf = Yf - float(self.mean)
        kernel = fit_se_kernel(Xf, Yf, init=self.kernel, max_iter=max_iter)
        self.set_kernel(kernel)
        if every is not None:
            self.fit_every = every
            self._fit_max_iter = max_iter
        self._since_fit = 0
        return kernel

    # ----------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        """Data, kernel, options and query sets as numpy arrays and plain values."""
        return {
            "class": "ExactGP",
            "input_dim": self.input_dim,
            "output_dim": self.output_dim,
            "kernel": self.kernel.to_dict(),
            "fit_every": self.fit_every,
            **posterior_state(self._post),
        }

    @classmethod
    def from_state_dict(cls, d: dict[str, Any]) -> ExactGP:
        """Rebuild a GP from `state_dict` (refactorises once; same predictions)."""
        gp = cls(
            d["input_dim"],
            d["output_dim"],
            kernel=SEKernel.from_dict(d["kernel"]),
            fit_every=d["fit_every"],
            **posterior_options(d),
        )
        restore_posterior(gp._post, d)
        return gp
