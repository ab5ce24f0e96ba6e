"""Direct, Frozen and Transferred: single-fidelity learners on a chain (the paper's baselines).

From Suryan, Gondhalekar & Tokekar (arXiv 1712.06489, §5.2), after Cutler, Walsh & How
(T-RO 2015): **Direct** learns in the real world (the top level) only; **Frozen** learns
``sim_samples`` samples in a simulator, then acts at the top with that policy, never updating;
**Transferred** learns ``sim_samples`` in the simulator, then keeps learning at the top. The
learner is any single-fidelity algorithm: an SB3 one (DQN, PPO, SAC, A2C, ...) or
[`GPQ`][mf_agents.model_free.GPQ]. It acts in a
[`PinnedFidelity`][mf_agents.baselines.PinnedFidelity] view of the chain, and ``learn(n)`` counts
**top-level** samples (the simulator phase runs first, on the first call, and is not counted).
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import safe_mean

from mf_agents.baselines.pinned import PinnedFidelity, chain_of
from mf_agents.baselines.scripted import act_without_learning
from mf_agents.baselines.wrapped import WrappedLearner
from mf_agents.common.base import MultiFidelityAlgorithm
from mf_agents.common.callbacks import FidelityLogger, merge_callbacks
from mf_agents.common.validation import check_integer, check_keywords

__all__ = ["Direct", "Frozen", "SingleFidelityBaseline", "Transferred"]

SelfBaseline = TypeVar("SelfBaseline", bound="SingleFidelityBaseline")


class _LevelBudget(BaseCallback):
    """Stops learning once ``budget`` samples were taken at the view's pinned level (counted
    by the chain).

    SB3 rolls out in chunks (``train_freq``, ``n_steps``) and would overshoot a budget.
    """

    def __init__(self, view: PinnedFidelity, budget: int) -> None:
        super().__init__()
        self.chain, self.level = view.chain, view.level
        self.stop_at = int(self.chain.samples_per_fidelity[view.level]) + int(budget)

    def _on_step(self) -> bool:
        return bool(self.chain.samples_per_fidelity[self.level] < self.stop_at)


def _with_budget(view: PinnedFidelity, budget: int, callback: MaybeCallback) -> CallbackList:
    return merge_callbacks(_LevelBudget(view, budget), FidelityLogger(view.chain), callback)


class SingleFidelityBaseline(WrappedLearner):
    """A single-fidelity learner on a chain: a simulator phase, then the top level.

    Subclasses fix the two choices: whether there is a simulator phase and whether the learner
    keeps learning at the top.

    Args:
        learner_class: An SB3 algorithm class (``DQN``, ``PPO``, ...) or a
            [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm] subclass such
            as ``GPQ``.
        env: The chain (without agent switching) or its registered id.
        sim_samples: Samples learned in the simulator before the top (0: none).
        sim_fidelity: Level of the simulator phase.
        policy: The SB3 policy (ignored for multi-fidelity learners, which have their own).
        **learner_kwargs: Passed to ``learner_class`` (``seed``, ``verbose``, ...).

    Raises:
        ValueError: On a negative ``sim_samples`` or a simulator level that is the top.
    """

    learns_at_top: ClassVar[bool] = True

    def __init__(
        self,
        learner_class: type[BaseAlgorithm],
        env: gym.Env | str,
        sim_samples: int = 0,
        sim_fidelity: int = 0,
        policy: Any = "MlpPolicy",
        **learner_kwargs: Any,
    ) -> None:
        gym_env = gym.make(env) if isinstance(env, str) else env
        self.chain = chain_of(gym_env)
        top = self.chain.n_fidelities - 1
        sim_samples = check_integer("sim_samples", sim_samples, minimum=0)
        sim_fidelity = check_integer("sim_fidelity", sim_fidelity, minimum=0)
        if sim_samples and not sim_fidelity < top:
            raise ValueError(f"sim_fidelity must be a level below the top ({top}): {sim_fidelity}")
        self.learner_class = learner_class
        self.sim_samples = sim_samples
        self.sim_fidelity = sim_fidelity
        self.top = top
        self.sim_done = self.sim_samples == 0
        self.view = PinnedFidelity(gym_env, top if self.sim_done else self.sim_fidelity)
        self.chain.reset_accounting()  # a new learner counts its own samples
        if issubclass(learner_class, MultiFidelityAlgorithm):
            learner_kwargs.setdefault("top_only", True)
            self.model: BaseAlgorithm = learner_class(self.view, **learner_kwargs)
        else:
            check_keywords(learner_class.__init__, learner_kwargs, learner_class.__name__)
            self.model = learner_class(policy, self.view, **learner_kwargs)

    # ------------------------------------------------------------------ SB3-like surface
    @property
    def num_timesteps(self) -> int:
        """Top-level samples taken (the chain's count; the simulator phase is not included)."""
        return int(self.samples_per_fidelity[self.top])

    def learn(
        self: SelfBaseline,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfBaseline:
        """Run the simulator phase (first call only), then ``total_timesteps`` top-level samples.

        Args:
            total_timesteps: Top-level samples to take.
            callback: SB3 callback(s) for the top-level phase; one returning ``False`` stops it.
            log_interval: Passed to the inner learner (episodes between log dumps).
            tb_log_name: Tensorboard run name (the simulator phase logs as ``<name>_sim``).
            reset_num_timesteps: Reset the inner learner's step counter (Direct only; after a
                simulator phase the count always goes on).
            progress_bar: SB3's progress bar.

        Returns:
            The baseline itself.

        Raises:
            ValueError: When ``total_timesteps`` is not a whole number ≥ 0.
        """
        total_timesteps = check_integer("total_timesteps", total_timesteps, minimum=0)
        continuing = not reset_num_timesteps
        if not self.sim_done:
            self.model.learn(
                self.sim_samples,
                callback=_with_budget(self.view, self.sim_samples, None),
                log_interval=log_interval,
                tb_log_name=f"{tb_log_name}_sim",
                progress_bar=progress_bar,
            )
            self.sim_done = True
            self.view.pin(self.top)
            env = self.model.get_env()
            assert env is not None
            self.model.set_env(env, force_reset=True)
            continuing = True
        if self.learns_at_top:
            self.model.learn(
                total_timesteps,
                callback=_with_budget(self.view, total_timesteps, callback),
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=not continuing,
                progress_bar=progress_bar,
            )
        else:
            self._act_frozen(total_timesteps, callback, log_interval, tb_log_name, progress_bar)
        return self

    def _act_frozen(
        self,
        total_timesteps: int,
        callback: MaybeCallback,
        log_interval: int,
        tb_log_name: str,
        progress_bar: bool,
    ) -> None:
        """Act greedily at the top for ``total_timesteps`` samples without any update."""
        act_without_learning(
            self.model,
            total_timesteps,
            callback,
            False,
            tb_log_name,
            progress_bar,
            log_interval,
            self._dump_frozen_logs,
        )

    def _dump_frozen_logs(self) -> None:
        buf = self.model.ep_info_buffer
        if buf:
            self.logger.record("rollout/ep_rew_mean", safe_mean([e["r"] for e in buf]))
            self.logger.record("rollout/ep_len_mean", safe_mean([e["l"] for e in buf]))
        self.logger.record("time/total_timesteps", self.model.num_timesteps, exclude="tensorboard")
        for k in range(self.top + 1):
            self.logger.record(f"fidelity/samples_{k}", int(self.view.samples_per_fidelity[k]))
        self.logger.dump(step=self.model.num_timesteps)

    # ------------------------------------------------------------------ save / load
    def _settings(self) -> dict[str, Any]:
        return {
            **super()._settings(),
            "sim_samples": self.sim_samples,
            "sim_fidelity": self.sim_fidelity,
            "sim_done": self.sim_done,
            "level": self.view.level if self.view is not None else self._level,
            "top": self.top,
        }

    def _restore(self, settings: dict[str, Any], env: gym.Env | None) -> Any:
        self.sim_samples = int(settings["sim_samples"])
        self.sim_fidelity = int(settings["sim_fidelity"])
        self.sim_done = bool(settings["sim_done"])
        self.top = int(settings["top"])
        self._level = int(settings["level"])
        view: Any = None
        self.chain = None
        if env is not None:
            view = PinnedFidelity(env, self._level)
            self.chain = view.chain
        self.view = view
        return view


class Direct(SingleFidelityBaseline):
    """Direct: the learner learns in the top level only; no simulator is ever used.

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from stable_baselines3 import DQN
        >>> from mf_agents.baselines import Direct
        >>> model = Direct(DQN, gym.make("mf_gym/ChainWalk-v0"), learning_starts=10).learn(50)
        >>> model.samples_per_fidelity.tolist()
        [0, 50]
    """

    def __init__(
        self,
        learner_class: type[BaseAlgorithm],
        env: gym.Env | str,
        policy: Any = "MlpPolicy",
        **learner_kwargs: Any,
    ) -> None:
        super().__init__(learner_class, env, sim_samples=0, policy=policy, **learner_kwargs)


class Frozen(SingleFidelityBaseline):
    """Frozen: learn ``sim_samples`` in the simulator, then act at the top without learning.

    ``learn(n)`` at the top runs the frozen greedy policy for ``n`` samples (episode rewards go
    to ``ep_info_buffer`` and the logger, callbacks are called) and changes no parameter.
    """

    learns_at_top = False

    def __init__(
        self,
        learner_class: type[BaseAlgorithm],
        env: gym.Env | str,
        sim_samples: int = 100,
        sim_fidelity: int = 0,
        policy: Any = "MlpPolicy",
        **learner_kwargs: Any,
    ) -> None:
        super().__init__(learner_class, env, sim_samples, sim_fidelity, policy, **learner_kwargs)


class Transferred(SingleFidelityBaseline):
    """Transferred: learn ``sim_samples`` in the simulator, then keep learning at the top.

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from stable_baselines3 import DQN
        >>> from mf_agents.baselines import Transferred
        >>> env = gym.make("mf_gym/ChainWalk-v0")
        >>> model = Transferred(DQN, env, sim_samples=30, learning_starts=10).learn(20)
        >>> model.samples_per_fidelity.tolist()
        [30, 20]
    """

    def __init__(
        self,
        learner_class: type[BaseAlgorithm],
        env: gym.Env | str,
        sim_samples: int = 100,
        sim_fidelity: int = 0,
        policy: Any = "MlpPolicy",
        **learner_kwargs: Any,
    ) -> None:
        super().__init__(learner_class, env, sim_samples, sim_fidelity, policy, **learner_kwargs)
