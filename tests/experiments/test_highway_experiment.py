"""``mfrl reproduce highway``: both families on the Highway chain."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from mfrl_bench.cli import reproduce
from mfrl_bench.registry import experiment
from mfrl_bench.suite import HIGHWAY_BUDGETS


def test_highway_rows_are_both_families_around_the_full_level() -> None:
    trials = experiment("highway").make_trials([0], False)
    labels = [t.label.split(": ", 1)[1] for t in trials]
    assert labels == [
        "GPQ-MFRL",
        "GPQ",
        "Direct DQN",
        "Frozen DQN",
        "Transferred DQN",
        "Direct PPO",
        "Frozen PPO",
        "Transferred PPO",
        "AgentSwitching DQN",
    ]
    assert {t.env_id for t in trials} == {"mf_gym/Highway-v0"}
    direct = next(t for t in trials if t.label.endswith("Direct DQN"))
    assert direct.steps == HIGHWAY_BUDGETS.real and direct.env_kwargs == {}
    switching = next(t for t in trials if t.learner == "agent-switching")
    assert switching.top_steps == HIGHWAY_BUDGETS.real
    assert switching.params["cost_penalty"] == pytest.approx(0.1 / 10.0)  # rewards in [0, 1]


@pytest.mark.slow
def test_highway_smoke_writes_its_table(tmp_path: Path) -> None:
    files = reproduce("highway", tmp_path, seeds=1, smoke=True, progress=False)
    assert "highway.png" in files
    with (tmp_path / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 9 and all(r["chain"] == "Highway" for r in rows)
    assert (tmp_path / "summary.md").read_text().startswith("# highway")
