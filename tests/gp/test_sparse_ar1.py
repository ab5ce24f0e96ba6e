"""SparseGP convergence to the exact GP, AR1GP recovery of ρ, persistence of both."""

from __future__ import annotations

import itertools
import pickle

import numpy as np
import pytest

from mf_agents.gp import AR1GP, CholeskyError, ExactGP, SEKernel, SparseGP

KERNEL = SEKernel(lengthscale=[0.3, 0.5, 0.7], outputscale=1.7, noise=1e-3)


def _data(n: int, p: int = 1, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, 3))
    cols = [np.sin(6 * X[:, 0]) + X[:, 1], np.cos(4 * X[:, 2]) * X[:, 0]]
    return X, np.stack(cols[:p], axis=1) + 0.03 * rng.normal(size=(n, p))


def test_sparse_approaches_exact_as_fraction_grows() -> None:
    X, Y = _data(300, 2)
    Xs = _data(80, seed=1)[0]
    exact = ExactGP(3, 2, KERNEL)
    exact.add(X, Y)
    me, se = exact.predict(Xs)
    errors = []
    for frac in (0.05, 0.15, 0.25, 0.5, 1.0):
        sp = SparseGP(3, 2, KERNEL, inducing_fraction=frac, refresh_every=10, inducing_tol=0.0)
        qid = sp.register_queries(Xs[:40])
        for i in range(300):
            sp.add(X[i], Y[i])
        sp.extend_queries(qid, Xs[40:])
        m, s = sp.predict(Xs)
        mr, sr = sp.predict_registered(qid)
        np.testing.assert_allclose(mr, m, atol=1e-10)
        np.testing.assert_allclose(sr, s, atol=1e-8)
        errors.append(max(np.abs(m - me).max(), np.abs(s - se).max()))
    assert all(a > b for a, b in itertools.pairwise(errors)), errors
    assert errors[-1] < 1e-4


def test_sparse_incremental_matches_refresh_free_rebuild() -> None:
    X, Y = _data(120)
    Xs = _data(20, seed=2)[0]
    sp = SparseGP(3, 1, KERNEL, refresh_every=50, mean="constant")
    qid = sp.register_queries(Xs)
    for i in range(120):
        sp.add(X[i], Y[i])  # rank-one updates between refreshes
    ref = SparseGP.from_state_dict(sp.state_dict())  # same Z, built in one go
    for a, b in (
        (sp.predict(Xs), ref.predict(Xs)),
        (sp.predict_registered(qid), ref.predict_registered(qid)),
    ):
        np.testing.assert_allclose(a[0], b[0], rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-8, atol=1e-10)
    clone = pickle.loads(pickle.dumps(sp))
    np.testing.assert_allclose(clone.predict(Xs)[0], sp.predict(Xs)[0], rtol=1e-8, atol=1e-10)
    sp.set_targets(2 * sp.Y)
    assert np.all(np.isfinite(sp.predict_registered(qid)[0]))


def test_sparse_bounded_inducing_and_errors() -> None:
    X, Y = _data(200)
    sp = SparseGP(3, 1, KERNEL, inducing_fraction=0.05, min_inducing=10)
    sp.add(X, Y)
    assert 10 <= sp.num_inducing <= 10
    with pytest.raises(ValueError, match="x contains NaN"):
        sp.add([np.nan, 0, 0], 0.0)
    with pytest.raises(ValueError):
        SparseGP(3, 1, SEKernel(0.5, 1.0, 0.0))
    _mean, std = SparseGP(3, 1, KERNEL).predict(X[:3])
    np.testing.assert_allclose(std, np.sqrt(KERNEL.outputscale))


def _two_level(n0: int, n1: int, seed: int = 0):
    rng = np.random.default_rng(seed)

    def f0(x):
        return np.sin(8 * x[:, 0]) + x[:, 0]

    def f1(x):
        return 1.5 * f0(x) + 0.3 * (x[:, 0] - 0.5) ** 2

    X0, X1 = rng.uniform(size=(n0, 1)), rng.uniform(size=(n1, 1))
    return X0, f0(X0) + 0.01 * rng.normal(size=n0), X1, f1(X1) + 0.01 * rng.normal(size=n1), f1


