"""MF-DQN and MF-SAC: the contract on the Box-action chains, and what makes them multi-fidelity
(σ from the ensemble fed to the shared switching rule, thresholds from its spread, values carried
up from the level below, per-level buffers).

The contract suite (test_contract.py) runs MF-DQN on its analytic chains; MF-SAC needs Box
actions, which those chains lack, so the same checks run here on PendulumMF (two levels) and
PendulumMF3 (three).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import contract_learners as cl
import gymnasium as gym
import numpy as np
import pytest
import test_contract as tc
import torch as th
from threadpoolctl import threadpool_limits

import mf_gym  # noqa: F401
from mf_agents.common import SwitchingRule
from mf_agents.deep import (
    MFDQN,
    MFSAC,
    SIGMA_SUM_TH_RATIO,
    SIGMA_TH_RATIO,
    PriorEnsemble,
    thresholds_from_spread,
)

SAC_CASES = [c for c in cl.CASES if c.startswith("mf-sac")]
SMALL = dict(cl.DEEP_KWARGS)


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


# ---------------------------------------------------------------------- MF-SAC under the contract
@pytest.mark.parametrize("case", SAC_CASES)
def test_mf_sac_keeps_the_contract(case: str, tmp_path: Path) -> None:
    tc.test_learn_predict_and_one_counter(case, tmp_path)
    tc.test_a_callback_returning_false_stops_learning(case)


def test_mf_sac_logger_keys(tmp_path: Path) -> None:
    """test_contract's logger check, on PendulumMF: the chain's time limit (200 steps) counts
    across switches, so an episode ends within the 300 samples however often MF-SAC switches."""
    from stable_baselines3.common.logger import configure

    env = gym.make("mf_gym/PendulumMF-v0")
    model = MFSAC(env, seed=0, **SMALL)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(300, log_interval=1)
    with (tmp_path / "progress.csv").open() as f:
        keys = set(next(tc.csv.reader(f)))
    assert {"fidelity", "rollout", "time", "train"} <= {k.split("/")[0] for k in keys}
    assert {"fidelity/samples_0", "fidelity/samples_1", "train/data_0"} <= keys


@pytest.mark.slow
def test_mf_sac_save_load_and_seeded_learning_in_a_fresh_process(tmp_path: Path) -> None:
    case = SAC_CASES[0]
    model = cl.build(case, seed=0).learn(tc.STEPS)
    model.save(tmp_path / "0.zip")
    expected = [{"actions": cl.actions(case, model), "counts": cl.counts(model)}]
    assert tc._run_script("load", str(tmp_path), case) == expected
    assert tc._run_script("learn", str(tc.STEPS), case) == expected


def test_mf_sac_actions_are_in_the_box_and_batches_agree() -> None:
    model = cl.build(SAC_CASES[0]).learn(60)
    obs = cl.probe_observations(SAC_CASES[0])
    acts, _ = model.predict(obs)
    space = model.action_space
    assert acts.shape == (len(obs), *space.shape)
    assert np.all(acts >= space.low) and np.all(acts <= space.high)
    one, _ = model.predict(obs[2])
    assert np.allclose(one, acts[2])


# ---------------------------------------------------------------------- the ensemble as σ
def test_thresholds_keep_the_papers_ratios() -> None:
    assert thresholds_from_spread(102.74) == pytest.approx((15.0, 60.0))
    assert SIGMA_SUM_TH_RATIO / SIGMA_TH_RATIO == pytest.approx(4.0)
    with pytest.raises(ValueError, match="initial_spread"):
        thresholds_from_spread(0.0)


def test_prior_ensemble_spread_stays_away_from_the_data() -> None:
    th.manual_seed(0)
    ens = PriorEnsemble(5, 1, 1, [32, 32], prior_scale=1.0)
    opt = th.optim.Adam(ens.trainable.parameters(), lr=1e-2)
    x = th.linspace(-1, 1, 32)[:, None]
    y = th.sin(3 * x)
    before_far = ens(th.full((1, 1), 4.0)).std(dim=0).item()
    for _ in range(500):
        opt.zero_grad()
        ((ens(x) - y) ** 2).mean().backward()
        opt.step()
    near = ens(x).std(dim=0).mean().item()
    far = ens(th.full((1, 1), 4.0)).std(dim=0).item()
    assert near < 0.2 * far, (near, far)  # known where trained, unknown far away
    assert far > 0.3 * before_far  # the priors keep the spread where no data is
    with pytest.raises(ValueError, match="2 members"):
        PriorEnsemble(1, 1, 1, [8], 1.0)


def test_mf_dqn_calibrates_its_thresholds_from_the_ensembles_spread() -> None:
    model = MFDQN(gym.make("mf_gym/ChainWalk-v0"), rule="paper", seed=0, **SMALL)
    assert not model.calibrated and model.sigma_th == 0.0
    model.learn(SMALL["learning_starts"])
    assert model.calibrated
    assert model.sigma_th == pytest.approx(SIGMA_TH_RATIO * model.initial_spread)
    assert model.sigma_sum_th == pytest.approx(SIGMA_SUM_TH_RATIO * model.initial_spread)
    rule = model._switching
    assert isinstance(rule, SwitchingRule) and rule.sigma_th == model.sigma_th
    # ChainWalk declares its rewards: the span is (100 - (-50)) / (1 - 0.99)
    assert model.q_span == pytest.approx(150.0 / 0.01)


def test_thresholds_given_are_kept_and_a_chain_without_a_reward_range_is_measured() -> None:
    model = MFDQN(gym.make("mf_gym/ChainWalk-v0"), sigma_th=1.5, seed=0, **SMALL)
    model.learn(40)
    assert model.sigma_th == 1.5
    assert model.sigma_sum_th == pytest.approx(SIGMA_SUM_TH_RATIO * model.initial_spread)
    acro = MFDQN(gym.make("mf_gym/AcrobotMF-v0"), seed=0, **SMALL).learn(30)
    # rewards -1 (and 0 at the goal) seen in the random samples: span of a range of width 1
    assert acro.q_span == pytest.approx(1.0 / 0.01)


def test_mf_dqn_feeds_its_spread_to_the_rule_and_switches_both_ways() -> None:
    model = MFDQN(gym.make("mf_gym/ChainWalk-v0"), rule="paper", seed=0, **SMALL).learn(600)
    reasons = {e.reason.split(":")[0] for e in model.switch_history}
    assert reasons == {"up", "down"}, model.switch_history
    spf = model.samples_per_fidelity
    assert spf[0] > 0 and spf[1] > 0
    assert [model.buffers[k].n for k in model.levels] == spf.tolist()  # one buffer per level
    obs = np.array([3.0], dtype=np.float32)
    std_here = model._uncertainty(obs, 1, 1)
    members = model._members(1, model._obs_tensor(obs))[:, 0, 1].detach()
    assert std_here == pytest.approx(float(members.std()) * model.q_span, rel=1e-5)


def test_a_pair_the_level_has_not_seen_is_worth_the_level_below_plus_beta() -> None:
    model = MFDQN(gym.make("mf_gym/ChainWalk-v0"), beta=[0.0, 40.0], seed=0, **SMALL)
    model.learn(80)  # level 1 untouched or nearly: its residual is still its prior
    x = model._obs_tensor(np.array([5.0], dtype=np.float32))
    with th.no_grad():
        q1 = model._members(1, x)
        own = model.nets[1].online(x)
        below = model._members(0, x).mean(dim=0)
    assert th.allclose(q1 - own, below + 40.0 / model.q_span, atol=1e-6)
    # and the level's training moves only its own residual
    level0 = [p.clone() for p in model.nets[0].online.trainable.parameters()]
    model.buffers[1].add(np.array([5.0]), 1, 1.0, np.array([6.0]), False, model._rng)
    for _ in range(SMALL["batch_size"]):
        model.buffers[1].add(np.array([5.0]), 1, 1.0, np.array([6.0]), False, model._rng)
    model._train_level(1)
    after = list(model.nets[0].online.trainable.parameters())
    assert all(th.equal(a, b) for a, b in zip(level0, after, strict=True))


def test_mf_sac_carries_the_actor_up() -> None:
    model = MFSAC(gym.make("mf_gym/PendulumMF-v0"), seed=0, **SMALL)
    model.learn(60)
    low = model.nets[0]
    assert low.started and low.updates > 0
    high = model.nets[1]
    if not high.started:
        model._acting_level(1)
    for a, b in zip(low.actor.parameters(), high.actor.parameters(), strict=True):
        if high.updates == 0:
            assert th.equal(a, b)


def test_bad_options_are_named() -> None:
    env = gym.make("mf_gym/ChainWalk-v0")
    for kwargs, name in (
        ({"n_members": 1}, "n_members"),
        ({"prior_scale": -1.0}, "prior_scale"),
        ({"bootstrap": 0.0}, "bootstrap"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"reward_range": (1.0, 0.0)}, "reward range"),
        ({"beta": [0.0, -1.0]}, "beta"),
        ({"exploration_fraction": 2.0}, "exploration_fraction"),
    ):
        with pytest.raises(ValueError, match=name):
            MFDQN(env, **kwargs)
    with pytest.raises(ValueError, match="discrete actions"):
        MFDQN(gym.make("mf_gym/PendulumMF-v0"))
    with pytest.raises(ValueError, match="Box actions"):
        MFSAC(env)


def test_top_only_learns_at_the_top_alone() -> None:
    model = MFDQN(gym.make("mf_gym/ChainWalk3-v0"), top_only=True, seed=0, **SMALL).learn(50)
    assert model.samples_per_fidelity.tolist() == [0, 0, 50]
    assert model.levels == [2] and not model.switch_history


def _value(model: Any) -> float:
    return float(model.value(np.array([0.0], dtype=np.float32)))


def test_save_load_keeps_buffers_and_learning_goes_on_the_same(tmp_path: Path) -> None:
    a = MFDQN(gym.make("mf_gym/ChainWalk-v0"), seed=0, **SMALL).learn(100)
    a.save(tmp_path / "m.zip")
    b = MFDQN.load(tmp_path / "m.zip", env=gym.make("mf_gym/ChainWalk-v0"))
    assert [b.buffers[k].n for k in b.levels] == [a.buffers[k].n for k in a.levels]
    assert b.sigma_th == a.sigma_th and b.calibrated
    assert _value(a) == pytest.approx(_value(b))


# ---------------------------------------------------------------------- issue 30: arguments
@pytest.mark.parametrize("cls", [MFDQN, MFSAC])
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"net_arch": 64}, r"net_arch must be a list of whole numbers, e\.g\. \[64, 64\], got 64"),
        ({"net_arch": "64"}, "net_arch must be a list of whole numbers"),
        ({"net_arch": [64, 0]}, r"net_arch\[1\] must be >= 1"),
        ({"net_arch": [64, 2.5]}, r"net_arch\[1\] must be a whole number"),
        ({"batch_size": 100, "buffer_size": 50}, r"batch_size \(100\) must be <= buffer_size"),
        ({"buffer_size": "1e4"}, "buffer_size must be a whole number"),
        ({"learning_rate": "fast"}, "learning_rate must be a finite number"),
        ({"reward_range": "0,1"}, "reward_range must be"),
        ({"reward_range": (0.0, "1")}, r"reward_range\[1\] must be a finite number"),
        ({"beta": "x"}, "beta must be a number or one number per level"),
        ({"beta": [0.0, None]}, "beta must be a number or one number per level"),
    ],
)
def test_a_bad_deep_option_is_named(cls: type[Any], kwargs: dict[str, Any], match: str) -> None:
    chain = "mf_gym/ChainWalk-v0" if cls is MFDQN else "mf_gym/PendulumMF-v0"
    with pytest.raises(ValueError, match=match):
        cls(gym.make(chain), **kwargs)


def test_bootstrap_one_trains_every_member_on_every_transition() -> None:
    model = MFDQN(gym.make("mf_gym/ChainWalk-v0"), bootstrap=1.0, learning_starts=10, seed=0)
    model.learn(20)
    level = model.first_level
    assert np.all(model.buffers[level].masks[: len(model.buffers[level])] == 1.0)


@pytest.mark.parametrize("cls", [MFDQN, MFSAC])
def test_a_vector_env_gets_our_message(cls: type[Any]) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    chain = "mf_gym/ChainWalk-v0" if cls is MFDQN else "mf_gym/PendulumMF-v0"
    with pytest.raises(TypeError, match=r"Gymnasium vector env of 2 copies: .* exactly one chain"):
        cls(gym.make_vec(chain, num_envs=2))
    with pytest.raises(TypeError, match=r"SB3 DummyVecEnv of 2 envs: .* exactly one chain"):
        cls(DummyVecEnv([lambda: gym.make(chain)] * 2))
    with pytest.raises(TypeError, match="env must be a chain"):
        cls(42)
