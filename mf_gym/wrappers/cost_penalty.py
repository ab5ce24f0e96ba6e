"""Cost shaping: every sample's reward reduced by what it cost."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym

from mf_gym.wrappers.utils import chain_under, check_penalty

__all__ = ["CostPenalty"]


class CostPenalty(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Each step's reward minus ``cost_penalty * info["cost"]``.

    The chain reports the cost of every sample in ``info["cost"]`` (0 for a switch), so with
    [`AgentSwitchingWrapper`][mf_gym.wrappers.AgentSwitchingWrapper] this is how an agent learns
    that high levels are dear. Spaces and accounting are untouched.

    Args:
        env: A chain, possibly already wrapped.
        cost_penalty: Reward reduction per unit of cost, finite and ``>= 0``.

    Raises:
        TypeError: When ``env.unwrapped`` is not a `MultiFidelityEnv`.
        ValueError: When ``cost_penalty`` is negative, infinite or NaN.

    Example:
        >>> import mf_gym
        >>> from mf_gym.envs.testing import make_chainwalk
        >>> env = CostPenalty(make_chainwalk(costs=(1.0, 10.0)), cost_penalty=0.1)
        >>> _ = env.reset(seed=0)
        >>> _, reward, *_ = env.step(1)  # a sample at level 0 pays 0, minus 0.1 * 1
        >>> round(reward, 3)
        -0.1
    """

    def __init__(self, env: gym.Env[Any, Any], cost_penalty: float) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cost_penalty=cost_penalty)
        gym.Wrapper.__init__(self, env)
        chain_under(env, "CostPenalty")
        self.cost_penalty = check_penalty(cost_penalty, "cost_penalty")

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the inner environment; subtract ``cost_penalty * info["cost"]`` from the reward."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        shaped = float(reward) - self.cost_penalty * float(info["cost"])
        return obs, shaped, terminated, truncated, info
