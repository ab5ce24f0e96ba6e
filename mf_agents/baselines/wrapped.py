"""What the baselines that wrap an inner learner share: SB3's surface and a two-part save file.

A baseline here holds an inner learner (an SB3 algorithm, or GPQ) acting in a view of the
chain. ``predict``, ``policy``, ``logger`` and ``get_env`` are the inner learner's; ``save``
writes one zip holding the inner learner's own SB3 zip and a JSON of the baseline's settings and
of the chain's sample counts, which ``load(path, env=chain)`` puts back into the chain. The chain
is the only counter: ``samples_per_fidelity`` is read from it.
"""

from __future__ import annotations

import importlib
import io
import json
import zipfile
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import Logger

from mf_gym import MultiFidelityEnv

__all__ = ["WrappedLearner"]

SelfWrapped = TypeVar("SelfWrapped", bound="WrappedLearner")


def class_path(cls: type[Any]) -> str:
    """``module:QualName`` of a class, to find it again on load."""
    return f"{cls.__module__}:{cls.__qualname__}"


def import_class(path: str) -> type[Any]:
    """The class named by `class_path`."""
    module, _, name = path.partition(":")
    obj: Any = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


class WrappedLearner(ABC):
    """Base of the baselines around an inner learner (``self.model``)."""

    learner_class: type[BaseAlgorithm]
    model: BaseAlgorithm
    chain: MultiFidelityEnv | None
    _saved_accounting: dict[str, list[float]] | None = None

    @property
    def samples_per_fidelity(self) -> NDArray[np.int64]:
        """Samples taken per level: the chain's counts (the archive's when loaded without)."""
        if self.chain is not None:
            return self.chain.samples_per_fidelity.copy()
        saved = self._saved_accounting or {"samples_per_fidelity": []}
        return np.asarray(saved["samples_per_fidelity"], dtype=np.int64)

    @property
    @abstractmethod
    def num_timesteps(self) -> int:
        """Samples the baseline counts as its own (read from the chain)."""

    @property
    def policy(self) -> Any:
        """The inner learner's policy."""
        return self.model.policy

    @property
    def logger(self) -> Logger:
        """The inner learner's SB3 logger."""
        return self.model.logger

    def set_logger(self, logger: Logger) -> None:
        """Log through ``logger`` (SB3's ``set_logger`` on the inner learner)."""
        self.model.set_logger(logger)

    def get_env(self) -> Any:
        """The inner learner's (vectorised) environment."""
        return self.model.get_env()

    def predict(
        self,
        observation: Any,
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[Any], tuple[NDArray[Any], ...] | None]:
        """The inner learner's action(s), SB3's signature."""
        return self.model.predict(observation, state, episode_start, deterministic)

    # ------------------------------------------------------------------ save / load
    def _settings(self) -> dict[str, Any]:
        """The baseline's own settings, as JSON values (subclasses add theirs)."""
        counts = self.chain.accounting() if self.chain is not None else self._saved_accounting or {}
        return {
            "baseline": class_path(type(self)),
            "learner_class": class_path(self.learner_class),
            "accounting": counts,
        }

    @abstractmethod
    def _restore(self, settings: dict[str, Any], env: gym.Env | None) -> Any:
        """Set the attributes `_settings` saved and ``chain`` (when ``env``, already made by
        `load`, is given); return the inner learner's env (or None)."""

    def save(self, path: str | Path | io.BufferedIOBase) -> None:
        """Save the inner learner (SB3's zip) and the baseline's settings in one zip archive."""
        inner = io.BytesIO()
        self.model.save(inner)
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr("learner.zip", inner.getvalue())
            archive.writestr("baseline.json", json.dumps(self._settings()))

    @classmethod
    def load(
        cls: type[SelfWrapped],
        path: str | Path | io.BufferedIOBase,
        env: gym.Env | str | None = None,
        **kwargs: Any,
    ) -> SelfWrapped:
        """Load a baseline saved by `save`.

        Args:
            path: The archive.
            env: The chain to act in (needed to keep learning; ``predict`` works without).
            **kwargs: Passed to the inner learner's ``load`` (e.g. ``device``).

        Raises:
            TypeError: When the archive holds another kind of baseline, or is not a baseline's.
            ArchiveError: (a ``ValueError``) naming the file, when it is missing, not a zip or
                truncated.
            ValueError: When ``env`` is a chain with another number of levels.
        """
        from mf_agents.common.base import ArchiveError, _archive_file

        if isinstance(path, str | Path):
            path = _archive_file(path)
            if not zipfile.is_zipfile(path):
                raise ArchiveError(
                    f"cannot load {path}: not a zip archive (truncated, or not "
                    f"written by {cls.__name__}.save)"
                )
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if "baseline.json" not in names:
                raise TypeError(
                    f"{path} is not a baseline's archive (no baseline.json): a learner's SB3 zip "
                    "loads with that learner's own load"
                )
            settings = json.loads(archive.read("baseline.json"))
            inner = archive.read("learner.zip")
        kind = import_class(settings["baseline"])
        if not issubclass(kind, cls):
            raise TypeError(f"the archive holds a {kind.__name__}, not a {cls.__name__}")
        self = kind.__new__(kind)
        self.learner_class = import_class(settings["learner_class"])
        counts = settings["accounting"]
        self._saved_accounting = counts
        self.chain = None
        if env is not None:
            env = gym.make(env) if isinstance(env, str) else env
            chain = env.unwrapped
            saved_levels = len(counts["samples_per_fidelity"])
            if isinstance(chain, MultiFidelityEnv) and chain.n_fidelities != saved_levels:
                raise ValueError(
                    f"{kind.__name__} was saved on a chain of {saved_levels} levels, this chain "
                    f"({chain!r}) has {chain.n_fidelities}"
                )
        inner_env = self._restore(settings, env)
        self.model = self.learner_class.load(io.BytesIO(inner), env=inner_env, **kwargs)
        if self.chain is not None:
            self.chain.restore_accounting(counts)
        return self
