"""SparseGP against GPyTorch's SGPR, and the incremental caches against a rebuild."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from mf_agents.gp import SEKernel, SparseGP

KERNEL = SEKernel(lengthscale=[0.3, 0.4, 0.6], outputscale=1.3, noise=1e-2)


def _data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, 3))
    y = np.sin(6 * X[:, 0]) * np.cos(3 * X[:, 1]) + X[:, 2] + 0.1 * rng.normal(size=n)
    return X, y


def _gpytorch_sgpr(X: np.ndarray, y: np.ndarray, Z: np.ndarray, kernel: SEKernel, c: float):
    """GPyTorch's SGPR (``InducingPointKernel``) with the same inducing points and kernel."""
    gpytorch = pytest.importorskip("gpytorch")
    torch = pytest.importorskip("torch")

    class SGPR(gpytorch.models.ExactGP):
        def __init__(self, x, t, lik):  # type: ignore[no-untyped-def]
            super().__init__(x, t, lik)
            self.mean_module = gpytorch.means.ConstantMean()
            base = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=3))
            self.covar_module = gpytorch.kernels.InducingPointKernel(
                base, torch.as_tensor(Z), likelihood=lik
            )

        def forward(self, x):  # type: ignore[no-untyped-def]
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(x), self.covar_module(x)
            )

    lik = gpytorch.likelihoods.GaussianLikelihood().double()
    model = SGPR(torch.as_tensor(X), torch.as_tensor(y), lik).double()
    base = model.covar_module.base_kernel
    base.base_kernel.lengthscale = torch.as_tensor(kernel.lengthscales(3))
    base.outputscale = kernel.outputscale
    lik.noise = kernel.noise
    model.mean_module.constant.data.fill_(c)
    model.eval()
    lik.eval()

    def predict(Xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # GPyTorch's default eval adds the diagonal correction k - Q to the training covariance
        # too (FITC's predictive). Without it the mean is SGPR / VFE's and the variance the
        # subset-of-regressors one, Q** - Q*f (Qff + ω²I)⁻¹ Qf*; VFE's adds k** - Q** back,
        # both read from GPyTorch's kernels.
        settings = gpytorch.settings
        tx = torch.as_tensor(Xs)
        with (
            torch.no_grad(),
            settings.fast_pred_var(False),
            settings.sgpr_diagonal_correction(False),
        ):
            post = model(tx)
            k_ss = model.covar_module.base_kernel(tx, diag=True)
            q_ss = model.covar_module(tx, diag=True)
            return post.mean.numpy(), (post.variance + k_ss - q_ss).numpy()

    return predict


@pytest.mark.parametrize("fraction", [0.05, 0.15, 0.25])
def test_matches_gpytorch_sgpr_on_the_same_inducing_points(fraction: float) -> None:
    X, y = _data(400)
    Xs = _data(60, seed=1)[0]
    gp = SparseGP(3, 1, KERNEL, inducing_fraction=fraction, mean=0.3, inducing_tol=0.0)
    qid = gp.register_queries(Xs[:30])
    gp.add(X[:100], y[:100])  # one block, then sample by sample: both update paths
    for i in range(100, 400):
        gp.add(X[i], y[i])
    gp.extend_queries(qid, Xs[30:])
    assert gp.num_inducing == gp.target_inducing() == int(np.ceil(fraction * 400))
    predict = _gpytorch_sgpr(X, y, gp.Z, KERNEL, 0.3)
    mean_t, var_t = predict(Xs)
    for mean, std in (gp.predict(Xs), gp.predict_registered(qid)):
        np.testing.assert_allclose(mean[:, 0], mean_t, rtol=0, atol=1e-6)
        np.testing.assert_allclose(std**2, var_t, rtol=0, atol=1e-6)


def test_incremental_caches_match_a_rebuild_and_round_trip() -> None:
    X, y = _data(600, seed=3)
    Xs = _data(50, seed=4)[0]
    gp = SparseGP(3, 1, KERNEL, inducing_fraction=0.25, mean="constant", inducing_tol=0.1)
    qid = gp.register_queries(Xs[:10])
    for i in range(600):
        gp.add(X[i], y[i])
        if i % 100 == 0:
            gp.extend_queries(qid, Xs[10 + i // 100 * 5 : 15 + i // 100 * 5])
    # the tolerance stopped the set below the 25 % budget: the inputs are covered
    assert 20 < gp.num_inducing < gp.target_inducing()
    ref = SparseGP.from_state_dict(gp.state_dict())  # same Z, factorised in one go
    np.testing.assert_array_equal(ref.inducing_index, gp.inducing_index)
    Xq = np.vstack([Xs[:10], *[Xs[10 + j * 5 : 15 + j * 5] for j in range(6)]])
    for a, b in (
        (gp.predict(Xs), ref.predict(Xs)),
        (gp.predict_registered(qid), ref.predict_registered(qid)),
        (gp.predict_registered(qid), gp.predict(Xq)),
    ):
        np.testing.assert_allclose(a[0], b[0], rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-8, atol=1e-10)
    clone = pickle.loads(pickle.dumps(gp))
    np.testing.assert_allclose(clone.predict_registered(qid)[1], gp.predict_registered(qid)[1])
    # retraining: new targets through Aᵀ Y only
    gp.set_targets(2.0 * gp.Y)
    ref.set_targets(2.0 * ref.Y)
    np.testing.assert_allclose(
        gp.predict_registered(qid)[0], ref.predict_registered(qid)[0], rtol=1e-9, atol=1e-10
    )
    # a later sample continues from the loaded copy exactly as from the original
    for g in (gp, ref):
        g.add(X[0] + 0.01, 1.0)
    np.testing.assert_allclose(gp.predict(Xs)[1], ref.predict(Xs)[1], rtol=1e-8, atol=1e-10)


def test_inducing_set_is_bounded_by_coverage_and_budget() -> None:
    X, y = _data(3000, seed=5)
    gp = SparseGP(3, 1, KERNEL, inducing_fraction=0.05, inducing_tol=0.1)
    gp.add(X[:2000], y[:2000])
    u = gp.num_inducing
    for i in range(2000, 3000):
        gp.add(X[i], y[i])
    # covered: 1000 more samples add (almost) no inducing point though the budget grew by 50
    assert gp.num_inducing - u <= 5
    assert gp.num_inducing < gp.target_inducing(3000)
    capped = SparseGP(3, 1, KERNEL, inducing_fraction=0.5, max_inducing=40)
    capped.add(X[:500], y[:500])
    assert capped.num_inducing == 40
    # every sample left out is covered to the tolerance, or the budget is spent
    loose = SparseGP(3, 1, KERNEL, inducing_fraction=1.0, inducing_tol=1.0)
    loose.add(X[:500], y[:500])
    assert loose.num_inducing < 500
    assert np.max(loose._res[:500]) <= 1.0 * KERNEL.noise
    assert gp.memory_bytes() < 3000 * gp.num_inducing * 8 * 2


def test_refit_every_ten_samples_on_a_bounded_subset() -> None:
    X, y = _data(400, seed=6)
    start = SEKernel(lengthscale=[1.0, 1.0, 1.0], outputscale=0.5, noise=0.1)
    gp = SparseGP(
        3,
        1,
        start,
        inducing_fraction=0.15,
        refit_on_refresh=True,
        fit_max_points=100,
        fit_max_iter=20,
    )
    gp.add(X[:300], y[:300])
    assert gp.refits == 1
    for i in range(300, 320):
        gp.add(X[i], y[i])
    assert gp.refits == 3
    assert gp.rebuilds >= 1 and gp.refit_seconds > 0
    # moved towards the data's short length scales and small noise
    assert gp.kernel.lengthscales(3)[0] < 0.6 and gp.kernel.noise < 0.05
    # the caches after refits agree with a rebuild under the final kernel
    ref = SparseGP.from_state_dict(gp.state_dict())
    Xs = _data(20, seed=7)[0]
    np.testing.assert_allclose(gp.predict(Xs)[0], ref.predict(Xs)[0], rtol=1e-8, atol=1e-9)
    assert len(gp._refit_subset()) == 100


def test_bad_options_and_unknown_query_set() -> None:
    for kwargs, word in (
        ({"inducing_fraction": 0.0}, "inducing_fraction"),
        ({"inducing_tol": -1.0}, "inducing_tol"),
        ({"max_inducing": 0}, "max_inducing"),
        ({"refresh_every": 0}, "refresh_every"),
        ({"refit_rtol": float("nan")}, "refit_rtol"),
    ):
        with pytest.raises(ValueError, match=word):
            SparseGP(3, 1, KERNEL, **kwargs)
    gp = SparseGP(3, 1, KERNEL)
    with pytest.raises(KeyError, match="query set 7"):
        gp.predict_registered(7)
    with pytest.raises(ValueError, match="Y"):
        gp.set_targets(np.zeros(3))


def test_gpq_pattern_add_extend_predict_every_step() -> None:
    """GPQ's step: add a sample, register its next-state points, read every point's posterior;
    the deferred variance downdates agree with predicting from scratch at every step."""
    X, y = _data(260, seed=8)
    gp = SparseGP(3, 1, KERNEL, inducing_fraction=0.15, mean=0.2)
    gp.add(X[:200], y[:200])
    qid = gp.register_queries(X[:200] + 0.05)
    for i in range(200, 260):
        gp.add(X[i], y[i])
        gp.extend_queries(qid, X[i : i + 1] + 0.05)
        if i % 7 == 0:
            mean, std = gp.predict_registered(qid)
            m_ref, s_ref = gp.predict(X[: i + 1] + 0.05)
            np.testing.assert_allclose(mean, m_ref, rtol=1e-9, atol=1e-10)
            np.testing.assert_allclose(std, s_ref, rtol=1e-8, atol=1e-10)
        if i % 11 == 0:
            gp.set_targets(gp.Y * 0.9)
    assert gp.num_inducing > 30
