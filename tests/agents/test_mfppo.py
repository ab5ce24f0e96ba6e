"""MF-PPO (`mf_agents.deep.mfppo`): it learns, counts every sample at its level, pairs its cheap
episodes with the real ones (start state and noise), survives save / load and names bad
arguments. The contract suite covers the rest through the registry."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from threadpoolctl import threadpool_limits

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.deep.mfppo import MFPPO

SMALL: dict[str, Any] = {
    "n_steps": 64,
    "batch_size": 32,
    "learning_rate": 3e-3,
    "patience": 3,
    "return_window": 5,
}


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    threads = th.get_num_threads()
    th.set_num_threads(1)
    with threadpool_limits(1):
        yield
    th.set_num_threads(threads)


def _greedy_return(model: MFPPO, chain_id: str) -> float:
    env = gym.make(chain_id)
    obs, _ = env.reset(seed=0, options={"fidelity": env.unwrapped.n_fidelities - 1})
    total = 0.0
    for _ in range(60):
        action, _ = model.predict(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        if terminated or truncated:
            break
    return total


def test_it_learns_the_top_levels_policy_on_chainwalk() -> None:
    """ChainWalk's top has an obstacle: the untrained policy bumps into it, the learnt one
    goes left to the small goal (+20) after the cheap level taught it to walk. (Without the
    control variate: on ChainWalk the levels' best moves disagree, partners anti-correlate,
    so the control variate is off while its batches take two thirds of the samples.)"""
    model = MFPPO(gym.make("mf_gym/ChainWalk-v0"), seed=0, control_variate=False, **SMALL)
    before = _greedy_return(model, "mf_gym/ChainWalk-v0")
    model.learn(1500)
    assert before < 0.0
    assert _greedy_return(model, "mf_gym/ChainWalk-v0") == 20.0
    assert model.learning_level == 1 and model.switch_history[0].to_level == 1


class _Levels(BaseCallback):
    """Records the level of every sample the learner's callback sees."""

    def __init__(self) -> None:
        super().__init__()
        self.levels: list[int] = []

    def _on_step(self) -> bool:
        self.levels.append(int(self.locals["info"]["fidelity"]))
        return True


def test_every_sample_is_counted_at_its_level_and_seen_by_the_callback() -> None:
    model = MFPPO(gym.make("mf_gym/ChainWalk-v0"), seed=0, **SMALL)
    seen = _Levels()
    model.learn(600, callback=seen)
    chain = model.chain
    counts = chain.samples_per_fidelity
    assert counts.sum() == 600 == len(seen.levels) == model.num_timesteps
    assert np.bincount(seen.levels, minlength=2).tolist() == counts.tolist()
    assert chain.total_cost == pytest.approx(float(counts @ chain.costs))
    # nothing at the top before the learner went up; cheap samples after it (paired, reference)
    up = model.switch_history[0].step
    assert set(seen.levels[:up]) == {0} and 1 not in seen.levels[:up]
    assert 0 in seen.levels[up:] and 1 in seen.levels[up:]


