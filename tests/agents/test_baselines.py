"""Direct, Frozen and Transferred around SB3 learners and GPQ (AgentSwitching: its own file)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import A2C, DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from threadpoolctl import threadpool_limits

from mf_agents.baselines import (
    Direct,
    Frozen,
    PinnedFidelity,
    SingleFidelityBaseline,
    Transferred,
)
from mf_agents.model_free import GPQ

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
    A2C: {"n_steps": 8},
    GPQ: {"q_init": 100.0},
}
LEARNERS = list(LEARNER_KWARGS)
BASELINES = [
    pytest.param(Direct, {}, id="Direct"),
    pytest.param(Frozen, {"sim_samples": 60}, id="Frozen"),
    pytest.param(Transferred, {"sim_samples": 60}, id="Transferred"),
]


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


def _make(
    baseline: type[SingleFidelityBaseline], learner: type[Any], seed: int = 0, **kwargs: Any
) -> SingleFidelityBaseline:
    return baseline(learner, gym.make(CHAIN), seed=seed, **LEARNER_KWARGS[learner], **kwargs)


def _params(model: BaseAlgorithm) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def _probe() -> np.ndarray:
    return np.arange(1, 9, dtype=np.float32).reshape(-1, 1)


def _ids(p: Any) -> str:
    return p.__name__ if isinstance(p, type) else ""


# ---------------------------------------------------------------------- what each baseline does
@pytest.mark.parametrize("learner", [DQN, PPO], ids=_ids)
def test_frozen_does_not_change_at_the_top(learner: type[BaseAlgorithm]) -> None:
    model = _make(Frozen, learner, sim_samples=80)
    model.learn(1)
    before = _params(model.model)
    model.learn(150)
    after = _params(model.model)
    assert all(torch.equal(before[k], after[k]) for k in before)
    assert model.samples_per_fidelity.tolist() == [80, 151]
    assert model.num_timesteps == 151
    buffer = model.model.ep_info_buffer  # rewards collected for curves
    assert buffer is not None and len(buffer) > 0


def test_frozen_gpq_does_not_change_at_the_top() -> None:
    model = _make(Frozen, GPQ, sim_samples=60)
    model.learn(100)
    assert model.model.models[1].n == 60  # type: ignore[attr-defined]
    assert model.samples_per_fidelity.tolist() == [60, 100]


@pytest.mark.parametrize("learner", [DQN, PPO], ids=_ids)
def test_transferred_keeps_learning_at_the_top(learner: type[BaseAlgorithm]) -> None:
    model = _make(Transferred, learner, sim_samples=80)
    model.learn(1)
    before = _params(model.model)
    model.learn(150)
    after = _params(model.model)
    assert not all(torch.equal(before[k], after[k]) for k in before)
    assert model.samples_per_fidelity.tolist() == [80, 151]


def test_transferred_gpq_keeps_sim_data_and_adds_top_data() -> None:
    model = _make(Transferred, GPQ, sim_samples=60).learn(40)
    assert model.model.models[1].n == 100  # type: ignore[attr-defined]


@pytest.mark.parametrize("learner", LEARNERS, ids=_ids)
def test_direct_never_touches_a_lower_level(learner: type[Any]) -> None:
    env = gym.make(CHAIN)
    model = Direct(learner, env, seed=0, **LEARNER_KWARGS[learner]).learn(120)
    assert model.samples_per_fidelity.tolist() == [0, 120]
    assert env.unwrapped.samples_per_fidelity[0] == 0  # type: ignore[attr-defined]


def test_pinned_view_refuses_a_moved_chain() -> None:
    view = PinnedFidelity(gym.make(CHAIN), level=1)
    view.reset(seed=0, options={"fidelity": 0})
    assert view.unwrapped.fidelity == 1  # type: ignore[attr-defined]
    view.unwrapped.set_fidelity(0)  # type: ignore[attr-defined]
    with pytest.raises(RuntimeError, match="pinned"):
        view.step(0)
    with pytest.raises(ValueError, match="level"):
        PinnedFidelity(gym.make(CHAIN), level=5)
    with pytest.raises(ValueError, match="sim_fidelity"):
        Transferred(DQN, gym.make(CHAIN), sim_samples=10, sim_fidelity=1)


# ---------------------------------------------------------------------- the SB3 contract
@pytest.mark.parametrize(("baseline", "extra"), BASELINES)
@pytest.mark.parametrize("learner", LEARNERS, ids=_ids)
def test_learn_predict_save_load(
    tmp_path: Any, learner: type[Any], baseline: type[SingleFidelityBaseline], extra: Any
) -> None:
    model = _make(baseline, learner, **extra).learn(150)
    assert model.num_timesteps == 150
    actions, _ = model.predict(_probe(), deterministic=True)
    assert actions.shape == (8,)
    model.save(tmp_path / "baseline.zip")
    loaded = baseline.load(tmp_path / "baseline.zip", env=gym.make(CHAIN))
    np.testing.assert_array_equal(loaded.predict(_probe(), deterministic=True)[0], actions)
    assert loaded.samples_per_fidelity.tolist() == model.samples_per_fidelity.tolist()
    loaded.learn(30)
    assert loaded.num_timesteps == 180
    assert loaded.samples_per_fidelity[0] == model.samples_per_fidelity[0]
    no_env = baseline.load(tmp_path / "baseline.zip")
    np.testing.assert_array_equal(no_env.predict(_probe(), deterministic=True)[0], actions)


@pytest.mark.parametrize(("baseline", "extra"), BASELINES)
@pytest.mark.parametrize("learner", LEARNERS, ids=_ids)
def test_seeded_determinism(
    learner: type[Any], baseline: type[SingleFidelityBaseline], extra: Any
) -> None:
    runs = [
        _make(baseline, learner, seed=5, **extra)
        .learn(120)
        .predict(_probe(), deterministic=True)[0]
        .tolist()
        for _ in range(2)
    ]
    assert runs[0] == runs[1]


class _StopAt(BaseCallback):
    def __init__(self, at: int) -> None:
        super().__init__()
        self.at, self.calls = at, 0

    def _on_step(self) -> bool:
        self.calls += 1
        return self.calls < self.at


@pytest.mark.parametrize(("baseline", "extra"), BASELINES)
@pytest.mark.parametrize("learner", [DQN, GPQ], ids=_ids)
def test_callback_returning_false_stops(
    learner: type[Any], baseline: type[SingleFidelityBaseline], extra: Any
) -> None:
    model = _make(baseline, learner, **extra).learn(500, callback=_StopAt(25))
    assert model.num_timesteps == 25


@pytest.mark.parametrize(("baseline", "extra"), BASELINES)
@pytest.mark.parametrize("learner", [DQN, GPQ], ids=_ids)
def test_on_lasernav(
    learner: type[Any], baseline: type[SingleFidelityBaseline], extra: Any
) -> None:
    env = gym.make("mf_gym/LaserNav-v0")
    kwargs = {} if learner is GPQ else LEARNER_KWARGS[learner]
    model = baseline(learner, env, seed=0, **kwargs, **extra).learn(150)
    assert model.samples_per_fidelity[2] == 150
    assert model.samples_per_fidelity[1] == 0
    obs = env.observation_space.sample()
    assert int(model.predict(obs, deterministic=True)[0]) in range(19)
