"""GP-VI-MFRL, GP-VI, RMax-MFRL and RMax on ChainWalk: optimality, the SB3 contract, errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from mf_agents.common.callbacks import LearningCurveCallback
from mf_agents.gp import SEKernel
from mf_agents.model_based import GPVI, GPVIMFRL, RMax, RMaxMFRL
from mf_gym import Grid

LEARNERS = [GPVIMFRL, GPVI, RMaxMFRL, RMax]
# Reachable positions below the obstacle at the top level: the optimal action there is "left".
PROBE = np.arange(1, 5, dtype=np.float32)[:, None]
OPTIMAL = np.zeros(4, dtype=np.int64)


# ChainWalk's transitions change from one cell to the next (the obstacle), so its GP gets a short
# kernel there; GridNav's walls are long and straight, where the default kernel generalises.
CHAINWALK_GP = {"kernel": SEKernel(0.7, 1.0, 1e-2), "sigma_th": 0.3, "sigma_sum_th": 1.0}


def chainwalk() -> gym.Env:
    return gym.make("mf_gym/ChainWalk-v0")


def top_samples_to_optimal(records: list[dict[str, Any]]) -> int | None:
    """Top-level samples after which the greedy policy is optimal and stays so; None if never."""
    bad = [i for i, r in enumerate(records) if not np.array_equal(r["actions"], OPTIMAL)]
    if not bad:
        return int(records[0]["samples"][-1])
    if bad[-1] == len(records) - 1:
        return None
    return int(records[bad[-1] + 1]["samples"][-1])


@pytest.mark.parametrize("cls", LEARNERS, ids=lambda c: c.__name__)
def test_reaches_the_optimal_policy_within_300_samples(cls: type) -> None:
    model = cls(chainwalk(), seed=0, convergence_tol=None).learn(300)
    actions, _ = model.predict(PROBE)
    np.testing.assert_array_equal(actions, OPTIMAL)
    # The top-level value of the start is the discounted small goal: 20 γ² (two steps left).
    assert model.value(np.array([3.0])) == pytest.approx(20 * 0.95**2, rel=0.05)


@pytest.mark.parametrize(
    ("multi", "single", "kwargs"), [(GPVIMFRL, GPVI, CHAINWALK_GP), (RMaxMFRL, RMax, {})]
)
def test_multi_fidelity_needs_fewer_top_samples_than_single_level(
    multi: type, single: type, kwargs: dict[str, Any]
) -> None:
    """The paper's direction of effect: learning below first saves real samples."""
    counts: dict[type, list[int]] = {multi: [], single: []}
    for seed in range(4):
        for cls in (multi, single):
            cb = LearningCurveCallback(probe_obs_set=PROBE)
            cls(chainwalk(), seed=seed, **kwargs).learn(300, callback=cb)
            n = top_samples_to_optimal(cb.records)
            assert n is not None
            counts[cls].append(n)
    assert np.mean(counts[multi]) < np.mean(counts[single])


def test_gp_learner_needs_fewer_top_samples_than_rmax_on_chainwalk() -> None:
    """On a 10-cell chain the GP and the table both know a pair after one visit, so the margin
    is small (8 seeds: 4.0 against 4.25 top samples), but it is the paper's direction."""
    counts: dict[str, list[int]] = {"gp": [], "rmax": []}
    for seed in range(8):
        for name, cls, kw in (("gp", GPVIMFRL, CHAINWALK_GP), ("rmax", RMaxMFRL, {})):
            cb = LearningCurveCallback(probe_obs_set=PROBE)
            cls(chainwalk(), seed=seed, **kw).learn(300, callback=cb)
            n = top_samples_to_optimal(cb.records)
            assert n is not None
            counts[name].append(n)
    assert np.mean(counts["gp"]) < np.mean(counts["rmax"])


def test_gp_learner_needs_fewer_top_samples_than_rmax_on_gridnav() -> None:
    """The paper's direction of effect: the GP generalises where the table has to visit."""
    from mf_agents.experiments.convergence import samples_to_target
    from mf_agents.experiments.trials import Trial, run_trial

    top: dict[str, list[float]] = {"gpvi-mfrl": [], "rmax-mfrl": []}
    for seed in range(3):
        for learner in top:
            trial = Trial("test", learner, "mf_gym/GridNav-v0", 4000, seed, top_steps=800)
            curve = run_trial(trial)["curve"]
            n, reached = samples_to_target(curve["top"], curve["greedy_return"], 100.0)
            if learner == "gpvi-mfrl":
                assert reached, f"GP-VI-MFRL seed {seed} did not reach the goal"
            top[learner].append(n)
    assert np.mean(top["gpvi-mfrl"]) < np.mean(top["rmax-mfrl"])


def test_multi_fidelity_learner_explores_the_cheap_level_first() -> None:
    model = GPVIMFRL(chainwalk(), seed=0, convergence_tol=None).learn(200)
    first = model.switch_history[0]
    assert first.from_level == 0 and first.to_level == 1
    assert first.step >= model.window, "it leaves level 0 only after a full window"
    assert model.samples_per_fidelity[0] > 0


@pytest.mark.parametrize("cls", LEARNERS, ids=lambda c: c.__name__)
def test_save_load_predicts_the_same(cls: type, tmp_path: Path) -> None:
    model = cls(chainwalk(), seed=1, convergence_tol=None).learn(120)
    model.save(tmp_path / "model")
    loaded = cls.load(tmp_path / "model", env=chainwalk())
    obs = np.arange(0, 10, dtype=np.float32)[:, None]
    np.testing.assert_array_equal(loaded.predict(obs)[0], model.predict(obs)[0])
    # the loaded model replans from the saved Q; value iteration stops within its tolerance,
    # so Q agrees to tol / (1 - γ)
    bound = model.planner.tol / (1.0 - model.gamma)
    for k in model.levels:
        np.testing.assert_allclose(loaded.q_values(k), model.q_values(k), rtol=0.0, atol=bound)
    np.testing.assert_array_equal(loaded.samples_per_fidelity, model.samples_per_fidelity)
    assert loaded.switch_history == model.switch_history
    loaded.learn(20, reset_num_timesteps=False)  # and it goes on learning
    assert loaded.num_timesteps == model.num_timesteps + 20


