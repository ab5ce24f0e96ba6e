"""PondWalk with continuous actions (`own_chain_continuous.py`): the chain of our own for MF-SAC."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from own_chain_continuous import (
    PondLevelContinuous,
    greedy_reaches_goal,
    make_pond_chain_continuous,
    top_samples_to_goal,
)
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mf_agents.deep import MFSAC


@pytest.mark.parametrize("n_levels", [2, 3])
def test_every_level_and_the_chain_pass_both_checkers(n_levels: int) -> None:
    chain = make_pond_chain_continuous(n_levels)
    for level in chain.envs:
        gym_check_env(level, skip_render_check=True)
    sb3_check_env(chain, warn=False)


def test_a_move_is_clipped_to_the_unit_box_and_scaled_by_the_level() -> None:
    exact, short = PondLevelContinuous(0), PondLevelContinuous(1)
    for env in (exact, short):
        env.reset(seed=0, options={"state": [0.1, 0.1]})
    obs, reward, terminated, _, _ = exact.step(np.array([5.0, -0.5]))
    np.testing.assert_allclose(obs, [0.2, 0.05], atol=1e-6)
    assert reward == -1.0 and not terminated
    obs, _, _, _, _ = short.step(np.array([1.0, 0.0]))
    assert 0.17 < obs[0] < 0.21  # 10 % short, with noise of 0.01


def test_walking_north_east_reaches_the_goal_and_ends_the_episode() -> None:
    class NorthEast:
        def predict(self, obs: object, deterministic: bool = True) -> tuple[np.ndarray, None]:
            x = float(np.asarray(obs, dtype=float)[0])
            # round the pond: east along the south edge, then north along the east edge
            return (np.array([1.0, 0.0]) if x < 0.85 else np.array([0.0, 1.0])), None

    class Still:
        def predict(self, obs: object, deterministic: bool = True) -> tuple[np.ndarray, None]:
            return np.zeros(2), None

    assert greedy_reaches_goal(NorthEast(), 2, seed=0)
    assert not greedy_reaches_goal(Still(), 2, seed=0)


def test_mf_sac_starts_at_the_cheap_level_and_acts_in_the_box() -> None:
    chain = make_pond_chain_continuous(2)
    model = MFSAC(chain, seed=0)
    model.learn(300)
    per_level = np.asarray(chain.samples_per_fidelity)
    assert per_level.sum() == 300
    assert per_level[0] > per_level[1]
    action = np.asarray(model.predict(np.array([0.1, 0.1], dtype=np.float32))[0])
    assert np.all(np.abs(action) <= 1.0)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="measured: MF-SAC and Direct SAC reach the goal in 0/3 runs each within 10 000 "
    "samples (python tests/agents/own_chain_continuous.py 3 10000 2); passes once MF-SAC does",
)
def test_mf_sac_reaches_the_goal_with_default_settings() -> None:
    reached, _ = top_samples_to_goal(MFSAC, 2, seed=0, budget=10000)
    assert reached
