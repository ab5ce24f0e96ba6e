"""Hyperparameter fitting by maximum marginal likelihood.

`fit_se_kernel` is GPyTorch's exact marginal likelihood for an SE kernel, optimised as
BoTorch's ``fit_gpytorch_mll`` does, in numpy with closed-form gradients;
`fit_se_kernel_botorch` is the same fit through GPyTorch and BoTorch (the reference).
`fit_ar1` uses torch autograd. Heavy imports happen inside the functions so
``import mf_agents.gp`` stays light.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg
import scipy.special
from numpy.typing import NDArray

from mf_agents.gp.kernel import SEKernel

FloatArray = NDArray[np.float64]


def fit_se_kernel(
    X: FloatArray,
    Y: FloatArray,
    init: SEKernel | None = None,
    max_iter: int = 200,
    min_noise: float = 1e-6,
    lengthscale_bounds: tuple[float, float] | None = None,
    outputscale_bounds: tuple[float, float] | None = None,
    max_noise: float | None = None,
    fit_outputscale: bool = True,
) -> SEKernel:
    """Fit an `SEKernel` by maximising the exact marginal likelihood.

    The objective, parametrisation and optimiser of GPyTorch's ``ExactGP`` with
    ``ScaleKernel(RBFKernel(ard_num_dims=d))``, a zero mean and a ``GaussianLikelihood``
    fitted by ``botorch.fit.fit_gpytorch_mll`` (`fit_se_kernel_botorch`, which the tests
    check it against), written in numpy with the gradient in closed form: the negative log
    marginal likelihood divided by ``n``, over GPyTorch's raw parameters (a bounded parameter
    is ``low + (high - low)·sigmoid(raw)``, an unbounded one ``softplus(raw)`` plus its floor),
    minimised by scipy's L-BFGS-B with ``maxiter = max_iter``. For ``p > 1`` outputs the
    objective is the sum of the ``p`` log marginal likelihoods under one shared kernel. A
    factorisation that fails is retried with GPyTorch's jitters (1e-8, 1e-7, 1e-6).

    Args:
        X: inputs, shape ``(n, d)``.
        Y: targets with the prior mean already removed, shape ``(n, p)``.
        init: starting hyperparameters (default: GPyTorch's defaults, every raw value 0).
        max_iter: L-BFGS-B iterations.
        min_noise: lower bound on the noise variance.
        lengthscale_bounds: ``(low, high)`` for every length scale (default: unbounded). A few
            nearly constant targets otherwise drive the length scale to 1e5 and the noise to
            its floor.
        outputscale_bounds: ``(low, high)`` for the output scale (default: unbounded).
        max_noise: upper bound on the noise variance (default: unbounded).
        fit_outputscale: ``False`` keeps ``init``'s output scale (the prior std, which sets
            what a "known" posterior std means) and fits the length scales and noise only.

    Returns:
        The fitted kernel.

    Raises:
        ValueError: When a bound is not positive or ``low > high`` (an ``init`` outside the
            bounds starts at the nearest bound), or on ``fit_outputscale=False`` without
            ``init``.
        FitError: When the covariance cannot be factorised even at the start.
    """
    import scipy.optimize

    X = np.asarray(X, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    if Y.ndim == 1:
        Y = Y[:, None]
    n, d = X.shape
    p = Y.shape[1]
    ls_t = _transform("lengthscale_bounds", lengthscale_bounds, 0.0)
    os_t = _transform("outputscale_bounds", outputscale_bounds, 0.0)
    noise_t = _transform(
        "noise bounds", None if max_noise is None else (min_noise, max_noise), min_noise
    )
    if not fit_outputscale and init is None:
        raise ValueError("fit_outputscale=False needs init (whose output scale is kept)")
    if init is None:
        raw_ls, raw_os, raw_noise = np.zeros(d), 0.0, 0.0
    else:
        raw_ls = ls_t.inverse(_inside(init.lengthscales(d), lengthscale_bounds))
        raw_os = float(os_t.inverse(_inside(np.array([init.outputscale]), outputscale_bounds))[0])
        noise = max(init.noise, 2 * min_noise)
        if max_noise is not None:
            noise = min(noise, 0.9 * max_noise)
        raw_noise = float(noise_t.inverse(np.array([noise]))[0])
    kept_os = None if fit_outputscale else float(init.outputscale)  # type: ignore[union-attr]
    Xc = X - X.mean(axis=0)  # differences are what matter; centred, the expansions below
    Xc2 = Xc**2  # lose no precision to a large offset

    def unpack(theta: FloatArray) -> tuple[FloatArray, float, float]:
        ls = ls_t.forward(theta[:d])
        os_ = kept_os if kept_os is not None else float(os_t.forward(theta[d : d + 1])[0])
        nz = float(noise_t.forward(theta[-1:])[0])
        return ls, os_, nz

    def objective(theta: FloatArray) -> tuple[float, FloatArray]:
        with np.errstate(all="ignore"):
            value, grad = evaluate(theta)
        if not (np.isfinite(value) and np.all(np.isfinite(grad))):
            # a step to a degenerate kernel (a length scale underflowing to 0, an overflow):
            # report it as a failed factorisation, so L-BFGS-B backs off
            return _FAILED, np.zeros_like(theta)
        return value, grad

    def evaluate(theta: FloatArray) -> tuple[float, FloatArray]:
        ls, os_, nz = unpack(theta)
        if not (np.all(ls > 0.0) and np.isfinite(os_) and os_ > 0.0 and np.isfinite(nz)):
            return _FAILED, np.zeros_like(theta)
        Z = Xc / ls
        zz = np.einsum("ij,ij->i", Z, Z)
        sq = np.maximum(zz[:, None] + zz[None, :] - 2.0 * (Z @ Z.T), 0.0)
        Kse = np.exp(-0.5 * sq) * os_
        K = Kse + nz * np.eye(n)
        try:
            L = _cholesky(K)
        except FitError:
            return _FAILED, np.zeros_like(theta)
        A = scipy.linalg.cho_solve((L, True), Y, check_finite=False)
        logdet = 2.0 * np.log(np.diag(L)).sum()
        value = 0.5 * (np.einsum("ij,ij->", Y, A) + p * logdet + n * p * np.log(2 * np.pi)) / n
        Kinv = scipy.linalg.cho_solve((L, True), np.eye(n), check_finite=False)
        W = 0.5 * (p * Kinv - A @ A.T) / n  # d value / d K
        WK = W * Kse
        # Σ_ik WK_ik (x_ij - x_kj)² per dimension j, without the (d, n, n) differences
        spread = 2.0 * (Xc2.T @ WK.sum(axis=1)) - 2.0 * np.einsum("ij,ij->j", Xc, WK @ Xc)
        grad = np.empty_like(theta)
        grad[:d] = spread / ls**3 * ls_t.slope(theta[:d])
        if kept_os is None:
            grad[d] = WK.sum() / os_ * os_t.slope(theta[d : d + 1])[0]
        grad[-1] = np.trace(W) * noise_t.slope(theta[-1:])[0]
        return float(value), grad

    parts = [raw_ls] + ([np.array([raw_os])] if kept_os is None else []) + [np.array([raw_noise])]
    theta0 = np.concatenate(parts)
    if objective(theta0)[0] == _FAILED:
        raise FitError(f"the covariance of the {n} fitting samples cannot be factorised")
    res = scipy.optimize.minimize(
        objective, theta0, jac=True, method="L-BFGS-B", options={"maxiter": max_iter}
    )
    ls, os_, nz = unpack(res.x)
    if not (np.all(np.isfinite(ls)) and np.all(ls > 0.0) and np.isfinite(nz) and os_ > 0.0):
        raise FitError(f"the fit ended at a degenerate kernel (length scales {ls}, noise {nz})")
    return SEKernel(lengthscale=ls.copy(), outputscale=os_, noise=nz)


class FitError(RuntimeError):
    """A marginal-likelihood fit that could not start: the covariance is not factorisable."""


_FAILED = 1e25  # the objective where the covariance cannot be factorised (steers L-BFGS-B away)


def _cholesky(K: FloatArray) -> FloatArray:
    """Lower Cholesky factor of ``K``, retried with GPyTorch's jitters (1e-8, 1e-7, 1e-6)."""
    for jitter in (0.0, 1e-8, 1e-7, 1e-6):
        M = K if jitter == 0.0 else K + jitter * np.eye(K.shape[0])
        try:
            L: FloatArray = scipy.linalg.cholesky(M, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            continue
        if np.all(np.isfinite(L)):
            return L
    raise FitError("covariance not positive definite")


def _inside(values: Any, bounds: tuple[float, float] | None) -> Any:
    """``values`` moved just inside ``bounds`` (an interval constraint cannot start on its
    edge)."""
    if bounds is None:
        return values
    return np.clip(values, bounds[0] * (1 + 1e-3), bounds[1] * (1 - 1e-3))


class _Transform:
    """GPyTorch's constraint transforms: ``Interval(low, high)``, ``low + (high - low)·
    sigmoid(raw)``, or ``GreaterThan(floor)``, ``softplus(raw) + floor``."""

    def __init__(self, bounds: tuple[float, float] | None, floor: float) -> None:
        self.bounds, self.floor = bounds, float(floor)

    def forward(self, raw: FloatArray) -> FloatArray:
        if self.bounds is None:
            return np.logaddexp(0.0, raw) + self.floor
        low, high = self.bounds
        return low + (high - low) * scipy.special.expit(raw)

    def slope(self, raw: FloatArray) -> FloatArray:
        """``d forward / d raw``."""
        s = scipy.special.expit(raw)
        if self.bounds is None:
            return s
        low, high = self.bounds
        return (high - low) * s * (1.0 - s)

    def inverse(self, value: Any) -> FloatArray:
        v = np.asarray(value, dtype=np.float64)
        if self.bounds is None:
            x = v - self.floor
            return x + np.log(-np.expm1(-x))
        low, high = self.bounds
        return scipy.special.logit((v - low) / (high - low))


def _transform(name: str, bounds: tuple[float, float] | None, floor: float) -> _Transform:
    if bounds is None:
        return _Transform(None, floor)
    low, high = (float(b) for b in bounds)
    if not (0.0 < low <= high < np.inf):
        raise ValueError(f"{name} must be (low, high) with 0 < low <= high, got {bounds}")
    return _Transform((low, high), 0.0)


def fit_se_kernel_botorch(
    X: FloatArray,
    Y: FloatArray,
    init: SEKernel | None = None,
    max_iter: int = 200,
    min_noise: float = 1e-6,
    lengthscale_bounds: tuple[float, float] | None = None,
    outputscale_bounds: tuple[float, float] | None = None,
    max_noise: float | None = None,
    fit_outputscale: bool = True,
) -> SEKernel:
    """`fit_se_kernel` done by GPyTorch and BoTorch: the reference it is checked against.

    Same arguments, bounds, starting point and objective as `fit_se_kernel`, about 6 times
    slower (autograd through a GPyTorch model at every evaluation; the first call also imports
    BoTorch). A GPyTorch ``ExactGP`` with ``ScaleKernel(RBFKernel(ard_num_dims=d))``, a zero
    mean and a ``GaussianLikelihood`` is optimised with ``botorch.fit.fit_gpytorch_mll``
    (scipy L-BFGS-B), in float64 with exact Cholesky solves. For ``p > 1`` outputs the
    training targets form a batch of ``p`` independent GPs whose kernel and likelihood are
    *not* batched, so the objective is the sum of the ``p`` log marginal likelihoods under
    one shared kernel.

    Args:
        X: inputs, shape ``(n, d)``.
        Y: targets with the prior mean already removed, shape ``(n, p)``.
        init: starting hyperparameters (default: GPyTorch's defaults).
        max_iter: L-BFGS-B iterations.
        min_noise: lower bound on the noise variance.
        lengthscale_bounds: ``(low, high)`` for every length scale (default: unbounded). A few
            nearly constant targets otherwise drive the length scale to 1e5 and the noise to
            its floor.
        outputscale_bounds: ``(low, high)`` for the output scale (default: unbounded).
        max_noise: upper bound on the noise variance (default: unbounded).
        fit_outputscale: ``False`` keeps ``init``'s output scale (the prior std, which sets
            what a "known" posterior std means) and fits the length scales and noise only.

    Returns:
        The fitted kernel.

    Raises:
        ValueError: When a bound is not positive or ``low > high`` (an ``init`` outside the
            bounds starts at the nearest bound).
        botorch.exceptions.ModelFittingError: When every optimisation attempt failed.
    """
    import gpytorch
    import torch
    from botorch.fit import fit_gpytorch_mll

    n, d = X.shape
    p = Y.shape[1]
    tx = torch.as_tensor(X, dtype=torch.float64)
    ty = torch.as_tensor(Y.T.copy(), dtype=torch.float64)  # (p, n)
    if p > 1:
        tx = tx.expand(p, n, d)
    else:
        ty = ty[0]

    def interval(name: str, bounds: tuple[float, float] | None) -> Any:
        if bounds is None:
            return None
        low, high = (float(b) for b in bounds)
        if not (0.0 < low <= high < np.inf):
            raise ValueError(f"{name} must be (low, high) with 0 < low <= high, got {bounds}")
        return gpytorch.constraints.Interval(low, high)

    ls_constraint = interval("lengthscale_bounds", lengthscale_bounds)
    os_constraint = interval("outputscale_bounds", outputscale_bounds)
    if max_noise is None:
        noise_constraint: Any = gpytorch.constraints.GreaterThan(min_noise)
    else:
        noise_constraint = interval("noise bounds", (min_noise, max_noise))

    def inside(values: Any, bounds: tuple[float, float] | None) -> Any:
        # an interval constraint cannot start on its edge: start just inside it
        if bounds is None:
            return values
        return np.clip(values, bounds[0] * (1 + 1e-3), bounds[1] * (1 - 1e-3))

    class _Model(gpytorch.models.ExactGP):
        def __init__(self, train_x: Any, train_y: Any, likelihood: Any) -> None:
            super().__init__(train_x, train_y, likelihood)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=d, lengthscale_constraint=ls_constraint),
                outputscale_constraint=os_constraint,
            )

        def transform_inputs(self, X: Any, input_transform: Any = None) -> Any:
            return X  # BoTorch's loss closure calls this; we use no input transforms

        def forward(self, x: Any) -> Any:
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(x), self.covar_module(x)
            )

    likelihood = gpytorch.likelihoods.GaussianLikelihood(noise_constraint=noise_constraint).double()
    model = _Model(tx, ty, likelihood).double()
    if init is not None:
        model.covar_module.base_kernel.lengthscale = torch.as_tensor(
            inside(init.lengthscales(d), lengthscale_bounds), dtype=torch.float64
        )
        model.covar_module.outputscale = torch.tensor(
            float(inside(init.outputscale, outputscale_bounds)), dtype=torch.float64
        )
        noise = max(init.noise, 2 * min_noise)
        if max_noise is not None:
            noise = min(noise, 0.9 * max_noise)
        likelihood.noise = torch.tensor(noise, dtype=torch.float64)
    if not fit_outputscale:
        if init is None:
            raise ValueError("fit_outputscale=False needs init (whose output scale is kept)")
        model.covar_module.raw_outputscale.requires_grad_(False)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    with (
        gpytorch.settings.max_cholesky_size(10**7),
        gpytorch.settings.fast_computations(False, False, False),
    ):
        fit_gpytorch_mll(mll, optimizer_kwargs={"options": {"maxiter": max_iter}})
    ls = model.covar_module.base_kernel.lengthscale.detach().numpy().reshape(-1)
    return SEKernel(
        lengthscale=ls.copy(),
        outputscale=(
            float(model.covar_module.outputscale.detach())
            if fit_outputscale or init is None
            else init.outputscale
        ),
        noise=float(likelihood.noise.detach().reshape(-1)[0]),
    )


