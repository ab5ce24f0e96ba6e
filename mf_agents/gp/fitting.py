"""Hyperparameter fitting by maximum marginal likelihood (GPyTorch + BoTorch, torch).

Heavy imports happen inside the functions so ``import mf_agents.gp`` stays light.
"""

from __future__ import annotations

from typing import Any

import numpy as np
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

    A GPyTorch ``ExactGP`` with ``ScaleKernel(RBFKernel(ard_num_dims=d))``, a zero mean and a
    ``GaussianLikelihood`` is optimised with ``botorch.fit.fit_gpytorch_mll`` (scipy L-BFGS-B),
    in float64 with exact Cholesky solves. For ``p > 1`` outputs the training targets form a
    batch of ``p`` independent GPs whose kernel and likelihood are *not* batched, so the
    objective is the sum of the ``p`` log marginal likelihoods under one shared kernel.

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
