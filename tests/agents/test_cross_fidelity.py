"""Cross-fidelity learners (AR1 GPs across levels) and cost-aware switching, on ChainWalk."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from mf_agents.common import SwitchingRule
from mf_agents.common.callbacks import LearningCurveCallback
from mf_agents.gp import SEKernel
from mf_agents.model_based import GPVI, GPVIMFRL
from mf_agents.model_based.cross_fidelity import CrossFidelityTransitionModels
from mf_agents.model_free import GPQ, GPQMFRL
from mf_agents.model_free.cross_fidelity import CrossFidelityQFunctions
from mf_gym.envs.testing import chainwalk_grid

# As in test_model_based: the reachable positions below the top level's obstacle, where the
# optimal action is "left".
PROBE = np.arange(1, 5, dtype=np.float32)[:, None]
OPTIMAL = np.zeros(4, dtype=np.int64)


def top_samples_to_optimal(records: list[dict[str, Any]]) -> int | None:
    """Top-level samples after which the greedy policy is optimal and stays so; None if never."""
    bad = [i for i, r in enumerate(records) if not np.array_equal(r["actions"], OPTIMAL)]
    if not bad:
        return int(records[0]["samples"][-1])
    if bad[-1] == len(records) - 1:
        return None
    return int(records[bad[-1] + 1]["samples"][-1])


def chainwalk(**kwargs: Any) -> gym.Env:
    return gym.make("mf_gym/ChainWalk-v0", **kwargs)


def test_cross_fidelity_needs_no_more_top_samples_than_per_level_gps() -> None:
    """Against the paper's per-level GPs with the same fixed kernel (the cross-fidelity model
    neither fits its kernels on this schedule nor doubts generalised knowledge)."""
    from mf_agents.model_based.gpvi import PAPER_ALGORITHM

    counts: dict[bool, list[int]] = {False: [], True: []}
    for seed in range(4):
        for cross in (False, True):
            cb = LearningCurveCallback(probe_obs_set=PROBE)
            kwargs = {"cross_fidelity": True} if cross else PAPER_ALGORITHM
            model = GPVIMFRL(chainwalk(), seed=seed, **kwargs).learn(300, callback=cb)
            n = top_samples_to_optimal(cb.records)
            assert n is not None, f"cross_fidelity={cross} seed {seed} never optimal"
            counts[cross].append(n)
            np.testing.assert_array_equal(model.predict(PROBE)[0], OPTIMAL)
    assert np.mean(counts[True]) <= np.mean(counts[False])


def test_a_cheap_sample_informs_every_level_above_and_none_below() -> None:
    models = CrossFidelityTransitionModels(chainwalk_grid(), 2, 3)
    before = [models.view(k).std().copy() for k in range(3)]
    view = models.view(1)
    view.add(np.array([3.0]), 0, np.array([2.0]))
    assert view.changed_levels == [1, 2]
    np.testing.assert_array_equal(models.view(0).std(), before[0])
    for k in (1, 2):
        assert models.view(k).std()[3, 0] < before[k][3, 0]
        assert models.view(k).std()[3, 1] == before[k][3, 1]  # the other action's GP


def test_gpvi_mfrl_cross_fidelity_replans_the_levels_above(monkeypatch: pytest.MonkeyPatch) -> None:
    model = GPVIMFRL(chainwalk(), seed=0, cross_fidelity=True)
    seen: list[Any] = []
    original = model.planner.plan

    def spy(P: Any, known: Any, changed: Any = None) -> Any:
        seen.append(changed)
        return original(P, known, changed)

    monkeypatch.setattr(model.planner, "plan", spy)
    model.learn(3)  # all at level 0
    assert all(set(c) == {0, 1} for c in seen)


@pytest.mark.parametrize("cls", [GPVIMFRL, GPQMFRL], ids=lambda c: c.__name__)
def test_save_load_keeps_the_joint_model(cls: type, tmp_path: Path) -> None:
    model = cls(chainwalk(), seed=1, cross_fidelity=True).learn(60)
    assert model.samples_per_fidelity.min() > 0, "the run should have used both levels"
    model.save(tmp_path / "model")
    loaded = cls.load(tmp_path / "model", env=chainwalk())
    obs = np.arange(0, 10, dtype=np.float32)[:, None]
    np.testing.assert_array_equal(loaded.predict(obs)[0], model.predict(obs)[0])
    for k in model.levels:
        if cls is GPVIMFRL:
            np.testing.assert_allclose(
                loaded.models[k].std(), model.models[k].std(), rtol=1e-6, atol=1e-8
            )
            np.testing.assert_allclose(
                loaded.models[k].probabilities(), model.models[k].probabilities(), atol=1e-8
            )
            # replanning from the saved Q moves it by at most the planner's tolerance
            np.testing.assert_allclose(loaded.q_values(k), model.q_values(k), atol=1e-3)
        else:
            for o in obs:
                a, b = loaded.models[k].predict_all(o), model.models[k].predict_all(o)
                np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-6)
                np.testing.assert_allclose(a[1], b[1], rtol=1e-6, atol=1e-6)
    loaded.learn(10, reset_num_timesteps=False)
    assert loaded.num_timesteps == model.num_timesteps + 10


def test_gpq_cross_fidelity_next_values_match_the_posterior() -> None:
    rng = np.random.default_rng(0)
    q = CrossFidelityQFunctions(2, 3, 3, SEKernel([1.0, 0.7, 0.5], 100.0, 1.0), 5.0, 0.9)
    for _ in range(40):
        s = rng.normal(size=2)
        q.view(int(rng.integers(3))).add(s, int(rng.integers(3)), 1.0, s + 0.1, False)
    for k in range(3):
        brute = [q.gps[k].predict(q.inputs(s), k)[0][:, 0] for s in q._next_obs[k]]
        np.testing.assert_allclose(q.next_values(k), np.array(brute), atol=1e-8)


def test_gpq_mfrl_cross_fidelity_learns_chainwalk() -> None:
    model = GPQMFRL(chainwalk(), seed=0, cross_fidelity=True).learn(150)
    assert model.samples_per_fidelity.sum() == 150
    assert model.models[1].n == model.samples_per_fidelity.sum()  # the top holds every sample
    assert model.models[0].n == model.samples_per_fidelity[0]


def test_cross_fidelity_fit_every_refits_the_hyperparameters() -> None:
    model = GPVIMFRL(chainwalk(), seed=0, cross_fidelity=True, fit_every=20).learn(60)
    joint = model._joint
    assert joint is not None
    assert any(k.outputscale != 0.1 for a in range(2) for k in joint.kernels(a)[1:])


def first_step_at_top(top_cost: float, cost_aware: bool) -> int:
    env = chainwalk(costs=(1.0, top_cost))
    model = GPVIMFRL(env, seed=0, cost_aware=cost_aware).learn(200)
    ups = [e.step for e in model.switch_history if e.to_level == 1]
    assert ups, "never reached the top"
    return ups[0]


def test_cost_aware_switching_enters_a_dearer_top_later() -> None:
    plain = first_step_at_top(10.0, cost_aware=False)
    assert first_step_at_top(100.0, cost_aware=False) == plain  # the paper ignores costs
    aware = first_step_at_top(10.0, cost_aware=True)
    assert plain < aware < first_step_at_top(100.0, cost_aware=True)


def test_cost_aware_up_threshold() -> None:
    rule = SwitchingRule(3, 0.3, 1.0, 5, costs=[1.0, 10.0, 100.0], cost_exponent=1.0)
    assert rule.up_threshold(0) == pytest.approx(0.1)
    assert rule.up_threshold(1) == pytest.approx(0.1)
    assert SwitchingRule(3, 0.3, 1.0, 5).up_threshold(0) == 1.0


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (GPVIMFRL, {"fit_every": 10}, "need cross_fidelity=True"),
        (GPVIMFRL, {"rho": 0.5}, "need cross_fidelity=True"),
        (GPVIMFRL, {"cross_fidelity": True, "rho": [1.0, 1.0]}, "one entry per level"),
        (GPVIMFRL, {"cross_fidelity": True, "rho": -1.0}, "rho must be finite and > 0"),
        (GPVIMFRL, {"cross_fidelity": True, "fit_every": 0}, "fit_every must be >= 1"),
        (GPVI, {"cross_fidelity": True}, "at least two levels"),
        (GPQ, {"cross_fidelity": True}, "at least two levels"),
        (GPQMFRL, {"cross_fidelity": True, "inducing_fraction": 0.1}, "exact GPs"),
        (GPQMFRL, {"delta_kernel": SEKernel()}, "need cross_fidelity=True"),
        (GPVIMFRL, {"cost_aware": True, "cost_exponent": -1.0}, "cost_exponent"),
    ],
)
def test_bad_options_raise(cls: type, kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cls(chainwalk(), **kwargs)


def test_bad_costs_raise() -> None:
    with pytest.raises(ValueError, match="one positive cost per level"):
        SwitchingRule(2, 0.3, 1.0, 5, costs=[1.0])
