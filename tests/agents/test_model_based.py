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
from mf_agents.model_based import GPVI, GPVIMFRL, RMax, RMaxMFRL
from mf_gym import Grid

LEARNERS = [GPVIMFRL, GPVI, RMaxMFRL, RMax]
# Reachable positions below the obstacle at the top level: the optimal action there is "left".
PROBE = np.arange(1, 5, dtype=np.float32)[:, None]
OPTIMAL = np.zeros(4, dtype=np.int64)


# ChainWalk's transitions change from one cell to the next (the obstacle). The fixed 2.5-cell
# kernel needed a short one here (0.7, σ_th = 0.3, σ_th^sum = 1); the default learner fits its
# kernels from the data and needs none (8 seeds: 3.75 top samples to the optimum against the
# short fixed kernel's 4.0 and RMax-MFRL's 4.25).
CHAINWALK_GP: dict[str, Any] = {}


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


@pytest.mark.slow  # an effect size (about 11 s of CPU); seed 0 of each: the test above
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


@pytest.mark.slow  # an effect size over 8 seeds (about 15 s of CPU)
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


def test_gpvi_mfrl_reaches_the_goal_on_gridnav() -> None:
    """Seed 0 of the slow test below: GP-VI-MFRL's greedy policy reaches GridNav's goal."""
    from mfrl_bench.convergence import samples_to_target
    from mfrl_bench.trials import Trial, run_trial

    trial = Trial("test", "gpvi-mfrl", "mf_gym/GridNav-v0", 4000, 0, top_steps=800)
    curve = run_trial(trial)["curve"]
    n, reached = samples_to_target(curve["top"], curve["greedy_return"], 100.0)
    assert reached and n <= 800, n


@pytest.mark.slow  # an effect size over 3 seeds (about 25 s of CPU)
def test_gp_learner_needs_fewer_top_samples_than_rmax_on_gridnav() -> None:
    """The paper's direction of effect: the GP generalises where the table has to visit."""
    from mfrl_bench.convergence import samples_to_target
    from mfrl_bench.trials import Trial, run_trial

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


# ---------------------------------------------------------------- issue 17: self-correction, fits
def gridnav_learner(**kwargs: Any) -> GPVIMFRL:
    # the self-correcting learner (not the default since the generated chains) on GridNav
    kwargs.setdefault("self_correcting", True)
    return GPVIMFRL(gym.make("mf_gym/GridNav-v0"), seed=0, fit_kernel=False, **kwargs)


def test_a_wall_hit_spread_by_the_kernel_does_not_block_an_untried_pair() -> None:
    """One hit at the top (east from (10, 10) stays put) makes the long kernel predict hits
    east of the cells around it. The paper's planner believes them; the self-correcting one
    keeps their value without that belief until they are tried, and believes the pair's own."""
    here, beside = np.array([10.5, 10.5]), np.array([10.5, 11.5])
    q: dict[bool, float] = {}
    for correcting in (False, True):
        model = gridnav_learner(self_correcting=correcting)
        for x in range(2, 16, 2):  # free moves east at the grid level: the typical move
            model.models[0].add(np.array([x + 0.5, 3.5]), 1, np.array([x + 1.5, 3.5]))
        top = model.models[model.top]
        top.add(here, 1, here)  # east, no move: a hit
        model._replan(changed=model.levels, action=1)
        model._replan(changed=model.top, action=1)  # doubts are decided on the last plan
        cell = model._cell(beside)
        assert top.std()[cell, 1] <= model.sigma_th, "the neighbour is known by generalisation"
        q[correcting] = float(model.q_values(model.top)[cell, 1])
        if correcting:
            # the pair's own hit is believed: its own sample settles it
            assert model.q_values(model.top)[model._cell(here), 1] < q[True] - 10.0
            top.add(beside, 1, beside + np.array([1.0, 0.0]))  # tried: it moves after all
            model._replan(changed=model.top, action=1)
            model._replan(changed=model.top, action=1)
            assert model.q_values(model.top)[cell, 1] > q[False] + 10.0
    assert q[False] < q[True] - 10.0, q


def test_generalised_knowledge_at_least_as_good_is_still_used() -> None:
    """Self-correction keeps the GP's gain: an untried pair that its neighbours predict to
    move like the action's typical move stays known, and is not doubted."""
    model = gridnav_learner()
    for level in model.levels:  # both levels saw the same free moves north
        for x in (3.5, 4.5, 5.5):
            model.models[level].add(np.array([x, 10.5]), 0, np.array([x, 11.5]))
    model._replan(changed=model.levels, action=0)
    model._replan(changed=model.levels, action=0)
    assert model._untrusted is not None and model._mask is not None
    i = model._plan_index(model.top)
    cell = model._cell(np.array([4.5, 11.5]))  # untried, known from its neighbours
    assert model.models[model.top].own_counts()[cell, 0] == 0
    assert model._mask[i][cell, 0] and not model._untrusted[i][cell, 0]
    assert model._uncertainty(np.array([4.5, 11.5]), 0, model.top) <= model.sigma_th


def test_paper_algorithm_plans_once_and_fixes_the_kernel() -> None:
    from mf_agents.model_based.gpvi import PAPER_ALGORITHM
    from mf_agents.model_based.models import default_transition_kernel

    model = GPVIMFRL(chainwalk(), seed=0, **PAPER_ALGORITHM).learn(150)
    assert model._untrusted is None, "the paper's planner doubts nothing"
    kernel = default_transition_kernel()
    for gp in model.models[model.top].gps:
        np.testing.assert_array_equal(gp.kernel.lengthscales(1), kernel.lengthscales(1))
        assert gp.kernel.noise == kernel.noise


