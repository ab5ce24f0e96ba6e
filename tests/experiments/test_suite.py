"""``mfrl reproduce suite``: the rows of every chain, the return level, and a smoke run."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from mf_agents.experiments.cli import reproduce
from mf_agents.experiments.registry import experiment
from mf_agents.experiments.suite import (
    LEVEL_SHARE,
    SUITE_BUDGETS,
    _ratio_rows,
    _rows,
    level_target,
    to_level,
)


def _run(greedy: list[float], top: list[int], samples: list[list[int]]) -> dict:
    return {"curve": {"greedy_return": greedy, "top": top, "samples": samples}}


def test_the_level_is_a_share_of_the_best_final_return_either_sign() -> None:
    groups = {
        "a": [_run([0.0, 100.0], [0, 1], [[0, 0], [0, 1]])] * 2,
        "b": [_run([0.0, 300.0], [0, 1], [[0, 0], [0, 1]])],
    }
    assert level_target(groups) == (pytest.approx(LEVEL_SHARE * 300.0), "b")
    low = {"a": [_run([-500.0, -100.0], [0, 1], [[0, 0], [0, 1]])]}
    assert level_target(low)[0] == pytest.approx(-100.0 - (1 - LEVEL_SHARE) * 100.0)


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


def test_every_chain_gets_both_families_and_gp_rows_only_where_they_run() -> None:
    for env_id, budgets in SUITE_BUDGETS.items():
        labels = [label for label, *_ in _rows(env_id, budgets)]
        for family in ("DQN", "PPO"):
            for kind in ("Direct", "Frozen", "Transferred"):
                assert f"{kind} {family}" in labels, (env_id, kind, family)
        assert "AgentSwitching DQN" in labels
        assert ("GPQ-MFRL" in labels) == (budgets.gp_real > 0) == ("GPQ" in labels)
    trials = experiment("suite").make_trials([0, 1], False)
    assert {t.env_id for t in trials} == set(SUITE_BUDGETS)
    assert all(t.top_steps is None or t.top_steps <= t.steps for t in trials)
    switching = [t for t in trials if t.learner == "agent-switching"]
    assert all(0 < t.params["cost_penalty"] < 1 for t in switching)


@pytest.mark.slow  # 10-20 s; test_experiments.py smoke-runs every experiment in the default run
def test_smoke_writes_a_table_a_figure_and_ratios_per_chain(tmp_path: Path) -> None:
    files = reproduce("suite", tmp_path, seeds=1, smoke=True, progress=False)
    assert {"cartpolemf.png", "curves.csv", "ratios.csv", "chains.csv", "summary.md"} <= set(files)
    with (tmp_path / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    learners = {r["learner"] for r in rows}
    assert {"GPQ-MFRL", "GPQ", "Direct DQN", "Transferred PPO", "AgentSwitching DQN"} <= learners
    frozen = next(r for r in rows if r["learner"] == "Frozen DQN")
    assert frozen["simulator samples"].startswith("40 ")  # its simulator phase, counted
    text = (tmp_path / "summary.md").read_text()
    assert text.startswith("# suite") and "## CartPoleMF" in text
