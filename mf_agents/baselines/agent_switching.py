"""A learned-switching baseline: an ordinary SB3 agent that picks the level itself.

The chain is wrapped for agent switching
([`AgentSwitchingWrapper`][mf_gym.wrappers.AgentSwitchingWrapper]): two extra actions move down
or up the chain without taking a sample and the observation carries the level; and
([`CostPenalty`][mf_gym.wrappers.CostPenalty]) every sample's reward is reduced by
``cost_penalty · cost`` so that the agent learns that high levels are dear. Unlike the GP
learners of Suryan et al. (arXiv 1712.06489) no rule decides when to switch; the agent's value
function does.
"""

from __future__ import annotations

import warnings
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import MaybeCallback

from mf_agents.baselines.pinned import chain_of
from mf_agents.baselines.wrapped import WrappedLearner
from mf_agents.common.callbacks import FidelityLogger, merge_callbacks
from mf_agents.common.validation import check_finite, check_integer, check_keywords
from mf_gym import MultiFidelityEnv
from mf_gym.wrappers import AgentSwitchingWrapper, CostPenalty, find_wrapper

__all__ = ["AgentSwitching", "agent_switching_env"]

SelfAS = TypeVar("SelfAS", bound="AgentSwitching")


def agent_switching_env(
    env: gym.Env | str,
    cost_penalty: float = 0.0,
    switch_penalty: float = 0.0,
    max_consecutive_switches: int | None = None,
) -> gym.Env:
    """The chain of ``env``, wrapped for agent switching and cost shaping.

    Args:
        env: A registered chain id (made with ``switching="agent"``), an environment whose stack
            already holds an `AgentSwitchingWrapper` (returned as is), or a chain, possibly
            wrapped (``gym.make(chain_id)``), which gets ``CostPenalty`` (when ``cost_penalty``
            is not 0) and ``AgentSwitchingWrapper`` on top. A ``TimeLimit`` already in ``env``
            then counts samples, not switches.
        cost_penalty: Reward reduction per unit of sample cost, finite and ``>= 0``.
        switch_penalty: Reward of a switch action is ``-switch_penalty``, finite and ``>= 0``.
        max_consecutive_switches: Switches allowed in a row before the episode is truncated
            (``None``: ``2 * (d - 1)``; see `AgentSwitchingWrapper`).

    Raises:
        TypeError: When ``env`` is not a chain.
        ValueError: Naming it, when a penalty is negative, infinite or NaN, or ``env`` is
            already wrapped with other penalties than those asked for.
    """
    cost_penalty = check_finite("cost_penalty", cost_penalty, minimum=0.0)
    switch_penalty = check_finite("switch_penalty", switch_penalty, minimum=0.0)
    if isinstance(env, str):
        return gym.make(
            env,
            switching="agent",
            cost_penalty=cost_penalty,
            switch_penalty=switch_penalty,
            max_consecutive_switches=max_consecutive_switches,
        )
    chain_of(env)
    switcher = find_wrapper(env, AgentSwitchingWrapper)
    if switcher is None:
        if cost_penalty != 0:
            env = CostPenalty(env, cost_penalty)
        return AgentSwitchingWrapper(env, switch_penalty, max_consecutive_switches)
    shaping = find_wrapper(env, CostPenalty)
    have = {
        "cost_penalty": 0.0 if shaping is None else shaping.cost_penalty,
        "switch_penalty": switcher.switch_penalty,
    }
    asked = {"cost_penalty": cost_penalty, "switch_penalty": switch_penalty}
    if max_consecutive_switches is not None:
        have["max_consecutive_switches"] = switcher.max_consecutive_switches
        asked["max_consecutive_switches"] = max_consecutive_switches
    for name, value in asked.items():
        if have[name] != value:
            raise ValueError(
                f"env is already wrapped for agent switching with {name}={have[name]}, "
                f"but {name}={value} was asked for: pass the chain unwrapped, or the same value"
            )
    return env


class _SampleBudget(BaseCallback):
    """Stops learning at ``budget`` samples or ``max_steps`` agent steps, whichever comes first.

    Switches are agent steps but not samples; the chain counts the samples.
    """

    def __init__(self, chain: MultiFidelityEnv, budget: int, max_steps: int) -> None:
        super().__init__()
        self.chain, self.budget, self.max_steps = chain, int(budget), int(max_steps)
        self.start_samples = chain.total_samples
        self.start_steps = 0

    def _on_training_start(self) -> None:
        self.start_steps = self.model.num_timesteps

    @property
    def samples(self) -> int:
        """Samples taken since this budget was made."""
        return self.chain.total_samples - self.start_samples

    @property
    def steps(self) -> int:
        """Agent steps (samples and switches) taken since learning started."""
        return self.model.num_timesteps - self.start_steps

    def _on_step(self) -> bool:
        return self.samples < self.budget and self.steps < self.max_steps


