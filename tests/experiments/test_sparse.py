"""sparse: GPQ-MFRL with 5/15/25 % inducing budgets and the full GP on LaserNav180."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mfrl_bench.registry import experiment
from mfrl_bench.sparse import FRACTIONS, LASERNAV180, MIDDLE, REFIT_EVERY, label_of
from mfrl_bench.trials import run_trial

SPARSE = experiment("sparse")


def test_five_seeds_four_gps_hyperparameters_refitted_every_ten_samples() -> None:
    assert SPARSE.default_seeds == 5
    trials = SPARSE.make_trials(list(range(5)), False)
    assert len(trials) == 4 * 5
    assert {t.label for t in trials} == {"sparse 5%", "sparse 15%", "sparse 25%", "full GP"}
    for t in trials:
        assert (t.learner, t.env_id) == ("gpq-mfrl", LASERNAV180)
        assert t.params["hyperparameters"] == "online"
        assert t.params["fit_every"] == t.params["refresh_every"] == REFIT_EVERY == 10
        assert t.label == label_of(t.params["inducing_fraction"])
    assert sorted({t.params["inducing_fraction"] or 1.0 for t in trials}) == [
        0.05,
        0.15,
        0.25,
        1.0,
    ]


def _result(label: str, seed: int, middle: list[float]) -> dict[str, Any]:
    n_mid = len(middle)
    return {
        "trial": {"label": label, "learner": "gpq-mfrl", "env_id": LASERNAV180, "seed": seed},
        "curve": {
            "step": np.array([100, 200, 300]),
            "top": np.array([0, 0, 5]),
            "samples": np.array([[100, 0, 0], [150, 50, 0], [170, n_mid, 5]]),
            "greedy_return": np.array([1.0, 2.0, 3.0]),
            "value": np.zeros(3),
            "wall": np.array([1.0, 2.0, 3.0 + seed]),
        },
        "top_rewards": np.ones(5),
        "level_rewards": [np.zeros(170), np.asarray(middle, dtype=np.float64), np.ones(5)],
        "switches": [],
        "samples_per_fidelity": np.array([170, n_mid, 5]),
        "wall_time": 3.0 + seed,
    }


def test_analysis_compares_the_middle_level_over_the_samples_every_run_took(
    tmp_path: Path,
) -> None:
    # per middle sample: 5 % earns 0, 15 % earns 1, 25 % about 1, the full GP 1
    reward = {0.05: 0.0, 0.15: 1.0, 0.25: 1.0, None: 1.0}
    results = [
        _result(label_of(f), s, list(reward[f] + 0.01 * s + np.zeros(100 + 10 * s)))
        for f in FRACTIONS
        for s in range(3)
    ]
    files = SPARSE.analyse(results, tmp_path)
    assert {"sparse.png", "sparse.csv", "sparse_wall.csv", "summary.md"} <= set(files)
    summary = (tmp_path / "summary.md").read_text()
    assert "first 100 middle samples" in summary  # the shortest run's middle samples
    lines = [ln for ln in summary.splitlines() if ln.startswith(("5 % → 15 %", "15 % → 25 %"))]
    assert "a clear difference" in lines[0] and "100.0" in lines[0]
    assert "no clear difference" in lines[1]
    with open(tmp_path / "sparse.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["gp"] for r in rows} == {label_of(f) for f in FRACTIONS}
    with open(tmp_path / "sparse_wall.csv") as fh:
        wall = list(csv.DictReader(fh))
    assert len(wall) == 3 * len(results) and wall[0]["samples_per_level"] == "100 0 0"
    assert MIDDLE == 1


def test_runs_with_no_middle_samples_are_reported_not_crashed(tmp_path: Path) -> None:
    results = [_result(label_of(f), 0, []) for f in FRACTIONS]
    SPARSE.analyse(results, tmp_path)
    assert "no middle-level samples" in (tmp_path / "summary.md").read_text()
    assert "no run left the lowest level" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "sparse.csv").read_text().startswith("gp,seed,middle_samples")


@pytest.mark.slow
def test_smoke_trial_runs_a_sparse_gpq_mfrl_with_refits() -> None:
    trial = next(t for t in SPARSE.make_trials([0], True) if t.label == "sparse 5%")
    result = run_trial(trial)
    assert int(np.sum(result["samples_per_fidelity"])) <= trial.steps
    assert len(result["level_rewards"]) == 3


def test_rows_share_columns_when_runs_stop_at_different_steps(tmp_path: Path) -> None:
    # a run that reaches its top budget early is evaluated at a step the others never see
    results = [_result(label_of(f), 0, [1.0] * 50) for f in FRACTIONS]
    results[0]["curve"]["step"] = np.array([100, 200, 209])
    SPARSE.analyse(results, tmp_path)
    with open(tmp_path / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(FRACTIONS)
    assert rows[0]["wall-clock at 209 samples (s)"] != "—"
    assert rows[1]["wall-clock at 209 samples (s)"] == "—"


def test_fixed_kernel_runs_report_every_gp_per_seed() -> None:
    from mfrl_bench.sparse import fixed_kernel_runs

    rows = fixed_kernel_runs([0], samples=30)
    assert [r["gp"] for r in rows] == [label_of(f) for f in FRACTIONS]
    for r in rows:
        assert sum(r["samples_per_level"]) == 30 and r["cpu_s"] >= 0
        assert r["first_switch_up"] is None  # 30 samples: before the reach is derived
