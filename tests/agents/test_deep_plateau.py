"""MF-DQN and MF-SAC's default switching rule (`PlateauSwitching`) and ensemble (shared torso,
centred priors): no ping-pong, its state saved, its options checked, the top starting from the
level below."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import contract_learners as cl
import gymnasium as gym
import numpy as np
import pytest
import torch as th
from threadpoolctl import threadpool_limits

import mf_gym  # noqa: F401
from mf_agents.deep import MFDQN, MFSAC, HeadEnsemble, PlateauSwitching, PriorEnsemble

SMALL = dict(cl.DEEP_KWARGS)


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


# ---------------------------------------------------------------------- the rule alone
def test_the_rule_cannot_ping_pong_whatever_it_is_fed() -> None:
    """Every pair unknown below and returns that never improve: the worst case for a rule that
    would bounce. Each stay still lasts min_stay samples."""
    rule = PlateauSwitching(3, min_stay=25, patience=1)
    rule.set_reference(0, 0.0)
    rule.set_reference(1, 0.0)
    level, n = 0, 1_000
    for _ in range(n):
        rule.note_progress(exploring=False, cheap=0, budget=n)
        down = rule.before_action(level, 1.0, 1.0 if level else None)
        if down is not None:
            rule.record(0, level, down, rule.reason)
            level = down
            continue
        rule.note_episode(level, 0.0)
        up = rule.after_action(level, 1.0)
        if up is not None:
            rule.record(0, level, up, rule.reason)
            level = up
    assert len(rule.history) <= n // 25
    reasons = {e.reason for e in rule.history}
    assert reasons == {"up: returns plateaued", "down: pairs unknown below"}


def test_up_on_a_plateau_only_once_exploration_is_over_or_on_the_cheap_share() -> None:
    rule = PlateauSwitching(2, min_stay=2, patience=2)
    rule.note_progress(exploring=True, cheap=0, budget=100)
    for ret in (1.0, 2.0, 2.0, 2.0, 2.0):
        rule.note_episode(0, ret)
    assert rule.plateaued
    assert [rule.after_action(0, 0.0) for _ in range(4)] == [None] * 4  # still exploring
    rule.note_progress(exploring=False, cheap=10, budget=100)
    assert rule.after_action(0, 0.0) == 1 and rule.reason == "up: returns plateaued"
    rule.record(5, 0, 1, rule.reason)
    assert rule.after_action(1, 0.0) is None  # the top: nowhere to go
    # improving returns: no plateau, until the cheap share is spent
    rule = PlateauSwitching(2, min_stay=1, patience=2, cheap_share=0.5)
    for ret in range(10):
        rule.note_episode(0, float(ret))
    rule.note_progress(exploring=False, cheap=49, budget=100)
    assert not rule.plateaued and rule.after_action(0, 0.0) is None
    rule.note_progress(exploring=False, cheap=50, budget=100)
    assert rule.after_action(0, 0.0) == 1 and rule.reason == "up: cheap share spent"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_stay": 0}, "min_stay must be >= 1"),
        ({"patience": 0}, "patience must be >= 1"),
        ({"cheap_share": 0.0}, r"cheap_share must be in \(0, 1\]"),
        ({"cheap_share": 1.5}, "cheap_share must be <= 1"),
        ({"down_fraction": "half"}, "down_fraction must be a finite number"),
        ({"down_quantile": 1.0}, "down_quantile must be < 1"),
    ],
)
def test_the_rules_options_are_checked(kwargs: dict[str, Any], match: str) -> None:
    args = {"n_fidelities": 2, "min_stay": 10, **kwargs}
    with pytest.raises(ValueError, match=match):
        PlateauSwitching(**args)


@pytest.mark.parametrize("cls", [MFDQN, MFSAC])
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rule": "gp"}, "rule must be one of plateau, paper, got 'gp'"),
        ({"min_stay": 0.0}, r"min_stay must be in \(0, 1\]"),
        ({"min_stay": 2.0}, "min_stay must be <= 1"),
        ({"patience": 1.5}, "patience must be a whole number"),
        ({"cheap_share": -0.1}, "cheap_share must be >= 0"),
        ({"down_quantile": 0.0}, "down_quantile must be > 0"),
        ({"shared_torso": "yes"}, "shared_torso must be True or False"),
    ],
)
def test_the_learners_rule_options_are_named(
    cls: type[Any], kwargs: dict[str, Any], match: str
) -> None:
    chain = "mf_gym/ChainWalk-v0" if cls is MFDQN else "mf_gym/PendulumMF-v0"
    with pytest.raises(ValueError, match=match):
        cls(gym.make(chain), **kwargs)


# ---------------------------------------------------------------------- in a learner
def test_mf_dqn_switches_at_most_once_per_min_stay_and_names_why() -> None:
    n = 400
    model = MFDQN(
        gym.make("mf_gym/ChainWalk3-v0"), min_stay=0.05, patience=2, seed=0, **SMALL
    ).learn(n)
    history = model.switch_history
    assert 0 < len(history) <= n // round(0.05 * n)
    steps = [0] + [e.step for e in history]
    assert all(b - a >= round(0.05 * n) for a, b in itertools.pairwise(steps))
    assert all(e.reason.startswith(("up: returns", "up: cheap", "down: pairs")) for e in history)
    assert model.samples_per_fidelity[-1] > 0
    assert isinstance(model._switching, PlateauSwitching)


def test_save_load_keeps_the_rules_state(tmp_path: Path) -> None:
    chain = "mf_gym/ChainWalk-v0"
    a = MFDQN(gym.make(chain), min_stay=0.05, patience=2, seed=0, **SMALL).learn(300)
    state = a._switching.state_dict()
    assert state["returns"] or state["steps_at_level"]
    a.save(tmp_path / "m.zip")
    b = MFDQN.load(tmp_path / "m.zip", env=gym.make(chain))
    np.testing.assert_equal(b._switching.state_dict(), state)  # nan: no reference yet
    assert b.switch_history == a.switch_history


def test_the_top_starts_as_the_level_below_plus_beta() -> None:
    """Centred priors and zero heads: before level 1 trains, its mean is level 0's plus β at
    every observation (not only where it has no data), and its spread is its priors'."""
    stay = {"cheap_share": 1.0, "patience": 10_000}  # the learner stays at level 0
    model = MFDQN(gym.make("mf_gym/ChainWalk-v0"), beta=[0.0, 40.0], seed=0, **stay, **SMALL)
    model.learn(60)
    assert model.nets[1].updates == 0 and model.nets[0].updates > 0
    for s in (0.0, 3.0, 7.0):
        obs = np.array([s], dtype=np.float32)
        q0, q1 = model.q_values(obs, 0), model.q_values(obs, 1)
        assert np.allclose(q1, q0 + 40.0, atol=1e-6 * model.q_span)
        assert model._uncertainty(obs, 0, 1) > 0
    sac = MFSAC(gym.make("mf_gym/PendulumMF-v0"), seed=0, **stay, **SMALL).learn(60)
    assert sac.nets[1].updates == 0 and sac.nets[0].updates > 0
    obs, act = np.zeros(3, dtype=np.float32), np.zeros(1, dtype=np.float32)
    assert sac.q_values(obs, act, 1)[0] == pytest.approx(sac.q_values(obs, act, 0)[0], abs=1e-3)


# ---------------------------------------------------------------------- the ensemble
@pytest.mark.parametrize("shared", [True, False])
def test_centred_priors_leave_the_mean_at_zero_and_the_spread_as_it_was(shared: bool) -> None:
    th.manual_seed(0)
    ens = PriorEnsemble(4, 3, 2, [16, 16], prior_scale=1.0, shared_torso=shared)
    x = th.randn(7, 3)
    with th.no_grad():
        members = ens(x)
    assert members.shape == (4, 7, 2)
    assert th.allclose(members.mean(dim=0), th.zeros(7, 2), atol=1e-6)
    assert th.allclose(ens.mean(x), th.zeros(7, 2))
    with th.no_grad():
        prior = ens.prior(x)
    assert th.allclose(members.std(dim=0), prior.std(dim=0), atol=1e-6)
    assert float(members.std(dim=0).min()) > 0


def test_heads_mean_is_the_members_mean() -> None:
    th.manual_seed(1)
    heads = HeadEnsemble(5, 3, 2, [8])
    x = th.randn(6, 3)
    assert th.allclose(heads.mean(x), heads(x).mean(dim=0), atol=1e-6)
    assert heads(x).shape == (5, 6, 2)
