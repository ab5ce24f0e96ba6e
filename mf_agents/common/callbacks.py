"""Callbacks that record what the experiments plot: the greedy policy's return at the top level
as a learner learns (`GreedyEvaluation`, what SB3's ``EvalCallback`` is to SB3), learning curves,
and the chain's counts in the logger."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.type_aliases import MaybeCallback

from mf_agents.common.base import MultiFidelityAlgorithm
from mf_agents.common.validation import check_finite, check_integer
from mf_gym import MultiFidelityEnv

__all__ = ["FidelityLogger", "GreedyEvaluation", "LearningCurveCallback", "merge_callbacks"]


class FidelityLogger(BaseCallback):
    """Puts the chain's counts in the inner learner's logger (``fidelity/samples_k``,
    ``fidelity/cost``, ``fidelity/level``), so an SB3 algorithm wrapped by a baseline logs what
    the multi-fidelity learners log. Records at each rollout's end; SB3 dumps them with its own.

    Args:
        chain: The [`MultiFidelityEnv`][mf_gym.MultiFidelityEnv] whose counts are logged.
    """

    def __init__(self, chain: Any) -> None:
        super().__init__()
        self.chain = chain

    def _record(self) -> None:
        for k, n in enumerate(self.chain.samples_per_fidelity):
            self.logger.record(f"fidelity/samples_{k}", int(n))
        self.logger.record("fidelity/cost", float(self.chain.total_cost))
        self.logger.record("fidelity/level", int(self.chain.fidelity))

    def _on_training_start(self) -> None:
        self._record()

    def _on_rollout_end(self) -> None:
        self._record()

    def _on_step(self) -> bool:
        return True


def merge_callbacks(*callbacks: MaybeCallback) -> CallbackList:
    """One SB3 ``CallbackList`` of everything given, in order.

    Each argument is what SB3's ``learn(callback=...)`` takes: ``None`` (skipped), a
    ``BaseCallback``, a list of them, or a function ``f(locals, globals) -> bool``. The baselines
    put their sample budget in front of the user's callbacks this way.

    Example:
        >>> from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes as Stop
        >>> len(merge_callbacks(None, Stop(3), [Stop(1)]).callbacks)
        2
    """
    merged: list[BaseCallback] = []
    for cb in callbacks:
        if cb is None:
            continue
        if isinstance(cb, BaseCallback):
            merged.append(cb)
        elif isinstance(cb, list):
            merged.append(CallbackList(list(cb)))
        else:
            merged.append(ConvertCallback(cb))
    return CallbackList(merged)


class LearningCurveCallback(BaseCallback):
    """Records, every ``every`` samples, the level, the per-level sample counts and (for learners
    that have ``value``) the top-level value of ``probe_obs`` and the greedy actions at
    ``probe_obs_set``.

    Args:
        every: Samples between two records.
        probe_obs: An observation whose value ``V(s0)`` is recorded (e.g. the start).
        probe_obs_set: Observations whose greedy actions are recorded, shape ``(k, ...)``.

    Attributes:
        records: One dict per record: ``step``, ``level``, ``samples`` (per level), ``value``,
            ``actions``.
    """

    def __init__(
        self,
        every: int = 1,
        probe_obs: Any = None,
        probe_obs_set: Any = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.every = int(every)
        self.probe_obs = probe_obs
        self.probe_obs_set = None if probe_obs_set is None else np.asarray(probe_obs_set)
        self.records: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every:
            return True
        model: Any = self.model
        rec: dict[str, Any] = {
            "step": self.num_timesteps,
            "level": int(model.chain.fidelity),
            "samples": np.asarray(model.samples_per_fidelity).copy(),
        }
        if self.probe_obs is not None and hasattr(model, "value"):
            rec["value"] = float(model.value(self.probe_obs))
        if self.probe_obs_set is not None:
            rec["actions"] = np.asarray(model.predict(self.probe_obs_set, deterministic=True)[0])
        self.records.append(rec)
        return True


class GreedyEvaluation(BaseCallback):
    """Every ``eval_every`` samples: the greedy policy's return at the top level, ``V(s0)`` and
    the samples per level, as SB3's ``EvalCallback`` evaluates a single-fidelity learner.

    The greedy policy runs on ``eval_env``, a separate copy of the chain reset into the top level
    (its samples are not the learner's and are not counted); the sample counts are read from
    ``chain``, the chain the learner acts in, so a learner that switches levels is evaluated at
    the same points of its budget whatever level it is at.

    Args:
        chain: The [`MultiFidelityEnv`][mf_gym.MultiFidelityEnv] the learner acts in.
        eval_env: A separate copy of the chain (e.g. another ``gym.make`` of its id), without
            agent switching; every evaluation episode resets it into the top level.
        eval_every: Samples (over all levels) between two evaluations.
        n_eval_episodes: Episodes per evaluation; their returns are averaged.
        seed: Seeds the evaluation: episode ``k`` starts from ``reset(seed=seed + k)``, and
            ``s0`` (whose value is recorded) is the first episode's start.
        max_steps: Cap on the length of an evaluation episode (``None``: the chain's own).
        act: The greedy action for a top-level observation (``None``: the calling learner's
            ``predict(obs, deterministic=True)``); an agent that switches levels itself is
            evaluated with its best non-switching action at the top this way.
        top_steps: Stop learning once the chain counts this many top-level samples.
        probes: Observations at which every evaluation also records, per level, the sum of
            ``V`` and the mean posterior std (``level_stats`` of a multi-fidelity learner; keys
            ``sum_v`` and ``mean_std``).
        std_map: Also record the top level's posterior std per cell (``std_table`` of a
            model-based learner, averaged over actions; key ``std_map``).
        stop_return: Stop learning at the first evaluation whose return reaches it (recorded as
            ``reached``); with it, the policy is evaluated again only after new top-level
            samples.
        hold: ``(target, checks)``: stop learning once the last ``checks`` evaluations all
            reached ``target``.

    Attributes:
        records: One dict per evaluation: ``step`` (samples, all levels), ``top``, ``samples``
            (per level), ``greedy_return``, ``value`` (``V(s0)``, NaN for a learner without
            one), ``wall`` (seconds since the callback was made) and what ``probes`` and
            ``std_map`` add.
        reached: The record that reached ``stop_return`` (``None`` until one does).

    Raises:
        TypeError: When ``eval_env`` is not a chain.
        ValueError: For a count below 1, a non-finite target, or an ``eval_env`` in agent
            switching mode (its action space is not its chain's).

    Example:
        >>> import mf_gym
        >>> from mf_agents import RMaxMFRL
        >>> chain = gym.make("mf_gym/ChainWalk-v0")
        >>> evaluation = GreedyEvaluation(
        ...     chain.unwrapped, gym.make("mf_gym/ChainWalk-v0"), eval_every=20, max_steps=50
        ... )
        >>> _ = RMaxMFRL(chain, seed=0).learn(60, callback=evaluation)
        >>> [(r["step"], r["samples"]) for r in evaluation.records]
        [(0, [0, 0]), (20, [20, 0]), (40, [30, 10]), (60, [30, 30])]
    """

    def __init__(
        self,
        chain: MultiFidelityEnv,
        eval_env: gym.Env,
        eval_every: int = 100,
        n_eval_episodes: int = 1,
        seed: int = 0,
        max_steps: int | None = None,
        act: Callable[[Any], Any] | None = None,
        top_steps: int | None = None,
        probes: Any = None,
        std_map: bool = False,
        stop_return: float | None = None,
        hold: tuple[float, int] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        base = eval_env.unwrapped
        if not isinstance(base, MultiFidelityEnv):
            raise TypeError(f"eval_env must be a chain, got {type(base).__name__}")
        if eval_env.action_space != base.action_space:
            raise ValueError(
                "eval_env must be a copy of the chain without agent switching: its action "
                f"space {eval_env.action_space} is not the chain's {base.action_space}"
            )
        self.chain = chain
        self.eval_env = eval_env
        self.eval_every = check_integer("eval_every", eval_every, minimum=1)
        self.n_eval_episodes = check_integer("n_eval_episodes", n_eval_episodes, minimum=1)
        self.seed = check_integer("seed", seed)
        self.max_steps = (
            None if max_steps is None else check_integer("max_steps", max_steps, minimum=1)
        )
        self.act = act
        self.top_steps = (
            None if top_steps is None else check_integer("top_steps", top_steps, minimum=0)
        )
        self.probes = probes
        self.std_map = bool(std_map)
        self.stop_return = None if stop_return is None else check_finite("stop_return", stop_return)
        if hold is not None:
            target, checks = hold
            hold = (
                check_finite("hold target", target),
                check_integer("hold checks", checks, minimum=1),
            )
        self.hold = hold
        self.top = chain.n_fidelities - 1
        self.s0 = self._reset(self.seed)
        self.records: list[dict[str, Any]] = []
        self.reached: dict[str, Any] | None = None
        self.start = time.perf_counter()
        self._last = -1

    def _reset(self, seed: int) -> Any:
        return self.eval_env.reset(seed=seed, options={"fidelity": self.top})[0]

    def _env_action(self, action: Any) -> Any:
        """The learner's action as the evaluation level takes it: an ``int`` for ``Discrete``,
        an array of the space's shape for ``Box`` (continuous-action learners such as MF-SAC)."""
        space = self.eval_env.action_space
        if isinstance(space, gym.spaces.Discrete):
            return int(np.asarray(action))
        return np.asarray(action, dtype=space.dtype).reshape(space.shape)

    def _greedy_return(self) -> float:
        total = 0.0
        for ep in range(self.n_eval_episodes):
            obs = self._reset(self.seed + ep)
            t = 0
            while True:
                if self.act is not None:
                    action = self.act(obs)
                else:
                    action, _ = self.model.predict(obs, deterministic=True)
                obs, r, term, trunc, _ = self.eval_env.step(self._env_action(action))
                total += float(r)
                t += 1
                cap = self.max_steps is not None and t >= self.max_steps
                if term or trunc or cap:
                    break
        return total / self.n_eval_episodes

    def record(self) -> None:
        """Evaluate now, unless nothing was sampled since the last evaluation (nor, with
        ``stop_return``, at the top level)."""
        samples = np.asarray(self.chain.samples_per_fidelity, dtype=np.int64)
        if int(samples.sum()) == self._last:
            return
        if self.stop_return is not None and self.records:
            # judged on top-level samples: the policy is only checked again once it has new ones
            if int(samples[self.top]) == self.records[-1]["top"]:
                return
        self._last = int(samples.sum())
        # the learner that calls back: a baseline's inner learner (GPQ, DQN) for a baseline
        model = self.model
        learner = model if isinstance(model, MultiFidelityAlgorithm) else None
        rec: dict[str, Any] = {
            "step": int(samples.sum()),
            "top": int(samples[self.top]),
            "samples": samples.tolist(),
            "greedy_return": self._greedy_return(),
            "value": float(learner.value(self.s0)) if learner is not None else np.nan,
            "wall": time.perf_counter() - self.start,
        }
        std_table = getattr(model, "std_table", None)
        if self.std_map and callable(std_table):
            rec["std_map"] = np.asarray(std_table()).mean(axis=1)
        if self.probes is not None and learner is not None:
            stats = learner.level_stats(self.probes)
            rec["sum_v"] = [float(x) for x in stats["sum_v"]]
            rec["mean_std"] = [float(x) for x in stats["mean_std"]]
        self.records.append(rec)
        if self.stop_return is not None and self.reached is None:
            if rec["greedy_return"] >= self.stop_return:
                self.reached = rec

    def checkpoint_state(self) -> dict[str, Any]:
        """What a resumed run needs to go on evaluating as this one would (records so far)."""
        return {
            "records": list(self.records),
            "last": self._last,
            "reached": self.reached,
            "elapsed": time.perf_counter() - self.start,
        }

    def restore_state(self, state: dict[str, Any]) -> None:
        """Take over what `checkpoint_state` returned (a run resumed from a checkpoint)."""
        self.records = list(state["records"])
        self._last = int(state["last"])
        self.reached = state["reached"]
        self.start = time.perf_counter() - float(state["elapsed"])

    def _held(self) -> bool:
        """Whether the last ``checks`` evaluations all reached ``hold``'s target."""
        if self.hold is None:
            return False
        target, checks = self.hold
        last = self.records[-checks:]
        return len(last) == checks and all(r["greedy_return"] >= target for r in last)

    def _on_training_start(self) -> None:
        if not self.records:
            self.record()

    def _on_step(self) -> bool:
        samples = np.asarray(self.chain.samples_per_fidelity)
        if int(samples.sum()) % self.eval_every == 0:
            self.record()
        if self.reached is not None or self._held():
            return False
        return not (self.top_steps is not None and samples[self.top] >= self.top_steps)
