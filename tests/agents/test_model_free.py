"""GPQ-MFRL and GPQ: the paper's behaviour on LaserNav, the SB3 contract on every chain."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback
from threadpoolctl import threadpool_limits

from mf_agents.common.callbacks import LearningCurveCallback
from mf_agents.gp import SEKernel
from mf_agents.model_free import GPQ, GPQMFRL, LASERNAV_KERNEL, QFunctionGP, default_kernel
from mf_agents.model_free.scales import PAPER_NN_SPACING, nn_spacing, reach_factor

CHAINS = ["mf_gym/ChainWalk-v0", "mf_gym/ChainWalk3-v0", "mf_gym/LaserNav-v0"]
LEARNERS = [GPQMFRL, GPQ]


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    # Small triangular solves are ~100x slower with OpenBLAS threads on a busy 2-core machine.
    with threadpool_limits(1):
        yield


def _make(chain: str) -> gym.Env:
    return gym.make(chain)


def _kwargs(chain: str) -> dict[str, Any]:
    return {"q_init": 100.0} if "ChainWalk" in chain else {}


def _probe(env: gym.Env, n: int = 8) -> np.ndarray:
    space = env.observation_space
    space.seed(0)
    return np.stack([space.sample() for _ in range(n)])


# ---------------------------------------------------------------------- the paper's behaviour
def test_gpq_mfrl_on_lasernav_starts_cheap() -> None:
    # (how its reward compares with random and scripted policies is what `mfrl reproduce
    # reward` measures: after 300 samples, nearly all at the kinematic level, the top-level
    # policy is not yet reliably better than random in the cluttered arena)
    env = _make("mf_gym/LaserNav-v0")
    curve = LearningCurveCallback(every=1)
    model = GPQMFRL(env, seed=0).learn(300, callback=curve)
    early = [r["level"] for r in curve.records[:100]]
    assert early.count(0) > len(early) / 2
    assert model.samples_per_fidelity[0] > model.samples_per_fidelity[2]


def test_choose_action_uses_highest_knowing_level_else_below_plus_beta() -> None:
    model = GPQMFRL(gym.make("mf_gym/ChainWalk3-v0"), beta=[0.0, 5.0, 7.0], q_init=50.0, seed=0)
    obs = np.array([3.0], dtype=np.float32)
    np.testing.assert_allclose(model.q_estimate(obs, 2), 50.0 + 12.0)
    np.testing.assert_allclose(model.q_estimate(obs, 0), 50.0)
    for _ in range(3):  # level 0 learns action 1 at obs well
        model.models[0].add(obs, 1, 1.0, np.array([9.0]), terminated=True)
    model._cache.clear()
    _, std0 = model.models[0].predict_all(obs)
    assert std0[1] <= model.sigma_th < std0[0]
    q2 = model.q_estimate(obs, 2)
    mean0, _ = model.models[0].predict_all(obs)
    assert q2[1] == pytest.approx(mean0[1] + 12.0)
    for _ in range(3):  # now the top knows it: its own estimate wins
        model.models[2].add(obs, 1, -5.0, np.array([9.0]), terminated=True)
    model._cache.clear()
    mean2, _ = model.models[2].predict_all(obs)
    assert model.q_estimate(obs, 2)[1] == pytest.approx(mean2[1])
    assert model.q_estimate(obs, 1)[1] == pytest.approx(mean2[1])


def test_batch_retraining_targets_use_max_over_next_actions() -> None:
    q = QFunctionGP(1, 2, SEKernel([1.0, 0.3], 100.0**2, 1e-2), q_init=0.0, gamma=0.5)
    q.add(np.array([1.0]), 0, 10.0, np.array([2.0]), terminated=True)
    q.add(np.array([0.0]), 1, 0.0, np.array([1.0]), terminated=False)
    y = q.targets()
    best = q.predict_all(np.array([1.0]))[0].max()
    np.testing.assert_allclose(y, [10.0, 0.5 * best])
    np.testing.assert_allclose(q.gp.Y[:, 0], y)


def test_default_kernel_is_the_papers_on_lasernav() -> None:
    env = _make("mf_gym/LaserNav-v0")
    k = default_kernel(env.observation_space, 19)
    np.testing.assert_allclose(k.lengthscales(8), [2.1, 5.1, 14, 6.2, 15, 2, 2, 1])
    assert k.outputscale == pytest.approx(102.74**2) == LASERNAV_KERNEL.outputscale
    assert k.noise == pytest.approx(20.0)


def test_gpq_learns_at_the_top_only() -> None:
    model = GPQ(gym.make("mf_gym/ChainWalk-v0"), q_init=100.0, seed=0).learn(80)
    assert model.samples_per_fidelity.tolist() == [0, 80]
    assert list(model.models) == [1]


def test_epsilon_schedule() -> None:
    model = GPQMFRL(
        gym.make("mf_gym/ChainWalk-v0"),
        epsilon=0.1,
        exploration_fraction=0.5,
        exploration_initial_eps=1.0,
        q_init=100.0,
        seed=0,
    )
    model.learn(40)
    assert model.exploration_rate == pytest.approx(0.1)
    with pytest.raises(ValueError, match="epsilon"):
        GPQMFRL(gym.make("mf_gym/ChainWalk-v0"), epsilon=1.5)


def test_hyperparameters_batch_and_online() -> None:
    env = gym.make("mf_gym/ChainWalk-v0")
    model = GPQMFRL(env, hyperparameters="batch", fit_samples=60, q_init=100.0, seed=0)
    start = model.kernel
    model.learn(20)
    assert model.kernel is not None and model.kernel is not start
    assert all(m.kernel.noise == model.kernel.noise for m in model.models.values())
    laser = _make("mf_gym/LaserNav-v0")  # continuous inputs: no repeated points
    online = GPQMFRL(laser, hyperparameters="online", fit_every=15, seed=0)
    online.learn(40)
    fitted = [m.kernel for m in online.models.values() if m.n >= 15]
    assert fitted and all(k.outputscale != 102.74**2 for k in fitted)


def test_bad_options() -> None:
    env = gym.make("mf_gym/ChainWalk-v0")
    with pytest.raises(ValueError, match="hyperparameters"):
        GPQMFRL(env, hyperparameters="sometimes")
    with pytest.raises(ValueError, match="beta"):
        GPQMFRL(env, beta=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="inducing_fraction"):
        GPQMFRL(env, inducing_fraction=0.0)


# ---------------------------------------------------------------------- the kernel's reach
def test_paper_nn_spacing_is_what_the_papers_kernel_gives_on_its_chain() -> None:
    # the constant is a measurement: GPQ-MFRL's first 200 observations on the paper's chain,
    # in the paper's length scales; the paper's kernel itself is kept there
    spacings = []
    for seed in range(5):
        model = GPQMFRL(_make("mf_gym/LaserNav-v0"), seed=seed).learn(200)
        q = model.models[0]
        assert q.n == 200 and model.reach_stretch is None
        spacings.append(nn_spacing(q.gp.X[: q.n, :7], LASERNAV_KERNEL.lengthscale[:7]))
    assert np.mean(spacings) == pytest.approx(PAPER_NN_SPACING, abs=0.01)
    assert model.kernel is not None
    np.testing.assert_array_equal(model.kernel.lengthscale, LASERNAV_KERNEL.lengthscale)


def test_nn_spacing_and_reach_factor() -> None:
    # duplicates are one point: a lattice of spacing 0.5 (in length scales), every point twice
    grid = np.array([[x, y] for x in range(4) for y in range(4)], dtype=float)
    X = np.concatenate([grid, grid])
    assert nn_spacing(X, 2.0) == pytest.approx(0.5)
    assert nn_spacing(X, [1.0, 4.0]) == pytest.approx(0.25)  # nearest along the long scale
    assert reach_factor(X, 2.0, spacing=0.1) == pytest.approx(5.0)
    assert reach_factor(X, 2.0, spacing=1.0) == 1.0  # never shorter
    with pytest.raises(ValueError, match="distinct"):
        nn_spacing(np.ones((5, 2)), 1.0)
    with pytest.raises(ValueError, match="positive"):
        nn_spacing(X, [1.0, 0.0])


def test_default_kernel_reaches_far_enough_to_climb_on_lasernav180(tmp_path: Any) -> None:
    # with the width default the 180-beam readings lie ~0.57 length scales apart and the
    # kinematic level never becomes known; stretched at 200 samples, the learner climbs
    env = _make("mf_gym/LaserNav180-v0")
    base = default_kernel(env.observation_space, 19, GPQMFRL(env).scale)
    model = GPQMFRL(env, seed=0).learn(400)
    assert model.reach_stretch is not None and model.reach_stretch > 2.0
    assert model.kernel is not None
    np.testing.assert_allclose(
        model.kernel.lengthscale[:-1], np.asarray(base.lengthscale)[:-1] * model.reach_stretch
    )
    assert model.kernel.lengthscale[-1] == base.lengthscale[-1]
    for q in model.models.values():
        np.testing.assert_allclose(q.kernel.lengthscale, model.kernel.lengthscale)
    assert model.samples_per_fidelity[1] > 0
    fixed = GPQMFRL(_make("mf_gym/LaserNav180-v0"), reach_samples=None, seed=0).learn(400)
    assert fixed.reach_stretch is None and fixed.samples_per_fidelity[1] == 0
    # the stretched kernel survives save / load
    obs = _probe(env)
    model.save(tmp_path / "m.zip")
    loaded = GPQMFRL.load(tmp_path / "m.zip", env=_make("mf_gym/LaserNav180-v0"))
    assert loaded.reach_stretch == model.reach_stretch
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
    np.testing.assert_allclose(loaded.models[0].targets(), model.models[0].targets(), atol=1e-6)


def test_a_given_kernel_is_never_stretched() -> None:
    env = _make("mf_gym/LaserNav180-v0")
    kernel = default_kernel(env.observation_space, 19, GPQMFRL(env).scale)
    model = GPQMFRL(env, kernel=kernel, seed=0).learn(210)
    assert model.reach_stretch is None
    np.testing.assert_array_equal(model.models[0].kernel.lengthscale, kernel.lengthscale)
    with pytest.raises(ValueError, match="reach_samples"):
        GPQMFRL(env, reach_samples=1)


# ---------------------------------------------------------------------- sparse
def test_local_exact_std_bounds_the_exact_gps_std_and_meets_it_with_all_samples() -> None:
    from mf_agents.gp import ExactGP
    from mf_agents.model_free.qmodel import local_exact_std

    rng = np.random.default_rng(0)
    X = rng.uniform(size=(300, 3))
    kernel = SEKernel([0.3, 0.3, 0.3], 4.0, 0.01)
    gp = ExactGP(3, 1, kernel=kernel, mean=0.0)
    gp.add(X, np.sin(X.sum(1)))
    queries = np.concatenate([rng.uniform(size=(20, 3)), X[:5]])
    _, exact = gp.predict(queries)
    few, many, every = (local_exact_std(kernel, X, queries, m) for m in (10, 50, 300))
    assert np.all(few >= exact - 1e-9) and np.all(many >= exact - 1e-9)
    assert np.all(many <= few + 1e-9)  # more neighbours, never a larger std
    np.testing.assert_allclose(every, exact, atol=1e-9)
    np.testing.assert_allclose(local_exact_std(kernel, X[:0], queries, 5), 2.0)  # the prior


def test_sparse_pairs_are_known_by_their_local_exact_std_on_lasernav180() -> None:
    # the VFE std at a sample that is not an inducing point stays near the prior in 181
    # dimensions, so without local_std only about the inducing points (5 %) are ever known
    known = {}
    for local in (50, None):
        model = GPQMFRL(
            _make("mf_gym/LaserNav180-v0"), inducing_fraction=0.05, local_std=local, seed=0
        ).learn(250)
        q = model.models[0]
        pairs = q.gp.X[q.n - 100 : q.n]
        _, std = q.predict_many(pairs[:, :-1])
        acts = np.round(pairs[:, -1]).astype(int)
        known[local] = float(np.mean(std[np.arange(len(pairs)), acts] <= model.sigma_th))
    assert known[50] > 0.9 > 0.2 > known[None]


def test_sparse_on_lasernav180_keeps_the_inducing_set_bounded() -> None:
    env = _make("mf_gym/LaserNav180-v0")
    pytest.importorskip("mf_agents.gp.sparse")
    model = GPQMFRL(env, inducing_fraction=0.05, refresh_every=10, seed=0).learn(200)
    assert int(model.samples_per_fidelity.sum()) == 200
    for q in model.models.values():
        if q.n:
            # the per-step cost is O(u² + u·m) with u inducing points, not O(n²)
            assert q.gp.num_inducing <= max(q.gp.min_inducing, int(np.ceil(0.05 * q.n))) + 1
            assert q.gp.num_inducing < q.n
    assert model.predict(env.observation_space.sample())[0] in range(19)


# ---------------------------------------------------------------------- the SB3 contract
@pytest.mark.parametrize("chain", CHAINS)
@pytest.mark.parametrize("learner", LEARNERS, ids=lambda c: c.__name__)
def test_learn_predict_save_load(tmp_path: Any, learner: type[GPQMFRL], chain: str) -> None:
    env = _make(chain)
    model = learner(env, seed=0, **_kwargs(chain)).learn(200)
    assert int(model.samples_per_fidelity.sum()) == 200 == model.num_timesteps
    obs = _probe(env)
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (len(obs),)
    model.save(tmp_path / "model.zip")
    loaded = learner.load(tmp_path / "model.zip", env=_make(chain))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    for k, m in model.models.items():
        np.testing.assert_allclose(loaded.models[k].targets(), m.targets(), atol=1e-6)
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded.num_timesteps == 220


@pytest.mark.parametrize("chain", CHAINS)
@pytest.mark.parametrize("learner", LEARNERS, ids=lambda c: c.__name__)
def test_seeded_determinism(learner: type[GPQMFRL], chain: str) -> None:
    runs = []
    for _ in range(2):
        env = _make(chain)
        model = learner(env, seed=3, epsilon=0.1, **_kwargs(chain)).learn(150)
        runs.append(
            (
                model.samples_per_fidelity.tolist(),
                model.predict(_probe(env), deterministic=True)[0].tolist(),
                [m.targets().tolist() for m in model.models.values()],
            )
        )
    assert runs[0] == runs[1]


class _StopAt(BaseCallback):
    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        return self.num_timesteps < self.at


@pytest.mark.parametrize("chain", CHAINS[:2])
@pytest.mark.parametrize("learner", LEARNERS, ids=lambda c: c.__name__)
def test_callback_returning_false_stops(learner: type[GPQMFRL], chain: str) -> None:
    model = learner(_make(chain), seed=0, **_kwargs(chain)).learn(500, callback=_StopAt(37))
    assert model.num_timesteps == 37


def test_bootstrap_targets_are_clipped_to_the_possible_returns() -> None:
    from mf_agents.model_free.qmodel import bootstrap_targets

    r = np.array([1.0, -2.0, 3.0])
    nv = np.array([[1e9, 0.0], [-1e9, -1e9], [5.0, 7.0]])
    y = bootstrap_targets(r, np.array([False, False, True]), nv, gamma=0.5)
    # returns lie in [-2 / 0.5, 3 / 0.5] = [-4, 6]
    np.testing.assert_allclose(y, [1.0 + 0.5 * 6.0, -2.0 + 0.5 * -4.0, 3.0])


def test_batch_retraining_stays_bounded_on_lasernav() -> None:
    """With the paper's kernel the fixed-point iteration diverged (V(s0) ~ 1e24) before the
    bootstrap was clipped; every value must stay within max|r| / (1 - γ)."""
    env = gym.make("mf_gym/LaserNav-v0")
    model = GPQMFRL(env, seed=0).learn(600)
    obs, _ = env.reset(seed=0)
    bound = 50.0 / (1.0 - model.gamma)
    for level in range(3):
        assert abs(model.value(obs, level=level)) <= bound
