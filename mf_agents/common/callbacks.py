"""Callbacks that record what the experiments plot."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.type_aliases import MaybeCallback

__all__ = ["FidelityLogger", "LearningCurveCallback", "merge_callbacks"]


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
