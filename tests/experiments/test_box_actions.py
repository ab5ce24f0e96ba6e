"""Trials of continuous-action learners: the greedy evaluation passes their actions as the
evaluation level takes them (a ``Box`` action was cast to ``int`` and crashed)."""

from __future__ import annotations

import numpy as np

from mfrl_bench.trials import Trial, run_trial


def test_a_box_action_learner_is_evaluated_greedily_in_a_trial() -> None:
    trial = Trial(
        "run",
        "mf-sac",
        "mf_gym/PendulumMF-v0",
        steps=200,
        seed=0,
        eval_every=100,
        eval_max_steps=20,
    )
    result = run_trial(trial)
    curve = result["curve"]
    assert curve["step"].tolist() == [0, 100, 200]
    returns = np.asarray(curve["greedy_return"])
    # Pendulum pays between -16.3 and 0 a step: 20 steps of it
    assert np.all(np.isfinite(returns)) and np.all((returns <= 0) & (returns >= -16.3 * 20))


def test_a_trial_leaves_its_params_as_they_were() -> None:
    """SB3's SAC writes ``use_sde`` into the ``policy_kwargs`` it is given; the trial's params
    (its cache key) must not change with it."""
    params = {"learner": "sb3-sac", "policy_kwargs": {"net_arch": [16]}, "learning_starts": 20}
    trial = Trial(
        "run",
        "direct",
        "mf_gym/PendulumMF-v0",
        steps=40,
        seed=0,
        params=params,
        eval_every=40,
        eval_max_steps=5,
    )
    key = trial.key
    run_trial(trial)
    assert trial.params == {
        "learner": "sb3-sac",
        "policy_kwargs": {"net_arch": [16]},
        "learning_starts": 20,
    }
    assert trial.key == key
