"""AgentSwitching: an SB3 agent in an AgentSwitchingWrapper, counted by the chain, bounded."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN, PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from threadpoolctl import threadpool_limits

from mf_agents.baselines import AgentSwitching, agent_switching_env
from mf_gym.wrappers import AgentSwitchingWrapper, CostPenalty, find_wrapper

CHAIN = "mf_gym/ChainWalk-v0"

#: Small, fast settings for each learner.
LEARNER_KWARGS: dict[type[Any], dict[str, Any]] = {
    DQN: {
        "learning_starts": 20,
        "buffer_size": 2000,
        "train_freq": 4,
        "target_update_interval": 50,
    },
    PPO: {"n_steps": 32, "batch_size": 16, "n_epochs": 2},
}


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


def _ids(p: Any) -> str:
    return p.__name__ if isinstance(p, type) else ""


class _StopAt(BaseCallback):
    def __init__(self, at: int) -> None:
        super().__init__()
        self.at, self.calls = at, 0

    def _on_step(self) -> bool:
        self.calls += 1
        return self.calls < self.at


# ---------------------------------------------------------------------- counting


@pytest.mark.parametrize("learner", [DQN, PPO], ids=_ids)
def test_agent_switching_counts_samples_and_round_trips(tmp_path: Any, learner: type[Any]) -> None:
    kwargs = LEARNER_KWARGS[learner]
    model = AgentSwitching(
        learner, CHAIN, cost_penalty=0.01, switch_penalty=0.1, seed=0, **kwargs
    ).learn(150)
    assert int(model.samples_per_fidelity.sum()) == 150 == model.num_timesteps
    assert model.model.num_timesteps >= 150, "switches are agent steps too"
    assert find_wrapper(model.env, AgentSwitchingWrapper) is not None
    obs = np.array([[3.0, 1.0, 0.0], [3.0, 0.0, 1.0]], dtype=np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    assert set(actions.tolist()) <= {0, 1, 2, 3}
    model.save(tmp_path / "agent.zip")
    loaded = AgentSwitching.load(tmp_path / "agent.zip", env=gym.make(CHAIN))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    assert (loaded.cost_penalty, loaded.switch_penalty) == (0.01, 0.1)
    loaded.learn(20)
    assert loaded.num_timesteps == 150 + 20


def test_the_chain_is_the_only_counter() -> None:
    env = gym.make(CHAIN)
    chain = env.unwrapped
    env.reset(seed=0)
    env.step(1)
    model = AgentSwitching(DQN, env, switch_penalty=0.1, seed=0, **LEARNER_KWARGS[DQN])
    assert chain.total_samples == 0, "a new learner starts counting from zero"
    model.learn(40)
    assert model.num_timesteps == chain.total_samples == 40
    counts = model.samples_per_fidelity
    counts[:] = 99
    assert chain.samples_per_fidelity.tolist() != [99, 99], "a copy, not the chain's array"
    with pytest.raises(AttributeError):
        model.num_timesteps = 0  # type: ignore[misc]
    assert not hasattr(model, "_start")


def test_load_restores_the_counts(tmp_path: Any) -> None:
    model = AgentSwitching(DQN, CHAIN, switch_penalty=0.1, seed=0, **LEARNER_KWARGS[DQN])
    model.learn(60)
    saved = model.samples_per_fidelity.tolist()
    assert sum(saved) == 60
    model.save(tmp_path / "agent.zip")
    fresh = gym.make(CHAIN)
    loaded = AgentSwitching.load(tmp_path / "agent.zip", env=fresh)
    assert loaded.chain is fresh.unwrapped
    assert loaded.samples_per_fidelity.tolist() == saved
    assert loaded.num_timesteps == 60


# ---------------------------------------------------------------------- the env


def test_agent_switching_wraps_the_chain_instance_and_stops_on_callback() -> None:
    env = gym.make(CHAIN)
    model = AgentSwitching(
        DQN, env, cost_penalty=0.01, max_consecutive_switches=5, seed=0, **LEARNER_KWARGS[DQN]
    )
    assert model.env.unwrapped is env.unwrapped, "wrapped, not rebuilt over the same levels"
    assert model.max_consecutive_switches == 5
    model.learn(500, callback=_StopAt(25))
    assert model.model.num_timesteps == 25
    assert model.num_timesteps <= 25


def test_agent_switching_env_wraps_once() -> None:
    env = gym.make(CHAIN)
    wrapped = agent_switching_env(env, cost_penalty=0.5, switch_penalty=0.2)
    switcher = find_wrapper(wrapped, AgentSwitchingWrapper)
    shaping = find_wrapper(wrapped, CostPenalty)
    assert switcher is wrapped and shaping is not None and shaping.env is env
    assert agent_switching_env(wrapped, 0.5, 0.2) is wrapped
    with pytest.raises(ValueError, match=r"cost_penalty=0.5, but cost_penalty=0.1"):
        agent_switching_env(wrapped, 0.1, 0.2)
    made = agent_switching_env(CHAIN, 0.5, 0.2)
    assert str(made) == str(
        gym.make(CHAIN, switching="agent", cost_penalty=0.5, switch_penalty=0.2)
    )
    with pytest.raises(TypeError, match="MultiFidelityEnv"):
        agent_switching_env(gym.make("CartPole-v1"))


@pytest.mark.parametrize("value", [-1.0, math.nan, math.inf])
@pytest.mark.parametrize("name", ["cost_penalty", "switch_penalty"])
def test_bad_penalties_are_refused_naming_them(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        AgentSwitching(DQN, CHAIN, **{name: value})
    with pytest.raises(ValueError, match=name):
        agent_switching_env(gym.make(CHAIN), **{name: value})


# ---------------------------------------------------------------------- the switch bound


def test_free_switching_with_a_cost_penalty_returns_within_seconds() -> None:
    """Issue 14: switches free and samples penalised made learn(200) run forever."""
    model = AgentSwitching(
        DQN,
        CHAIN,
        cost_penalty=1.0,
        learning_starts=10,
        exploration_fraction=0.05,
        exploration_final_eps=0.0,
        seed=0,
        train_freq=1,
        target_update_interval=20,
    )
    cap = 200 * (model.max_consecutive_switches + 1)
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(200)
    assert time.perf_counter() - start < 60
    assert model.model.num_timesteps <= cap
    taken = model.num_timesteps
    if taken < 200:
        messages = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
        assert any(f"taken only {taken} samples" in m for m in messages), messages
        assert model.model.num_timesteps == cap
    else:
        assert taken == 200


def test_no_warning_when_the_budget_is_reached() -> None:
    model = AgentSwitching(DQN, CHAIN, switch_penalty=0.1, seed=0, **LEARNER_KWARGS[DQN])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        model.learn(60)
    assert model.num_timesteps == 60


# ---------------------------------------------------------------------- kept at one level


@pytest.mark.parametrize("learner", [DQN, PPO], ids=_ids)
def test_predict_in_level_never_switches_and_takes_the_best_level_action(
    learner: type[Any],
) -> None:
    import torch as th

    model = AgentSwitching(learner, "mf_gym/LaserNav-v0", seed=0, **LEARNER_KWARGS[learner])
    obs = np.random.default_rng(0).uniform(0.2, 5.0, size=(64, 7)).astype(np.float32)
    for level in (0, 2):
        actions = model.predict_in_level(obs, level)
        assert actions.shape == (64,) and actions.max() < 19  # 19 and 20 are the switches
        onehot = np.zeros((64, 3), dtype=np.float32)
        onehot[:, level] = 1
        obs_t, _ = model.model.policy.obs_to_tensor(np.concatenate([obs, onehot], axis=1))
        with th.no_grad():
            policy: Any = model.model.policy
            if learner is DQN:
                scores = policy.q_net(obs_t)
            else:
                scores = policy.get_distribution(obs_t).distribution.logits
        np.testing.assert_array_equal(actions, scores[:, :19].argmax(dim=1).numpy())
    single = model.predict_in_level(obs[0], 2)
    assert single.shape == () and int(single) == int(model.predict_in_level(obs[:1], 2)[0])
    sampled = model.predict_in_level(obs, 2, deterministic=False)
    assert sampled.max() < 19


def test_predict_in_level_with_box_actions_drops_the_switch_component() -> None:
    model = AgentSwitching(SAC, "mf_gym/PendulumMF-v0", seed=0, learning_starts=10, buffer_size=500)
    base = find_wrapper(model.env, AgentSwitchingWrapper).base_action_space
    obs = np.random.default_rng(0).uniform(-1.0, 1.0, size=(8, 3)).astype(np.float32)
    for level in (0, 1):
        actions = model.predict_in_level(obs, level)
        assert actions.shape == (8, 1) and actions.dtype == base.dtype
        assert np.all(actions >= base.low) and np.all(actions <= base.high)
        onehot = np.zeros((8, 2), dtype=np.float32)
        onehot[:, level] = 1
        full, _ = model.model.predict(np.concatenate([obs, onehot], axis=1), deterministic=True)
        np.testing.assert_allclose(actions, np.clip(full[:, :1], base.low, base.high))
    assert model.predict_in_level(obs[0], 1).shape == (1,)


def test_predict_in_level_refuses_a_level_outside_the_chain() -> None:
    model = AgentSwitching(DQN, CHAIN, seed=0, **LEARNER_KWARGS[DQN])
    with pytest.raises(ValueError, match="level must be below the chain's 2 levels, got 2"):
        model.predict_in_level(np.zeros(1), 2)
