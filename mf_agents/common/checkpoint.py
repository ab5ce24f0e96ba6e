"""Checkpoints a killed run resumes from: SB3's zip, plus what the zip leaves out.

A learner's ``save`` (SB3's zip) keeps what it learned: the GP data and hyperparameters, the
networks as arrays, the switch history, the chain's sample and cost counts. Continuing a run as
if it had never stopped needs more, and
[`ResumableCheckpoint`][mf_agents.common.checkpoint.ResumableCheckpoint] writes it next to the
zip, in ``<prefix>_<N>_steps.state.pkl``:

* what SB3's save excludes: the environment with its whole wrapper stack (the chain's levels in
  their simulator state, the current fidelity, the time limit's step count, the ``Monitor``'s
  episode so far, every level's random generator), replay buffers (SB3's, MF-DQN's per-level
  buffers), the learner's live models and caches (the GP posteriors as they were updated, not
  refitted), its own generator, the switching rule's window and the observation it acts on;
* the spaces with their generators, SB3's ``_last_obs`` and the random states of ``random``,
  numpy and torch (SB3's ``load`` reseeds them);
* whatever the caller's callbacks need (``extra_state``: the CLI's evaluation records).

Checkpoints are taken between two samples only (a multi-fidelity learner calls
:func:`at_step_boundary` after each step; an SB3 learner inside a baseline is checkpointed at its
next rollout's start, after the gradient steps of the last), so that the state written is one a
run passes through. Files are written to a temporary name and renamed, and ``latest.json``,
naming the newest complete checkpoint, is replaced last: a run killed with SIGKILL at any moment
leaves the previous checkpoint usable.

:func:`load_checkpoint` puts it all back; ``learner.learn(remaining, reset_num_timesteps=False)``
then makes the decisions the uninterrupted run makes (same seed, same chain: the same actions,
switches, samples per level and final model).

**Trust.** The state file is a pickle, like the objects in SB3's zip: resuming runs what it
holds. Resume only from checkpoints you (or someone you trust) wrote.
"""

from __future__ import annotations

import io
import json
import os
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

__all__ = [
    "LATEST",
    "Checkpoint",
    "CheckpointError",
    "ResumableCheckpoint",
    "at_step_boundary",
    "capture_rng",
    "latest_checkpoint",
    "load_checkpoint",
    "restore_rng",
    "save_checkpoint",
]

#: The file naming the newest complete checkpoint of a folder.
LATEST = "latest.json"
#: Bumped when the state file's layout changes (an older checkpoint is refused, not misread).
VERSION = 1

# Excluded from SB3's zip but rebuilt by ``load`` (the policy's parameters are in the zip) or
# the caller's (the logger): not part of the state file.
_REBUILT = frozenset({"policy", "device", "_logger", "_custom_logger"})
# SB3 names these besides what it excludes: the spaces carry generators (``load`` reseeds them),
# ``_last_obs`` is dropped by ``load(force_reset=True)``.
_ALSO = ("action_space", "observation_space", "_last_obs", "_last_episode_starts")


class CheckpointError(ValueError):
    """A folder without a usable checkpoint, or one written by another version; the message
    names the folder or file."""


# ---------------------------------------------------------------------- random states
def capture_rng() -> dict[str, Any]:
    """The process-wide random states: ``random``, numpy's global one, torch's (CPU, CUDA)."""
    state: dict[str, Any] = {
        "random": random.getstate(),
        "numpy": np.random.get_state(),  # noqa: NPY002  (SB3 draws from the global one)
        "torch": th.get_rng_state(),
    }
    if th.cuda.is_available():
        state["torch_cuda"] = th.cuda.get_rng_state_all()
    return state


