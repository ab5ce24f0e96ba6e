"""Tabular Q-MFRL, the reference learner: what is particular to it (the contract suite covers the
rest, as for every registered learner)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from mf_agents import TabularQMFRL
from mf_gym import MultiFidelityEnv
from mf_gym.envs.testing import ChainWalkLevel, chainwalk_grid
from mfrl_bench.cli import main

POSITIONS = np.arange(10, dtype=np.float32)[:, None]


def test_an_untried_pair_is_worth_the_level_below_plus_beta() -> None:
    model = TabularQMFRL(gym.make("mf_gym/ChainWalk3-v0"), beta=2.0, seed=0)
    cell = model._cell(POSITIONS[3])
    model.q[0, cell], model.visits[0, cell] = [5.0, 7.0], 1
    assert [model.value(POSITIONS[3], level) for level in range(3)] == [7.0, 9.0, 11.0]
    model.q[1, cell, 1], model.visits[1, cell, 1] = -1.0, 1  # tried at level 1: its own value
    assert model.value(POSITIONS[3], 1) == 5.0 + 2.0
    assert model.value(POSITIONS[3]) == 5.0 + 4.0  # the top reads level 1's, plus beta


@pytest.mark.parametrize("seed", [0, 1])
def test_on_chainwalk_it_learns_the_tops_optimum_after_cheap_samples(seed: int) -> None:
    model = TabularQMFRL(gym.make("mf_gym/ChainWalk-v0"), q_init=100.0, seed=seed).learn(600)
    low, top = model.samples_per_fidelity
    assert 0 < low < top
    # from the start the top meets the obstacle: left from every position below it, unlike the
    # simulator's right (above it, where the top does not go, values carried up decide)
    assert model.predict(POSITIONS[1:5])[0].tolist() == [0, 0, 0, 0]


def test_a_chain_without_a_grid_needs_one_given() -> None:
    levels = [ChainWalkLevel(), ChainWalkLevel(obstacle=5)]
    with pytest.raises(ValueError, match="needs a grid"):
        TabularQMFRL(MultiFidelityEnv(levels, costs=(1.0, 10.0)))
    model = TabularQMFRL(MultiFidelityEnv(levels, costs=(1.0, 10.0)), grid=chainwalk_grid(10))
    assert model.learn(50).samples_per_fidelity.sum() == 50
    with pytest.raises(TypeError, match="grid must be"):
        TabularQMFRL("mf_gym/ChainWalk-v0", grid=[0, 1])  # type: ignore[arg-type]


def test_mfrl_run_runs_it(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["run", "tabular-q-mfrl", "--env", "mf_gym/ChainWalk-v0", "--steps", "200"]
    assert main([*args, "--param", "q_init=100.0", "--out", str(out)]) == 0
    model = TabularQMFRL.load(out / "model.zip", env=gym.make("mf_gym/ChainWalk-v0"))
    assert model.samples_per_fidelity.sum() == 200 and model.q_init == 100.0
