"""One trial — a learner, a chain, a budget, a seed — and the pure function that runs it.

:func:`run_trial` is what every backend executes: picklable input, plain arrays and records out,
the same output for the same trial (wall-clock times aside). While the learner learns, a
:class:`~mf_agents.common.callbacks.GreedyEvaluation` callback runs its greedy policy on a
separate copy of the chain pinned at the top level every ``eval_every`` samples (those samples
are not counted) and records the return, ``V(s0)``, the samples per level and, when asked,
per-level statistics of the models; :class:`TopRewards` records the reward of every real sample.
The types (:class:`~mfrl_bench.spec.Trial`, :class:`~mfrl_bench.spec.Experiment`, ``Result``)
are :mod:`mfrl_bench.spec`'s, importable from here too.
"""

from __future__ import annotations

import copy
import re
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from mfrl_bench.callbacks import SwitchLog, switch_record, trial_evaluation
from mfrl_bench.registry import INNER_DEFAULTS, check_chain, inner_learner, learner_spec
from mfrl_bench.spec import Experiment, Result, Trial, UsageError

__all__ = [
    "CheckpointMismatchError",
    "Experiment",
    "LearnerParameterError",
    "ModelNotSavedError",
    "Result",
    "TopRewards",
    "Trial",
    "build_learner",
    "run_trial",
]


def _limit_threads() -> None:
    """One BLAS thread: small solves on a few busy cores are far slower with more."""
    import os

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


class LearnerParameterError(UsageError):
    """The learner's constructor rejected a parameter (with a ``ValueError`` or ``TypeError``).

    Args:
        message: What was rejected, and why.
        learner: The learner's command-line name.
        parameters: The parameters the constructor's message names.

    Attributes:
        learner: As given.
        parameters: As given.
    """

    def __init__(
        self, message: str, learner: str = "", parameters: dict[str, Any] | None = None
    ) -> None:
        super().__init__(message)
        self.learner = learner
        self.parameters = dict(parameters or {})

    def __reduce__(self) -> tuple[Any, ...]:
        # raised in worker processes too: keep the attributes through pickling
        return (type(self), (str(self), self.learner, self.parameters))

    @classmethod
    def rejected(
        cls, learner: str, env_id: str, params: dict[str, Any], exc: Exception
    ) -> LearnerParameterError:
        """The error for ``exc``, naming the parameters its message mentions (all the given
        ones when it mentions none; the chain when none were given).

        Example:
            >>> err = ValueError("sigma_th must be >= 0, got -1.0")
            >>> print(LearnerParameterError.rejected("gpvi", "c", {"sigma_th": -1.0}, err))
            gpvi rejected sigma_th=-1.0: sigma_th must be >= 0, got -1.0
        """
        text = str(exc)
        named = {k: v for k, v in params.items() if re.search(rf"\b{re.escape(k)}\b", text)}
        named = named or dict(params)
        if not named:
            return cls(f"{learner} cannot run on {env_id}: {text}", learner)
        given = ", ".join(f"{k}={v!r}" for k, v in named.items())
        return cls(f"{learner} rejected {given}: {text}", learner, named)


class ModelNotSavedError(OSError):
    """A run's ``model.zip`` could not be written, or was not where the run looked (SB3's save
    writes ``model.zip_2`` when ``model.zip`` is a folder): its ``progress.csv`` and
    ``switches.csv`` were written as it went."""


