"""vi-vs-q: GP-VI-MFRL against GPQ-MFRL on LaserNav (planning on readings) and GridNav."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mfrl_bench.registry import experiment
from mfrl_bench.trials import Trial, run_trial
from mfrl_bench.vi_vs_q import CHAINS, LASER_BUDGET, LEARNERS

VI_VS_Q = experiment("vi-vs-q")


def test_ten_seeds_both_learners_on_both_chains_labelled_by_chain() -> None:
    assert VI_VS_Q.default_seeds == 10
    trials = VI_VS_Q.make_trials(list(range(10)), False)
    assert len(trials) == 2 * 2 * 10
    labels = {(t.label, t.env_id) for t in trials}
    assert labels == {(f"{lr}, {c}", env) for lr in LEARNERS for c, env in CHAINS.items()}
    total, top, every, _ = LASER_BUDGET
    laser = [t for t in trials if t.env_id == CHAINS["LaserNav"]]
    assert all(
        (t.steps, t.top_steps, t.eval_every, t.eval_max_steps) == LASER_BUDGET for t in laser
    )
    assert sorted({t.seed for t in laser}) == list(range(10))
    assert top < total and every <= top


def _result(label: str, env_id: str, seed: int, top_rewards: list[float]) -> dict[str, Any]:
    top = len(top_rewards)
    return {
        "trial": {
            "label": label,
            "learner": label.split(",")[0],
            "env_id": env_id,
            "seed": seed,
            "eval_max_steps": 200,
        },
        "curve": {
            "step": np.array([0, 50, 100]),
            "top": np.array([0, top // 2, top]),
            "samples": np.array([[0, 0, 0], [40, 10, top // 2], [60, 40 - top, top]]),
            "greedy_return": np.array([10.0, 20.0, 30.0 + seed]),
            "value": np.array([0.0, 0.0, 0.0]),
            "wall": np.array([0.0, 1.0, 2.0]),
        },
        "top_rewards": np.asarray(top_rewards, dtype=np.float64),
        "switches": [],
        "samples_per_fidelity": np.array([60, 40 - top, top]),
        "wall_time": 2.0,
    }


def test_lasernav_table_counts_the_real_samples_of_the_runs_that_got_there(tmp_path: Path) -> None:
    laser, grid = CHAINS["LaserNav"], CHAINS["GridNav"]
    results = [
        _result("gpvi-mfrl, LaserNav", laser, 0, [10.0, 20.0, 30.0, 40.0]),
        _result("gpvi-mfrl, LaserNav", laser, 1, [1.0, 2.0, 3.0]),
        _result("gpq-mfrl, LaserNav", laser, 0, []),
        _result("gpq-mfrl, LaserNav", laser, 1, [-50.0, 5.0, 5.0, 5.0, 5.0]),
        _result("gpvi-mfrl, GridNav", grid, 0, [0.0, 100.0]),
        _result("gpq-mfrl, GridNav", grid, 0, [0.0, -50.0]),
    ]
    files = VI_VS_Q.analyse(results, tmp_path)
    assert {"vi_vs_q_lasernav.png", "vi_vs_q_gridnav.png", "summary.md"} <= set(files)
    with (tmp_path / "summary.csv").open() as f:
        rows = {r["learner"]: r for r in csv.DictReader(f)}
    assert list(rows) == ["gpvi-mfrl, LaserNav", "gpq-mfrl, LaserNav"]  # GridNav: 2nd table
    vi, q = rows["gpvi-mfrl, LaserNav"], rows["gpq-mfrl, LaserNav"]
    # the fewest real samples of a run that reached the top: 3
    assert vi["cumulative reward, first 3 real samples"] == "33 ± 27"  # 60 and 6
    assert q["cumulative reward, first 3 real samples"] == "-40 ± 0"  # the one run up there
    assert (vi["runs reaching the top"], q["runs reaching the top"]) == ("2/2", "1/2")
    assert q["mean reward per real sample"] == "-6.0 ± 0.0"
    assert (vi["collisions in the first 3"], q["collisions in the first 3"]) == (
        "0.0 ± 0.0",
        "1.0 ± 0.0",
    )
    assert vi["final greedy return"] == "30 ± 0"  # 30 and 31: one decimal short of a tie
    assert vi["samples per level"] == "60 / 36 / 4"  # (37 + 36) / 2 rounds to even
    text = (tmp_path / "summary.md").read_text()
    assert "gpvi-mfrl, GridNav" in text and "3 bins per beam" in text
    with (tmp_path / "vi_vs_q_lasernav.csv").open() as f:
        curve = list(csv.DictReader(f))
    assert len(curve) == 4 * 3 and {"middle_samples", "greedy_return"} <= set(curve[0])


@pytest.mark.slow
def test_gpvi_mfrl_on_lasernav_reaches_the_top_level() -> None:
    """A short LaserNav trial of the experiment's kind: GP-VI-MFRL plans on the readings and
    climbs the chain to the real level within 400 samples."""
    trial = Trial(
        "vi-vs-q",
        "gpvi-mfrl",
        CHAINS["LaserNav"],
        400,
        0,
        top_steps=20,
        eval_every=100,
        eval_max_steps=50,
    )
    result = run_trial(trial)
    assert len(result["top_rewards"]) == 20
    assert result["samples_per_fidelity"][0] > result["samples_per_fidelity"][2]
