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

    Returns:
        The fitted kernel.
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

    class _Model(gpytorch.models.ExactGP):
        def __init__(self, train_x: Any, train_y: Any, likelihood: Any) -> None:
            super().__init__(train_x, train_y, likelihood)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=d)
            )

        def transform_inputs(self, X: Any, input_transform: Any = None) -> Any:
            return X  # BoTorch's loss closure calls this; we use no input transforms

        def forward(self, x: Any) -> Any:
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(x), self.covar_module(x)
            )

    likelihood = gpytorch.likelihoods.GaussianLikelihood(
        noise_constraint=gpytorch.constraints.GreaterThan(min_noise)
    ).double()
    model = _Model(tx, ty, likelihood).double()
    if init is not None:
        model.covar_module.base_kernel.lengthscale = torch.as_tensor(
            init.lengthscales(d), dtype=torch.float64
        )
        model.covar_module.outputscale = torch.tensor(init.outputscale, dtype=torch.float64)
        likelihood.noise = torch.tensor(max(init.noise, 2 * min_noise), dtype=torch.float64)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    with (
        gpytorch.settings.max_cholesky_size(10**7),
        gpytorch.settings.fast_computations(False, False, False),
    ):
        fit_gpytorch_mll(mll, optimizer_kwargs={"options": {"maxiter": max_iter}})
    ls = model.covar_module.base_kernel.lengthscale.detach().numpy().reshape(-1)
    return SEKernel(
        lengthscale=ls.copy(),
        outputscale=float(model.covar_module.outputscale.detach()),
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