@pytest.mark.parametrize("cls", [RMaxMFRL, GPVIMFRL], ids=lambda c: c.__name__)
def test_greedy_policy_prefers_a_known_action_over_an_equally_valued_unknown_one(
    cls: type,
) -> None:
    """An unknown pair's optimism can tie with a known way to the goal: the policy exploits."""
    model = cls(chainwalk(), seed=0)
    s = np.array([5.0])
    cell = model._cell(s)
    model.models[model.top].add(s, 1, np.array([6.0]))  # "right" becomes known at the top
    model.planner.Q[model._plan_index(model.top)][cell] = [3.0, 3.0]  # a tie, "left" first
    assert model.predict(s[None].astype(np.float32))[0][0] == 1
    # stochastic predictions still break ties at random
    picks = {int(model.predict(s[None], deterministic=False)[0][0]) for _ in range(50)}
    assert picks == {0, 1}


def test_load_without_env_still_predicts(tmp_path: Path) -> None:
    model = GPVIMFRL(chainwalk(), seed=1).learn(100)
    model.save(tmp_path / "m.zip")
    loaded = GPVIMFRL.load(tmp_path / "m.zip")
    np.testing.assert_array_equal(loaded.predict(PROBE)[0], model.predict(PROBE)[0])


@pytest.mark.parametrize("cls", LEARNERS, ids=lambda c: c.__name__)
def test_same_seed_same_run(cls: type) -> None:
    a = cls(chainwalk(), seed=5, convergence_tol=None).learn(150)
    b = cls(chainwalk(), seed=5, convergence_tol=None).learn(150)
    assert a.switch_history == b.switch_history
    np.testing.assert_array_equal(a.samples_per_fidelity, b.samples_per_fidelity)
    for k in a.levels:
        np.testing.assert_array_equal(a.q_values(k), b.q_values(k))


def test_callback_returning_false_stops_learning() -> None:
    class StopAt(BaseCallback):
        def _on_step(self) -> bool:
            return self.num_timesteps < 17

    model = GPVIMFRL(chainwalk(), seed=0).learn(500, callback=StopAt())
    assert model.num_timesteps == 17


def test_switch_history_and_counts_are_consistent() -> None:
    env = chainwalk()
    model = RMaxMFRL(env, seed=2).learn(250)
    chain = env.unwrapped
    assert model.samples_per_fidelity.sum() == model.num_timesteps == 250
    np.testing.assert_array_equal(model.samples_per_fidelity, chain.samples_per_fidelity)
    level = 0
    for event in model.switch_history:
        assert event.from_level == level and abs(event.to_level - level) == 1
        assert event.reason.startswith("up" if event.to_level > level else "down")
        level = event.to_level
    assert level == chain.fidelity


def test_single_level_baselines_never_leave_the_top() -> None:
    env = chainwalk()
    model = GPVI(env, seed=0, convergence_tol=None).learn(60)
    assert model.samples_per_fidelity.tolist() == [0, 60]
    assert model.switch_history == []


def test_convergence_stops_learning_early() -> None:
    model = GPVIMFRL(chainwalk(), seed=0, convergence_tol=0.1, check_every=20).learn(5000)
    assert model.num_timesteps < 5000
    np.testing.assert_array_equal(model.predict(PROBE)[0], OPTIMAL)


def test_logger_records_fidelity_keys(tmp_path: Path) -> None:
    model = RMaxMFRL(chainwalk(), seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(200, log_interval=1)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in (
        "fidelity/level",
        "fidelity/samples_0",
        "fidelity/samples_1",
        "fidelity/cost",
        "rollout/ep_rew_mean",
        "time/total_timesteps",
    ):
        assert key in header


def test_progress_bar(capsys: pytest.CaptureFixture[str]) -> None:
    model = GPVIMFRL(chainwalk(), seed=0).learn(30, progress_bar=True)
    assert model.num_timesteps == 30
    err = capsys.readouterr()
    assert "30/30" in err.out + err.err, "SB3's progress bar shows the samples taken"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sigma_th": -1.0}, "sigma_th must be >= 0"),
        ({"sigma_sum_th": -1.0}, "sigma_sum_th must be >= 0"),
        ({"window": 0}, "window must be >= 1"),
        ({"beta": [1.0, 2.0, 3.0]}, "beta needs one entry per level"),
        ({"beta": -1.0}, "beta must be finite and >= 0"),
        ({"gamma": 1.0}, "gamma must be in"),
        ({"grid": Grid([0, 0], [1, 1], (2, 2))}, "does not fit the observation space"),
    ],
)
def test_bad_parameters_say_which(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GPVIMFRL(chainwalk(), **kwargs)


def test_rmax_parameters_are_checked() -> None:
    with pytest.raises(ValueError, match="m must be"):
        RMax(chainwalk(), m=0)
    with pytest.raises(ValueError, match="m_known must be"):
        RMaxMFRL(chainwalk(), m_known=0)


def test_needs_a_chain() -> None:
    with pytest.raises(TypeError, match="not a MultiFidelityEnv"):
        GPVIMFRL(gym.make("mf_gym/ChainWalk-Low-v0"))
