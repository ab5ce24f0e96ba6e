"""The deep experiment: its rows, its measures and the tables it writes."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mfrl_bench import deep
from mfrl_bench.registry import experiment
from mfrl_bench.trials import Trial


def test_every_chain_gets_mf_dqn_and_the_four_dqn_baselines_with_one_setting() -> None:
    trials = deep._deep_trials([0, 1, 2, 3, 4], smoke=False)
    chains = {t.env_id for t in trials}
    assert chains == set(deep.BUDGETS)
    for env_id, b in deep.BUDGETS.items():
        rows = [t for t in trials if t.env_id == env_id]
        assert len(rows) == 5 * min(5, b.seeds)
        names = {t.label.split(": ")[1] for t in rows}
        assert names == {
            "MF-DQN",
            "Direct DQN",
            "Frozen DQN",
            "Transferred DQN",
            "AgentSwitching DQN",
        }
        for t in rows:
            if t.learner in ("mf-dqn", "agent-switching"):
                assert t.steps == b.mf_total and t.top_steps == b.real
            else:
                assert t.steps == b.real and t.params["learner"] == "dqn"
                assert t.params["learning_rate"] == deep.DQN_SETTINGS["learning_rate"]
            if t.learner in ("frozen", "transferred"):
                assert t.params["sim_samples"] == b.sim
        mf = next(t for t in rows if t.learner == "mf-dqn")
        assert mf.params["net_arch"] == (64, 64) and "policy_kwargs" not in mf.params
    assert experiment("deep").make_trials is deep._deep_trials


def test_the_cost_penalty_makes_a_real_sample_cost_a_tenth_of_the_reward_range() -> None:
    # LaserNav declares rewards in [-50, 35] and costs (1, 10, 100)
    assert deep.cost_penalty("mf_gym/LaserNav-v0") == pytest.approx(0.1 * 85.0 / 100.0)
    # MountainCar declares none: its random samples all give -1, a range of width 1
    assert deep.cost_penalty("mf_gym/MountainCarMF-v0") == pytest.approx(0.1 / 100.0)


def test_samples_to_return_level_uses_the_running_mean_of_evaluations() -> None:
    top = [0, 100, 200, 300, 400]
    returns = [-500.0, -100.0, -500.0, -100.0, -100.0]
    assert deep.samples_to_return_level(top, returns, -150.0, 1) == (100.0, True)
    assert deep.samples_to_return_level(top, returns, -150.0, 2) == (400.0, True)
    assert deep.samples_to_return_level(top, returns, -50.0, 2) == (400.0, False)
    with pytest.raises(ValueError, match="equal"):
        deep.samples_to_return_level([0, 1], [1.0], 0.0, 1)


def _result(
    label: str, learner: str, env: str, seed: int, top: list[int], ret: list[float], spf: list[int]
) -> dict[str, Any]:
    trial = Trial("deep", learner, env, 100, seed, label=label, top_steps=None)
    from dataclasses import asdict

    return {
        "trial": asdict(trial),
        "curve": {"top": np.asarray(top), "greedy_return": np.asarray(ret)},
        "top_rewards": np.zeros(0),
        "level_rewards": [],
        "switches": [],
        "samples_per_fidelity": np.asarray(spf),
        "wall_time": 1.0,
    }


def test_the_analysis_times_each_row_to_the_level_and_ratios_against_the_best(
    tmp_path: Path,
) -> None:
    env = "mf_gym/AcrobotMF-v0"
    results = []
    top = [0, 100, 200, 300, 400, 500]
    for s in range(3):
        # over 3 evaluations: MF-DQN at -100 from 300 real samples on, Direct from 500, Frozen never
        for label, learner, ret, spf in (
            ("MF-DQN", "mf-dqn", [-500.0] + [-100.0] * 5, [3000, 600]),
            ("Direct DQN", "direct", [-500.0] * 3 + [-100.0] * 3, [0, 600]),
            ("Frozen DQN", "frozen", [-500.0] * 6, [200, 600]),
        ):
            results.append(_result(f"AcrobotMF: {label}", learner, env, s, top, ret, spf))
    files = deep._deep_analyse(results, tmp_path)
    assert {"deep.png", "deep.csv", "ratios.csv", "summary.md"} <= set(files)
    with (tmp_path / "ratios.csv").open() as f:
        ratios = {r["baseline"]: r for r in csv.DictReader(f)}
    best = ratios["Direct DQN (best)"]
    assert best["ratio of real samples to the level"] == "0.60"  # 300 / 500
    assert ratios["Frozen DQN"]["ratio of real samples to the level"] == "≤ 0.60"
    assert ratios["Frozen DQN"]["runs that never reached it (learner, baseline)"] == "0, 3"
    with (tmp_path / "summary.csv").open() as f:
        rows = {r["learner"]: r for r in csv.DictReader(f)}
    assert rows["MF-DQN"]["total cost"] == "63000 ± 0"  # 3000 x 1 + 600 x 100
    assert rows["Frozen DQN"]["real samples to the level"].endswith("(3 never: a lower bound)")


@pytest.mark.slow
def test_the_smoke_run_writes_its_tables(tmp_path: Path) -> None:
    from mfrl_bench.cli import reproduce

    files = reproduce("deep", tmp_path, seeds=1, smoke=True, progress=False)
    assert "summary.md" in files and (tmp_path / "deep.png").stat().st_size > 0
    assert deep.reproduce_sac(1, tmp_path / "sac", smoke=True)


def test_a_chain_where_nothing_is_learned_gets_no_level_and_no_ratio(tmp_path: Path) -> None:
    env = "mf_gym/MountainCarMF-v0"
    results = [
        _result(f"MountainCarMF: {label}", learner, env, s, [0, 100, 200], [-200.0] * 3, [0, 200])
        for s in range(2)
        for label, learner in (("MF-DQN", "mf-dqn"), ("Direct DQN", "direct"))
    ]
    deep._deep_analyse(results, tmp_path)
    text = (tmp_path / "summary.md").read_text()
    assert "nothing was learned within the budget" in text
    with (tmp_path / "ratios.csv").open() as f:
        assert not list(csv.DictReader(f))
