"""The library's greedy evaluation callback (``mf_agents.common.callbacks.GreedyEvaluation``):
when it evaluates, what it records, when it stops learning, and what it refuses."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents import GreedyEvaluation, RMaxMFRL
from mf_agents.baselines import PinnedFidelity

CHAIN = "mf_gym/ChainWalk-v0"


def _run(steps: int, **kwargs: object) -> tuple[GreedyEvaluation, RMaxMFRL]:
    env = gym.make(CHAIN)
    evaluation = GreedyEvaluation(env.unwrapped, gym.make(CHAIN), **kwargs)  # type: ignore[arg-type]
    model = RMaxMFRL(env, seed=0)
    model.learn(steps, callback=evaluation)
    return evaluation, model


def test_evaluates_every_eval_every_samples_at_the_top_without_counting() -> None:
    evaluation, model = _run(60, eval_every=20, max_steps=30)
    records = evaluation.records
    assert [r["step"] for r in records] == [0, 20, 40, 60]
    assert [sum(r["samples"]) for r in records] == [0, 20, 40, 60]  # the chain's counts
    assert int(np.sum(model.samples_per_fidelity)) == 60  # evaluation samples not counted
    assert evaluation.eval_env.unwrapped.fidelity == evaluation.top  # it acts at the top
    assert all(np.isfinite(r["value"]) and np.isfinite(r["greedy_return"]) for r in records)


def test_hold_stops_learning_once_the_target_held() -> None:
    # every return reaches -1e9: held after the first two evaluations
    evaluation, model = _run(200, eval_every=20, max_steps=10, hold=(-1e9, 2))
    assert [r["step"] for r in evaluation.records] == [0, 20]
    assert int(np.sum(model.samples_per_fidelity)) == 20


def test_stop_return_records_the_evaluation_that_reached_it() -> None:
    evaluation, _ = _run(200, eval_every=20, max_steps=10, stop_return=-1e9)
    assert evaluation.reached is evaluation.records[0]


def test_top_steps_stops_at_that_many_real_samples() -> None:
    env = gym.make(CHAIN)
    chain = env.unwrapped
    evaluation = GreedyEvaluation(chain, gym.make(CHAIN), eval_every=10, top_steps=5)
    model = RMaxMFRL(env, seed=0)
    model.learn(2_000, callback=evaluation)
    top = chain.n_fidelities - 1
    assert model.samples_per_fidelity[top] == 5 and sum(model.samples_per_fidelity) < 2_000


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"eval_every": 0}, "eval_every must be >= 1"),
        ({"n_eval_episodes": 1.5}, "n_eval_episodes must be a whole number"),
        ({"hold": (float("nan"), 2)}, "hold target must be a finite number"),
        ({"hold": (1.0, 0)}, "hold checks must be >= 1"),
        ({"stop_return": float("inf")}, "stop_return must be a finite number"),
    ],
)
def test_bad_settings_name_the_culprit(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GreedyEvaluation(gym.make(CHAIN).unwrapped, gym.make(CHAIN), **kwargs)  # type: ignore[arg-type]


def test_eval_env_must_be_a_chain() -> None:
    with pytest.raises(TypeError, match="eval_env must be a chain, got CartPoleEnv"):
        GreedyEvaluation(gym.make(CHAIN).unwrapped, gym.make("CartPole-v1"))  # type: ignore[arg-type]
    pinned = PinnedFidelity(gym.make(CHAIN), 0)  # a pinned view is a chain as well
    assert GreedyEvaluation(gym.make(CHAIN).unwrapped, pinned).top == 1  # type: ignore[arg-type]
