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
    """Fit an :class:`SEKernel` by maximising the exact marginal likelihood.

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
