"""A learned-switching baseline: an ordinary SB3 agent that picks the level itself.

The chain is put in agent-switching mode ([`MultiFidelityEnv`][mf_gym.MultiFidelityEnv] with
``switching="agent"``): two extra actions move down or up the chain without taking a sample, the
observation carries the level, and every sample's reward is reduced by ``cost_penalty · cost`` so
that the agent learns that high levels are dear. Unlike the GP learners of Suryan et al. (arXiv
1712.06489) no rule decides when to switch; the agent's value function does.
"""

from __future__ import annotations

from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import TimeLimit
from numpy.typing import NDArray
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import MaybeCallback

from mf_agents.baselines.pinned import chain_of
from mf_agents.baselines.wrapped import WrappedLearner
from mf_gym import MultiFidelityEnv

__all__ = ["AgentSwitching", "agent_switching_env"]

SelfAS = TypeVar("SelfAS", bound="AgentSwitching")


def agent_switching_env(
    env: gym.Env | str, cost_penalty: float = 0.0, switch_penalty: float = 0.0
) -> gym.Env:
    """The chain of ``env`` in agent-switching mode.

    Args:
        env: A registered chain id (made with ``switching="agent"``), a chain already in agent
            mode (returned as is), or a chain in algorithm mode (rebuilt over the same level
            environments, with the same time limit).
        cost_penalty: Reward reduction per unit of sample cost.
        switch_penalty: Reward of a switch action is ``-switch_penalty``.
    """
    if isinstance(env, str):
        return gym.make(
            env, switching="agent", cost_penalty=cost_penalty, switch_penalty=switch_penalty
        )
    chain = chain_of(env)
    if chain.switching == "agent":
        return env
    agent = MultiFidelityEnv(
        chain.envs,
        chain.state_maps,
        chain.costs.tolist(),
        switching="agent",
        initial_fidelity=chain.initial_fidelity,
        cost_penalty=cost_penalty,
        switch_penalty=switch_penalty,
        reward_fn=chain.reward_fn,
        terminal_fn=chain.terminal_fn,
        grid=chain.grid,
        check_observations=chain.check_observations,
    )
    spec = getattr(env, "spec", None)
    steps = getattr(spec, "max_episode_steps", None)
    return TimeLimit(agent, steps) if steps else agent


class _SampleBudget(BaseCallback):
    """Stops learning once the chain has taken ``budget`` samples (switches are not samples)."""

    def __init__(self, chain: MultiFidelityEnv, budget: int) -> None:
        super().__init__()
        self.chain, self.start, self.budget = chain, chain.total_samples, int(budget)

    @property
    def reached(self) -> bool:
        return self.chain.total_samples - self.start >= self.budget

    def _on_step(self) -> bool:
        return not self.reached


class AgentSwitching(WrappedLearner):
    """An SB3 agent that chooses the level itself, compared by samples like the others.

    Args:
        learner_class: An SB3 algorithm for discrete or box actions (DQN, PPO, A2C, SAC, ...).
        env: The chain or its id (see `agent_switching_env`).
        cost_penalty: Reward reduction per unit of sample cost (the chain's costs).
        switch_penalty: Reward of a switch action is ``-switch_penalty``.
        policy: The SB3 policy.
        **learner_kwargs: Passed to ``learner_class``.

    Example:
        >>> from stable_baselines3 import DQN
        >>> from mf_agents.baselines import AgentSwitching
        >>> model = AgentSwitching(DQN, "mf_gym/ChainWalk-v0", cost_penalty=0.01,
        ...                        learning_starts=10).learn(50)
        >>> int(model.samples_per_fidelity.sum())
        50
    """

    def __init__(
        self,
        learner_class: type[BaseAlgorithm],
        env: gym.Env | str,
        cost_penalty: float = 0.0,
        switch_penalty: float = 0.0,
        policy: Any = "MlpPolicy",
        **learner_kwargs: Any,
    ) -> None:
        self.learner_class = learner_class
        self.cost_penalty = float(cost_penalty)
        self.switch_penalty = float(switch_penalty)
        self.env = agent_switching_env(env, cost_penalty, switch_penalty)
        self.chain = chain_of(self.env)
        self._start = self.chain.samples_per_fidelity.copy()
        self.model: BaseAlgorithm = learner_class(policy, self.env, **learner_kwargs)
        self.num_timesteps = 0

    @property
    def samples_per_fidelity(self) -> NDArray[np.int64]:
        """Samples taken per level since construction."""
        return self.chain.samples_per_fidelity - self._start

    def learn(
        self: SelfAS,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfAS:
        """Learn until ``total_timesteps`` samples were taken, at all levels together.

        Switch actions are agent steps but not samples, so the inner learner may take more
        steps than ``total_timesteps``.

        Returns:
            The baseline itself.
        """
        budget = _SampleBudget(self.chain, total_timesteps)
        first = reset_num_timesteps
        while not budget.reached:
            remaining = total_timesteps - (self.chain.total_samples - budget.start)
            steps = max(2 * remaining, 1)
            before = 0 if first else self.model.num_timesteps
            cbs: list[BaseCallback] = [budget]
            if callback is not None:
                user = callback if isinstance(callback, BaseCallback) else CallbackList(callback)  # type: ignore[arg-type]
                cbs.append(user)
            self.model.learn(
                steps,
                callback=CallbackList(cbs),
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=first,
                progress_bar=progress_bar,
            )
            first = False
            took = self.model.num_timesteps - before
            if not budget.reached and took < steps:
                break  # the user's callback stopped learning
        self.num_timesteps += self.chain.total_samples - budget.start
        return self

    def _settings(self) -> dict[str, Any]:
        return {
            **super()._settings(),
            "cost_penalty": self.cost_penalty,
            "switch_penalty": self.switch_penalty,
        }

    def _restore(self, settings: dict[str, Any], env: gym.Env | str | None) -> Any:
        self.cost_penalty = float(settings["cost_penalty"])
        self.switch_penalty = float(settings["switch_penalty"])
        if env is None:
            return None
        self.env = agent_switching_env(env, self.cost_penalty, self.switch_penalty)
        self.chain = chain_of(self.env)
        self._start = self.chain.samples_per_fidelity.copy()
        return self.env