def restore_rng(state: dict[str, Any]) -> None:
    """Set the process-wide random states `capture_rng` returned."""
    random.setstate(state["random"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    th.set_rng_state(state["torch"])
    if "torch_cuda" in state and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["torch_cuda"])


# ---------------------------------------------------------------------- what the zip leaves out
def _algorithm_runtime(algo: BaseAlgorithm) -> dict[str, Any]:
    from mf_agents.common.base import MultiFidelityAlgorithm

    names = set(algo._excluded_save_params()) - _REBUILT | set(_ALSO)
    state = {n: algo.__dict__[n] for n in sorted(names) if n in algo.__dict__}
    if not isinstance(algo, MultiFidelityAlgorithm):
        # SB3's aliases of the policy's networks (DQN's q_net, SAC's actor): rebuilt by load
        state = {k: v for k, v in state.items() if not isinstance(v, th.nn.Module)}
    return state


def _runtime_state(learner: Any) -> dict[str, Any]:
    from mf_agents.baselines.wrapped import WrappedLearner

    if isinstance(learner, WrappedLearner):
        outer = {k: v for k, v in vars(learner).items() if k != "model"}
        return {"outer": outer, "inner": _algorithm_runtime(learner.model)}
    if isinstance(learner, BaseAlgorithm):
        return {"outer": None, "inner": _algorithm_runtime(learner)}
    raise TypeError(
        f"cannot checkpoint a {type(learner).__name__}: a Stable-Baselines3 algorithm or one of "
        "the mf_agents baselines is needed"
    )


def _restore_algorithm(algo: BaseAlgorithm, state: dict[str, Any]) -> None:
    from mf_agents.common.base import MultiFidelityAlgorithm

    algo.__dict__.update(state)
    if isinstance(algo, MultiFidelityAlgorithm):
        algo._saved_accounting = None  # the chain (restored with the env) holds the counts
        # the exploration schedule runs over the interrupted learn call, not a new one
        algo.__dict__["_resume_schedule"] = (algo._num_timesteps_at_start, algo._total_timesteps)


def _restore_runtime(learner: Any, state: dict[str, Any]) -> None:
    if state["outer"] is not None:
        vars(learner).update(state["outer"])
        _restore_algorithm(learner.model, state["inner"])
    else:
        _restore_algorithm(learner, state["inner"])


# ---------------------------------------------------------------------- exact pickles
def _bare_instance(cls: Any) -> Any:
    return cls.__new__(cls)


def _set_dict(obj: Any, state: dict[str, Any]) -> None:
    obj.__dict__.update(state)


class _ExactPickler(cloudpickle.Pickler):
    """cloudpickle, except that a GP goes in as it is in memory: its ordinary pickle is its
    ``state_dict`` (data, no factors), and refactorising on load changes the posterior in the
    last bits, enough for a near tie to go the other way after the resume."""

    def reducer_override(self, obj: Any) -> Any:
        from mf_agents.gp.persistence import PicklesByStateDict

        if isinstance(obj, PicklesByStateDict) and not isinstance(obj, type):
            return (_bare_instance, (type(obj),), dict(obj.__dict__), None, None, _set_dict)
        return super().reducer_override(obj)


def _dumps(obj: Any) -> bytes:
    out = io.BytesIO()
    _ExactPickler(out, protocol=5).dump(obj)
    return out.getvalue()


# ---------------------------------------------------------------------- writing
def _write_atomic(path: Path, data: bytes) -> None:
    part = path.with_name(path.name + ".part")
    with part.open("wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(part, path)


def _class_path(obj: Any) -> str:
    cls = type(obj)
    return f"{cls.__module__}:{cls.__qualname__}"


def save_checkpoint(
    learner: Any,
    folder: str | Path,
    prefix: str = "ckpt",
    extra: dict[str, Any] | None = None,
    keep_last: int = 1,
) -> Path:
    """Write a checkpoint of ``learner`` into ``folder`` now (call it between two samples).

    Args:
        learner: A multi-fidelity learner, an SB3 algorithm or a baseline.
        folder: Where (created if need be).
        prefix: File names are ``<prefix>_<N>_steps.zip`` and ``.state.pkl``, ``N`` the
            learner's ``num_timesteps``.
        extra: Picklable state of the caller's (callbacks), returned by `load_checkpoint`.
        keep_last: Complete checkpoints kept (older ones are deleted once this one is named in
            ``latest.json``).

    Returns:
        The zip written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    step = int(learner.num_timesteps)
    rng = capture_rng()
    model = folder / f"{prefix}_{step}_steps.zip"
    state = folder / f"{prefix}_{step}_steps.state.pkl"
    buffer = io.BytesIO()
    learner.save(buffer)
    _write_atomic(model, buffer.getvalue())
    payload = {
        "version": VERSION,
        "runtime": _runtime_state(learner),
        "rng": rng,
        "extra": dict(extra or {}),
    }
    _write_atomic(state, _dumps(payload))
    meta = {
        "version": VERSION,
        "step": step,
        "learner": _class_path(learner),
        "model": model.name,
        "state": state.name,
    }
    _write_atomic(folder / LATEST, json.dumps(meta, indent=1).encode())
    kept = {model.name, state.name}
    done = sorted(
        (p for p in folder.glob(f"{prefix}_*_steps.zip") if p.name not in kept),
        key=lambda p: p.stat().st_mtime_ns,
    )
    for old in done[: max(len(done) - (keep_last - 1), 0)]:
        old.unlink(missing_ok=True)
        old.with_name(old.name[: -len(".zip")] + ".state.pkl").unlink(missing_ok=True)
    return model


# ---------------------------------------------------------------------- reading
@dataclass
class Checkpoint:
    """A checkpoint put back into memory.

    Attributes:
        learner: The learner, in the state it was saved in (its chain included).
        step: Its ``num_timesteps`` then.
        extra: What the caller saved with it (``save_checkpoint(extra=...)``).
        path: The zip it was loaded from.
    """

    learner: Any
    step: int
    extra: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


def latest_checkpoint(folder: str | Path) -> Path | None:
    """The zip of ``folder``'s newest complete checkpoint, or ``None`` when it has none."""
    meta = Path(folder) / LATEST
    if not meta.is_file():
        return None
    try:
        name = json.loads(meta.read_text())["model"]
    except (ValueError, KeyError, TypeError):
        return None
    path = Path(folder) / name
    return path if path.is_file() else None


def load_checkpoint(folder: str | Path) -> Checkpoint:
    """Put back the newest checkpoint of ``folder``.

    The learner comes with the chain as it was (continue with ``learner.learn(remaining,
    reset_num_timesteps=False)``); the process-wide random states are set to the saved ones.
    Load only checkpoints from a trusted source (the state file is a pickle).

    Raises:
        CheckpointError: When ``folder`` holds no complete checkpoint, or one of another version.
    """
    from mf_agents.baselines.wrapped import import_class

    folder = Path(folder)
    meta_path = folder / LATEST
    try:
        meta = json.loads(meta_path.read_text())
        model, state_file = folder / meta["model"], folder / meta["state"]
        learner_class = import_class(meta["learner"])
    except FileNotFoundError:
        raise CheckpointError(f"{folder} holds no checkpoint (no {LATEST})") from None
    except (ValueError, KeyError, TypeError, ImportError, AttributeError) as exc:
        raise CheckpointError(f"{meta_path} is not a checkpoint's index ({exc})") from exc
    if meta.get("version") != VERSION:
        raise CheckpointError(
            f"{meta_path} was written by another version (layout {meta.get('version')}, this "
            f"one reads {VERSION})"
        )
    for path in (model, state_file):
        if not path.is_file():
            raise CheckpointError(f"{meta_path} names {path.name}, which is missing")
    payload = cloudpickle.loads(state_file.read_bytes())
    learner = learner_class.load(model)
    _restore_runtime(learner, payload["runtime"])
    restore_rng(payload["rng"])
    return Checkpoint(learner, int(meta["step"]), payload["extra"], model)


# ---------------------------------------------------------------------- the callback
def at_step_boundary(callback: BaseCallback | None) -> None:
    """Tell ``callback`` (and those inside a ``CallbackList``) that one step is complete: the
    learner's state is one between two samples. The multi-fidelity learners' loop calls it."""
    if callback is None:
        return
    if isinstance(callback, CallbackList):
        for inner in callback.callbacks:
            at_step_boundary(inner)
        return
    hook = getattr(callback, "on_step_boundary", None)
    if callable(hook):
        hook()


class ResumableCheckpoint(CheckpointCallback):
    """SB3's ``CheckpointCallback``, saving what a run needs to resume exactly (see the module).

    Every ``save_freq`` samples of ``learner`` (its ``num_timesteps``: every level for a
    multi-fidelity learner, top-level samples for Direct / Frozen / Transferred) it writes
    ``<name_prefix>_<N>_steps.zip`` (the learner's ``save``), ``<name_prefix>_<N>_steps.state.pkl``
    and ``latest.json`` into ``save_path``, keeping the newest ``keep_last``.

    Args:
        save_freq: Samples between two checkpoints.
        save_path: The folder.
        name_prefix: Start of the file names.
        learner: What to save (default: the learner calling back; a baseline passes itself, as
            its inner learner is the one calling back).
        extra_state: Called at each checkpoint; its picklable dict comes back as
            ``Checkpoint.extra``.
        keep_last: Complete checkpoints kept.
        verbose: 2 prints each checkpoint's path.

    Raises:
        ValueError: When ``save_freq`` or ``keep_last`` is not a whole number >= 1.
    """

    def __init__(
        self,
        save_freq: int,
        save_path: str | Path,
        name_prefix: str = "ckpt",
        learner: Any = None,
        extra_state: Callable[[], dict[str, Any]] | None = None,
        keep_last: int = 1,
        verbose: int = 0,
    ) -> None:
        from mf_agents.common.validation import check_integer

        super().__init__(
            check_integer("save_freq", save_freq, minimum=1),
            str(save_path),
            name_prefix=name_prefix,
            verbose=verbose,
        )
        self.learner = learner
        self.extra_state = extra_state
        self.keep_last = check_integer("keep_last", keep_last, minimum=1)
        self.saved: list[Path] = []
        self._pending = False
        self._next: int | None = None

    def _target(self) -> Any:
        return self.learner if self.learner is not None else self.model

    def _init_callback(self) -> None:
        super()._init_callback()
        done = int(self._target().num_timesteps)
        self._next = (done // self.save_freq + 1) * self.save_freq

    def _on_step(self) -> bool:
        assert self._next is not None
        if int(self._target().num_timesteps) >= self._next:
            self._pending = True
        return True

    def on_step_boundary(self) -> None:
        """Write the due checkpoint (a multi-fidelity learner's loop calls this between steps)."""
        if self._pending:
            self.save_now()

    def _on_rollout_start(self) -> None:
        # an SB3 learner: its last rollout's gradient steps are done
        if self._pending:
            self.save_now()

    def save_now(self) -> Path:
        """Write a checkpoint now (the learner must be between two samples)."""
        target = self._target()
        extra = self.extra_state() if self.extra_state is not None else None
        path = save_checkpoint(target, self.save_path, self.name_prefix, extra, self.keep_last)
        self.saved.append(path)
        done = int(target.num_timesteps)
        self._next = (done // self.save_freq + 1) * self.save_freq
        self._pending = False
        if self.verbose >= 2:
            print(f"Saving checkpoint to {path}")
        return path
