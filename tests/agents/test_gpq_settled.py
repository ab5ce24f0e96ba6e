"""GPQ-MFRL's ``up_when_settled``: the pessimistic twins and the settled test."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.model_free import GPQMFRL


def _chain() -> gym.Env:
    return gym.make("mf_gym/RandomNav-v0", seed=3, n_levels=3)


def test_twins_hold_each_lower_level_data_and_stay_below_its_values(tmp_path) -> None:
    model = GPQMFRL(_chain(), seed=0, up_when_settled=True).learn(150)
    assert sorted(model.twins) == [0, 1]  # every level but the top
    for k, twin in model.twins.items():
        assert twin.n == model.models[k].n == model.samples_per_fidelity[k]
    assert model.scale is not None and model.twins[0].q_init == model.scale.q_low
    obs, _ = model.chain.reset(seed=1)
    far = model.observation_space.high  # a corner the start is far from
    for k in model.twins:  # same data, lower prior: where data are few the twin lies below
        low = model.twins[k].predict_all(far)[0]
        high = model.models[k].predict_all(far)[0]
        assert np.all(high > low)
    model.save(tmp_path / "m.zip")
    loaded = GPQMFRL.load(tmp_path / "m.zip", env=_chain())
    for k in model.twins:
        assert np.allclose(loaded.twins[k].predict_all(obs)[0], model.twins[k].predict_all(obs)[0])


def test_settled_needs_the_chosen_actions_pessimistic_value_to_beat_the_others() -> None:
    model = GPQMFRL(_chain(), seed=0, up_when_settled=True)
    obs, _ = model.chain.reset(seed=0)
    # nothing learned: every other action is worth q_init, the twin's value q_low
    assert not model.settled(obs, 0, 0)
    assert model.settled(obs, 0, model.top)  # no twin at the top
    assert model._window_std(obs, 0, 0, 0.0) == float("inf")
    paper = GPQMFRL(_chain(), seed=0, up_when_settled=False)
    assert paper.twins == {} and paper._window_std(obs, 0, 0, 0.25) == 0.25


def test_settled_rule_keeps_the_lowest_level_longer_than_the_papers() -> None:
    settled = GPQMFRL(_chain(), seed=0, up_when_settled=True).learn(150)
    paper = GPQMFRL(_chain(), seed=0, up_when_settled=False).learn(150)
    first_up = [
        next(e.step for e in m.switch_history if e.from_level == 0 and e.to_level == 1)
        for m in (settled, paper)
        if any(e.from_level == 0 for e in m.switch_history)
    ]
    assert settled.samples_per_fidelity[0] > paper.samples_per_fidelity[0] or (
        len(first_up) == 2 and first_up[0] > first_up[1]
    )


def test_twins_share_their_levels_variances_and_refuse_online_kernels() -> None:
    model = GPQMFRL(_chain(), seed=0, up_when_settled=True).learn(150)
    twin, level = model.twins[1], model.models[1]
    assert twin.known_from is level  # the variance does not depend on targets or prior
    assert twin.next_known().shape == (twin.n, model.n_actions)
    assert np.array_equal(twin.next_known(), level.next_known())
    with pytest.raises(ValueError, match="online"):
        GPQMFRL(_chain(), up_when_settled=True, hyperparameters="online")
    assert not GPQMFRL(_chain()).up_when_settled  # the paper's rule stays the default
