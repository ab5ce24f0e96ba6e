"""Scripted policies (random, obstacle avoider) as learners, and PPO inside the baselines."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

import mf_gym
from mf_agents.baselines import Direct, Frozen, ObstacleAvoider, RandomPolicy, Transferred
from mf_gym.envs.lasernav.base import N_ACTIONS

STRAIGHT = N_ACTIONS // 2


def _top_reward(cls: type, steps: int, seed: int) -> tuple[float, list[float]]:
    model = Direct(cls, gym.make("mf_gym/LaserNav-v0"), seed=seed)
    rewards: list[float] = []

    from stable_baselines3.common.callbacks import BaseCallback

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            rewards.append(float(self.locals["rewards"][0]))
            return True

    model.learn(steps, callback=Record())
    assert model.samples_per_fidelity.tolist() == [0, 0, steps]
    return float(np.mean(rewards)), rewards


def test_avoider_turns_away_from_the_shorter_side() -> None:
    model = ObstacleAvoider(env=gym.make("mf_gym/LaserNav-Kinematic-v0"))
    clear = np.full(7, 5.0)
    right_close = np.array([0.5, 1.0, 5.0, 5.0, 5.0, 5.0, 5.0])
    left_close = right_close[::-1].copy()
    assert int(model.predict(clear)[0]) == STRAIGHT
    assert int(model.predict(right_close)[0]) == N_ACTIONS - 1  # turn left
    assert int(model.predict(left_close)[0]) == 0  # turn right
    batch, _ = model.predict(np.stack([clear, right_close, left_close]))
    assert batch.tolist() == [STRAIGHT, N_ACTIONS - 1, 0]
    with pytest.raises(ValueError, match=r"expects an observation of shape \(7,\)"):
        model.predict(np.zeros(5))
    with pytest.raises(ValueError, match="clearance must be above 0"):
        ObstacleAvoider(env=gym.make("mf_gym/LaserNav-Kinematic-v0"), clearance=0.0)


def test_avoider_beats_random_at_the_top_and_random_is_seeded() -> None:
    avoider, _ = _top_reward(ObstacleAvoider, 300, seed=0)
    random, first = _top_reward(RandomPolicy, 300, seed=0)
    _, again = _top_reward(RandomPolicy, 300, seed=0)
    _, other = _top_reward(RandomPolicy, 300, seed=1)
    assert avoider > random + 3.0
    assert first == again and first != other


def test_scripted_policy_saves_and_loads(tmp_path: Path) -> None:
    env = gym.make("mf_gym/LaserNav-v0")
    model = Direct(ObstacleAvoider, env, seed=0, clearance=1.0).learn(20)
    model.save(tmp_path / "avoider.zip")
    loaded = Direct.load(tmp_path / "avoider.zip", env=gym.make("mf_gym/LaserNav-v0"))
    assert isinstance(loaded.model, ObstacleAvoider) and loaded.model.clearance == 1.0
    assert loaded.samples_per_fidelity.tolist() == [0, 0, 20]
    obs = np.array([5.0, 5.0, 5.0, 0.8, 5.0, 5.0, 1.2])
    assert int(loaded.predict(obs)[0]) == int(model.predict(obs)[0]) == 0


def _params(model: PPO) -> list[np.ndarray]:
    return [p.detach().clone().numpy() for p in model.policy.parameters()]


def test_ppo_inside_frozen_and_transferred_counts_and_learns_where_it_should() -> None:
    th.manual_seed(0)
    kwargs = {"n_steps": 16, "batch_size": 8, "n_epochs": 1, "seed": 0}
    chain = "mf_gym/ChainWalk-v0"
    transferred = Transferred(PPO, gym.make(chain), sim_samples=32, **kwargs)
    start = _params(transferred.model)
    transferred.learn(32)
    assert transferred.samples_per_fidelity.tolist() == [32, 32]
    after = _params(transferred.model)
    assert any(not np.allclose(a, b) for a, b in zip(start, after, strict=True))
    frozen = Frozen(PPO, gym.make(chain), sim_samples=32, **kwargs)
    frozen.learn(0)  # the simulator phase only
    before_top = _params(frozen.model)
    frozen.learn(40)
    assert frozen.samples_per_fidelity.tolist() == [32, 40]
    for a, b in zip(before_top, _params(frozen.model), strict=True):
        np.testing.assert_array_equal(a, b)  # frozen at the top: on-policy or not
    assert mf_gym.CHAIN_IDS  # the chains stay registered for the other tests