class TopRewards(gym.Wrapper[Any, Any, Any, Any]):
    """Records the reward of every top-level sample (the real world) of a chain.

    Args:
        env: The chain, possibly wrapped.

    Attributes:
        top: The top level's index.
        rewards: The reward of each top-level sample, in order.
        level_rewards: The reward of each sample at each level, in order (one list per level).

    Example:
        >>> import mf_gym
        >>> env = TopRewards(gym.make("mf_gym/ChainWalk-v0"))
        >>> _ = env.reset(seed=0, options={"fidelity": env.top})
        >>> _ = env.step(1)
        >>> len(env.rewards), [len(r) for r in env.level_rewards]
        (1, [0, 1])
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.top = int(env.get_wrapper_attr("n_fidelities")) - 1
        self.rewards: list[float] = []
        self.level_rewards: list[list[float]] = [[] for _ in range(self.top + 1)]

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, r, term, trunc, info = self.env.step(action)
        level = info.get("fidelity")
        if level == self.top:
            self.rewards.append(float(r))
        if isinstance(level, int) and 0 <= level <= self.top:
            self.level_rewards[level].append(float(r))
        return obs, r, term, trunc, info


def build_learner(trial: Trial, env: Any, tensorboard_log: str | None = None) -> Any:
    """Construct the trial's learner on ``env`` with the chain's defaults and the trial's params.

    Raises:
        UnknownNameError: For an unknown learner or inner learner.
        LearnerParameterError: When the constructor rejects a value (``ValueError`` or
            ``TypeError``); the message names the parameter.
    """
    spec = learner_spec(trial.learner)
    params = {**spec.params_for(trial.env_id), **trial.params}
    cls = spec.load()
    args: tuple[Any, ...] = (env,)
    if spec.baseline:
        inner_name = str(params.pop("learner", "gpq"))
        args = (inner_learner(inner_name).load(), env)
        params = {**INNER_DEFAULTS.get(inner_name, {}), **params}
    # SB3 writes into nested settings it is given (SAC adds ``use_sde`` to ``policy_kwargs``):
    # a copy keeps the trial's params (its cache key) and the registry's defaults as they were
    params = copy.deepcopy(params)
    try:
        return cls(*args, seed=trial.seed, tensorboard_log=tensorboard_log, **params)
    except (ValueError, TypeError) as exc:
        raise LearnerParameterError.rejected(spec.name, trial.env_id, trial.params, exc) from exc


def _stack(records: list[dict[str, Any]], key: str) -> Any:
    return np.asarray([r[key] for r in records])


def run_trial(
    trial: Trial,
    out_dir: str | None = None,
    checkpoint_every: int | None = None,
    resume: bool = False,
) -> Result:
    """Run one trial and return what the analyses need.

    Args:
        trial: The trial.
        out_dir: When given, the run also writes there SB3's logs (``progress.csv``, and
            tensorboard when installed) and the switch history (``switches.csv``) as it goes,
            so an interrupted run keeps them, and the model (``model.zip``) at the end.
        checkpoint_every: With ``out_dir``: write a checkpoint to ``out_dir/checkpoints`` every
            this many samples of the learner's budget (see
            [`ResumableCheckpoint`][mf_agents.common.checkpoint.ResumableCheckpoint]; the
            newest is kept); ``None``: none.
        resume: With ``out_dir``: continue from the newest checkpoint there, if any (the logs
            are cut back to it), as if the run had not stopped; without one, start afresh.

    Returns:
        ``trial`` (its settings as a dict), ``curve`` (arrays over evaluations: ``step``,
        ``top``, ``samples`` ``(m, d)``, ``greedy_return``, ``value``, ``wall`` and any extras),
        ``top_rewards`` (reward of every top-level sample, in order), ``level_rewards`` (the
        same per level), ``switches`` (records of
        ``step``, ``from_level``, ``to_level``, ``reason``), ``samples_per_fidelity``,
        ``wall_time`` and ``cpu_time`` (seconds; the process's CPU, since this run's start or
        resume).

    Raises:
        UnknownNameError: For an unknown chain, learner or inner learner.
        LearnerParameterError: When the learner's constructor rejects a parameter.
        ModelNotSavedError: When ``model.zip`` cannot be written (the logs were).
        CheckpointMismatchError: When resuming from a checkpoint of another trial.
    """
    _limit_threads()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional: workers set the env vars instead
        return _run(trial, out_dir, checkpoint_every, resume)
    with threadpool_limits(1):
        return _run(trial, out_dir, checkpoint_every, resume)


def _switch_history(model: Any) -> list[Any]:
    """The switch events of a multi-fidelity learner (none for a baseline)."""
    from mf_agents.common import MultiFidelityAlgorithm

    return list(model.switch_history) if isinstance(model, MultiFidelityAlgorithm) else []


def _top_action(model: Any, top: int) -> Any:
    """How the evaluation acts at the top for ``model``: ``None`` (its ``predict``) except for an
    agent that switches levels itself, kept at the top with its best level action."""
    from mf_agents.baselines import AgentSwitching

    if isinstance(model, AgentSwitching):
        return lambda obs: model.predict_in_level(obs, top)
    return None


def _find_wrapper(env: Any, kind: type[Any]) -> Any:
    """The ``kind`` wrapper in ``env``'s stack (a gymnasium env or a one-env ``DummyVecEnv``)."""
    layer = env.envs[0] if hasattr(env, "envs") else env
    while not isinstance(layer, kind):
        if not isinstance(layer, gym.Wrapper):
            raise TypeError(f"no {kind.__name__} in the checkpoint's environment")
        layer = layer.env
    return layer


