"""Defaults derived from the chain, checked on a chain of our own (PondWalk, `own_chain.py`).

PondWalk's rewards (``-1`` a step, ``-10`` in the pond, ``0`` at the goal) are on a scale no
shipped chain has, and nothing was tuned on it: GPQ-MFRL runs with its default settings.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from own_chain import PondLevel, make_pond_chain, top_samples_to_goal

from mf_agents.model_free import GPQ, GPQMFRL
from mf_agents.model_free.scales import QScale
from mf_gym import MultiFidelityEnv
from mf_gym.core import ChainError


class _Undeclared(PondLevel):
    """PondWalk's level without a declared reward range."""

    def __init__(self, level: int) -> None:
        super().__init__(level)
        del self.reward_range


def test_the_chain_takes_its_reward_range_from_the_levels() -> None:
    assert make_pond_chain(3).reward_range == (-10.0, 0.0)
    assert MultiFidelityEnv([_Undeclared(0), PondLevel(1)]).reward_range is None
    chain = MultiFidelityEnv([_Undeclared(0), _Undeclared(1)], reward_range=(-3, 4))
    assert chain.reward_range == (-3.0, 4.0)


@pytest.mark.parametrize("bad", [(1.0, 0.0), (0.0, np.nan), (0.0,), "wide"])
def test_a_bad_reward_range_is_refused(bad: object) -> None:
    with pytest.raises(ChainError, match="reward_range"):
        MultiFidelityEnv([PondLevel(0), PondLevel(1)], reward_range=bad)  # type: ignore[arg-type]


def test_a_reward_outside_the_declared_range_warns_once_naming_the_level() -> None:
    chain = MultiFidelityEnv([PondLevel(0), PondLevel(1)], reward_range=(-0.5, 0.0))
    chain.reset(seed=0)
    with pytest.warns(UserWarning, match=r"level 0 .* outside the chain's reward_range"):
        chain.step(1)  # -1 a step
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chain.step(1)


def test_gpq_mfrl_derives_its_defaults_from_the_reward_range() -> None:
    model = GPQMFRL(make_pond_chain(2), seed=0)
    scale = QScale(-10.0, 0.0, 0.9)
    assert model.q_init == 0.0  # every return is <= 0: optimistic
    assert model.sigma_th == pytest.approx(scale.sigma_th) == pytest.approx(100 * 15 / 850)
    assert model.sigma_sum_th == pytest.approx(100 * 60 / 850)
    assert model.kernel is not None
    assert model.kernel.outputscale == pytest.approx((100 * 102.74 / 850) ** 2)
    # the paper's chain gets the paper's values
    laser = GPQMFRL(gym.make("mf_gym/LaserNav-v0"), seed=0)
    assert (laser.sigma_th, laser.sigma_sum_th) == pytest.approx((15.0, 60.0))
    assert laser.q_init == pytest.approx(350.0)
    # what the user sets wins
    set_by_user = GPQMFRL(make_pond_chain(2), sigma_th=0.5, q_init=3.0, seed=0)
    assert (set_by_user.sigma_th, set_by_user.q_init) == (0.5, 3.0)
    assert set_by_user.sigma_sum_th == pytest.approx(model.sigma_sum_th)


def test_without_a_declared_range_the_first_learn_probes_it_and_keeps_the_samples() -> None:
    chain = MultiFidelityEnv([_Undeclared(0), _Undeclared(1)])
    model = GPQMFRL(chain, reward_probe=60, seed=0)
    model.learn(40)
    assert model.probe_samples_taken == 60
    assert chain.total_samples == model.num_timesteps == 100
    assert model.scale is not None
    assert -10.0 <= model.scale.r_min <= model.scale.r_max <= 0.0
    assert model.sigma_th == pytest.approx(model.scale.sigma_th)
    assert model.models[0].n + model.models[1].n == 100  # the probe's samples are data too
    model.learn(10)
    assert model.probe_samples_taken == 60  # probed once


def test_the_prior_of_a_level_is_the_level_below_plus_beta() -> None:
    model = GPQMFRL(make_pond_chain(2), beta=0.5, seed=0)
    obs = np.array([0.3, 0.3], dtype=np.float32)
    model.models[0].add(obs, 1, -1.0, np.array([0.4, 0.3]), terminated=False)
    below, _ = model.models[0].predict_all(obs)
    above, _ = model.models[1].predict_all(obs)
    np.testing.assert_allclose(above, below + 0.5)  # no data at level 1 yet
    paper = GPQMFRL(make_pond_chain(2), beta=0.5, prior_from_below=False, seed=0)
    np.testing.assert_allclose(paper.models[1].predict_all(obs)[0], paper.q_init)


def _compare(levels: int, seeds: range, budget: int) -> tuple[list[int], list[int], int]:
    """Top samples to the goal of GPQ-MFRL and GPQ (a miss counts the top samples it took),
    and how many GPQ-MFRL runs reached the goal."""
    mf = [top_samples_to_goal(GPQMFRL, levels, s, budget) for s in seeds]
    single = [top_samples_to_goal(GPQ, levels, s, budget) for s in seeds]
    return [t for _, t in mf], [t for _, t in single], sum(ok for ok, _ in mf)


@pytest.mark.parametrize(
    "levels",
    [2, pytest.param(3, marks=pytest.mark.slow)],  # three levels: about 55 s of CPU
)
def test_gpq_mfrl_reaches_the_goal_on_an_untuned_chain(levels: int) -> None:
    """One seed shows no saving (seed 0: 78 top samples against GPQ's 75 on two levels, 530
    against 150 on three): the saving is a mean over seeds, asserted by the slow test below.
    Three levels in the default run: ``test_known_targets.py``'s seed 3 reaches the goal."""
    reached, top = top_samples_to_goal(GPQMFRL, levels, 0, 1500)
    assert reached, top


@pytest.mark.slow
@pytest.mark.parametrize("levels", [2, 3])
def test_gpq_mfrl_needs_fewer_top_samples_than_gpq_over_five_seeds(levels: int) -> None:
    """What ``python tests/agents/own_chain.py 5 3000`` prints, asserted (about 90 s of CPU)."""
    mf, single, reached = _compare(levels, range(5), 3000)
    assert reached == 5
    assert np.mean(mf) < np.mean(single), (mf, single)


def _compare_model_based(levels: int, seeds: range, budget: int) -> tuple[list[int], list[int]]:
    from mf_agents.model_based import GPVI, GPVIMFRL

    mf = [top_samples_to_goal(GPVIMFRL, levels, s, budget) for s in seeds]
    single = [top_samples_to_goal(GPVI, levels, s, budget) for s in seeds]
    assert all(ok for ok, _ in mf), mf
    return [t for _, t in mf], [t for _, t in single]


@pytest.mark.parametrize("levels", [2, 3])
def test_gpvi_mfrl_needs_fewer_top_samples_than_gpvi_on_an_untuned_chain(levels: int) -> None:
    """The model-based family with its defaults (fitted kernels, self-correction) on PondWalk,
    through its planner grid, reward and terminal functions."""
    mf, single = _compare_model_based(levels, range(1), 1500)
    assert np.mean(mf) < np.mean(single), (mf, single)


@pytest.mark.slow
@pytest.mark.parametrize("levels", [2, 3])
def test_gpvi_mfrl_needs_fewer_top_samples_than_gpvi_over_five_seeds(levels: int) -> None:
    """What ``python tests/agents/own_chain.py 5 3000 gpvi`` prints, asserted (~2 min)."""
    mf, single = _compare_model_based(levels, range(5), 3000)
    assert np.mean(mf) < np.mean(single), (mf, single)
