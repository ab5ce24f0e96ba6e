"""Wall-clock of GP-VI-MFRL on GridNav, split into GP update and planning, and the baselines.

Times a full run of each model-based learner on ``mf_gym/GridNav-v0`` (the paper reports about
10 minutes of GP time for GP-VI-MFRL's run) and splits every step of GP-VI-MFRL into the model
update (the GP absorbing the sample and refreshing its cached predictions at every cell) and the
planning (multi-fidelity value iteration). Prints a table and writes ``model_based.csv``.

This measures; it asserts nothing. Top-level samples to convergence over seeds are the
``value`` experiment's job (``mfrl reproduce value``).

Example:
    python benchmarks/model_based.py --steps 3000 --seeds 0 1 2
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small solves: threads only contend

import argparse
import csv
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.model_based import GPVI, GPVIMFRL, RMax, RMaxMFRL
from mf_agents.model_based.base import ModelBasedAlgorithm


class _Timed:
    """Wraps a learner's model updates and planning with timers (monkey-patching one object)."""

    def __init__(self, model: ModelBasedAlgorithm) -> None:
        self.update_s = 0.0
        self.plan_s = 0.0
        self.model = model
        for level, m in model.models.items():
            m.add = self._timed_add(m.add)  # type: ignore[method-assign]
            del level
        plan = model.planner.plan

        def timed_plan(*args: Any, **kwargs: Any) -> Any:
            t = time.perf_counter()
            out = plan(*args, **kwargs)
            self.plan_s += time.perf_counter() - t
            return out

        model.planner.plan = timed_plan  # type: ignore[method-assign]

    def _timed_add(self, add: Any) -> Any:
        def timed(*args: Any, **kwargs: Any) -> Any:
            t = time.perf_counter()
            out = add(*args, **kwargs)
            self.update_s += time.perf_counter() - t
            return out

        return timed


def run(cls: type[ModelBasedAlgorithm], steps: int, seed: int) -> dict[str, Any]:
    env = gym.make("mf_gym/GridNav-v0")
    t0 = time.perf_counter()
    model = cls(env, seed=seed)
    setup = time.perf_counter() - t0
    timer = _Timed(model)
    t0 = time.perf_counter()
    model.learn(steps)
    total = time.perf_counter() - t0
    env.close()
    return {
        "learner": cls.__name__,
        "seed": seed,
        "steps": model.num_timesteps,
        "setup_s": round(setup, 2),
        "learn_s": round(total, 2),
        "update_ms_per_step": round(1e3 * timer.update_s / model.num_timesteps, 3),
        "plan_ms_per_step": round(1e3 * timer.plan_s / model.num_timesteps, 3),
        "other_ms_per_step": round(
            1e3 * (total - timer.update_s - timer.plan_s) / model.num_timesteps, 3
        ),
        "top_samples": int(model.samples_per_fidelity[-1]),
        "V_s0": round(model.value(np.array([1.5, 1.5])), 3),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--out", type=Path, default=Path("."))
    args = parser.parse_args(argv)
    rows = [run(cls, args.steps, s) for s in args.seeds for cls in (GPVIMFRL, RMaxMFRL, GPVI, RMax)]
    keys = list(rows[0])
    print(" | ".join(keys))
    for r in rows:
        print(" | ".join(str(r[k]) for k in keys))
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "model_based.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()
