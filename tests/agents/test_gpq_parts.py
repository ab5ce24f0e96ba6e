"""GPQ-MFRL built from parts: its kind of Q function, kernel fitting and reward scale."""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.gp import SEKernel
from mf_agents.model_free import (
    GPQ,
    GPQMFRL,
    CrossFidelityGPs,
    FactoryQFunctions,
    KernelFitting,
    LevelGPs,
    QFunctionGP,
    RewardScale,
)
from mf_agents.model_free.known_targets import KnownTargetsQFunctionGP
from mf_agents.model_free.options import OPTIONS, options_from_archive


def _walk(levels: int = 2) -> gym.Env:
    return gym.make("mf_gym/ChainWalk3-v0" if levels == 3 else "mf_gym/ChainWalk-v0")


@pytest.mark.parametrize(
    ("flat", "q_function", "fitting"),
    [  # what the benchmark passes, and the parts each stands for
        ({}, LevelGPs(), KernelFitting()),
        ({"window": 20}, LevelGPs(), KernelFitting()),
        ({"up_when_settled": True}, LevelGPs(), KernelFitting()),
        ({"prior_from_below": False}, LevelGPs(prior_from_below=False), KernelFitting()),
        ({"reach_samples": None}, LevelGPs(reach_samples=None), KernelFitting()),
        ({"hyperparameters": "online"}, LevelGPs(), KernelFitting("online")),
        ({"cross_fidelity": True}, CrossFidelityGPs(), KernelFitting()),
    ],
)
def test_flat_keywords_build_the_parts_they_name(
    flat: dict[str, Any], q_function: Any, fitting: KernelFitting
) -> None:
    model = GPQMFRL(_walk(), seed=0, **flat)
    assert model.q_function == q_function and model.fitting == fitting
    assert model.reward_scale == RewardScale()
    assert model.window == flat.get("window", 5)
    assert model.up_when_settled == flat.get("up_when_settled", False)


def test_online_fitting_refits_every_hundred_samples_unless_told() -> None:
    assert GPQMFRL(_walk(), hyperparameters="online").fitting.fit_every == 100
    assert GPQMFRL(_walk(), hyperparameters="online", fit_every=7).fitting.fit_every == 7
    assert GPQMFRL(_walk(), fit_every=7).fitting.fit_every is None  # used online only
    assert GPQ(_walk()).q_function == LevelGPs()


def test_parts_and_their_flat_keywords_make_the_same_decisions() -> None:
    parts = GPQMFRL(
        _walk(3),
        LevelGPs(known_targets=False, retrain_every=2),
        reward_scale=RewardScale(q_init=5.0),
        beta=0.2,
        seed=0,
    ).learn(60)
    flat = GPQMFRL(
        _walk(3), known_targets=False, retrain_every=2, q_init=5.0, beta=0.2, seed=0
    ).learn(60)
    assert parts.switch_history == flat.switch_history
    assert parts.samples_per_fidelity.tolist() == flat.samples_per_fidelity.tolist()
    obs = np.array([1.0], dtype=np.float32)
    for k in parts.levels:
        assert np.array_equal(parts.q_estimate(obs, k), flat.q_estimate(obs, k))


def test_a_part_beside_the_keywords_that_build_it_is_refused() -> None:
    with pytest.raises(ValueError, match="prior_from_below"):
        GPQMFRL(_walk(), LevelGPs(), prior_from_below=False)
    with pytest.raises(ValueError, match=r"fitting=.* pass hyperparameters to it"):
        GPQMFRL(_walk(), fitting=KernelFitting(), hyperparameters="online")
    with pytest.raises(ValueError, match="reward_scale"):
        GPQMFRL(_walk(), reward_scale=RewardScale(), q_init=1.0)
    with pytest.raises(ValueError, match="local_std"):
        GPQMFRL(_walk(), cross_fidelity=True, local_std=3)
    with pytest.raises(ValueError, match="kernel: not used with your own q_function"):
        GPQMFRL(_walk(), _constant_q, kernel=SEKernel([1.0, 1.0], 1.0, 0.01))
    with pytest.raises(ValueError, match="inducing_fraction"):
        LevelGPs(factored=True)


def test_a_part_of_the_wrong_kind_is_named() -> None:
    with pytest.raises(TypeError, match="q_function"):
        GPQMFRL(_walk(), q_function="gp")
    with pytest.raises(TypeError, match="fitting"):
        GPQMFRL(_walk(), fitting="online")
    with pytest.raises(TypeError, match="reward_scale"):
        GPQMFRL(_walk(), reward_scale=(-1.0, 0.0))
    with pytest.raises(ValueError, match="hyperparameters"):
        KernelFitting("sometimes")
    with pytest.raises(ValueError, match="fit_samples"):
        KernelFitting("batch", samples=0)
    with pytest.raises(ValueError, match="reward range"):
        RewardScale(reward_range=(1.0, 0.0))
    with pytest.raises(ValueError, match="no kernel to fit"):
        GPQMFRL(_walk(), FactoryQFunctions(_constant_q), KernelFitting("batch"))


