"""Every registered chain and level, in both switching modes (the bare chain, and the chain in
an ``AgentSwitchingWrapper`` as ``gym.make(id, switching="agent")`` builds it): the Gymnasium
and SB3 checkers, seeded determinism and pickling (as Gymnasium's own suite does)."""

from __future__ import annotations

import importlib
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import mf_gym
from mf_gym.registration import ENV_SPECS
from mf_gym.wrappers import AgentSwitchingWrapper, find_wrapper


def _available(entry_point: str) -> bool:
    module = entry_point.split(":")[0]
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("mf_gym"):
            return False
        raise
    return True


SPECS = [s for s in ENV_SPECS if _available(s.entry_point)]
SLOW_IDS = {"mf_gym/Highway-v0", "mf_gym/Highway-Fast-v0", "mf_gym/Highway-Full-v0"}


def _params(chains_only: bool = False) -> list:
    out = []
    for spec in SPECS:
        if chains_only and not spec.is_chain:
            continue
        marks = [pytest.mark.slow] if spec.id in SLOW_IDS else []
        out.append(pytest.param(spec.id, marks=marks, id=spec.id.split("/")[1]))
    return out


def _make(env_id: str, switching: str = "algorithm") -> gym.Env:
    spec = next(s for s in ENV_SPECS if s.id == env_id)
    kwargs = {"switching": switching} if spec.is_chain else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id, **kwargs)


def _rollout(env: gym.Env, seed: int, n: int = 20) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [np.asarray(obs, dtype=np.float64)]
    for _ in range(n):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append(np.append(np.asarray(obs, dtype=np.float64).ravel(), float(reward)))
        if terminated or truncated:
            obs, _ = env.reset()
            out.append(np.asarray(obs, dtype=np.float64))
    return out


def test_registration_is_idempotent() -> None:
    before = len(gym.registry)
    mf_gym.register_all()
    importlib.reload(mf_gym)
    assert len(gym.registry) == before
    for spec in ENV_SPECS:
        assert spec.id in gym.registry


@pytest.mark.parametrize("switching", ["algorithm", "agent"])
@pytest.mark.parametrize("env_id", _params())
def test_check_env(env_id: str, switching: str) -> None:
    spec = next(s for s in ENV_SPECS if s.id == env_id)
    if switching == "agent" and not spec.is_chain:
        pytest.skip("agent switching is a chain option")
    env = _make(env_id, switching)
    # the layer under make's own wrappers: the chain, or the switching wrapper right on it
    checked = (
        env.unwrapped if switching == "algorithm" else find_wrapper(env, AgentSwitchingWrapper)
    )
    assert checked is not None
    if switching == "agent":
        assert checked.env is env.unwrapped
        assert checked.action_space != env.unwrapped.action_space
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check_env(checked, skip_render_check=True)
        sb3_check_env(checked, warn=False)
    env.close()


@pytest.mark.parametrize("switching", ["algorithm", "agent"])
@pytest.mark.parametrize("env_id", _params())
def test_seeded_determinism(env_id: str, switching: str) -> None:
    spec = next(s for s in ENV_SPECS if s.id == env_id)
    if switching == "agent" and not spec.is_chain:
        pytest.skip("agent switching is a chain option")
    a, b = _make(env_id, switching), _make(env_id, switching)
    for x, y in zip(_rollout(a, 7), _rollout(b, 7), strict=True):
        np.testing.assert_allclose(x, y)
    a.close()
    b.close()


@pytest.mark.parametrize("switching", ["algorithm", "agent"])
@pytest.mark.parametrize("env_id", _params())
def test_pickle_round_trip(env_id: str, switching: str) -> None:
    spec = next(s for s in ENV_SPECS if s.id == env_id)
    if switching == "agent" and not spec.is_chain:
        pytest.skip("agent switching is a chain option")
    env = _make(env_id, switching)
    env.reset(seed=3)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.observation_space == env.observation_space
    assert clone.action_space == env.action_space
    obs, _ = clone.reset(seed=3)
    assert clone.observation_space.contains(obs)
    env.close()
    clone.close()


@pytest.mark.parametrize("env_id", _params(chains_only=True))
def test_make_from_the_spec_rebuilds_the_wrappers(env_id: str) -> None:
    env = _make(env_id, "agent")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = gym.make(env.spec)
    assert str(again) == str(env)
    assert again.action_space == env.action_space
    env.close()
    again.close()


@pytest.mark.parametrize("env_id", _params(chains_only=True))
def test_chain_reachable_through_make(env_id: str) -> None:
    env = _make(env_id)
    chain = env.unwrapped
    assert isinstance(chain, mf_gym.MultiFidelityEnv)
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obs, info = chain.set_fidelity(chain.n_fidelities - 1)
    assert info["fidelity"] == chain.n_fidelities - 1
    assert chain.observation_space.contains(obs)
    env.step(env.action_space.sample())
    assert chain.samples_per_fidelity[-1] == 1
    env.close()