class AgentSwitching(WrappedLearner):
    """An SB3 agent that chooses the level itself, compared by samples like the others.

    The chain is the only counter: `samples_per_fidelity` and `num_timesteps` are the chain's
    own counts, and constructing the baseline calls ``chain.reset_accounting()``, so a new
    learner starts counting from zero (whatever was sampled in the chain before is forgotten).

    Switching takes no sample, so an agent could switch forever (free switches and a
    ``cost_penalty`` make every sample look worse than a switch). Two bounds keep `learn`
    finite: the wrapper lets at most ``K = max_consecutive_switches`` switches follow each
    other without a sample and truncates the episode at the next (default ``2 * (d - 1)``, see
    [`AgentSwitchingWrapper`][mf_gym.wrappers.AgentSwitchingWrapper]), and `learn` stops after
    ``total_timesteps * (K + 1)`` agent steps, the most an agent needs to take
    ``total_timesteps`` samples with at most K switches before each.

    Args:
        learner_class: An SB3 algorithm for discrete or box actions (DQN, PPO, A2C, SAC, ...).
        env: The chain or its id (see `agent_switching_env`).
        cost_penalty: Reward reduction per unit of sample cost (the chain's costs); finite and
            ``>= 0``.
        switch_penalty: Reward of a switch action is ``-switch_penalty``; finite and ``>= 0``.
        max_consecutive_switches: K above (``None``: ``2 * (d - 1)``).
        policy: The SB3 policy.
        **learner_kwargs: Passed to ``learner_class``.

    Raises:
        ValueError: Naming it, when ``cost_penalty`` or ``switch_penalty`` is negative,
            infinite or NaN.

    Example:
        >>> from stable_baselines3 import DQN
        >>> from mf_agents.baselines import AgentSwitching
        >>> model = AgentSwitching(DQN, "mf_gym/ChainWalk-v0", cost_penalty=0.01,
        ...                        switch_penalty=0.1, learning_starts=10, seed=0).learn(50)
        >>> int(model.samples_per_fidelity.sum()), model.num_timesteps
        (50, 50)
    """

    env: gym.Env | None

    def __init__(
        self,
        learner_class: type[BaseAlgorithm],
        env: gym.Env | str,
        cost_penalty: float = 0.0,
        switch_penalty: float = 0.0,
        max_consecutive_switches: int | None = None,
        policy: Any = "MlpPolicy",
        **learner_kwargs: Any,
    ) -> None:
        self.learner_class = learner_class
        self.cost_penalty = check_finite("cost_penalty", cost_penalty, minimum=0.0)
        self.switch_penalty = check_finite("switch_penalty", switch_penalty, minimum=0.0)
        self.env = agent_switching_env(
            env, self.cost_penalty, self.switch_penalty, max_consecutive_switches
        )
        self.chain = chain_of(self.env)
        self.max_consecutive_switches = self._switch_bound(self.env)
        self.chain.reset_accounting()
        check_keywords(learner_class.__init__, learner_kwargs, learner_class.__name__)
        self.model: BaseAlgorithm = learner_class(policy, self.env, **learner_kwargs)

    @staticmethod
    def _switch_bound(env: gym.Env) -> int:
        switcher = find_wrapper(env, AgentSwitchingWrapper)
        assert switcher is not None, "agent_switching_env always adds the wrapper"
        return switcher.max_consecutive_switches

    def _counting_chain(self) -> MultiFidelityEnv:
        if self.chain is None:
            raise RuntimeError(
                "this AgentSwitching was loaded without an env, so it has no chain to learn "
                "in: load(path, env=...)"
            )
        return self.chain

    @property
    def num_timesteps(self) -> int:
        """Samples taken at all levels together: the chain's ``total_samples`` (read-only; the
        archive's count when loaded without an env)."""
        return int(self.samples_per_fidelity.sum())

    def learn(
        self: SelfAS,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfAS:
        """Learn until ``total_timesteps`` more samples were taken, at all levels together.

        Switch actions are agent steps but not samples, so the inner learner takes more steps
        than ``total_timesteps``, but at most ``total_timesteps * (K + 1)`` with ``K =
        max_consecutive_switches``; the inner learner's schedules (learning rate, exploration)
        run over that many steps. A callback returning False stops learning too.

        Returns:
            The baseline itself.

        Raises:
            ValueError: When ``total_timesteps`` is not a whole number ``>= 0``.
            RuntimeError: When loaded without an env.

        Warns:
            UserWarning: When stopped by the step cap before ``total_timesteps`` samples, naming
                how many were taken (the agent mostly switched).
        """
        total_timesteps = check_integer("total_timesteps", total_timesteps, minimum=0)
        chain = self._counting_chain()
        cap = total_timesteps * (self.max_consecutive_switches + 1)
        budget = _SampleBudget(chain, total_timesteps, cap)
        self.model.learn(
            cap,
            callback=merge_callbacks(budget, FidelityLogger(chain), callback),
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
        if budget.samples < total_timesteps and budget.steps >= cap:
            warnings.warn(
                f"AgentSwitching.learn({total_timesteps}) stopped after {budget.steps} agent "
                f"steps (the cap, {total_timesteps} * (max_consecutive_switches + 1)) having "
                f"taken only {budget.samples} samples: the agent mostly switches levels; a "
                "switch_penalty > 0 makes switching dear",
                stacklevel=2,
            )
        return self

    def predict_in_level(
        self, observation: Any, level: int, deterministic: bool = True
    ) -> NDArray[Any]:
        """The agent's best action *without switching* for a level's observation.

        What the agent does when it is kept at ``level`` (e.g. the real world, to evaluate it
        there): the level is appended to ``observation`` as the wrapper does, and the switch
        actions are masked out of the policy's scores (DQN's Q-values, or an actor-critic's
        action logits). With ``Box`` level actions the policy's action is taken without its
        last (switch) component, which is what staying in the level means.

        Args:
            observation: The level's observation, shape ``(d,)`` or a batch ``(n, d)``.
            level: The level the agent is in.
            deterministic: The highest-scoring action; else one sampled from the masked
                distribution (an actor-critic) or, for Q-values, ε-greedily as ``predict``.

        Returns:
            The action(s) of the level's action space: shape ``()`` or ``(n,)`` for
            ``Discrete`` actions, the level's action shape (with the batch in front) for ``Box``.

        Raises:
            TypeError: When the chain's actions are neither ``Discrete`` nor a 1-D ``Box``, or
                a ``Discrete`` policy exposes neither Q-values nor a categorical distribution.
            ValueError: When ``level`` is not a level of the chain.
        """
        switcher = find_wrapper(self.env, AgentSwitchingWrapper) if self.env else None
        base = None if switcher is None else switcher.base_action_space
        if switcher is None or not isinstance(base, spaces.Discrete | spaces.Box):
            raise TypeError("predict_in_level needs Discrete or Box level actions and the env")
        d = switcher.n_fidelities
        level = check_integer("level", level, minimum=0)
        if level >= d:
            raise ValueError(f"level must be below the chain's {d} levels, got {level}")
        obs = np.asarray(observation, dtype=np.float32)
        batch = obs.reshape(-1, obs.shape[-1])
        onehot = np.zeros((batch.shape[0], d), dtype=np.float32)
        onehot[:, level] = 1.0
        inputs = np.concatenate([batch, onehot], axis=1)
        if isinstance(base, spaces.Box):
            act, _ = self.model.predict(inputs, deterministic=deterministic)
            act = np.clip(np.asarray(act)[:, : base.shape[0]], base.low, base.high)
            return act.astype(base.dtype).reshape(obs.shape[:-1] + base.shape)
        obs_t, _ = self.model.policy.obs_to_tensor(inputs)
        n = int(base.n)
        with th.no_grad():
            policy: Any = self.model.policy
            if hasattr(policy, "q_net"):
                scores = policy.q_net(obs_t)[:, :n]
            elif hasattr(policy, "get_distribution"):
                scores = policy.get_distribution(obs_t).distribution.logits[:, :n]
            else:
                raise TypeError(f"{type(policy).__name__} has neither q_net nor get_distribution")
        if deterministic:
            actions = scores.argmax(dim=1).cpu().numpy()
        else:
            actions = th.distributions.Categorical(logits=scores).sample().cpu().numpy()
        actions = actions + int(base.start)
        return actions.reshape(obs.shape[:-1]).astype(np.int64)

    def _settings(self) -> dict[str, Any]:
        return {
            **super()._settings(),
            "cost_penalty": self.cost_penalty,
            "switch_penalty": self.switch_penalty,
            "max_consecutive_switches": self.max_consecutive_switches,
        }

    def _restore(self, settings: dict[str, Any], env: gym.Env | None) -> Any:
        self.cost_penalty = float(settings["cost_penalty"])
        self.switch_penalty = float(settings["switch_penalty"])
        bound = settings.get("max_consecutive_switches")
        # An archive from before the bound was saved leaves it to the env's wrapper (0: unknown).
        self.max_consecutive_switches = 0 if bound is None else int(bound)
        if env is None:
            self.env = None
            return None
        self.env = agent_switching_env(env, self.cost_penalty, self.switch_penalty, bound)
        self.chain = chain_of(self.env)
        self.max_consecutive_switches = self._switch_bound(self.env)
        return self.env
