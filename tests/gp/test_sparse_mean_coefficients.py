"""SparseGP.mean_coefficients: the mean as ``c + K(x, Z) α`` (what GPQ's factored cache reads)."""

from __future__ import annotations

import numpy as np
import pytest

from mf_agents.gp import SEKernel, SparseGP


@pytest.mark.parametrize("mean", ["zero", "constant", 3.0])
def test_mean_coefficients_reproduce_the_posterior_mean(mean: str | float) -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(300, 5))
    Y = np.column_stack([np.sin(X).sum(1), X[:, 0] ** 2]) + 0.1 * rng.normal(size=(300, 2))
    kernel = SEKernel(1.2, 2.0, 0.05)
    gp = SparseGP(5, 2, kernel=kernel, inducing_fraction=0.1, mean=mean)
    c, alpha = gp.mean_coefficients()
    assert alpha.shape == (0, 2)  # no data: the prior mean
    for x, y in zip(X, Y, strict=True):
        gp.add(x, y)
    c, alpha = gp.mean_coefficients()
    assert alpha.shape == (gp.num_inducing, 2) and gp.num_inducing > 5
    Xq = rng.normal(size=(40, 5))
    mean_q, _ = gp.predict(Xq)
    np.testing.assert_allclose(c + kernel(Xq, gp.Z) @ alpha, mean_q, rtol=1e-9, atol=1e-9)


def test_max_inducing_caps_u_with_the_fraction_asking_for_more() -> None:
    rng = np.random.default_rng(1)
    gp = SparseGP(20, 1, kernel=SEKernel(0.5, 1.0, 0.01), inducing_fraction=0.5, max_inducing=9)
    gp.add(rng.normal(size=(200, 20)), rng.normal(size=200))
    assert gp.target_inducing() == 9 and gp.num_inducing == 9
    with pytest.raises(ValueError, match="max_inducing"):
        SparseGP(3, max_inducing=0)


def test_update_targets_equals_set_targets_and_checks_its_indices() -> None:
    rng = np.random.default_rng(2)
    X, y = rng.normal(size=(150, 4)), rng.normal(size=150)
    a = SparseGP(4, 1, kernel=SEKernel(1.0, 1.0, 0.1), inducing_fraction=0.2, mean="constant")
    b = SparseGP(4, 1, kernel=SEKernel(1.0, 1.0, 0.1), inducing_fraction=0.2, mean="constant")
    a.add(X, y)
    b.add(X, y)
    new = y.copy()
    new[[3, 77, 149]] = [5.0, -2.0, 0.5]
    a.set_targets(new)
    b.mean_coefficients()  # cached coefficients must not survive the update
    b.update_targets([3, 77, 149], [5.0, -2.0, 0.5])
    np.testing.assert_array_equal(b.Y[:, 0], new)
    Xq = rng.normal(size=(20, 4))
    np.testing.assert_allclose(b.predict(Xq)[0], a.predict(Xq)[0], rtol=1e-10, atol=1e-12)
    c, alpha = b.mean_coefficients()
    np.testing.assert_allclose(c + SEKernel(1.0, 1.0, 0.1)(Xq, b.Z) @ alpha, a.predict(Xq)[0])
    with pytest.raises(ValueError, match="idx"):
        b.update_targets([150], [1.0])
    with pytest.raises(ValueError):
        b.update_targets([1, 2], [1.0])
