"""The reward experiment's figures: reward levels, samples to a level, bootstrap ratios, probes."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import mf_gym
from mfrl_bench.callbacks import probe_grid, trial_evaluation
from mfrl_bench.model_free import (
    LEVEL_SHARE,
    LEVEL_WINDOW,
    PAPER_SIM_SAMPLES,
    _reward_analyse,
    _reward_trials,
)
from mfrl_bench.registry import PPO_DEFAULTS, learner_spec, parse_params
from mfrl_bench.tables import bootstrap_ratio, running_level, samples_to_level
from mfrl_bench.trials import Trial, build_learner

# ---------------------------------------------------------------------- levels


def test_running_level_is_the_trailing_mean() -> None:
    r = np.arange(10, dtype=float)
    np.testing.assert_allclose(running_level(r, 4), [1.5 + i for i in range(7)])
    assert running_level(r, 11).size == 0
    with pytest.raises(ValueError, match="window must be at least 1, got 0"):
        running_level(r, 0)


def test_samples_to_level_counts_until_the_window_mean_reaches_the_target() -> None:
    rewards = np.r_[np.zeros(50), np.full(50, 10.0)]
    n, ok = samples_to_level(rewards, 9.0, 10)
    assert ok and n == 59  # the window of samples 50..59 holds 9 tens and one zero
    n, ok = samples_to_level(rewards, 11.0, 10)
    assert not ok and n == 100  # never: all its samples, a lower bound
    with pytest.raises(ValueError, match="target must be a finite reward level"):
        samples_to_level(rewards, float("nan"), 10)


# ---------------------------------------------------------------------- bootstrap


def test_bootstrap_ratio_covers_the_true_ratio() -> None:
    rng = np.random.default_rng(0)
    covered, widths = 0, []
    for rep in range(200):
        num = rng.normal(50.0, 10.0, size=10)
        den = rng.normal(100.0, 10.0, size=10)
        ratio, low, high = bootstrap_ratio(num, den, n_boot=2000, seed=rep)
        assert low <= ratio <= high
        covered += low <= 0.5 <= high
        widths.append(high - low)
    assert 0.85 <= covered / 200 <= 1.0  # a 95% percentile interval, near its nominal rate
    assert 0.05 < float(np.mean(widths)) < 0.3


def test_bootstrap_ratio_pairs_seeds_and_is_reproducible() -> None:
    base = np.array([100.0, 300.0, 500.0, 700.0, 900.0])
    num = 0.5 * base  # the learner halves each seed's count: a paired ratio of exactly 0.5
    ratio, low, high = bootstrap_ratio(num, base)
    assert (ratio, low, high) == pytest.approx((0.5, 0.5, 0.5))
    _, ulow, uhigh = bootstrap_ratio(num, base, paired=False)
    assert ulow < 0.4 and uhigh > 0.6  # independent resampling ignores the pairing
    assert bootstrap_ratio(num, base, seed=3) == bootstrap_ratio(num, base, seed=3)
    nan = bootstrap_ratio([1.0], [0.0])
    assert all(np.isnan(x) for x in nan)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([], [1.0]), "the numerator has no values"),
        (([1.0], [np.inf]), "the denominator has non-finite values"),
        (([1.0, 2.0], [1.0]), "paired sides need one value per seed each, got 2 and 1"),
    ],
)
def test_bootstrap_ratio_names_bad_input(args: tuple[Any, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        bootstrap_ratio(*args)


def test_bootstrap_ratio_names_bad_settings() -> None:
    with pytest.raises(ValueError, match="n_boot must be at least 1, got 0"):
        bootstrap_ratio([1.0], [1.0], n_boot=0)
    with pytest.raises(ValueError, match=r"level must be in \(0, 1\), got 1.0"):
        bootstrap_ratio([1.0], [1.0], level=1.0)


# ---------------------------------------------------------------------- the analysis


def _result(label: str, seed: int, rewards: np.ndarray, sim: int = 0) -> dict[str, Any]:
    n = len(rewards)
    return {
        "trial": {
            "label": f"LaserNav: {label}",
            "learner": "x",
            "seed": seed,
            "env_id": "mf_gym/LaserNav-v0",
        },
        "curve": {"top": np.array([0, n]), "greedy_return": np.array([0.0, 1.0])},
        "top_rewards": rewards,
        "samples_per_fidelity": np.array([sim, 0, n]),
        "wall_time": 1.0,
    }


def _ramp(reach: int, n: int, top: float = 20.0, low: float = 10.0) -> np.ndarray:
    return np.where(np.arange(n) < reach, low, top).astype(float)


def test_reward_analysis_times_every_learner_to_the_same_level(tmp_path: Path) -> None:
    results = []
    for seed, jitter in enumerate((0, 40, 80, 120, 160)):
        results.append(_result("GPQ-MFRL", seed, _ramp(200 + jitter, 1000), sim=3000))
        results.append(_result("GPQ", seed, _ramp(500 + 2 * jitter, 1000)))
        results.append(_result("Direct DQN", seed, _ramp(1500, 3000)))
        results.append(_result("random", seed, np.full(1000, 10.0)))
        results.append(_result("avoider", seed, np.full(1000, 25.0)))  # a ceiling, not a target
    files = _reward_analyse(results, tmp_path)
    assert "reward_lasernav.png" in files and (tmp_path / "reward_lasernav.png").stat().st_size
    with (tmp_path / "ratios.csv").open() as f:
        ratios = {row["baseline"]: row for row in csv.DictReader(f)}
    assert set(ratios) == {"GPQ (best)", "Direct DQN"}  # the scripted rows are no baselines
    # target 18 = 90 % of 20: reached once the window holds 80 twenties
    row = ratios["GPQ (best)"]
    expected = np.mean([280 + j for j in (0, 40, 80, 120, 160)]) / np.mean(
        [580 + 2 * j for j in (0, 40, 80, 120, 160)]
    )
    assert float(row["ratio of real samples to the level"]) == pytest.approx(expected, abs=0.005)
    low, high = (float(x) for x in row["95% CI (seeds resampled)"].strip("[]").split(","))
    assert low <= expected <= high and high - low < 0.2
    assert row["runs that never reached it (learner, baseline)"] == "0, 0"
    assert ratios["Direct DQN"]["runs that never reached it (learner, baseline)"] == "0, 0"
    text = (tmp_path / "summary.md").read_text()
    assert "Target level: 18.00" in text and f"{LEVEL_SHARE:.0%}" in text
    assert f"over {LEVEL_WINDOW} real samples" in text
    with (tmp_path / "summary.csv").open() as f:
        rows = {r["learner"]: r for r in csv.DictReader(f)}
    assert rows["random"]["real samples to the level"] == "1000 ± 0 (5 never: a lower bound)"


def test_reward_trials_hold_both_families_on_the_same_seeds() -> None:
    trials = _reward_trials([0, 1], smoke=False)
    rows = {t.label for t in trials if t.env_id == "mf_gym/LaserNav-v0"}
    for name in (
        "GPQ-MFRL",
        "GPQ",
        "Direct DQN",
        "Direct PPO",
        "AgentSwitching DQN",
        "random",
        "avoider",
    ):
        assert f"LaserNav: {name}" in rows
    for family in ("GPQ", "DQN", "PPO"):
        for kind in ("Frozen", "Transferred"):
            assert f"LaserNav: {kind} {family}, {PAPER_SIM_SAMPLES} sim" in rows
    assert any(t.params.get("sim_samples", 0) > PAPER_SIM_SAMPLES for t in trials)
    assert {t.seed for t in trials} == {0, 1}
    assert (
        len({(t.eval_every, t.eval_max_steps) for t in trials if t.env_id.endswith("Nav-v0")}) == 1
    )
    gpq_mfrl = [t for t in trials if t.learner == "gpq-mfrl"]
    assert gpq_mfrl and all(not t.params for t in gpq_mfrl)  # the learner's own defaults
    assert any(t.env_id == "mf_gym/LaserNav180-v0" for t in trials)


# ---------------------------------------------------------------------- learners by name


def test_ppo_and_agent_switching_are_learners_by_name() -> None:
    env = gym.make("mf_gym/ChainWalk-v0")
    model = build_learner(
        Trial("t", "direct", "mf_gym/ChainWalk-v0", 10, 0, params={"learner": "ppo"}), env
    )
    assert model.model.n_steps == PPO_DEFAULTS["n_steps"]
    spec = learner_spec("agent-switching")
    params = parse_params(["cost_penalty=0.01", "learning_starts=5"], spec)
    assert params == {"cost_penalty": 0.01, "learning_starts": 5}
    switching = build_learner(
        Trial("t", "agent-switching", "mf_gym/ChainWalk-v0", 10, 0, params=params),
        gym.make("mf_gym/ChainWalk-v0"),
    )
    assert type(switching).__name__ == "AgentSwitching" and switching.cost_penalty == 0.01
    assert type(switching.model).__name__ == "DQN"
    with pytest.raises(Exception, match="unknown inner learner 'sac'; choose from: avoider"):
        parse_params(["learner=sac"], learner_spec("direct"))


# ---------------------------------------------------------------------- value-change probes


def test_probe_grid_is_the_papers_on_seven_beams_and_sectors_on_more() -> None:
    grid = probe_grid(gym.spaces.Box(1e-3, 5.0, (7,)))
    assert grid is not None and grid.shape == (2187, 7)
    assert len({tuple(row) for row in grid}) == 2187
    assert set(np.unique(grid)) == {1.0, 3.0, 5.0}
    wide = probe_grid(gym.spaces.Box(0.0, 5.0, (180,)))
    assert wide is not None and wide.shape == (2187, 180)
    # each of the 7 sectors is a contiguous run of beams that read one value
    sectors = np.diff(wide, axis=1) != 0
    assert sectors.sum(axis=1).max() <= 6
    assert probe_grid(gym.spaces.Box(0.0, 21.0, (2,))) is None  # a position, not a fan
    assert probe_grid(gym.spaces.Box(-np.inf, np.inf, (2,))) is None
    assert probe_grid(gym.spaces.Discrete(4)) is None


def test_levels_extra_uses_the_paper_probes_on_lasernav_and_a_walk_elsewhere() -> None:
    lasernav = gym.make("mf_gym/LaserNav-v0").unwrapped
    ev = trial_evaluation(
        Trial("t", "gpq-mfrl", "mf_gym/LaserNav-v0", 10, 0, extras=("levels",)), lasernav
    )
    assert ev.probes is not None and ev.probes.shape == (2187, 7)
    few = trial_evaluation(
        Trial("t", "gpq-mfrl", "mf_gym/LaserNav-v0", 10, 0, extras=("levels",), max_probes=27),
        lasernav,
    )
    assert few.probes.shape == (27, 7)
    np.testing.assert_array_equal(few.probes[[0, -1]], ev.probes[[0, -1]])  # spread over all
    walk = gym.make("mf_gym/GridNav-v0").unwrapped
    ev = trial_evaluation(
        Trial("t", "gpq-mfrl", "mf_gym/GridNav-v0", 10, 0, extras=("levels",)), walk
    )
    assert ev.probes is not None and ev.probes.shape[0] == 32
    assert mf_gym.CHAIN_IDS


def test_a_learner_that_never_reaches_the_level_gets_a_lower_bound(tmp_path: Path) -> None:
    results = []
    for seed in range(3):
        stuck = np.full(100, 10.0) if seed == 0 else _ramp(300, 1000)  # 100 real samples only
        results.append(_result("GPQ-MFRL", seed, stuck))
        results.append(_result("GPQ", seed, _ramp(600, 1000)))
        results.append(_result("Frozen GPQ, 100 sim", seed, np.full(1000, 12.0)))
    _reward_analyse(results, tmp_path)
    with (tmp_path / "ratios.csv").open() as f:
        ratios = {row["baseline"]: row for row in csv.DictReader(f)}
    # the run stuck at 100 real samples counts 100: the true ratio can only be larger
    assert ratios["GPQ (best)"]["ratio of real samples to the level"].startswith("≥ ")
    assert ratios["GPQ (best)"]["runs that never reached it (learner, baseline)"] == "1, 0"
    frozen = ratios["Frozen GPQ, 100 sim"]
    assert frozen["ratio of real samples to the level"].startswith("unbounded: ")


def test_a_learner_that_never_goes_up_has_no_ratio(tmp_path: Path) -> None:
    results = []
    for seed in range(2):
        results.append(_result("GPQ-MFRL", seed, np.zeros(0), sim=3000))
        results.append(_result("GPQ", seed, _ramp(100, 300)))
    _reward_analyse(results, tmp_path)
    with (tmp_path / "ratios.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert row["ratio of real samples to the level"] == "n/a: no real sample in any run"
    with (tmp_path / "summary.csv").open() as f:
        rows = {r["learner"]: r for r in csv.DictReader(f)}
    assert rows["GPQ-MFRL"]["N: real samples every run took"] == "300"  # the runs that took any
    assert rows["GPQ-MFRL"]["final level (last 100)"] == "nan ± nan"
