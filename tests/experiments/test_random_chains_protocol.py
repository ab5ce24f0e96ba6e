"""The random-chains protocol: its chain sets, its statistics and its early stop."""

from __future__ import annotations

import dataclasses

import pytest

from mfrl_bench.random_chains import (
    HELDOUT_BASE,
    PAIRS,
    SMOKE_OFFSET,
    chain_of,
    chain_trials,
    pair_rows,
)
from mfrl_bench.trials import run_trial


def test_the_sets_do_not_overlap_and_cycle_through_the_cases() -> None:
    tune = {chain_of(i, 0)[1]["seed"] for i in range(64)}
    held = {chain_of(i, HELDOUT_BASE)[1]["seed"] for i in range(64)}
    assert not tune & held
    cases = {
        (env_id, kw["n_levels"], kw["declare_range"])
        for env_id, kw in (chain_of(i, HELDOUT_BASE) for i in range(8))
    }
    assert len(cases) == 8  # both families x 2 and 3 levels x declared or not
    smoke = chain_trials("random-chains", HELDOUT_BASE, 2, smoke=True)
    assert all(t.env_kwargs["seed"] >= HELDOUT_BASE + SMOKE_OFFSET for t in smoke)
    assert {t.label for t in smoke} == {label for pair in PAIRS for label in pair}


def test_pair_rows_counts_wins_failures_and_ratios() -> None:
    a, b = ("env", 1), ("env", 2)
    c, d = ("env", 3), ("env", 4)
    outcomes = {
        # reached with fewer; reached where single failed; failed where single reached; neither
        "MF": {a: (True, 10), b: (True, 50), c: (False, 1500), d: (False, 1500)},
        "S": {a: (True, 100), b: (False, 1500), c: (True, 300), d: (False, 1500)},
    }
    (row,) = pair_rows(outcomes, [("MF", "S")])
    assert row["chains"] == "4"
    assert row["fewer real samples"] == "50 %"
    assert row["fails where single succeeds"] == "25 %"
    assert row["neither"] == "1"
    assert row["reached (MF / single)"] == "2 / 2"
    # ratios 0.1, 50/1500 and 1500/300: the median is the middle one
    assert row["median ratio [95 % CI]"].startswith("0.10")


def test_a_trial_stops_once_near_optimal() -> None:
    (trial,) = [
        t for t in chain_trials("random-chains-tune", 0, 1, smoke=True) if t.label == "GP-VI-MFRL"
    ]
    trial = dataclasses.replace(trial, steps=400, top_steps=200, eval_every=25)
    result = run_trial(trial)
    top = result["curve"]["top"]
    returns = result["curve"]["greedy_return"]
    # it stopped at its first near-optimal evaluation, well inside the budget
    assert int(result["samples_per_fidelity"][-1]) < 200
    assert len(set(top.tolist())) == len(top)  # evaluated only after new top-level samples
    assert returns[-1] == pytest.approx(max(returns))
