"""The chain generator: every drawn chain is a valid chain with a reference return."""

from __future__ import annotations

import dataclasses
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import mf_gym
from mf_gym.envs.random import FAMILIES, GeneratedChain
from mf_gym.envs.random.control import ControlLevel
from mf_gym.envs.random.nav import NavLevel, _reachable

CASES = [(family, seed, levels) for family in FAMILIES for seed, levels in ((1, 2), (2, 3), (3, 4))]


@pytest.mark.parametrize(("family", "seed", "n_levels"), CASES)
def test_drawn_chain_passes_both_checkers(family: str, seed: int, n_levels: int) -> None:
    chain = mf_gym.random_chain(seed, family, n_levels=n_levels)
    assert isinstance(chain, GeneratedChain) and chain.n_fidelities == n_levels
    check_env(chain, skip_render_check=True)
    sb3_check_env(chain)
    assert chain.reward_fn is not None and chain.terminal_fn is not None and chain.grid is not None


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_chain_and_given_options_keep_the_world(family: str) -> None:
    a, b = mf_gym.random_chain(5, family), mf_gym.random_chain(5, family)
    assert a.describe() == b.describe()
    assert mf_gym.random_chain(6, family).describe() != a.describe()
    # giving n_levels or declare_range does not redraw the top level's world
    c = mf_gym.random_chain(5, family, n_levels=4, declare_range=True)
    d = mf_gym.random_chain(5, family, n_levels=2, declare_range=False)
    assert c.task.levels[-1].gaps == d.task.levels[-1].gaps == ()
    assert c.task.reward == d.task.reward if family == "control" else True
    assert (c.reward_range is not None) and (d.reward_range is None)


@pytest.mark.parametrize("family", FAMILIES)
def test_state_is_carried_across_levels(family: str) -> None:
    chain = mf_gym.random_chain(4, family, n_levels=3)
    chain.reset(seed=0)
    for _ in range(3):
        chain.step(1)
    state = chain.envs[0].unwrapped.get_state()  # type: ignore[attr-defined]
    chain.set_fidelity(2)
    np.testing.assert_allclose(chain.envs[2].unwrapped.get_state(), state, atol=1e-6)  # type: ignore[attr-defined]


@pytest.mark.parametrize("family", FAMILIES)
def test_reward_fn_matches_the_levels_rewards(family: str) -> None:
    chain = mf_gym.random_chain(8, family, n_levels=2)
    rng = np.random.default_rng(0)
    for level in chain.envs:
        env = level.unwrapped
        env.reset(seed=1)
        for _ in range(60):
            s = env.get_state()  # type: ignore[attr-defined]
            a = int(rng.integers(env.action_space.n))  # type: ignore[attr-defined]
            _, r, term, trunc, _ = env.step(a)
            s2 = env.get_state()  # type: ignore[attr-defined]
            assert r == pytest.approx(chain.reward_fn(s, a, s2))  # type: ignore[misc]
            assert term == chain.terminal_fn(s2)  # type: ignore[misc]
            if term or trunc:
                env.reset()


def test_reward_fn_takes_batches() -> None:
    chain = mf_gym.random_chain(9, "nav")
    S = chain.grid.centers()  # type: ignore[union-attr]
    A = np.zeros(len(S), dtype=np.int64)
    batch = chain.reward_fn(S, A, S[::-1])  # type: ignore[misc]
    assert batch.shape == (len(S),)
    assert batch[3] == pytest.approx(chain.reward_fn(S[3], 0, S[::-1][3]))  # type: ignore[misc]


def test_goal_is_reachable_at_the_top_and_declared_range_bounds_rewards() -> None:
    for seed in range(20):
        chain = mf_gym.random_chain(seed, "nav", declare_range=True)
        task = chain.task
        dist = _reachable(task.levels[-1].obstacles, task.start)
        assert dist[task.reward.goal] > 0
        lo, hi = chain.reward_range  # type: ignore[misc]
        top = NavLevel(task, len(task.levels) - 1)
        top.reset(seed=seed)
        for _ in range(50):
            _, r, term, trunc, _ = top.step(int(top.np_random.integers(4)))
            assert lo - 1e-9 <= r <= hi + 1e-9
            if term or trunc:
                top.reset()


def test_control_chains_need_swinging_and_the_level_steps_the_task_physics() -> None:
    for seed in range(12):
        task = mf_gym.random_chain(seed, "control").task
        for action in range(3):  # no constant action arrives
            assert not task.arrives(lambda x, v, a=action: a), (seed, action)
        assert task.arrives(lambda x, v: 2 if v >= 0 else 0), seed  # pumping energy does
    task = mf_gym.random_chain(3, "control").task
    quiet = dataclasses.replace(task.levels[0], noise=0.0)
    task = dataclasses.replace(task, levels=(quiet, *task.levels[1:]))
    level = ControlLevel(task, 0)
    level.reset(seed=0)
    x, v = level.get_state()
    for action in (2, 2, 0, 1):  # without noise a step is exactly the task's physics
        s, *_ = level.step(action)
        x, v = task.advance(quiet, x, v, action)
        assert np.allclose(s, [x, v], atol=1e-5)


@pytest.mark.parametrize("family", FAMILIES)
def test_reference_beats_chance(family: str) -> None:
    ref = mf_gym.random_chain(2, family, n_levels=2).reference()
    assert ref.optimal > ref.random and ref.optimal > ref.failure
    assert ref.failure < ref.near_optimal < ref.optimal
    assert np.isfinite(ref.constant) and ref.trivial == (ref.constant >= ref.near_optimal)


def test_registered_and_picklable() -> None:
    env = gym.make("mf_gym/RandomControl-v0", seed=3, n_levels=3)
    chain = env.unwrapped
    assert isinstance(chain, GeneratedChain) and chain.n_fidelities == 3
    clone = pickle.loads(pickle.dumps(chain))
    assert clone.describe() == chain.describe()


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True])
def test_bad_seed_is_named(bad: object) -> None:
    with pytest.raises(ValueError, match="seed"):
        mf_gym.random_chain(bad)  # type: ignore[arg-type]


def test_bad_family_and_levels_are_named() -> None:
    with pytest.raises(ValueError, match="family"):
        mf_gym.random_chain(0, "maze")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_levels"):
        mf_gym.random_chain(0, "nav", n_levels=5)
