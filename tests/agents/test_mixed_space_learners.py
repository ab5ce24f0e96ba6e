"""The learners on chains whose levels see the world differently (issue 28), with their defaults,
through the chain's public spaces (the top's): they run, the chain counts every level's samples,
GP-VI-MFRL makes progress, and save / load round-trips.

A chain with a tabular grid level (``mf_gym/GridNavTabular-v0``) shows the learners the same
observations as the same-space chain, so GP-VI-MFRL learns on it exactly what it learns on
``mf_gym/GridNav-v0``; the 7-beam laser under the 180-beam one (``mf_gym/LaserNav7Under180-v0``)
shows them 180 readings at every level.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN
from threadpoolctl import threadpool_limits

from mf_agents import GPQ, GPQMFRL, GPVIMFRL
from mf_agents.baselines import Direct, Frozen, Transferred
from mf_agents.deep import MFDQN

GRID = "mf_gym/GridNavTabular-v0"
LASER = "mf_gym/LaserNav7Under180-v0"
#: The deep learners and the baselines on GridNavTabular in the slow tier (GP-VI-MFRL and GPQ-MFRL
#: cover it in the default run; the learners see there what they see on GridNav).
GRID_SLOW = pytest.param(GRID, marks=pytest.mark.slow)


@pytest.fixture(autouse=True)
def _quiet_one_thread() -> Iterator[None]:
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _probes(chain_id: str) -> np.ndarray:
    """Observations of the chain's public space: a few resets and seeded samples."""
    env = gym.make(chain_id)
    obs = [env.reset(seed=s)[0] for s in range(2)]
    env.observation_space.seed(1)
    obs += [env.observation_space.sample() for _ in range(3)]
    return np.asarray(obs, dtype=env.observation_space.dtype)


def _reaches_the_goal(model: Any, chain_id: str, level: int) -> bool:
    """Whether the greedy policy reaches GridNav's goal at ``level`` of a new chain in one
    episode (200 steps)."""
    env = gym.make(chain_id)
    obs, _ = env.reset(seed=0, options={"fidelity": level})
    while True:
        obs, reward, done, cut, _ = env.step(int(model.predict(obs, deterministic=True)[0]))
        if done or cut:
            return bool(done) and float(reward) == 100.0


def test_gpvi_mfrl_learns_on_the_tabular_chain_what_it_learns_on_gridnav() -> None:
    mixed = GPVIMFRL(gym.make(GRID), seed=0).learn(300)
    same = GPVIMFRL(gym.make("mf_gym/GridNav-v0"), seed=0).learn(300)
    assert mixed.samples_per_fidelity.tolist() == same.samples_per_fidelity.tolist()
    assert mixed.samples_per_fidelity.sum() == 300 and mixed.samples_per_fidelity[0] > 0
    assert mixed.switch_history == same.switch_history
    probes = _probes(GRID)
    np.testing.assert_array_equal(mixed.predict(probes)[0], same.predict(probes)[0])
    # progress: after 300 more samples the greedy policy reaches the goal at the top (pymunk)
    mixed.learn(300, reset_num_timesteps=False)
    assert _reaches_the_goal(mixed, GRID, level=1)


@pytest.mark.parametrize("chain_id", [GRID, LASER])
def test_gpq_mfrl_runs_with_its_defaults_and_counts_every_level(chain_id: str) -> None:
    model = GPQMFRL(gym.make(chain_id), seed=0).learn(80)
    chain = model.chain
    assert model.samples_per_fidelity.tolist() == chain.samples_per_fidelity.tolist()
    assert chain.total_samples == model.num_timesteps == 80
    assert chain.total_cost == pytest.approx(float(chain.samples_per_fidelity @ chain.costs))
    assert np.isfinite(model.value(_probes(chain_id)[0]))


@pytest.mark.parametrize("chain_id", [GRID_SLOW, LASER])
def test_mf_dqn_runs_with_its_defaults_and_counts_every_level(chain_id: str) -> None:
    model = MFDQN(gym.make(chain_id), seed=0).learn(120)
    assert int(model.samples_per_fidelity.sum()) == 120
    assert model.samples_per_fidelity.tolist() == model.chain.samples_per_fidelity.tolist()
    actions, _ = model.predict(_probes(chain_id))
    assert all(model.chain.action_space.contains(int(a)) for a in actions)


@pytest.mark.parametrize("chain_id", [GRID_SLOW, LASER])
def test_direct_frozen_and_transferred_count_their_levels(chain_id: str) -> None:
    top = gym.make(chain_id).unwrapped.n_fidelities - 1
    direct = Direct(DQN, gym.make(chain_id), seed=0).learn(60)
    frozen = Frozen(DQN, gym.make(chain_id), sim_samples=40, seed=0).learn(30)
    transferred = Transferred(GPQ, gym.make(chain_id), sim_samples=40, seed=0).learn(30)
    for model, sim, at_top in ((direct, 0, 60), (frozen, 40, 30), (transferred, 40, 30)):
        counts = model.chain.samples_per_fidelity.tolist()
        assert counts[0] == sim and counts[top] == at_top and sum(counts) == sim + at_top
        actions, _ = model.predict(_probes(chain_id))
        assert len(actions) == 5


@pytest.mark.parametrize(("cls", "chain_id"), [(GPVIMFRL, GRID), (GPQMFRL, LASER)])
def test_save_and_load_round_trip_on_a_mixed_chain(cls: Any, chain_id: str, tmp_path: Path) -> None:
    model = cls(gym.make(chain_id), seed=0).learn(60)
    probes = _probes(chain_id)
    before = model.predict(probes)[0]
    model.save(tmp_path / "m.zip")
    loaded = cls.load(tmp_path / "m.zip", env=gym.make(chain_id))
    np.testing.assert_array_equal(loaded.predict(probes)[0], before)
    assert loaded.samples_per_fidelity.tolist() == model.samples_per_fidelity.tolist()
    loaded.learn(10)
    assert int(loaded.samples_per_fidelity.sum()) == 70


def test_gpvi_mfrl_plans_on_the_coarse_mountain_car() -> None:
    model = GPVIMFRL(gym.make("mf_gym/MountainCarMFCoarse-v0"), seed=0).learn(60)
    assert int(model.samples_per_fidelity.sum()) == 60 and model.samples_per_fidelity[0] > 0
    assert model.grid is model.chain.grid


@pytest.mark.slow
def test_gpvi_mfrl_plans_on_the_7_beams_of_the_180_beam_chain() -> None:
    """The chain's grid bins the cheap level's 7 beams (3^7 cells over 180 readings)."""
    model = GPVIMFRL(gym.make(LASER), seed=0).learn(40)
    assert int(model.samples_per_fidelity.sum()) == 40
    assert model.grid.n_cells == 3**7
    assert np.isfinite(model.value(_probes(LASER)[0]))
