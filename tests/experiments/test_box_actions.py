"""Trials of continuous-action learners: the greedy evaluation passes their actions as the
evaluation level takes them (a ``Box`` action was cast to ``int`` and crashed)."""

from __future__ import annotations

import numpy as np

from mf_agents.experiments.trials import Trial, run_trial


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
