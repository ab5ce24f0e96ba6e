"""QFunctionGP's long-run options: ``max_inducing``, ``retrain_every`` and ``factored``."""

from __future__ import annotations

import pickle
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from mf_agents.gp import ExactGP, SEKernel, SparseGP
from mf_agents.model_free.qmodel import (
    LowerLevelPrior,
    ObservationKernels,
    QFunctionGP,
    bootstrap_targets,
    local_exact_std,
)

D, A, GAMMA = 6, 4, 0.9


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


def _kernel() -> SEKernel:
    return SEKernel(np.r_[np.full(D, 1.5), 0.8], 100.0, 1.0)


def _transitions(n: int, seed: int = 0) -> list[tuple[Any, int, float, Any, bool]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        s = rng.normal(size=D)
        out.append(
            (
                s,
                int(rng.integers(A)),
                float(rng.normal(1.0, 2.0)),
                s + 0.2 * rng.normal(size=D),
                bool(rng.random() < 0.05),
            )
        )
    return out


def _q(**kw: Any) -> QFunctionGP:
    kw.setdefault("inducing_fraction", 0.2)
    return QFunctionGP(D, A, _kernel(), q_init=30.0, gamma=GAMMA, **kw)


def _two_levels(**kw: Any) -> tuple[QFunctionGP, QFunctionGP]:
    q0 = _q(local_std=20, **kw)
    q1 = _q(local_std=20, prior=LowerLevelPrior(q0, 2.0), **kw)
    return q0, q1


def _feed(levels: tuple[QFunctionGP, ...], n: int, switch_every: int = 25) -> None:
    for t, tr in enumerate(_transitions(n)):
        levels[(t // switch_every) % len(levels)].add(*tr)


# ---------------------------------------------------------------------- retrain_every
@pytest.mark.parametrize("sparse", [True, False])
def test_retrain_every_one_sweeps_all_targets_after_every_sample(sparse: bool) -> None:
    # the reference: the engine driven by hand, a full sweep y = r + γ max_a Q̂(s', a) per sample
    frac = 0.2 if sparse else None
    q = _q(inducing_fraction=frac, retrain_every=1)
    gp: ExactGP | SparseGP
    if sparse:
        gp = SparseGP(D + 1, 1, kernel=_kernel(), mean=30.0, inducing_fraction=0.2)
    else:
        gp = ExactGP(D + 1, 1, kernel=_kernel(), mean=30.0, fit_every=None)
    rewards, ends, nexts = [], [], []
    for s, a, r, s2, term in _transitions(60):
        q.add(s, a, r, s2, term)
        gp.add(q.inputs(s)[a], r)
        rewards.append(r)
        ends.append(term)
        nexts.append(s2)
        mean, _ = gp.predict(np.concatenate([q.inputs(x) for x in nexts]))
        y = bootstrap_targets(rewards, ends, np.asarray(mean)[:, 0].reshape(-1, A), GAMMA)
        gp.set_targets(y)
        np.testing.assert_allclose(np.asarray(q.gp.Y)[:, 0], y, rtol=1e-9, atol=1e-9)


def test_retrain_every_k_sweeps_every_k_samples_and_bootstraps_the_new_one_between() -> None:
    # as in a sweep, the new target is bootstrapped from the posterior that holds the new
    # sample with its reward as a placeholder target
    q = _q(retrain_every=5)
    for t, (s, a, r, s2, term) in enumerate(_transitions(40)):
        before = np.asarray(q.gp.Y)[:, 0].copy()
        q.add(s, a, r, s2, term)
        Y = np.asarray(q.gp.Y)[:, 0].copy()
        if (t + 1) % 5:
            np.testing.assert_array_equal(Y[:-1], before)  # the old targets stay
            q.gp.set_targets(np.r_[before, r])
            values = q.mean_all(s2[None])[0]
            q.gp.set_targets(Y)
            rs = np.asarray(q._rewards)
            best = np.clip(values.max(), min(rs.min(), 0) / (1 - GAMMA), rs.max() / (1 - GAMMA))
            assert Y[-1] == pytest.approx(r + (0.0 if term else GAMMA * best), rel=1e-9)
        else:  # a full sweep: the targets are the bootstrap of the posterior before it
            assert not np.array_equal(Y[:-1], before)
    ref = _q(retrain_every=1)
    for tr in _transitions(40):
        ref.add(*tr)
    assert q.n == ref.n == 40


def test_retrain_every_defers_a_changed_prior_until_k_changes_are_pending() -> None:
    q0, q1 = _two_levels(retrain_every=3, factored=True)
    trs = _transitions(40)
    for tr in trs[:18]:  # swept at the 18th: nothing pending
        q1.add(*tr)
    stored = q1._prior_next.copy()
    q0.add(*trs[20])
    q1.predict_all(trs[0][0])  # one change seen: still the old prior values
    np.testing.assert_array_equal(q1._prior_next, stored)
    q0.add(*trs[21])
    q1.predict_all(trs[0][0])
    np.testing.assert_array_equal(q1._prior_next, stored)
    q0.add(*trs[22])
    q1.predict_all(trs[0][0])  # the third: resynchronised to the level below's current mean
    S2 = np.asarray(q1._next_obs)
    np.testing.assert_allclose(q1._prior_next, q0.mean_all(S2) + 2.0, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("bad", [0, -2, 1.5, True, "3"])
def test_retrain_every_rejects_non_positive_integers(bad: Any) -> None:
    with pytest.raises((ValueError, TypeError), match="retrain_every"):
        _q(retrain_every=bad)


# ---------------------------------------------------------------------- max_inducing
def test_max_inducing_caps_the_inducing_set_and_memory() -> None:
    capped, free = _q(inducing_fraction=0.5, max_inducing=7), _q(inducing_fraction=0.5)
    for tr in _transitions(120):
        capped.add(*tr)
        free.add(*tr)
        assert capped.gp.num_inducing <= 7
    assert capped.gp.num_inducing == 7
    assert free.gp.num_inducing > 30
    assert capped.gp.memory_bytes() < free.gp.memory_bytes() / 3


def test_max_inducing_and_factored_need_a_sparse_gp() -> None:
    with pytest.raises(ValueError, match="sparse"):
        _q(inducing_fraction=None, max_inducing=10)
    with pytest.raises(ValueError, match="sparse"):
        _q(inducing_fraction=None, factored=True)
    with pytest.raises(ValueError, match="max_inducing"):
        _q(max_inducing=0)


# ---------------------------------------------------------------------- factored
def test_factored_gives_the_query_sets_values_without_the_query_set() -> None:
    plain, fact = _two_levels(), _two_levels(factored=True)
    _feed(plain, 300)
    _feed(fact, 300)
    obs = np.random.default_rng(5).normal(size=(6, D))
    for p, f in zip(plain, fact, strict=True):
        assert p.gp.num_inducing == f.gp.num_inducing > 10
        np.testing.assert_allclose(f.next_values(), p.next_values(), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(f.mean_all(obs), p.mean_all(obs), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.asarray(f.gp.Y), np.asarray(p.gp.Y), rtol=1e-9, atol=1e-8)
        for o in obs:
            for x, y in zip(f.predict_all(o), p.predict_all(o), strict=True):
                np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)
        assert not f.gp._queries  # no (n·A) × u query cache
        n, u = f.n, f.gp.num_inducing
        # the next-state block is n × u, the query set it replaces n·A × u
        assert f._next_rows.block(f).shape == (n, u)
        assert p.gp.memory_bytes() - f.gp.memory_bytes() >= 8 * n * A * u


def test_factored_state_dict_round_trip() -> None:
    q0, q1 = _two_levels(factored=True, retrain_every=4)
    _feed((q0, q1), 120)
    state = pickle.loads(pickle.dumps(q1.state_dict()))
    r1 = _q(local_std=20, prior=LowerLevelPrior(q0, 2.0), factored=True, retrain_every=4)
    r1.load_state_dict(state)
    np.testing.assert_allclose(r1.next_values(), q1.next_values(), rtol=1e-9, atol=1e-9)
    s = _transitions(1, seed=9)[0][0]
    for x, y in zip(r1.predict_all(s), q1.predict_all(s), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)


def test_observation_kernels_follow_new_rows_inducing_points_and_kernels() -> None:
    q = _q(factored=True)
    rows = ObservationKernels(D)
    rng = np.random.default_rng(2)
    trs = _transitions(150)

    def direct() -> np.ndarray:
        k_s, _ = q._split_kernel()
        return np.asarray(k_s(rows.S, q.gp.Z[:, :D]))

    for t, tr in enumerate(trs):
        q.add(*tr)
        if t % 7 == 0:
            rows.append(rng.normal(size=(3, D)))
        if t % 11 == 0:
            np.testing.assert_allclose(rows.block(q), direct(), rtol=1e-12, atol=1e-14)
    q.set_kernel(SEKernel(np.r_[np.full(D, 2.5), 0.8], 100.0, 1.0))
    np.testing.assert_allclose(rows.block(q), direct(), rtol=1e-12, atol=1e-14)
    assert rows.block(q).shape == (rows.k, q.gp.num_inducing)


# ---------------------------------------------------------------------- the local std
def test_local_std_scaled_data_and_shared_observation() -> None:
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.normal(size=(900, D)), rng.integers(0, A, 900)])
    kernel = _kernel()
    ls = kernel.lengthscales(D + 1)
    Q = np.column_stack([np.repeat(rng.normal(size=(1, D)), A, 0), np.arange(A, dtype=float)])
    plain = local_exact_std(kernel, X, Q, 30)
    Z = X / ls
    scaled = local_exact_std(kernel, X, Q, 30, scaled=(Z, (Z * Z).sum(1)))
    np.testing.assert_array_equal(scaled, plain)  # the cache changes nothing
    shared = local_exact_std(kernel, X, Q, 30, shared_obs=True)
    np.testing.assert_allclose(shared, plain, rtol=1e-9, atol=1e-9)


def test_default_local_std_is_unchanged_by_the_scaled_cache() -> None:
    q = _q(local_std=20)
    trs = _transitions(80)
    for tr in trs:
        q.add(*tr)
    X = q.inputs(trs[3][0])
    ref = local_exact_std(q.kernel, q.gp.X, X, 20)
    np.testing.assert_array_equal(q.predict_all(trs[3][0])[1], ref)


def test_local_std_action_groups_find_the_same_neighbours() -> None:
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.normal(size=(1500, D)), rng.integers(0, A, 1500)])
    kernel = _kernel()
    Q = np.column_stack([np.repeat(rng.normal(size=(1, D)), A, 0), np.arange(A, dtype=float)])
    groups = [np.flatnonzero(X[:, -1] == a) for a in range(A)]
    plain = local_exact_std(kernel, X, Q, 40)
    grouped = local_exact_std(kernel, X, Q, 40, shared_obs=True, groups=groups)
    np.testing.assert_allclose(grouped, plain, rtol=1e-9, atol=1e-9)
    q = _q(local_std=20, factored=True)
    for tr in _transitions(200):
        q.add(*tr)
    for a, g in enumerate(q._action_groups()):
        np.testing.assert_array_equal(g, np.flatnonzero(q.gp.X[:, D] == a))


