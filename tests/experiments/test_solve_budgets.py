"""``mfrl reproduce solve``: zoo settings read from rl_zoo3, the rows, the target, a smoke run."""

from __future__ import annotations

import csv
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mf_gym  # noqa: F401
from mf_gym.solve import SOLVE_TASKS, make_solve_chain
from mfrl_bench.cli import reproduce
from mfrl_bench.solve import (
    SOLVE_SPECS,
    solve_trials,
    target_of,
    to_target,
    zoo_settings,
)
from mfrl_bench.spec import hold_extra

pytest.importorskip("rl_zoo3")


def test_the_zoo_settings_come_from_the_rl_zoo3_package() -> None:
    n, settings = zoo_settings("dqn", "CartPole-v1")
    assert n == 50_000 and settings["policy_kwargs"] == {"net_arch": [256, 256]}
    assert "n_timesteps" not in settings and "policy" not in settings
    with pytest.raises(KeyError, match="no entry"):
        zoo_settings("sac", "InvertedPendulum-v5")


def test_every_task_has_chains_with_the_task_at_the_top_and_a_target() -> None:
    assert set(SOLVE_SPECS) == set(SOLVE_TASKS)
    chain = make_solve_chain("CartPole", "three")
    assert [e.env.unwrapped.gravity for e in chain.envs] == pytest.approx([0.98, 4.9, 9.8])
    assert target_of("CartPole") == gym.spec("CartPole-v1").reward_threshold
    assert target_of("Pendulum") == -200.0
    with pytest.raises(ValueError, match="chain"):
        make_solve_chain("CartPole", "medium")


def test_the_rows_share_the_zoo_settings_and_direct_runs_once_per_task() -> None:
    trials = solve_trials(range(5), tasks=["CartPole"])
    labels = {t.label for t in trials}
    assert sum(lb.endswith("Direct") for lb in labels) == 1
    assert len(labels) == 1 + 3 * 3  # Direct; Frozen, Transferred, MF-DQN per chain
    direct = next(t for t in trials if t.label.endswith("Direct"))
    assert direct.steps == 50_000 and direct.params["gradient_steps"] == 128
    mf = next(t for t in trials if t.label == "CartPole three: MF-DQN")
    assert mf.params == {
        "net_arch": [256, 256],
        "learning_rate": 0.0023,
        "batch_size": 64,
        "gamma": 0.99,
    }
    assert (mf.steps, mf.top_steps) == (100_000, 50_000)
    assert len(solve_trials(range(5), tasks=["Acrobot"], learners=["Direct"])) == 3


def test_a_run_solves_at_the_first_of_the_held_checks_and_is_censored_otherwise() -> None:
    curve = {
        "top": [0, 10, 20, 30],
        "greedy_return": [0.0, 10.0, 5.0, 10.0],
        "samples": [[0, 0], [50, 10], [50, 20], [50, 30]],
    }
    costs = np.array([1.0, 100.0])
    run = {"curve": curve, "trial": {"extras": [hold_extra(10.0, 2)]}}
    assert to_target(run, costs) == (30.0, 50.0, 3050.0, False)  # never held twice
    run["trial"]["extras"] = [hold_extra(10.0, 1)]
    assert to_target(run, costs)[::3] == (10.0, True)


def test_smoke_writes_the_table_the_ratios_and_the_figure(tmp_path: Path) -> None:
    files = reproduce("solve", tmp_path, seeds=1, smoke=True, progress=False)
    assert {"solve.png", "ratios.csv", "runs.csv", "summary.md"} <= set(files)
    with (tmp_path / "summary.csv").open() as f:
        rows = {r["learner"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"Direct", "Frozen", "Transferred", "MF-DQN"}
    assert rows["Transferred"]["cheap samples"] == "60"
