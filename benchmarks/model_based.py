"""Wall-clock of GP-VI-MFRL on GridNav, split into GP update and planning, and the baselines.

Times a full run of each model-based learner on ``mf_gym/GridNav-v0`` (the paper reports about
10 minutes of GP time for GP-VI-MFRL's run) and splits every step of GP-VI-MFRL into the model
update (the GP absorbing the sample and refreshing its cached predictions at every cell) and the
planning (everything the learner does to replan after the sample: reading the models' tables
and the planner). GP-VI-MFRL runs once with each planner of ``--planners`` (default both: the
incremental ``prioritised`` one, the learners' default, and full ``value-iteration``), one after
the other for every seed in the same process, so the two splits are measured under the same
load; the other learners run with the default planner. GP-VI-MFRL runs as each variant of
``--variants`` (default both: its defaults, and ``PAPER_ALGORITHM``, the paper's Algorithm 1
with a fixed kernel and no self-correction). Prints a table and writes ``model_based.csv``.

With ``--readings`` it measures instead what planning on LaserNav's laser readings costs
(`mf_gym.envs.lasernav.readings`: 3 bins per beam, 3^7 = 2187 cells × 19 actions): the memory
of GP-VI-MFRL's tables (the peak resident memory of the process and the size of each table)
and its time per step split the same way, with each planner of ``--planners``, and how often
the collision region of the readings agrees with the levels' collisions on real transitions of
a random policy (``readings.csv``, ``collisions.csv``; ``--collision-samples 0`` skips it).

This measures; it asserts nothing. Top-level samples to convergence over seeds are the
``value`` experiment's job (``mfrl reproduce value``).

Example:
    python benchmarks/model_based.py --steps 3000 --seeds 0 1 2
    python benchmarks/model_based.py --readings --steps 300 --seeds 0
    python benchmarks/model_based.py --steps 3000 --planners prioritised --learners GPVIMFRL
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small solves: threads only contend

import argparse
import csv
import resource
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

# mf_agents.gp.fitting imported here, not in the first run's first kernel fit (its scipy
# import, about 0.2 s of CPU, would be charged to whichever row runs first)
import mf_agents.gp.fitting  # noqa: F401
import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.model_based import GPVI, GPVIMFRL, RMax, RMaxMFRL
from mf_agents.model_based.base import ModelBasedAlgorithm
from mf_agents.model_based.gpvi import PAPER_ALGORITHM
from mf_agents.model_based.planner import DEFAULT_PLANNER, PLANNERS

LEARNERS: dict[str, type[ModelBasedAlgorithm]] = {
    c.__name__: c for c in (GPVIMFRL, RMaxMFRL, GPVI, RMax)
}
#: GP-VI-MFRL's variants ``--variants`` can name: its defaults, and the paper's Algorithm 1.
VARIANTS: dict[str, dict[str, Any]] = {"default": {}, "paper": PAPER_ALGORITHM}


class _Timed:
    """Wraps a learner's model updates and replanning with timers (monkey-patching one object).

    The planning time is the learner's whole ``_replan`` after a sample (reading the models'
    tables and every planner it runs), not only ``planner.plan``.
    """

    def __init__(self, model: ModelBasedAlgorithm) -> None:
        self.update_s = self.plan_s = 0.0
        self.update_cpu_s = self.plan_cpu_s = 0.0
        self.model = model
        for m in model.models.values():
            m.add = self._timed_add(m.add)  # type: ignore[method-assign]
        replan = model._replan

        def timed_replan(*args: Any, **kwargs: Any) -> Any:
            t, c = time.perf_counter(), time.process_time()
            out = replan(*args, **kwargs)
            self.plan_s += time.perf_counter() - t
            self.plan_cpu_s += time.process_time() - c
            return out

        model._replan = timed_replan  # type: ignore[method-assign]

    def per_step(self, total: float, steps: int, digits: int) -> dict[str, float]:
        """Milliseconds per step in the model updates, the planning, both together and the rest
        of ``total`` (wall-clock), then the update and the planning in this process's CPU time
        (on a loaded machine the wall-clock also counts the time other processes ran)."""
        parts = {
            "update_ms_per_step": self.update_s,
            "plan_ms_per_step": self.plan_s,
            "update_plus_plan_ms": self.update_s + self.plan_s,
            "other_ms_per_step": total - self.update_s - self.plan_s,
            "update_cpu_ms": self.update_cpu_s,
            "plan_cpu_ms": self.plan_cpu_s,
        }
        return {k: round(1e3 * v / steps, digits) for k, v in parts.items()}

    def _timed_add(self, add: Any) -> Any:
        def timed(*args: Any, **kwargs: Any) -> Any:
            t, c = time.perf_counter(), time.process_time()
            out = add(*args, **kwargs)
            self.update_s += time.perf_counter() - t
            self.update_cpu_s += time.process_time() - c
            return out

        return timed


def run(
    cls: type[ModelBasedAlgorithm], steps: int, seed: int, planner: str, variant: str = "default"
) -> dict[str, Any]:
    env = gym.make("mf_gym/GridNav-v0")
    t0 = time.perf_counter()
    model = cls(env, seed=seed, planner=planner, **VARIANTS[variant])
    setup = time.perf_counter() - t0
    timer = _Timed(model)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(steps)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return {
        "learner": cls.__name__,
        "variant": variant,
        "planner": planner,
        "seed": seed,
        "steps": model.num_timesteps,
        "setup_s": round(setup, 2),
        "learn_s": round(total, 2),
        "learn_cpu_s": round(cpu, 2),
        **timer.per_step(total, model.num_timesteps, 3),
        "top_samples": int(model.samples_per_fidelity[-1]),
        "V_s0": round(model.value(np.array([1.5, 1.5])), 3),
    }


def _peak_mb() -> float:
    """Peak resident memory of this process so far [MB] (Linux reports KB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _planner_mb(planner: Any) -> float:
    """Memory of the planner's arrays (its sparse tables and whatever it keeps beside) [MB]."""
    seen: set[int] = set()

    def size(x: Any) -> int:
        if id(x) in seen:
            return 0
        seen.add(id(x))
        if isinstance(x, np.ndarray):  # a view counts its base, once
            return int(x.nbytes) if x.base is None else size(x.base)
        if hasattr(x, "indptr"):  # a scipy sparse matrix
            return sum(size(a) for a in (x.data, x.indices, x.indptr))
        if isinstance(x, (list, tuple)):
            return sum(size(v) for v in x)
        return 0

    return size(list(vars(planner).values())) / 2**20


def run_readings(steps: int, seed: int, env_id: str, planner: str) -> dict[str, Any]:
    """GP-VI-MFRL on ``env_id`` with the chain's reading grid: memory and time per step."""
    env = gym.make(env_id)
    before = _peak_mb()
    t0 = time.perf_counter()
    model = GPVIMFRL(env, seed=seed, planner=planner)
    setup = time.perf_counter() - t0
    after_setup = _peak_mb()
    timer = _Timed(model)
    t0 = time.perf_counter()
    model.learn(steps)
    total = time.perf_counter() - t0
    grid = model.grid
    assert grid is not None
    tables = sum(m.probabilities().nbytes for m in model.models.values())
    built: Any = model.planner
    sparse_bytes = built.nbytes()  # the compiled rows (and what the planner keeps beside them)
    A = int(model.action_space.n)  # type: ignore[attr-defined]
    nnz = [sum(built.rows(k, a).nnz for a in range(A)) for k in range(built.d)]
    env.close()
    return {
        "chain": env_id,
        "planner": planner,
        "seed": seed,
        "cells": grid.n_cells,
        "actions": int(model.action_space.n),  # type: ignore[attr-defined]
        "steps": model.num_timesteps,
        "samples_per_level": "/".join(str(int(n)) for n in model.samples_per_fidelity),
        "setup_s": round(setup, 2),
        "learn_s": round(total, 2),
        **timer.per_step(total, model.num_timesteps, 1),
        "next_cell_tables_MB": round(tables / 2**20, 1),
        "planner_sparse_MB": round(sparse_bytes / 2**20, 1),
        "planner_all_MB": round(_planner_mb(model.planner), 1),
        "planner_nnz_per_level": "/".join(str(n) for n in nnz),
        "peak_rss_before_MB": round(before),
        "peak_rss_after_setup_MB": round(after_setup),
        "peak_rss_end_MB": round(_peak_mb()),
    }


def collision_agreement(env_id: str, samples: int, seed: int) -> list[dict[str, Any]]:
    """At every level of ``env_id``: a random policy's transitions, and how the collision region
    of the readings (`reading_terminal` on the next readings) matches the level's collisions."""
    from mf_gym.envs.lasernav.readings import COLLISION_DISTANCE, reading_terminal

    rows = []
    env = gym.make(env_id)
    n_levels = int(env.unwrapped.n_fidelities)  # type: ignore[attr-defined]
    for level in range(n_levels):
        rng = np.random.default_rng(seed)
        obs, _ = env.reset(seed=seed, options={"fidelity": level})
        flagged, collided = [], []
        for _ in range(samples):
            obs, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))  # type: ignore[attr-defined]
            flagged.append(bool(reading_terminal(obs)))
            collided.append(bool(terminated))
            if terminated or truncated:
                obs, _ = env.reset(options={"fidelity": level})
        f, c = np.asarray(flagged), np.asarray(collided)
        rows.append(
            {
                "chain": env_id,
                "level": level,
                "threshold_m": round(COLLISION_DISTANCE, 3),
                "transitions": samples,
                "collisions": int(c.sum()),
                "in_region": int(f.sum()),
                "collisions_in_region": int((f & c).sum()),
                "agreement": round(float(np.mean(f == c)), 4),
                "recall": round(float((f & c).sum() / max(1, c.sum())), 3),
                "precision": round(float((f & c).sum() / max(1, f.sum())), 3),
            }
        )
    env.close()
    return rows