class _ConstantQ:
    """A Q function whose values and stds the test sets (the same at every observation)."""

    def __init__(self, n_actions: int, by_prior: bool) -> None:
        self.mean = np.zeros(n_actions)
        self.std = np.full(n_actions, 1e9)
        self.by_prior = by_prior

    @property
    def values_unknown_by_prior(self) -> bool:
        return self.by_prior

    @property
    def n(self) -> int:
        return 0

    def predict_all(self, obs: Any) -> tuple[np.ndarray, np.ndarray]:
        return self.mean.copy(), self.std.copy()

    def add(self, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool) -> None:
        pass

    def state_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "std": self.std}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mean, self.std = state["mean"], state["std"]


def _constant_q(level: int, obs_dim: int, n_actions: int) -> _ConstantQ:
    return _ConstantQ(n_actions, by_prior=False)


@pytest.mark.parametrize("by_prior", [False, True])
def test_your_own_q_function_can_value_unknown_pairs_by_its_prior(by_prior: bool) -> None:
    def factory(level: int, obs_dim: int, n_actions: int) -> _ConstantQ:
        return _ConstantQ(n_actions, by_prior=by_prior and level > 0)

    model = GPQMFRL(_walk(3), factory, beta=0.5)
    q0, q1 = model.models[0], model.models[1]
    q0.mean[:], q0.std[:] = 1.0, 0.0  # level 0 knows every pair, worth 1
    q1.mean[:] = 4.0  # level 1 knows none, its own values are 4
    obs = np.array([0.0], dtype=np.float32)
    # nothing known from level 2 up: the paper's recursion takes Q̂_0 + β_1 + β_2; a level
    # whose targets value unknown pairs by its prior takes that prior, Q̂_1 + β_2
    expected = 4.0 + 0.5 if by_prior else 1.0 + 0.5 + 0.5
    assert np.allclose(model.q_estimate(obs, 2), expected)


def test_level_gps_builds_known_targets_above_the_lowest_level_and_twins_below_the_top() -> None:
    model = GPQMFRL(_walk(3), up_when_settled=True)
    assert [type(model.models[k]) for k in model.levels] == [
        QFunctionGP,
        KnownTargetsQFunctionGP,
        KnownTargetsQFunctionGP,
    ]
    assert sorted(model.twins) == [0, 1] and model.twins[1].known_from is model.models[1]
    paper = GPQMFRL(_walk(3), prior_from_below=False, up_when_settled=True)
    assert all(type(m) is QFunctionGP for m in paper.models.values())
    # a kernel of your own is not stretched; cross-fidelity has no twins
    given = GPQMFRL(_walk(3), LevelGPs(kernel=SEKernel([1.0, 1.0], 1.0, 0.01)))
    assert given._reach_samples is None and GPQMFRL(_walk(3))._reach_samples == 200
    assert GPQMFRL(_walk(3), CrossFidelityGPs(), up_when_settled=True).twins == {}


def test_the_signature_lists_the_flat_keywords_for_the_command_line() -> None:
    params = inspect.signature(GPQMFRL).parameters
    assert set(OPTIONS) <= set(params)
    assert params["prior_from_below"].default is True and params["window"].default == 5
    assert params["hyperparameters"].default == "fixed"


def test_an_old_archives_flat_options_become_its_parts() -> None:
    gp = {"kernel": None, "q_init": None, "sigma_th": 3.0, "sigma_sum_th": None}
    state: dict[str, Any] = {
        "scale_args": gp,
        "q_function": None,
        "cross_fidelity": False,
        "delta_kernel": None,
        "rho": 1.0,
        "prior_from_below": False,
        "hyperparameters": "online",
        "fit_every": 25,
        "reward_range": None,
        "reward_probe": 60,
        "q_init": 7.0,  # the resolved value: the learner's own attribute, kept
    }
    factory, options = options_from_archive(state)
    model = GPQMFRL(_walk(), q_function=factory, **options)
    assert model.q_function == LevelGPs(
        prior_from_below=False, known_targets=False, local_std=None, reach_samples=None
    )  # options newer than such an archive: the behaviour it was saved with
    assert model.fitting == KernelFitting("online", every=25)
    assert model.reward_scale == RewardScale(reward_probe=60, sigma_th=3.0)
    assert state == {"q_init": 7.0}
    cross = {"scale_args": dict(gp), "q_function": None, "cross_fidelity": True, "rho": 0.5}
    cross |= {"prior_from_below": True, "inducing_fraction": None}
    assert GPQMFRL(_walk(), **options_from_archive(cross)[1]).q_function == CrossFidelityGPs(
        rho=0.5
    )
