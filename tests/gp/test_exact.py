"""ExactGP against dense numpy and scikit-learn, incremental updates, errors, persistence."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from mf_agents.gp import CholeskyError, ExactGP, SEKernel

KERNEL = SEKernel(lengthscale=[0.3, 0.5, 0.7], outputscale=1.7, noise=1e-3)


def _data(n: int, p: int = 1, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, 3))
    cols = [np.sin(6 * X[:, 0]) + X[:, 1], np.cos(4 * X[:, 2]) * X[:, 0], X.sum(1) ** 2]
    Y = np.stack(cols[:p], axis=1) + 0.03 * rng.normal(size=(n, p))
    return X, Y


def _dense(kernel: SEKernel, X, Y, Xs, c=0.0):
    K = kernel(X, X) + kernel.noise * np.eye(len(X))
    Ks = kernel(X, Xs)
    mean = c + Ks.T @ np.linalg.solve(K, Y - c)
    var = kernel.outputscale - np.einsum("ij,ij->j", Ks, np.linalg.solve(K, Ks))
    return mean, np.sqrt(var)


def _sklearn(kernel: SEKernel, X, Y, Xs):
    # imported here, not at collection: about 1.6 s in every pytest-xdist worker otherwise
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    k = ConstantKernel(kernel.outputscale, "fixed") * RBF(kernel.lengthscales(3), "fixed")
    reg = GaussianProcessRegressor(k, alpha=kernel.noise, optimizer=None, normalize_y=False)
    reg.fit(X, Y)
    mean, std = reg.predict(Xs, return_std=True)
    return mean.reshape(len(Xs), -1), std.reshape(len(Xs), -1)[:, 0]


def _close(a, b, rtol=1e-8):
    scale = max(np.abs(b).max(), 1e-12)
    assert np.abs(a - b).max() <= rtol * scale, np.abs(a - b).max() / scale


@pytest.mark.parametrize("p", [1, 3])
def test_incremental_matches_dense_and_sklearn(p: int) -> None:
    X, Y = _data(400, p)
    Xs = _data(60, 1, seed=1)[0]
    gp = ExactGP(3, p, KERNEL, refresh_every=None)
    qid = gp.register_queries(Xs[:30])
    for i in range(300):  # one by one
        gp.add(X[i], Y[i])
    gp.extend_queries(qid, Xs[30:])
    gp.add(X[300:], Y[300:])  # a batch
    assert gp.n == 400 and gp.X.shape == (400, 3) and gp.Y.shape == (400, p)
    ref_m, ref_s = _dense(KERNEL, X, Y, Xs)
    sk_m, sk_s = _sklearn(KERNEL, X, Y, Xs)
    _close(ref_m, sk_m, 1e-7)
    for mean, std in (gp.predict(Xs), gp.predict_registered(qid)):
        assert mean.shape == (60, p) and std.shape == (60,)
        _close(mean, ref_m)
        _close(std, ref_s)
        _close(mean, sk_m, 1e-7)
        _close(std, sk_s, 1e-7)


def test_set_targets_and_constant_mean() -> None:
    X, Y = _data(250, 2)
    Xs = _data(40, 1, seed=2)[0]
    gp = ExactGP(3, 2, KERNEL, mean="constant")
    qid = gp.register_queries(Xs)
    for i in range(250):
        gp.add(X[i], Y[i])
    Y2 = 3.0 * Y[:, ::-1] + 1.0
    gp.set_targets(Y2)
    ref_m, ref_s = _dense(KERNEL, X, Y2, Xs, c=Y2.mean(0))
    for mean, std in (gp.predict(Xs), gp.predict_registered(qid)):
        _close(mean, ref_m)
        _close(std, ref_s)


def test_refresh_and_float_mean() -> None:
    X, Y = _data(120)
    Xs = _data(20, seed=3)[0]
    gp = ExactGP(3, 1, KERNEL, mean=0.5, refresh_every=25)
    qid = gp.register_queries(Xs)
    for i in range(120):
        gp.add(X[i], Y[i, 0])
    ref_m, ref_s = _dense(KERNEL, X, Y, Xs, c=0.5)
    _close(gp.predict_registered(qid)[0], ref_m)
    _close(gp.predict_registered(qid)[1], ref_s)


def test_empty_gp_is_prior() -> None:
    gp = ExactGP(3, 2, KERNEL, mean=1.0)
    mean, std = gp.predict(np.zeros((4, 3)))
    np.testing.assert_allclose(mean, 1.0)
    np.testing.assert_allclose(std, np.sqrt(KERNEL.outputscale))
    qid = gp.register_queries(np.zeros((2, 3)))
    np.testing.assert_allclose(gp.predict_registered(qid)[1], np.sqrt(KERNEL.outputscale))


def test_fit_hyperparameters_then_matches_dense() -> None:
    X, Y = _data(150, 2)
    Xs = _data(30, seed=4)[0]
    gp = ExactGP(3, 2, SEKernel(1.0, 1.0, 0.1))
    qid = gp.register_queries(Xs)
    gp.add(X, Y)
    k = gp.fit_hyperparameters(max_iter=50)
    assert gp.kernel is k and k.noise < 0.05
    ref_m, ref_s = _dense(k, X, Y, Xs)
    for mean, std in (gp.predict(Xs), gp.predict_registered(qid)):
        _close(mean, ref_m)
        _close(std, ref_s)


def test_fit_every_refits_automatically() -> None:
    X, Y = _data(40)
    gp = ExactGP(3, 1, SEKernel(1.0, 1.0, 0.1), fit_every=20)
    for i in range(40):
        gp.add(X[i], Y[i])
    assert gp.kernel.noise < 0.1


def test_duplicates_with_noise_and_with_zero_noise() -> None:
    X, Y = _data(30)
    gp = ExactGP(3, 1, KERNEL)
    gp.add(X, Y)
    gp.add(X[:5], Y[:5])  # duplicates: fine with noise > 0
    assert gp.n == 35
    gp0 = ExactGP(3, 1, SEKernel([0.3, 0.5, 0.7], 1.7, 0.0))
    gp0.add(X, Y)
    gp0.add(X[0], Y[0])  # escalates jitter
    assert gp0._post.jitters[-1] > 0
    assert np.all(np.isfinite(gp0.predict(X)[0]))


def test_cholesky_error_leaves_gp_usable() -> None:
    X, Y = _data(30)
    Xs = _data(10, seed=5)[0]
    gp = ExactGP(3, 1, SEKernel([0.3, 0.5, 0.7], 1.7, 0.0), jitter=0.0)
    qid = gp.register_queries(Xs)
    gp.add(X, Y)
    before = gp.predict(Xs), gp.predict_registered(qid)
    with pytest.raises(CholeskyError, match=r"sample 30 \(n=31\).*last jitter tried 0"):
        gp.add(X[3], Y[3])
    with pytest.raises(CholeskyError):
        gp.add(np.vstack([_data(3, seed=9)[0], X[:2]]), np.zeros(5))  # batch with duplicates
    assert gp.n == 30
    after = gp.predict(Xs), gp.predict_registered(qid)
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(b[0], a[0])
        np.testing.assert_array_equal(b[1], a[1])
    gp.add(Xs[0] + 0.01, 0.0)
    assert gp.n == 31


def test_max_jitter_tiny_raises() -> None:
    X, Y = _data(20)
    gp = ExactGP(3, 1, SEKernel(0.5, 1.0, 0.0), jitter=1e-12, max_jitter=1e-11)
    gp.add(X, Y)
    with pytest.raises(CholeskyError, match="last jitter tried 1e-11"):
        gp.add(X[0], Y[0])
    assert gp.n == 20


def test_nan_and_shape_errors() -> None:
    gp = ExactGP(3, 2, KERNEL)
    with pytest.raises(ValueError, match="x contains NaN"):
        gp.add([0.0, np.nan, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="y contains NaN"):
        gp.add([0.0, 0.0, 1.0], [np.nan, 0.0])
    with pytest.raises(ValueError, match="shape"):
        gp.add([0.0, 1.0], [0.0, 0.0])
    assert gp.n == 0


def test_set_kernel_failure_keeps_old_kernel() -> None:
    X, Y = _data(20)
    gp = ExactGP(3, 1, KERNEL, jitter=0.0)
    gp.add(np.vstack([X, X[:1]]), np.vstack([Y, Y[:1]]))
    before = gp.predict(X)
    with pytest.raises(CholeskyError):
        gp.set_kernel(SEKernel(0.5, 1.0, 0.0))
    assert gp.kernel is KERNEL
    np.testing.assert_allclose(gp.predict(X)[0], before[0], rtol=1e-10)


@pytest.mark.parametrize(
    ("kernel", "rtol"), [(SEKernel(0.4, 1.0, 1e-4), 1e-9), (SEKernel(0.1, 1.0, 0.0), 1e-6)]
)
def test_state_dict_and_pickle_round_trip(kernel: SEKernel, rtol: float) -> None:
    X, Y = _data(300, 2)
    Xs = _data(25, seed=6)[0]
    gp = ExactGP(3, 2, kernel, mean="constant")
    qid = gp.register_queries(Xs)
    for i in range(300):
        gp.add(X[i], Y[i])
    gp.add(X[0], Y[0])  # a duplicate: needs jitter when noise == 0
    for clone in (ExactGP.from_state_dict(gp.state_dict()), pickle.loads(pickle.dumps(gp))):
        assert clone.n == gp.n
        np.testing.assert_array_equal(clone._post.jitters, gp._post.jitters)
        pairs = (
            (clone.predict(Xs), gp.predict(Xs)),
            (clone.predict_registered(qid), gp.predict_registered(qid)),
        )
        for a, b in pairs:
            np.testing.assert_allclose(a[0], b[0], rtol=rtol, atol=rtol)
            np.testing.assert_allclose(a[1], b[1], rtol=rtol, atol=rtol)
        clone.add(Xs[0], Y[0])
    d = gp.state_dict()
    assert all(
        isinstance(v, np.ndarray | int | float | str | list | dict | None) for v in d.values()
    )


def test_memory_is_panelled() -> None:
    X, Y = _data(1000)
    gp = ExactGP(3, 1, KERNEL)
    gp.add(X, Y)
    assert gp._post.factor.nbytes < 0.7 * 1000**2 * 8


@pytest.mark.parametrize("mean", ["zero", "constant", 2.5])
def test_weights_are_the_dense_representer_weights(mean: str | float) -> None:
    rng = np.random.default_rng(4)
    kernel = SEKernel([0.6, 1.3], 1.7, 0.05)
    X, Y = rng.normal(size=(600, 2)), rng.normal(size=(600, 2))  # > two factor panels
    gp = ExactGP(2, 2, kernel=kernel, mean=mean)
    for i in range(0, 600, 25):
        gp.add(X[i : i + 25], Y[i : i + 25])
    c = Y.mean(axis=0) if mean == "constant" else np.zeros(2) if mean == "zero" else mean
    K = kernel(X, X) + kernel.noise * np.eye(600)
    np.testing.assert_allclose(gp.weights(), np.linalg.solve(K, Y - c), rtol=1e-7, atol=1e-9)