def _write(rows: list[dict[str, Any]], path: Path) -> None:
    keys = list(rows[0])
    print(" | ".join(keys))
    for r in rows:
        print(" | ".join(str(r[k]) for k in keys))
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--out", type=Path, default=Path("."))
    parser.add_argument(
        "--planners",
        nargs="+",
        choices=sorted(PLANNERS),
        default=[DEFAULT_PLANNER, *sorted(set(PLANNERS) - {DEFAULT_PLANNER})],
        help="GP-VI-MFRL's planners to time, one run each per seed (default: all)",
    )
    parser.add_argument(
        "--variants",
        nargs="+",
        choices=list(VARIANTS),
        default=list(VARIANTS),
        help="GP-VI-MFRL's variants: its defaults and the paper's Algorithm 1 (default: both)",
    )
    parser.add_argument(
        "--learners",
        nargs="+",
        choices=list(LEARNERS),
        default=list(LEARNERS),
        help="learners to time on GridNav (the baselines with the default planner)",
    )
    parser.add_argument(
        "--readings", action="store_true", help="GP-VI-MFRL on LaserNav's laser readings"
    )
    parser.add_argument(
        "--collision-samples",
        type=int,
        default=3000,
        help="random transitions per level (0: skip the collision check)",
    )
    args = parser.parse_args(argv)
    if args.readings:
        chains = ("mf_gym/LaserNav-v0", "mf_gym/LaserNavOpen-v0")
        if args.collision_samples > 0:
            agreement = [
                r for c in chains for r in collision_agreement(c, args.collision_samples, 0)
            ]
            _write(agreement, args.out / "collisions.csv")
        readings = [
            run_readings(args.steps, s, chains[0], p) for s in args.seeds for p in args.planners
        ]
        _write(readings, args.out / "readings.csv")
        return
    rows = []
    for seed in args.seeds:
        for name in args.learners:
            if name != "GPVIMFRL":
                rows.append(run(LEARNERS[name], args.steps, seed, DEFAULT_PLANNER))
                continue
            for variant in args.variants:
                rows += [run(GPVIMFRL, args.steps, seed, p, variant) for p in args.planners]
    _write(rows, args.out / "model_based.csv")


if __name__ == "__main__":
    main()
