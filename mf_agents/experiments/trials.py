"""One trial — a learner, a chain, a budget, a seed — and the pure function that runs it.

:func:`run_trial` is what every backend executes: picklable input, plain arrays and records out,
the same output for the same trial (wall-clock times aside). While the learner learns, a
:class:`GreedyEvaluation` callback runs its greedy policy on a separate copy of the chain pinned at
the top level every ``eval_every`` samples (those samples are not counted) and records the return,
``V(s0)``, the samples per level and, when asked, per-level statistics of the models.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from typing import Any, SupportsFloat

import numpy as np

__all__ = ["Experiment", "Trial", "build_learner", "run_trial"]

#: Extras a trial can ask to record at every evaluation.
EXTRAS = ("std_map", "levels")


@dataclass(frozen=True)
class Trial:
    """Everything that defines one run.

    Attributes:
        experiment: The experiment id it belongs to (or ``"run"``).
        learner: The learner's command-line name (see :mod:`mf_agents.experiments.registry`).
        env_id: The chain's registered id.
        steps: Sample budget: over all levels for a multi-fidelity learner, top-level samples for
            a baseline (its simulator phase comes on top).
        seed: Seeds the learner, the chain and the evaluation copy.
        env_kwargs: Passed to ``gym.make`` (e.g. ``{"noise": 0.2}``).
        params: Learner parameters, over the chain's defaults.
        label: The curve this trial belongs to in the experiment's plots.
        top_steps: Stop once this many top-level samples were taken (``None``: the budget only).
        eval_every: Samples between two greedy evaluations.
        eval_episodes: Episodes per evaluation.
        eval_max_steps: Cap on the length of an evaluation episode (``None``: the chain's).
        extras: What else to record: ``"std_map"`` (top-level posterior std per cell, grid
            learners) and ``"levels"`` (per level: sum of V and mean std over probe states).
    """

    experiment: str
    learner: str
    env_id: str
    steps: int
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    top_steps: int | None = None
    eval_every: int = 100
    eval_episodes: int = 1
    eval_max_steps: int | None = None
    extras: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        """A stable file name for the trial's result (its settings, hashed)."""
        text = json.dumps(asdict(self), sort_keys=True, default=str)
        digest = hashlib.sha1(text.encode()).hexdigest()[:10]
        name = self.label or self.learner
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
        return f"{safe}-s{self.seed}-{digest}"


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


def build_learner(trial: Trial, env: Any, tensorboard_log: str | None = None) -> Any:
    """Construct the trial's learner on ``env`` with the chain's defaults and the trial's params.

    Raises:
        UnknownNameError: For an unknown learner or inner learner.
    """
    from mf_agents.experiments.registry import DQN_DEFAULTS, inner_learner, learner_spec

    spec = learner_spec(trial.learner)
    params = {**spec.params_for(trial.env_id), **trial.params}
    cls = spec.load()
    if spec.baseline:
        inner_name = str(params.pop("learner", "gpq"))
        inner = inner_learner(inner_name).load()
        if inner_name == "dqn":
            params = {**DQN_DEFAULTS, **params}
        return cls(inner, env, seed=trial.seed, tensorboard_log=tensorboard_log, **params)
    return cls(env, seed=trial.seed, tensorboard_log=tensorboard_log, **params)


def _top_rewards_wrapper(env: Any) -> Any:
    import gymnasium as gym

    class TopRewards(gym.Wrapper):
        """Records the reward of every top-level sample (the real world)."""

        def __init__(self, inner: gym.Env) -> None:
            super().__init__(inner)
            self.top = inner.unwrapped.n_fidelities - 1  # type: ignore[attr-defined]
            self.rewards: list[float] = []

        def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
            obs, r, term, trunc, info = self.env.step(action)
            if info.get("fidelity") == self.top:
                self.rewards.append(float(r))
            return obs, r, term, trunc, info

    return TopRewards(env)


def _make_callback(trial: Trial, chain_samples: Any, top: int) -> Any:
    """The :class:`GreedyEvaluation` callback (defined here so SB3 loads only in workers)."""
    import gymnasium as gym
    from stable_baselines3.common.callbacks import BaseCallback

    from mf_agents.baselines import PinnedFidelity

    class GreedyEvaluation(BaseCallback):
        """Every ``eval_every`` samples: the greedy top-level return and what the plots need."""

        def __init__(self) -> None:
            super().__init__()
            eval_env = gym.make(trial.env_id, **trial.env_kwargs)
            self.eval_env = PinnedFidelity(eval_env, top)
            self.s0 = self.eval_env.reset(seed=trial.seed + 10_000)[0]
            self.records: list[dict[str, Any]] = []
            self.probes = self._probe_states(eval_env) if "levels" in trial.extras else None
            self.start = time.perf_counter()
            self._last = -1

        def _probe_states(self, env: Any) -> Any:
            rng = np.random.default_rng(trial.seed)
            obs, _ = env.reset(seed=trial.seed + 20_000, options={"fidelity": 0})
            out = []
            for _ in range(32):
                out.append(np.asarray(obs, dtype=np.float64))
                obs, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
                if term or trunc:
                    obs, _ = env.reset(options={"fidelity": 0})
            return np.stack(out)

        def _greedy_return(self) -> float:
            total = 0.0
            for ep in range(trial.eval_episodes):
                obs, _ = self.eval_env.reset(seed=trial.seed + 10_000 + ep)
                t = 0
                while True:
                    action, _ = self.model.predict(obs, deterministic=True)
                    obs, r, term, trunc, _ = self.eval_env.step(int(np.asarray(action)))
                    total += float(r)
                    t += 1
                    cap = trial.eval_max_steps is not None and t >= trial.eval_max_steps
                    if term or trunc or cap:
                        break
            return total / trial.eval_episodes

        def _level_stats(self, model: Any) -> dict[str, Any]:
            levels = getattr(model, "levels", [top])
            sum_v, mean_std = [], []
            for k in levels:
                if hasattr(model, "planner"):  # grid learners: over every cell
                    sum_v.append(float(model.planner.values(model._plan_index(k)).sum()))
                    mean_std.append(float(model.models[k].std().mean()))
                else:
                    assert self.probes is not None
                    stats = [model.models[k].predict_all(o) for o in self.probes]
                    sum_v.append(float(sum(float(m.max()) for m, _ in stats)))
                    mean_std.append(float(np.mean([s for _, s in stats])))
            return {"sum_v": sum_v, "mean_std": mean_std}

        def record(self) -> None:
            samples = np.asarray(chain_samples(), dtype=np.int64)
            if int(samples.sum()) == self._last:
                return
            self._last = int(samples.sum())
            model: Any = self.model
            rec: dict[str, Any] = {
                "step": int(samples.sum()),
                "top": int(samples[top]),
                "samples": samples.tolist(),
                "greedy_return": self._greedy_return(),
                "value": float(model.value(self.s0)) if hasattr(model, "value") else np.nan,
                "wall": time.perf_counter() - self.start,
            }
            if "std_map" in trial.extras and hasattr(model, "models"):
                rec["std_map"] = np.asarray(model.models[top].std()).mean(axis=1)
            if "levels" in trial.extras and hasattr(model, "models"):
                rec.update(self._level_stats(model))
            self.records.append(rec)

        def _on_training_start(self) -> None:
            if not self.records:
                self.record()

        def _on_step(self) -> bool:
            samples = np.asarray(chain_samples())
            if int(samples.sum()) % trial.eval_every == 0:
                self.record()
            if trial.top_steps is not None and samples[top] >= trial.top_steps:
                return False
            return True

    return GreedyEvaluation()


def _stack(records: list[dict[str, Any]], key: str) -> Any:
    return np.asarray([r[key] for r in records])


def run_trial(trial: Trial, out_dir: str | None = None) -> dict[str, Any]:
    """Run one trial and return what the analyses need.

    Args:
        trial: The trial.
        out_dir: When given, the run also saves the model (``model.zip``), SB3's logs (CSV,
            and tensorboard when installed) and the switch history (``switches.csv``) there.

    Returns:
        ``trial`` (its settings as a dict), ``curve`` (arrays over evaluations: ``step``,
        ``top``, ``samples`` ``(m, d)``, ``greedy_return``, ``value``, ``wall`` and any extras),
        ``top_rewards`` (reward of every top-level sample, in order), ``switches`` (records of
        ``step``, ``from_level``, ``to_level``, ``reason``), ``samples_per_fidelity`` and
        ``wall_time`` (seconds).
    """
    _limit_threads()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional: workers set the env vars instead
        return _run(trial, out_dir)
    with threadpool_limits(1):
        return _run(trial, out_dir)


def _run(trial: Trial, out_dir: str | None) -> dict[str, Any]:
    import gymnasium as gym

    import mf_gym  # noqa: F401  (registers the chains)
    from mf_agents.experiments.registry import check_chain, learner_spec

    check_chain(trial.env_id)
    spec = learner_spec(trial.learner)
    env = _top_rewards_wrapper(gym.make(trial.env_id, **trial.env_kwargs))
    chain = env.unwrapped
    top = chain.n_fidelities - 1
    tb = None
    if out_dir is not None:
        try:
            import tensorboard  # noqa: F401

            tb = out_dir
        except ImportError:
            tb = None
    model = build_learner(trial, env, tensorboard_log=tb)
    if out_dir is not None:
        from stable_baselines3.common.logger import configure

        formats = ["csv", "tensorboard"] if tb else ["csv"]
        logger = configure(out_dir, formats)
        inner = getattr(model, "model", model)
        inner.set_logger(logger)
    callback = _make_callback(trial, lambda: chain.samples_per_fidelity, top)
    start = time.perf_counter()
    model.learn(trial.steps, callback=callback)
    callback.record()  # the final state, whatever the budget's remainder
    wall = time.perf_counter() - start
    inner = getattr(model, "model", model)
    history = getattr(inner, "switch_history", []) if not spec.baseline else []
    switches = [
        {"step": e.step, "from_level": e.from_level, "to_level": e.to_level, "reason": e.reason}
        for e in history
    ]
    records = callback.records
    curve: dict[str, Any] = {
        k: _stack(records, k) for k in ("step", "top", "samples", "greedy_return", "value", "wall")
    }
    for extra in ("std_map", "sum_v", "mean_std"):
        if records and extra in records[0]:
            curve[extra] = _stack(records, extra)
    if out_dir is not None:
        _save_run(model, switches, out_dir)
    return {
        "trial": asdict(trial),
        "curve": curve,
        "top_rewards": np.asarray(env.rewards, dtype=np.float64),
        "switches": switches,
        "samples_per_fidelity": np.asarray(chain.samples_per_fidelity, dtype=np.int64),
        "wall_time": wall,
    }


def _save_run(model: Any, switches: list[dict[str, Any]], out_dir: str) -> None:
    import csv
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    with (out / "switches.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["step", "from_level", "to_level", "reason"])
        writer.writeheader()
        writer.writerows(switches)


@dataclass(frozen=True)
class Experiment:
    """An experiment of DESIGN.md §4: its trials and the analysis that turns results into files.

    Attributes:
        name: The experiment id (``mfrl reproduce NAME``).
        description: One line for ``mfrl list``.
        make_trials: ``make_trials(seeds, smoke)``: the trials, ``smoke`` shrinking them to
            seconds.
        analyse: ``analyse(results, out_dir)``: writes PNGs, CSVs and ``summary.md``; returns
            the names of the files written.
        default_seeds: Seeds when ``--seeds`` is not given.
    """

    name: str
    description: str
    make_trials: Any
    analyse: Any
    default_seeds: int = 5