def fit_ar1(
    X: FloatArray,
    Y: FloatArray,
    kernels: list[SEKernel],
    rho: FloatArray,
    max_iter: int = 200,
    min_noise: float = 1e-6,
) -> tuple[list[SEKernel], FloatArray]:
    """Fit an AR1 cross-fidelity GP by maximising its exact joint marginal likelihood.

    The joint covariance of [`AR1Covariance`][mf_agents.gp.ar1.AR1Covariance] is written in torch
    (float64); log length scales, log output scales, log noises (one per level) and ``ρ`` are
    optimised with scipy's L-BFGS-B on torch autograd gradients. For ``p > 1`` outputs the
    objective is the sum of their log-likelihoods.

    Args:
        X: inputs with the level as last column, shape ``(N, d + 1)``.
        Y: targets with the prior mean removed, shape ``(N, p)``.
        kernels: starting per-level kernels.
        rho: starting ``ρ``, shape ``(L - 1,)``.
        max_iter: L-BFGS-B iterations.
        min_noise: noise floor added to the fitted noise variances.

    Returns:
        ``(kernels, rho)``.
    """
    import scipy.optimize
    import torch

    L = len(kernels)
    d = X.shape[1] - 1
    tx = torch.as_tensor(X[:, :-1], dtype=torch.float64)
    lev = torch.as_tensor(X[:, -1].astype(np.int64))
    ty = torch.as_tensor(Y, dtype=torch.float64)
    N, p = ty.shape
    x0 = np.concatenate(
        [
            np.log(np.concatenate([k.lengthscales(d) for k in kernels])),
            np.log([k.outputscale for k in kernels]),
            np.log([max(k.noise, 2 * min_noise) - min_noise for k in kernels]),
            np.asarray(rho, dtype=np.float64),
        ]
    )

    def unpack(t: Any) -> tuple[Any, Any, Any, Any]:
        ls = t[: L * d].reshape(L, d).exp()
        os_ = t[L * d : L * d + L].exp()
        nz = t[L * d + L : L * d + 2 * L].exp() + min_noise
        r = t[L * d + 2 * L :]
        return ls, os_, nz, r

    def nll(t: Any) -> Any:
        ls, os_, nz, r = unpack(t)
        rows = []
        for i in range(L):
            row = [torch.ones((), dtype=torch.float64)]
            for l_ in range(i - 1, -1, -1):
                row.insert(0, row[0] * r[l_])
            rows.append(torch.stack(row + [torch.zeros((), dtype=torch.float64)] * (L - i - 1)))
        C = torch.stack(rows)  # (L, L)
        K = torch.zeros((N, N), dtype=torch.float64)
        for l_ in range(L):
            z = tx / ls[l_]
            sq = torch.cdist(z, z).pow(2)
            c = C[lev, l_]
            K = K + torch.outer(c, c) * os_[l_] * torch.exp(-0.5 * sq)
        K = K + torch.diag(nz[lev])
        Lc = torch.linalg.cholesky(K)
        a = torch.cholesky_solve(ty, Lc)
        return 0.5 * (ty * a).sum() + p * torch.log(torch.diagonal(Lc)).sum()

    def fun(x: FloatArray) -> tuple[float, FloatArray]:
        t = torch.as_tensor(x, dtype=torch.float64).requires_grad_(True)
        try:
            v = nll(t)
        except RuntimeError:  # not positive definite: steer the optimiser away
            return 1e25, np.zeros_like(x)
        v.backward()
        assert t.grad is not None
        return float(v.detach()), t.grad.numpy().copy()

    bounds = [(-7.0, 7.0)] * (L * d + 2 * L) + [(-10.0, 10.0)] * (L - 1)
    res = scipy.optimize.minimize(
        fun, x0, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": max_iter}
    )
    ls, os_, nz, r = (v.numpy() for v in unpack(torch.as_tensor(res.x)))
    fitted = [
        SEKernel(lengthscale=ls[i].copy(), outputscale=float(os_[i]), noise=float(nz[i]))
        for i in range(L)
    ]
    return fitted, np.asarray(r, dtype=np.float64).copy()
