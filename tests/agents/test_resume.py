"""Checkpoint and resume, learner by learner: a run stopped after a checkpoint and continued from
it (``load_checkpoint`` + ``learn(remaining, reset_num_timesteps=False)``) ends where the
uninterrupted run of the same seed ends: the same learned state (GP data and targets, networks,
optimiser moments, replay buffers), switch history, samples and cost per level, level, random
generators and greedy actions. (AgentSwitching resumes too, but not exactly: its inner
learner's schedules span the resumed call; see the learners' page.)

The stop is a callback returning ``False`` a few samples after the checkpoint, the learner then
dropped: what it did after the checkpoint is lost, as after SIGKILL (the command-line run killed
for real is in ``tests/experiments/test_run_resume.py``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.callbacks import BaseCallback

from mf_agents import GPQ, GPQMFRL, GPVIMFRL
from mf_agents.baselines import Direct, Frozen, Transferred
from mf_agents.baselines.wrapped import WrappedLearner
from mf_agents.common.checkpoint import (
    CheckpointError,
    ResumableCheckpoint,
    latest_checkpoint,
    load_checkpoint,
)
from mf_agents.deep import MFDQN

CHAIN, GRID = "mf_gym/ChainWalk-v0", "mf_gym/GridNav-v0"
DQN_KWARGS: dict[str, Any] = {
    "learning_starts": 20,
    "buffer_size": 2000,
    "train_freq": 4,
    "target_update_interval": 50,
}


class _StopAfter(BaseCallback):
    """Stops learning once ``learner`` has taken ``n`` samples (its own count)."""

    def __init__(self, learner: Any, n: int) -> None:
        super().__init__()
        self.learner, self.n = learner, n

    def _on_step(self) -> bool:
        return int(self.learner.num_timesteps) < self.n


def _algorithm(model: Any) -> Any:
    return model.model if isinstance(model, WrappedLearner) else model


def _chain(model: Any) -> Any:
    return _algorithm(model).env.envs[0].unwrapped


def _state(model: Any) -> dict[str, Any]:
    """Everything compared: what the learner learned, its chain's accounting, its generators."""
    algo = _algorithm(model)
    chain = _chain(model)
    state: dict[str, Any] = {
        "samples": chain.samples_per_fidelity.tolist(),
        "cost": chain.cost_per_fidelity.tolist(),
        "fidelity": chain.fidelity,
        "obs": np.asarray(chain._last_obs).tolist(),
    }
    if hasattr(algo, "_learned_state"):
        state["learned"] = algo._learned_state()
        state["switches"] = list(algo.switch_history)
        state["rng"] = algo._rng.bit_generator.state
    else:  # an SB3 algorithm
        state["policy"] = algo.policy.state_dict()
        state["optimizer"] = algo.policy.optimizer.state_dict()
        buffer = getattr(algo, "replay_buffer", None)  # PPO: none
        if buffer is not None:
            state["buffer"] = {
                k: getattr(buffer, k)[: buffer.pos] for k in ("observations", "actions", "rewards")
            }
    return state


def _assert_same(a: Any, b: Any, where: str = "") -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, th.Tensor):
        assert th.equal(a, b), where
    elif isinstance(a, np.ndarray):
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), where
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b), where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _probe_actions(model: Any, env_id: str) -> list[Any]:
    env = gym.make(env_id)
    obs = np.asarray([env.reset(seed=s)[0] for s in range(4)])
    actions, _ = model.predict(obs, deterministic=True)
    return np.asarray(actions).tolist()


def _check_resume(
    make: Callable[[], Any], env_id: str, steps: int, every: int, tmp_path: Path
) -> None:
    """Uninterrupted vs stopped after the first checkpoint and resumed: the same end."""
    reference = make().learn(steps)

    stopped = make()
    checkpoint = ResumableCheckpoint(every, tmp_path, learner=stopped)
    stopped.learn(steps, callback=[checkpoint, _StopAfter(stopped, every + 7)])
    assert [p.name for p in checkpoint.saved] == [f"ckpt_{every}_steps.zip"]
    assert latest_checkpoint(tmp_path) == tmp_path / f"ckpt_{every}_steps.zip"
    del stopped

    restored = load_checkpoint(tmp_path)
    assert restored.step == every
    assert int(restored.learner.num_timesteps) == every
    resumed = restored.learner.learn(steps - restored.step, reset_num_timesteps=False)

    _assert_same(_state(reference), _state(resumed))
    assert _probe_actions(reference, env_id) == _probe_actions(resumed, env_id)