def test_ar1_recovers_rho_and_beats_top_level_only() -> None:
    X0, Y0, X1, Y1, f1 = _two_level(60, 6)
    gp = AR1GP(2, 1, kernels=[SEKernel(0.3, 1.0, 1e-3), SEKernel(0.5, 0.1, 1e-3)], rho=[1.0])
    gp.add(X0, Y0, level=0)
    for x, y in zip(X1, Y1, strict=True):
        gp.add(x, y, level=1)
    _kernels, rho = gp.fit_hyperparameters(max_iter=100)
    assert abs(rho[0] - 1.5) < 0.1
    Xt = np.linspace(0, 1, 200)[:, None]
    rmse_ar1 = np.sqrt(np.mean((gp.predict(Xt, level=1)[0][:, 0] - f1(Xt)) ** 2))
    top = ExactGP(1, 1, SEKernel(0.3, 1.0, 1e-3))
    top.add(X1, Y1)
    top.fit_hyperparameters(max_iter=100)
    rmse_top = np.sqrt(np.mean((top.predict(Xt)[0][:, 0] - f1(Xt)) ** 2))
    assert rmse_ar1 < 0.5 * rmse_top, (rmse_ar1, rmse_top)


def test_ar1_matches_dense_joint_and_round_trips() -> None:
    X0, Y0, X1, Y1, _ = _two_level(40, 10, seed=3)
    kernels = [SEKernel(0.2, 1.0, 1e-3), SEKernel(0.4, 0.2, 2e-3), SEKernel(0.5, 0.1, 1e-3)]
    gp = AR1GP(3, 1, kernels=kernels, rho=[1.3, 0.8])
    Xq = np.linspace(0, 1, 15)[:, None]
    qid = gp.register_queries(Xq, level=2)
    gp.add(X0, Y0, 0)
    gp.add(X1, Y1, 1)
    gp.add(X1[:4], 1.1 * Y1[:4], 2)
    cov = gp._post.cov
    A = gp.X
    K = cov.cross(A, A) + np.diag(cov.noise_var(A))
    Aq = np.hstack([Xq, np.full((15, 1), 2.0)])
    Ks = cov.cross(A, Aq)
    mean = Ks.T @ np.linalg.solve(K, gp.Y)
    var = cov.prior_var(Aq) - np.einsum("ij,ij->j", Ks, np.linalg.solve(K, Ks))
    for m, s in (gp.predict(Xq, level=2), gp.predict_registered(qid)):
        np.testing.assert_allclose(m, mean, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(s, np.sqrt(var), rtol=1e-8, atol=1e-10)
    for clone in (AR1GP.from_state_dict(gp.state_dict()), pickle.loads(pickle.dumps(gp))):
        np.testing.assert_allclose(clone.predict_registered(qid)[0], mean, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(clone.predict(Xq, 0)[1], gp.predict(Xq, 0)[1], atol=1e-10)
    assert gp.n_at(2) == 4


def test_ar1_cholesky_error_keeps_model() -> None:
    kernels = [SEKernel(0.3, 1.0, 0.0), SEKernel(0.3, 0.1, 0.0)]
    gp = AR1GP(2, 1, kernels=kernels, rho=[1.0], jitter=0.0)
    X = np.linspace(0, 1, 5)[:, None]
    gp.add(X, np.sin(X[:, 0]), 0)
    before = gp.predict(X, 1)
    with pytest.raises(CholeskyError):
        gp.add(X[:1], 0.0, 0)
    np.testing.assert_array_equal(gp.predict(X, 1)[0], before[0])
    gp.add(X[:1], 0.1, 1)  # a new level-1 point is fine
    assert gp.n == 6