def test_paired_episodes_start_in_the_mapped_real_start_and_replay_its_noise() -> None:
    model = MFPPO(
        gym.make("mf_gym/Solve-v0", task="CartPole", chain="mild"),
        seed=0,
        n_steps=200,
        reference_ratio=1.0,
    )
    model.learning_level = 1
    model.learn(0)  # sets the budget and logger up
    model._total_timesteps = 10_000
    cb = _Levels()
    cb.init_callback(model)
    real = model._collect(1, cb, min_samples=200, real=True)
    assert len(real) >= 200 and real.ended and all(s is not None for _, s in real.starts)
    paired, reference = model._cheap_batches(real, cb)
    assert paired is not None and reference is not None
    chain = model.chain
    assert len(paired.starts) == len(real.starts)
    for (r0, state), (p0, _) in zip(real.starts, paired.starts, strict=True):
        assert state is not None
        mapped = chain.map_state(state, 1, 0)
        np.testing.assert_allclose(paired.obs[p0], mapped[:4], rtol=1e-6)
        np.testing.assert_allclose(paired.obs[p0], real.obs[r0], rtol=1e-6)
        assert np.array_equal(paired.noise[p0], real.noise[r0])
        assert np.array_equal(paired.actions[p0], real.actions[r0])
    pairs = model._pairs(real, paired)
    assert len(pairs) >= 100
    # the shared noise makes partners act alike: their actions agree far more often than
    # those of the reference batch's episodes, which start and draw on their own
    same = np.mean([real.actions[i].item() == paired.actions[j].item() for i, j in pairs])
    m = min(len(real), len(reference))
    chance = np.mean([real.actions[i].item() == reference.actions[i].item() for i in range(m)])
    assert same > 0.85 and same > chance + 0.2
    assert sum(len(b) for b in (real, paired, reference)) == chain.total_samples


def test_save_load_round_trip(tmp_path: Path) -> None:
    model = MFPPO(gym.make("mf_gym/ChainWalk-v0"), seed=0, **SMALL).learn(400)
    probe = np.arange(10, dtype=np.float32)[:, None]
    model.save(tmp_path / "mfppo.zip")
    loaded = MFPPO.load(tmp_path / "mfppo.zip", env=gym.make("mf_gym/ChainWalk-v0"))
    assert np.array_equal(loaded.predict(probe)[0], model.predict(probe)[0])
    assert loaded.value(probe[3]) == pytest.approx(model.value(probe[3]))
    assert (loaded.learning_level, loaded.best_return, loaded.stale_updates) == (
        model.learning_level,
        model.best_return,
        model.stale_updates,
    )
    assert loaded.samples_per_fidelity.tolist() == model.samples_per_fidelity.tolist()
    assert loaded.n_steps == 64 and loaded.ppo.n_epochs == model.ppo.n_epochs
    loaded.learn(100)
    assert loaded.samples_per_fidelity.sum() == 500


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"batch_size": 1}, "batch_size"),
        ({"n_steps": 0}, "n_steps"),
        ({"clip_range": "x"}, "clip_range"),
        ({"learning_rate": -1.0}, "learning_rate"),
        ({"c_ema": 1.0}, "c_ema"),
        ({"reference_ratio": 0.0}, "reference_ratio"),
        ({"activation_fn": "sigmoid"}, "activation_fn"),
        ({"net_arch": 64}, "net_arch"),
        ({"control_variate": "yes"}, "control_variate"),
        ({"patience": 2.5}, "patience"),
        ({"gae_lambda": 1.5}, "gae_lambda"),
        ({"target_kl": float("nan")}, "target_kl"),
    ],
)
def test_a_bad_argument_is_refused_by_name(kwargs: dict[str, Any], named: str) -> None:
    with pytest.raises(ValueError, match=named):
        MFPPO(gym.make("mf_gym/ChainWalk-v0"), **kwargs)


def test_learn_refuses_a_bad_budget() -> None:
    model = MFPPO(gym.make("mf_gym/ChainWalk-v0"), **SMALL)
    with pytest.raises(ValueError, match="total_timesteps"):
        model.learn(-5)


@pytest.mark.slow
def test_the_control_variate_is_used_on_cartpole() -> None:
    """On CartPole under half the gravity, partners correlate: ρ of ``A log π`` is positive and
    the updates at the top use ``c > 0``."""
    model = MFPPO(
        gym.make("mf_gym/Solve-v0", task="CartPole", chain="mild"),
        seed=0,
        n_steps=256,
        batch_size=256,
        n_epochs=20,
        gamma=0.98,
        gae_lambda=0.8,
        learning_rate=1e-3,
        patience=2,
    )
    model.learn(20_000)
    assert model.learning_level == 1
    assert model.cv_stats["rho"] > 0.2
    assert model.samples_per_fidelity[0] > model.samples_per_fidelity[1]