def test_gpq_mfrl_passes_the_long_run_options_to_every_level() -> None:
    import gymnasium as gym

    import mf_gym  # noqa: F401  (registers the chains)
    from mf_agents.model_free import GPQMFRL

    model = GPQMFRL(
        gym.make("mf_gym/LaserNav180-v0"),
        inducing_fraction=0.05,
        max_inducing=8,
        retrain_every=5,
        factored=True,
        seed=0,
    )
    model.learn(300)
    assert model.samples_per_fidelity[0] > 200  # the cap binds: 5 % of them is above 8
    for q in model.models.values():
        assert q.gp.num_inducing <= 8
        assert q.retrain_every == 5
        assert q.factored


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"max_inducing": 10}, "apply to sparse GPs"),
        ({"factored": True}, "apply to sparse GPs"),
        ({"retrain_every": 0}, "retrain_every"),
        ({"inducing_fraction": 0.05, "max_inducing": 0}, "max_inducing"),
    ],
)
def test_gpq_mfrl_refuses_bad_long_run_options(options: dict[str, Any], match: str) -> None:
    import gymnasium as gym

    import mf_gym  # noqa: F401
    from mf_agents.model_free import GPQMFRL

    with pytest.raises(ValueError, match=match):
        GPQMFRL(gym.make("mf_gym/LaserNav-v0"), **options)