def test_kernels_are_fitted_from_the_cheap_level_and_carried_up() -> None:
    """A noisy level fits a large noise; the level above starts from that fit until it fits
    its own."""
    from mf_agents.model_based.models import FIT_FROM, GPTransitionModel

    grid = gym.make("mf_gym/GridNav-v0").unwrapped.grid  # type: ignore[attr-defined]
    low, high = GPTransitionModel(grid, 4, fit=True), GPTransitionModel(grid, 4, fit=True)
    low.above, high.level = high, 1
    rng = np.random.default_rng(0)
    start = 1e-2
    for _ in range(FIT_FROM):
        s = np.floor(rng.uniform(2, 19, size=2)) + 0.5
        low.add(s, 0, s + np.array([0.0, 1.0]) + np.rint(rng.normal(0.0, 0.7, size=2)))
    fitted = low.gps[0].kernel
    assert low.fitted_at[0] == FIT_FROM and fitted.noise > 10 * start
    assert low.changed_levels == [0, 1], "the level above took the new kernel"
    np.testing.assert_allclose(high.gps[0].kernel.lengthscales(2), fitted.lengthscales(2))
    assert high.gps[0].kernel.outputscale == fitted.outputscale == 1.0, "output scale kept"
    assert high.gps[0].kernel.noise == start, "the noise is each level's own"
    assert high.gps[1].kernel.lengthscales(2)[0] == 1.0, "other actions keep theirs"
    assert low.own_counts()[:, 0].sum() == FIT_FROM and low.own_counts()[:, 1:].sum() == 0
    state = low.state_dict()
    again = GPTransitionModel(grid, 4, fit=True)
    again.load_state_dict(state)
    np.testing.assert_allclose(again.std(), low.std())
    np.testing.assert_array_equal(again.own_counts(), low.own_counts())


def test_the_typical_move_is_the_median_so_hits_do_not_drag_it() -> None:
    """Two hits among five east moves: the mean move would be 0.6 cells, a prediction of 0.4
    would then sit within σ_th of it and not be doubted; the median is the free move."""
    model = gridnav_learner()
    low = model.models[0]
    for x, dx in ((2, 1.0), (4, 0.0), (8, 1.0), (12, 0.0), (16, 1.0)):
        s = np.array([x + 0.5, 3.5])
        low.add(s, 1, s + np.array([dx, 0.0]))
    moves = model._typical_moves([model.models[k] for k in model.levels])
    np.testing.assert_allclose(moves[1], [1.0, 0.0])
    np.testing.assert_allclose(moves[0], [0.0, 0.0])  # an action without samples: no move


def test_a_fitting_model_reverts_to_the_actions_mean_move_away_from_its_data() -> None:
    """With a zero prior mean a GP predicts "no move" (a hit on GridNav) where its data thin
    out; a fitting model's prior mean is the action's mean move, and its fit sees the targets
    less that mean (so a constant move is not explained by the longest length scale)."""
    from mf_agents.model_based.models import FIT_FROM, GPTransitionModel

    grid = gym.make("mf_gym/GridNav-v0").unwrapped.grid  # type: ignore[attr-defined]
    far = int(grid.cell_of(np.array([18.5, 18.5])))
    means = {}
    for fit in (False, True):
        model = GPTransitionModel(grid, 4, fit=fit)
        for y in range(2, 2 + FIT_FROM // 2):  # north moves along x = 2.5 and 3.5
            for x in (2.5, 3.5):
                model.add(np.array([x, y + 0.5]), 0, np.array([x, y + 1.5]))
        means[fit] = model.means()[far, 0]
        assert model.std()[far, 0] > 0.5, "far from the data the pair stays unknown"
    assert means[False][1] < 0.05, "zero prior mean: no move predicted far away"
    np.testing.assert_allclose(means[True], [0.0, 1.0], atol=1e-6)


def test_a_fitting_model_plans_a_pair_with_its_posterior_mean() -> None:
    """A known pair's remaining std is not charged as a chance of a hit: the fitting model's
    next-cell distribution is the posterior mean spread by PLAN_NOISE only; the paper's
    spreads the latent std too."""
    from mf_agents.model_based.models import GPTransitionModel

    grid = gym.make("mf_gym/GridNav-v0").unwrapped.grid  # type: ignore[attr-defined]
    stay = {}
    for fit in (False, True):
        model = GPTransitionModel(grid, 4, fit=fit)
        s = np.array([10.5, 10.5])
        model.add(s, 0, s + np.array([0.0, 1.0]))
        near = int(grid.cell_of(np.array([10.5, 11.5])))  # one cell away: generalised
        std = model.std()[near, 0]
        row = model.probabilities()[near, 0]
        stay[fit] = float(row[near])
        if fit:
            assert 0.3 < std <= 0.8, std
    assert stay[True] < 1e-3 < stay[False], stay


@pytest.mark.slow
def test_noisy_grid_self_correcting_reaches_the_goal_where_the_paper_does_not() -> None:
    """GridNav with 0.5 cells of noise on the grid level, seed 0, 2500 samples: the paper's
    Algorithm 1 (fixed 2.5-cell kernel) settles on a policy that never reaches the goal; the
    default learner reaches it."""
    from mf_agents.model_based.gpvi import PAPER_ALGORITHM
    from mfrl_bench.trials import Trial, run_trial

    final = {}
    for name, params in (("paper", PAPER_ALGORITHM), ("default", {})):
        trial = Trial(
            "test", "gpvi-mfrl", "mf_gym/GridNav-v0", 2500, 0, {"noise": 0.5}, dict(params)
        )
        final[name] = float(run_trial(trial)["curve"]["greedy_return"][-1])
    assert final == {"paper": 0.0, "default": 100.0}
