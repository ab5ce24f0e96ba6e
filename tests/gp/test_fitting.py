"""The numpy marginal-likelihood fit against GPyTorch + BoTorch on the same problem."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mf_agents.gp import SEKernel
from mf_agents.gp.fitting import FitError, fit_se_kernel, fit_se_kernel_botorch


def _data(n: int, d: int, p: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(0.0, 10.0, (n, d))
    Y = np.sin(X[:, :1]) + 0.5 * np.cos(0.7 * X[:, -1:]) + 0.1 * rng.standard_normal((n, p))
    return X, Y


CASES = [
    # GP-VI-MFRL's transition fit: fixed output scale, bounded length scales and noise
    (
        (120, 2, 2),
        dict(
            init=SEKernel(1.0, 1.0, 1e-2),
            max_iter=50,
            min_noise=1e-4,
            lengthscale_bounds=(0.5, 10.0),
            max_noise=4.0,
            fit_outputscale=False,
        ),
    ),
    # the GPs' own refit: everything free, from a given start
    ((80, 3, 1), dict(init=SEKernel([1.0, 2.0, 0.5], 2.0, 0.1))),
    # GPyTorch's defaults, a bounded output scale
    ((60, 2, 1), dict(outputscale_bounds=(0.1, 5.0))),
]


@pytest.mark.parametrize(("shape", "options"), CASES)
def test_matches_botorch(shape: tuple[int, int, int], options: dict) -> None:
    X, Y = _data(*shape, seed=shape[0])
    ours = fit_se_kernel(X, Y, **options)
    ref = fit_se_kernel_botorch(X, Y, **options)
    d = shape[1]
    # the same optimum: length scales that matter agree closely; a length scale the data
    # cannot see (flat direction, ~1e4) only roughly
    ls, ls_ref = ours.lengthscales(d), ref.lengthscales(d)
    seen = ls_ref < 50.0
    np.testing.assert_allclose(ls[seen], ls_ref[seen], rtol=1e-3)
    np.testing.assert_allclose(ls[~seen], ls_ref[~seen], rtol=0.2)
    assert ours.outputscale == pytest.approx(ref.outputscale, rel=1e-3)
    assert ours.noise == pytest.approx(ref.noise, rel=1e-3)


def test_fit_improves_the_likelihood_and_keeps_bounds() -> None:
    X, Y = _data(100, 2, 1, seed=1)
    init = SEKernel(5.0, 1.0, 0.5)
    fitted = fit_se_kernel(
        X, Y, init=init, lengthscale_bounds=(0.5, 3.0), max_noise=1.0, fit_outputscale=False
    )
    assert np.all((fitted.lengthscales(2) >= 0.5) & (fitted.lengthscales(2) <= 3.0))
    assert 1e-6 <= fitted.noise <= 1.0 and fitted.outputscale == 1.0

    def nll(k: SEKernel) -> float:
        K = k(X, X) + k.noise * np.eye(len(X))
        L = np.linalg.cholesky(K)
        a = np.linalg.solve(L, Y)
        return float(0.5 * (a * a).sum() + np.log(np.diag(L)).sum())

    assert nll(fitted) < nll(init) - 1.0


def test_bad_options_are_named() -> None:
    X, Y = _data(20, 2, 1, seed=2)
    with pytest.raises(ValueError, match="lengthscale_bounds"):
        fit_se_kernel(X, Y, lengthscale_bounds=(2.0, 1.0))
    with pytest.raises(ValueError, match="outputscale_bounds"):
        fit_se_kernel(X, Y, outputscale_bounds=(0.0, 1.0))
    with pytest.raises(ValueError, match="fit_outputscale=False needs init"):
        fit_se_kernel(X, Y, fit_outputscale=False)


def test_unfactorisable_start_raises_fit_error() -> None:
    X = np.zeros((5, 2))  # five copies of one input: singular without noise
    Y = np.arange(5.0)[:, None]
    with pytest.raises(FitError, match="cannot be factorised"):
        fit_se_kernel(X, Y, init=SEKernel(1.0, 1e20, 1e-12), min_noise=1e-12)
    assert issubclass(FitError, RuntimeError)  # the callers' except RuntimeError catches it


def test_awkward_scales_give_a_finite_kernel_without_warnings() -> None:
    """Inputs, targets and starts from 1e-3 to 1e3: a line-search step to a degenerate kernel
    (a length scale underflowing to 0) is backed off from, never a NaN kernel or a warning."""
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(40):
            n, d = int(rng.integers(5, 60)), int(rng.integers(1, 8))
            X = rng.standard_normal((n, d)) * rng.choice([1e-3, 1.0, 1e3])
            Y = rng.standard_normal((n, 1)) * rng.choice([1e-3, 1.0, 1e3])
            init = SEKernel(
                float(rng.choice([1e-3, 1.0, 1e3])),
                float(rng.choice([1e-2, 1.0, 1e2])),
                float(rng.choice([1e-6, 1e-2, 1.0])),
            )
            k = fit_se_kernel(X, Y, init=init, max_iter=30)
            assert np.all(np.isfinite(k.lengthscales(d))) and np.all(k.lengthscales(d) > 0)
            assert np.isfinite(k.noise) and np.isfinite(k.outputscale)