def test_gpq_mfrl_resumes_as_if_never_stopped(tmp_path: Path) -> None:
    _check_resume(lambda: GPQMFRL(gym.make(CHAIN), seed=3, q_init=100.0), CHAIN, 240, 80, tmp_path)


def test_direct_gpq_resumes_as_if_never_stopped(tmp_path: Path) -> None:
    make = lambda: Direct(GPQ, gym.make(CHAIN), seed=3, q_init=100.0)  # noqa: E731
    _check_resume(make, CHAIN, 160, 60, tmp_path)


def test_transferred_gpq_resumes_in_its_top_phase(tmp_path: Path) -> None:
    make = lambda: Transferred(GPQ, gym.make(CHAIN), sim_samples=40, seed=3, q_init=100.0)  # noqa: E731
    _check_resume(make, CHAIN, 120, 50, tmp_path)


def test_gpvi_mfrl_resumes_as_if_never_stopped(tmp_path: Path) -> None:
    _check_resume(lambda: GPVIMFRL(gym.make(CHAIN), seed=3), CHAIN, 200, 12, tmp_path)


@pytest.mark.slow
def test_gpvi_mfrl_resumes_on_gridnav(tmp_path: Path) -> None:
    _check_resume(lambda: GPVIMFRL(gym.make(GRID), seed=3), GRID, 300, 150, tmp_path)


@pytest.mark.slow
def test_mf_dqn_resumes_as_if_never_stopped(tmp_path: Path) -> None:
    kwargs: dict[str, Any] = {"learning_starts": 20, "batch_size": 16, "n_members": 3}
    make = lambda: MFDQN(gym.make(CHAIN), seed=3, net_arch=(16, 16), **kwargs)  # noqa: E731
    _check_resume(make, CHAIN, 120, 50, tmp_path)


@pytest.mark.slow
def test_frozen_ppo_resumes_in_its_frozen_phase(tmp_path: Path) -> None:
    make = lambda: Frozen(  # noqa: E731
        PPO, gym.make(CHAIN), sim_samples=40, seed=3, n_steps=32, batch_size=16, n_epochs=2
    )
    _check_resume(make, CHAIN, 120, 50, tmp_path)


@pytest.mark.slow
def test_direct_dqn_resumes_as_if_never_stopped(tmp_path: Path) -> None:
    make = lambda: Direct(DQN, gym.make(CHAIN), seed=3, **DQN_KWARGS)  # noqa: E731
    _check_resume(make, CHAIN, 160, 60, tmp_path)


def test_checkpointing_changes_no_decision(tmp_path: Path) -> None:
    """Saving every few samples leaves the run as it is without checkpoints."""
    reference = GPQMFRL(gym.make(CHAIN), seed=5, q_init=100.0).learn(150)
    model = GPQMFRL(gym.make(CHAIN), seed=5, q_init=100.0)
    checkpoint = ResumableCheckpoint(20, tmp_path, keep_last=2)
    model.learn(150, callback=checkpoint)
    _assert_same(_state(reference), _state(model))
    assert len(checkpoint.saved) == 7
    kept = sorted(p.name for p in tmp_path.glob("ckpt_*"))
    assert kept == [
        "ckpt_120_steps.state.pkl",
        "ckpt_120_steps.zip",
        "ckpt_140_steps.state.pkl",
        "ckpt_140_steps.zip",
    ]
    # the checkpoint's zip is an ordinary archive of the learner
    loaded = GPQMFRL.load(tmp_path / "ckpt_140_steps.zip")
    assert loaded.samples_per_fidelity.sum() == 140


def test_a_folder_without_a_checkpoint_is_named(tmp_path: Path) -> None:
    assert latest_checkpoint(tmp_path) is None
    with pytest.raises(CheckpointError, match="holds no checkpoint"):
        load_checkpoint(tmp_path)
    (tmp_path / "latest.json").write_text(json.dumps({"version": 99, "model": "x", "state": "y"}))
    with pytest.raises(CheckpointError, match=r"latest\.json"):
        load_checkpoint(tmp_path)


def test_save_freq_is_checked() -> None:
    with pytest.raises(ValueError, match="save_freq"):
        ResumableCheckpoint(0, "ignored")