def _learner_env(model: Any) -> Any:
    """The env stack a (restored) learner acts in."""
    from stable_baselines3.common.base_class import BaseAlgorithm

    algo = model if isinstance(model, BaseAlgorithm) else model.model
    return algo.env


def _logging_model(model: Any) -> Any:
    from stable_baselines3.common.base_class import BaseAlgorithm

    return model if isinstance(model, BaseAlgorithm) else model.model


class CheckpointMismatchError(UsageError):
    """``--resume`` found a checkpoint of another run (another learner, chain, budget, seed or
    parameters) in the output folder."""


def _cut_progress(path: Path, step: int) -> tuple[list[str], list[str]]:
    """The header and the rows of ``progress.csv`` logged at or before ``step`` samples."""
    import csv

    if not path.is_file():
        return [], []
    lines = path.read_text().splitlines(keepends=True)
    if not lines:
        return [], []
    header = next(csv.reader([lines[0]]))
    col = header.index("time/total_timesteps") if "time/total_timesteps" in header else None
    kept = []
    for line in lines[1:]:
        row = next(csv.reader([line]), [])
        try:
            logged = float(row[col]) if col is not None else None
        except (IndexError, ValueError):
            logged = None
        if logged is None or logged <= step:
            kept.append(line if line.endswith("\n") else line + "\n")
    return header, kept


def _restore_progress(logger: Any, header: list[str], rows: list[str]) -> None:
    """Write back into the logger's new ``progress.csv`` the rows a resumed run keeps."""
    from stable_baselines3.common.logger import CSVOutputFormat

    if not header:
        return
    for fmt in logger.output_formats:
        if isinstance(fmt, CSVOutputFormat):
            fmt.keys = list(header)
            fmt.file.write(",".join(header) + "\n")
            fmt.file.writelines(rows)
            fmt.file.flush()


