"""Targets that value an unknown next pair as chooseAction does (`known_targets.py`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from own_chain import make_pond_chain, top_samples_to_goal

from mf_agents.gp import SEKernel
from mf_agents.model_free import GPQ, GPQMFRL
from mf_agents.model_free.known_targets import KnownTargetsQFunctionGP
from mf_agents.model_free.qmodel import LowerLevelPrior, QFunctionGP

KERNEL = SEKernel([0.35, 0.35, 1.0], 12.0**2, 0.5**2)


def _filled(n: int, seed: int = 0, **kwargs: object) -> KnownTargetsQFunctionGP:
    q = KnownTargetsQFunctionGP(2, 4, KERNEL.copy(), q_init=0.0, gamma=0.9, sigma_th=1.76, **kwargs)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        s = rng.uniform(0, 1, 2)
        q.add(s, int(rng.integers(4)), -1.0, np.clip(s + rng.normal(0, 0.1, 2), 0, 1), False)
    return q


def _exact_next_std(q: QFunctionGP) -> np.ndarray:
    X = np.concatenate([q.inputs(s) for s in q._next_obs])
    return np.asarray(q.gp.predict(X)[1]).reshape(q.n, q.n_actions)


def test_the_incremental_variances_are_the_gps_own() -> None:
    q = _filled(120)
    np.testing.assert_allclose(np.sqrt(q._var_next), _exact_next_std(q), atol=1e-6)
    assert 0 < q.next_known().mean() < 1  # some next pairs known, some not
    q.set_kernel(SEKernel([0.2, 0.2, 1.0], 12.0**2, 0.5**2))  # a new kernel: afresh
    np.testing.assert_allclose(np.sqrt(q._var_next), _exact_next_std(q), atol=1e-6)
    q.add(np.array([0.5, 0.5]), 1, -1.0, np.array([0.6, 0.5]), False)  # then incremental
    np.testing.assert_allclose(np.sqrt(q._var_next), _exact_next_std(q), atol=1e-6)


def test_unknown_next_pairs_take_the_prior_in_the_targets() -> None:
    below = QFunctionGP(2, 4, KERNEL.copy(), q_init=0.0, gamma=0.9)
    below.add(np.array([0.9, 0.9]), 0, -3.0, np.array([0.9, 0.9]), True)
    q = _filled(60, prior=LowerLevelPrior(below, 0.5))
    known = q.next_known()
    prior = q._prior_next[: q.n]
    mean = QFunctionGP.next_values(q)  # the GP's posterior mean at every next pair
    expected = np.where(known, mean, prior)
    np.testing.assert_allclose(q.next_values(), expected)
    assert not np.allclose(mean[~known], prior[~known])  # the rule changes something
    rewards = np.full(q.n, -1.0)
    np.testing.assert_allclose(q.targets(), rewards + 0.9 * np.clip(expected.max(1), -10, 0))


def test_the_lowest_level_keeps_its_gps_targets() -> None:
    model = GPQMFRL(make_pond_chain(3), seed=0)
    assert type(model.models[0]) is QFunctionGP
    assert all(isinstance(model.models[k], KnownTargetsQFunctionGP) for k in (1, 2))
    assert type(GPQ(make_pond_chain(2), seed=0).models[1]) is QFunctionGP
    for paper in (
        GPQMFRL(make_pond_chain(3), prior_from_below=False, seed=0),
        GPQMFRL(make_pond_chain(3), known_targets=False, seed=0),
        GPQMFRL(make_pond_chain(3), inducing_fraction=0.25, seed=0),
    ):
        assert not any(isinstance(m, KnownTargetsQFunctionGP) for m in paper.models.values())


def test_choose_action_values_a_pair_unknown_from_the_level_up_by_the_levels_prior() -> None:
    beta = [0.0, 0.5, 0.25]
    obs = np.array([0.3, 0.3], dtype=np.float32)
    for known_targets in (True, False):
        model = GPQMFRL(make_pond_chain(3), beta=beta, known_targets=known_targets, seed=0)
        for _ in range(5):  # level 0 knows (obs, 1); levels 1 and 2 know nothing
            model.models[0].add(obs, 1, -1.0, np.array([0.4, 0.3]), terminated=False)
        q0, std0 = model.models[0].predict_all(obs)
        q1, std1 = model.models[1].predict_all(obs)
        assert std0[1] <= model.sigma_th < std1[1]
        q = model.q_estimate(obs, 2)
        if known_targets:  # level 2's prior: level 1's estimate plus β_2
            np.testing.assert_allclose(q, q1 + 0.25)
        else:  # the paper's recursion: the highest level that knows, plus the bonuses
            assert q[1] == pytest.approx(q0[1] + 0.75)


def test_save_and_load_keep_the_variances(tmp_path: Path) -> None:
    model = GPQMFRL(make_pond_chain(2), seed=0).learn(150)
    top = model.models[1]
    assert isinstance(top, KnownTargetsQFunctionGP) and top.n > 0
    model.save(tmp_path / "m.zip")
    loaded = GPQMFRL.load(tmp_path / "m.zip", env=make_pond_chain(2))
    again = loaded.models[1]
    assert isinstance(again, KnownTargetsQFunctionGP)
    np.testing.assert_allclose(again._var_next, top._var_next)
    np.testing.assert_allclose(again.next_values(), top.next_values())


def test_bad_options() -> None:
    with pytest.raises(ValueError, match="exact GP"):
        KnownTargetsQFunctionGP(
            2, 4, KERNEL.copy(), q_init=0.0, gamma=0.9, sigma_th=1.0, inducing_fraction=0.1
        )
    with pytest.raises(ValueError, match="sigma_th"):
        KnownTargetsQFunctionGP(2, 4, KERNEL.copy(), q_init=0.0, gamma=0.9, sigma_th=-1.0)


@pytest.mark.parametrize(
    "seed",
    [pytest.param(1, marks=pytest.mark.slow), 3],  # seed 1: about 60 s of CPU
)
def test_three_levels_reach_the_goal_where_the_gp_mean_targets_got_stuck(seed: int) -> None:
    """Seed 3 walked the top level's walls for 2662 samples with the GP's mean in the targets;
    seed 1 pushed into a corner when the targets took the level below's mean where
    chooseAction took the level two below (the known test recursion). Seed 1's run is slow;
    the recursion it caught is checked directly by
    ``test_choose_action_values_a_pair_unknown_from_the_level_up_by_the_levels_prior``."""
    reached, _ = top_samples_to_goal(GPQMFRL, 3, seed, 3000)
    assert reached
