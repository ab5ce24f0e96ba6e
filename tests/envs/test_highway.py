"""Highway: two highway-env levels sharing spaces; a switch resets them (warned once)."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mf_gym import ChainError, MultiFidelityEnv
from mf_gym.envs.highway import HIGHWAY_COSTS, HighwayFast, HighwayFull, make_highway


def _rollout(env: gym.Env, seed: int, n: int = 6) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rows = [np.append(obs, 0.0)]
    for a in range(n):
        obs, reward, terminated, truncated, _ = env.step(a % 5)
        rows.append(np.append(obs, float(reward)))
        if terminated or truncated:
            break
    return np.asarray(rows)


def test_check_env_fast_level() -> None:
    env = gym.make("mf_gym/Highway-Fast-v0", render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check_env(env)
        sb3_check_env(env)
    env.close()


def test_levels_share_spaces_and_differ_in_simulation() -> None:
    fast, full = HighwayFast(), HighwayFull()
    assert fast.observation_space == full.observation_space
    assert fast.observation_space == gym.spaces.Box(-1.0, 1.0, (25,), np.float32)
    assert fast.action_space == full.action_space == gym.spaces.Discrete(5)
    assert fast.config["simulation_frequency"] == 5 and full.config["simulation_frequency"] == 15
    assert fast.config["vehicles_count"] == 20 and full.config["vehicles_count"] == 50
    for key in ("lanes_count", "duration", "policy_frequency", "observation", "action"):
        assert fast.config[key] == full.config[key]
    obs, _ = fast.reset(seed=0)
    full.reset(seed=0)
    assert obs.dtype == np.float32 and fast.observation_space.contains(obs)
    others = [v for v in fast.road.vehicles if v not in fast.controlled_vehicles]
    assert others and not any(v.check_collisions for v in others)
    assert all(v.check_collisions for v in full.road.vehicles)
    fast.close()
    full.close()


def test_seeded_determinism_and_pickle() -> None:
    a, b = HighwayFast(), HighwayFast()
    b.reset(seed=1)
    np.testing.assert_array_equal(_rollout(a, 3), _rollout(b, 3))
    a.reset(seed=4)
    a.step(1)
    clone = pickle.loads(pickle.dumps(a))
    for act in (3, 1, 0):
        x, y = a.step(act), clone.step(act)
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:4] == y[1:4]
    a.close()
    b.close()
    clone.close()


def test_render_rgb_array_headless() -> None:
    env = HighwayFast(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img is not None and img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 10, "the frame shows the road, not a blank screen"
    clone = pickle.loads(pickle.dumps(env))  # the pygame viewer is dropped, not pickled
    assert clone.viewer is None
    env.close()
    clone.close()


def test_levels_cannot_be_placed() -> None:
    env = HighwayFast()
    assert not hasattr(env, "get_state")
    with pytest.raises(ValueError, match="cannot be placed"):
        env.reset(options={"state": np.zeros(3)})
    env.close()


def test_chain_switch_resets_with_a_single_warning() -> None:
    chain = make_highway()
    assert isinstance(chain, MultiFidelityEnv)
    np.testing.assert_array_equal(chain.costs, HIGHWAY_COSTS)
    assert chain.placeable == [False, False]
    chain.reset(seed=0)
    chain.step(1)
    with pytest.warns(UserWarning, match="cannot be placed") as record:
        obs, info = chain.set_fidelity(1)
    assert len(record) == 1
    assert info["fidelity"] == 1 and chain.observation_space.contains(obs)
    assert chain.current_env.unwrapped.time == 0  # type: ignore[attr-defined]
    chain.step(1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chain.set_fidelity(0)
    assert chain.samples_per_fidelity.tolist() == [1, 1]
    with pytest.raises(ChainError, match="cannot be placed"):
        chain.reset(options={"state": np.zeros(3)})
    chain.close()


def test_chain_through_make_supports_agent_switching() -> None:
    env = gym.make("mf_gym/Highway-v0", switching="agent")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (27,)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obs, reward, *_ = env.step(6)  # switch up
    assert obs[-1] == 1.0 and reward == 0.0
    env.close()
