"""``mfrl reproduce suite``: the rows of every chain, the return level, and a smoke run."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from mfrl_bench.cli import reproduce
from mfrl_bench.registry import experiment
from mfrl_bench.suite import (
    LEVEL_SHARE,
    SUITE_BUDGETS,
    _ratio_rows,
    _rows,
    level_target,
    to_level,
)


def _run(greedy: list[float], top: list[int], samples: list[list[int]]) -> dict:
    return {"curve": {"greedy_return": greedy, "top": top, "samples": samples}}


def test_the_level_is_a_share_of_the_way_from_the_start_to_the_best_final_return() -> None:
    groups = {
        "a": [_run([0.0, 100.0], [0, 1], [[0, 0], [0, 1]])] * 2,
        "b": [_run([30.0, 300.0], [0, 1], [[0, 0], [0, 1]])],
    }
    # from the runs' mean first return (10) to the best final one (300)
    assert level_target(groups) == (pytest.approx(10.0 + LEVEL_SHARE * 290.0), "b")
    low = {"a": [_run([-500.0, -100.0], [0, 1], [[0, 0], [0, 1]])]}
    assert level_target(low)[0] == pytest.approx(-500.0 + LEVEL_SHARE * 400.0)


def test_a_run_reaches_the_level_where_it_stays_there_and_pays_what_it_spent() -> None:
    costs = np.array([1.0, 100.0])
    # it touches the level at the second evaluation, falls back, and stays from the fourth
    run = _run(
        [0.0, 10.0, 0.0, 10.0, 12.0],
        [0, 5, 10, 20, 30],
        [[0, 0], [50, 5], [100, 10], [100, 20], [100, 30]],
    )
    assert to_level(run, 9.0, costs) == (20.0, 100.0 + 2000.0, True)
    # a run that ends below counts everything it took: a lower bound
    assert to_level(run, 11.0, costs) == (30.0, 3100.0, True)
    assert to_level(run, 13.0, costs) == (30.0, 3100.0, False)


def test_the_learners_that_use_the_cheap_level_are_compared_with_the_best_top_only_one() -> None:
    reached = {
        "C: GPQ-MFRL": [(10.0, 1000.0, True), (20.0, 3000.0, True)],
        "C: GPQ": [(40.0, 4000.0, True), (60.0, 6000.0, True)],
        "C: Direct DQN": [(100.0, 10000.0, True), (80.0, 8000.0, False)],
        "C: Frozen DQN": [(0.0, 500.0, True), (0.0, 500.0, True)],
    }
    rows = {r["learner"]: r for r in _ratio_rows(reached)}
    assert set(rows) == {"GPQ-MFRL", "Frozen DQN"}  # GPQ and Direct are the top-only ones
    assert rows["GPQ-MFRL"]["against"].startswith("GPQ ")  # reached the level in both runs
    assert rows["GPQ-MFRL"]["ratio of real samples to the level"] == "0.30"
    assert rows["GPQ-MFRL"]["ratio of cost to the level"] == "0.40"
    assert rows["Frozen DQN"]["ratio of real samples to the level"] == "0.00"


def test_every_suite_chain_has_rows_of_both_families_where_they_apply() -> None:
    import mf_gym.suite

    assert set(SUITE_BUDGETS) == {f"mf_gym/{n}-v0" for n in mf_gym.suite.SUITE}
    for env_id, budgets in SUITE_BUDGETS.items():
        labels = [label for label, *_ in _rows(env_id, budgets)]
        box = "sac" in budgets.families
        name = "SAC" if box else "PPO"
        for kind in ("Direct", "Frozen", "Transferred"):
            assert f"{kind} {name}" in labels, (env_id, kind)
        assert f"AgentSwitching {name}" in labels
        assert ("MF-SAC" if box else "MF-DQN") in labels
        assert box or "Direct DQN" in labels  # MF-DQN's top-only counterpart
        assert ("GPQ-MFRL" in labels) == (budgets.gp_real > 0) == ("GPQ" in labels)
        # GP-VI needs the chain's planner grid: MountainCar's only
        gpvi = "GP-VI-MFRL" in labels
        assert gpvi == ("GP-VI" in labels) == ("MountainCar" in env_id)
    trials = experiment("suite").make_trials([0, 1, 2, 3, 4], False)
    assert {t.env_id for t in trials} == set(SUITE_BUDGETS)
    assert all(t.top_steps is None or t.top_steps <= t.steps for t in trials)
    switching = [t for t in trials if t.learner == "agent-switching"]
    assert all(0 < t.params["cost_penalty"] < 1 for t in switching)
    seeds = {e: {t.seed for t in trials if t.env_id == e} for e in SUITE_BUDGETS}
    assert seeds["mf_gym/HopperMF-v0"] == {0, 1, 2}  # the dear chains run fewer seeds
    assert seeds["mf_gym/CartPoleMF-v0"] == {0, 1, 2, 3, 4}
    # the DQN and SAC rows and MF-DQN / MF-SAC share the deep experiment's settings
    for t in trials:
        if t.params.get("learner") in ("dqn", "sb3-sac") or t.learner in ("mf-dqn", "mf-sac"):
            assert t.params["learning_rate"] == 1e-3 and t.params["batch_size"] == 64, t.label


def test_a_box_chain_given_a_discrete_family_is_refused() -> None:
    from mfrl_bench.suite import ChainBudgets

    with pytest.raises(ValueError, match="PendulumMF-v0 has Box actions"):
        _rows("mf_gym/PendulumMF-v0", ChainBudgets(10, 10, 20, 0, 0, 10))


def test_no_level_when_no_learner_ends_above_the_start() -> None:
    flat = {"a": [_run([-200.0, -200.0], [0, 1], [[0, 0], [0, 1]])]}
    target, best = level_target(flat)
    assert np.isnan(target) and best == "a"


@pytest.mark.slow  # 10-20 s; test_experiments.py smoke-runs every experiment in the default run
def test_smoke_writes_a_table_a_figure_and_ratios_per_chain(tmp_path: Path) -> None:
    files = reproduce("suite", tmp_path, seeds=1, smoke=True, progress=False)
    assert {"mountaincarmf.png", "pendulummf.png", "ratios.csv", "chains.csv"} <= set(files)
    with (tmp_path / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    learners = {(r["chain"], r["learner"]) for r in rows}
    assert {
        ("MountainCarMF", "GPQ-MFRL"),
        ("MountainCarMF", "GP-VI-MFRL"),
        ("MountainCarMF", "GP-VI"),
        ("MountainCarMF", "AgentSwitching PPO"),
        ("MountainCarMF", "MF-DQN"),
        ("PendulumMF", "Transferred SAC"),
        ("PendulumMF", "AgentSwitching SAC"),
        ("PendulumMF", "MF-SAC"),
    } <= learners
    frozen = next(r for r in rows if r["learner"] == "Frozen PPO")
    assert frozen["simulator samples"].startswith("40 ")  # its simulator phase, counted
    text = (tmp_path / "summary.md").read_text()
    assert text.startswith("# suite") and "## PendulumMF" in text