def _run(trial: Trial, out_dir: str | None, checkpoint_every: int | None, resume: bool) -> Result:
    import mf_gym  # registers the chains
    from mf_agents.common.checkpoint import ResumableCheckpoint, load_checkpoint

    check_chain(trial.env_id)
    out = None if out_dir is None else Path(out_dir)
    folder = None if out is None else out / "checkpoints"
    restored = None
    if resume and folder is not None and (folder / "latest.json").is_file():
        restored = load_checkpoint(folder)
        if restored.extra.get("trial") != trial.key:
            raise CheckpointMismatchError(
                f"the checkpoint in {folder} is of another run ({restored.extra.get('trial')}, "
                f"this one is {trial.key}): rerun with the same arguments, or without --resume "
                "to start afresh"
            )
    tb = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        try:
            import tensorboard  # noqa: F401

            tb = str(out)
        except ImportError:
            tb = None
    if restored is None:
        env = TopRewards(gym.make(trial.env_id, **trial.env_kwargs))
        model = build_learner(trial, env, tensorboard_log=tb)
    else:
        model = restored.learner
        env = _find_wrapper(_learner_env(model), TopRewards)
    chain = env.unwrapped
    assert isinstance(chain, mf_gym.MultiFidelityEnv)
    evaluation = trial_evaluation(trial, chain, act=_top_action(model, chain.n_fidelities - 1))
    done_before = 0.0
    if restored is not None:
        evaluation.restore_state(restored.extra["evaluation"])
        done_before = float(restored.extra.get("wall", 0.0))
    callbacks: list[Any] = [evaluation]
    switch_log = None
    start = time.perf_counter()
    cpu_start = time.process_time()
    if out is not None:
        from stable_baselines3.common.logger import configure

        # SB3's CSV logger flushes at every dump: progress.csv grows as the run goes
        kept = _cut_progress(out / "progress.csv", restored.extra["log_step"]) if restored else None
        logger = configure(str(out), ["csv", "tensorboard"] if tb else ["csv"])
        if kept is not None:
            _restore_progress(logger, *kept)
        _logging_model(model).set_logger(logger)
        switch_log = SwitchLog(out / "switches.csv", lambda: _switch_history(model))
        switch_log.flush()  # a resumed run's switches so far (none for a new one)
        callbacks.append(switch_log)
        if checkpoint_every is not None:
            assert folder is not None

            def extra() -> dict[str, Any]:
                return {
                    "trial": trial.key,
                    "evaluation": evaluation.checkpoint_state(),
                    "log_step": int(_logging_model(model).num_timesteps),
                    "wall": done_before + time.perf_counter() - start,
                }

            callbacks.append(
                ResumableCheckpoint(checkpoint_every, folder, learner=model, extra_state=extra)
            )
    remaining = trial.steps if restored is None else max(trial.steps - restored.step, 0)
    model.learn(remaining, callback=callbacks, reset_num_timesteps=restored is None)
    evaluation.record()  # the final state, whatever the budget's remainder
    wall = done_before + time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    switches = [switch_record(e) for e in _switch_history(model)]
    records = evaluation.records
    curve: dict[str, Any] = {
        k: _stack(records, k) for k in ("step", "top", "samples", "greedy_return", "value", "wall")
    }
    for extra_key in ("std_map", "sum_v", "mean_std"):
        if records and extra_key in records[0]:
            curve[extra_key] = _stack(records, extra_key)
    if out is not None and switch_log is not None:
        switch_log.flush()
        _save_model(model, out)
    return {
        "trial": asdict(trial),
        "curve": curve,
        "top_rewards": np.asarray(env.rewards, dtype=np.float64),
        "level_rewards": [np.asarray(x, dtype=np.float64) for x in env.level_rewards],
        "switches": switches,
        "samples_per_fidelity": np.asarray(chain.samples_per_fidelity, dtype=np.int64),
        "wall_time": wall,
        "cpu_time": cpu,
    }


def _save_model(model: Any, out: Path) -> None:
    """``model.zip``, written last: the logs and switches are on disk already."""
    path = out / "model.zip"
    kept = f"{out / 'progress.csv'} and {out / 'switches.csv'} hold what the run measured"
    if path.is_dir():  # SB3 would write model.zip_2 instead, and the run would report model.zip
        raise ModelNotSavedError(f"could not write {path}: it is a folder; {kept}")
    before = path.stat().st_mtime_ns if path.exists() else None
    try:
        model.save(path)
    except OSError as exc:
        raise ModelNotSavedError(f"could not write {path}: {exc}; {kept}") from exc
    if not path.is_file() or path.stat().st_mtime_ns == before:
        others = sorted(p.name for p in out.glob("model.zip*") if p != path)
        where = f" (the folder holds {', '.join(others)})" if others else ""
        raise ModelNotSavedError(f"the learner's save did not write {path}{where}; {kept}")
