"""Cross-fidelity GPs and cost-aware switching against the paper's learners (issue 9).

For each chain and each variant of the learner — ``paper`` (each level's GP on its own data, the
paper's up rule), ``cross`` (``cross_fidelity=True``), ``cost`` (``cost_aware=True``) and
``cross+cost`` — over seeds: every ``--eval-every`` samples the greedy policy runs one whole
episode (at most ``--eval-steps`` steps if given; not counted) on a separate copy of the chain
pinned at the top level. From that curve:

* **top samples to convergence**: the top-level samples at the first evaluation from which every
  later greedy return stays within 5% of the final return (the mean of the last 3 evaluations),
  measured against ``max(|final|, range of the returns)``. A run that only settles at its last
  evaluations reports (nearly) its whole top-level budget — a lower bound on what it needs;
* **cost to convergence**: ``Σ_k samples_k · c_k`` (the chain's costs) at that evaluation;
* the final greedy return and the wall time.

Learners: GP-VI-MFRL on GridNav and GridNav3 (pose observations), GPQ-MFRL on LaserNav (laser
readings). Writes ``runs.jsonl`` (one line per finished run: an interrupted sweep keeps them),
``curves.csv``, ``runs.csv``, ``summary.md`` and one PNG per chain to ``--out``;
``--summarise`` rebuilds the last three from ``runs.jsonl``.

Example:
    python benchmarks/cross_fidelity.py --out results/cross_fidelity --seeds 5
    python benchmarks/cross_fidelity.py --out /tmp/xf --quick
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small solves: threads only contend
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse
import csv
import json
import time
from multiprocessing import Pool
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

import mf_gym  # noqa: F401  (registers the chains)

VARIANTS: dict[str, dict[str, Any]] = {
    "paper": {},
    "cross": {"cross_fidelity": True},
    "cost": {"cost_aware": True},
    "cross+cost": {"cross_fidelity": True, "cost_aware": True},
}

#: chain id → (learner, total budget over all levels)
CHAINS: dict[str, tuple[str, int]] = {
    "mf_gym/GridNav-v0": ("gpvi-mfrl", 3000),
    "mf_gym/GridNav3-v0": ("gpvi-mfrl", 2000),
    "mf_gym/LaserNav-v0": ("gpq-mfrl", 1000),
}

TOL, TAIL = 0.05, 3


def convergence_index(returns: np.ndarray, tol: float = TOL, tail: int = TAIL) -> int:
    """First evaluation from which every return stays near the final one (see the module)."""
    g = np.asarray(returns, dtype=np.float64)
    final = float(np.mean(g[-min(tail, g.size) :]))
    band = tol * max(abs(final), float(g.max() - g.min()))
    outside = np.flatnonzero(np.abs(g - final) > band + 1e-12)
    if outside.size == 0:
        return 0
    return int(min(outside[-1] + 1, g.size - 1))


class TopEvaluation(BaseCallback):
    """Every ``every`` samples: one greedy episode at the top of a separate chain."""

    def __init__(self, env_id: str, every: int, max_steps: int | None, seed: int) -> None:
        super().__init__()
        self.every, self.max_steps, self.seed = every, max_steps, seed
        self.env = gym.make(env_id)
        self.rows: list[dict[str, Any]] = []

    def _on_training_start(self) -> None:
        self._evaluate()

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            self._evaluate()
        return True

    def _evaluate(self) -> None:
        model: Any = self.model
        chain = self.env.unwrapped
        obs, _ = self.env.reset(
            seed=10_000 + self.seed, options={"fidelity": chain.n_fidelities - 1}
        )
        ret = 0.0
        t = 0
        while self.max_steps is None or t < self.max_steps:
            t += 1
            obs, r, terminated, truncated, _ = self.env.step(int(model.predict(obs)[0]))
            ret += float(r)
            if terminated or truncated:
                break
        samples = np.asarray(model.samples_per_fidelity, dtype=np.int64)
        self.rows.append(
            {
                "step": int(self.num_timesteps),
                "top_samples": int(samples[-1]),
                "cost": float(samples @ np.asarray(chain.costs)),
                "return": ret,
            }
        )


def run_one(task: tuple[str, str, int, int, int, int | None]) -> dict[str, Any]:
    """One (chain, variant, seed) run; returns its curve and summary."""
    env_id, variant, seed, budget, every, max_steps = task
    learner, _ = CHAINS[env_id]
    if learner == "gpvi-mfrl":
        from mf_agents.model_based import GPVIMFRL as cls
    else:
        from mf_agents.model_free import GPQMFRL as cls  # type: ignore[assignment]
    cb = TopEvaluation(env_id, every, max_steps, seed)
    t0 = time.perf_counter()
    model = cls(gym.make(env_id), seed=seed, **VARIANTS[variant])
    model.learn(budget, callback=cb)
    wall = time.perf_counter() - t0
    curve = cb.rows
    j = convergence_index(np.array([r["return"] for r in curve]))
    samples = np.asarray(model.samples_per_fidelity)
    return {
        "env": env_id,
        "variant": variant,
        "seed": seed,
        "curve": curve,
        "top_to_conv": curve[j]["top_samples"],
        "cost_to_conv": curve[j]["cost"],
        "final_return": float(np.mean([r["return"] for r in curve[-TAIL:]])),
        "samples": samples.tolist(),
        "total_cost": float(samples @ np.asarray(gym.make(env_id).unwrapped.costs)),
        "first_top": next((e.step for e in model.switch_history if e.to_level == model.top), None),
        "wall_s": wall,
        "ms_per_step": 1e3 * wall / max(int(samples.sum()), 1),
    }


def _mean_std(values: list[float]) -> str:
    arr = np.asarray(values, dtype=np.float64)
    return f"{arr.mean():.0f} ± {arr.std():.0f}"


def summarise(runs: list[dict[str, Any]], out: Path) -> None:
    """Write runs.csv, curves.csv, summary.md and the figures."""
    envs, variants = list(CHAINS), list(VARIANTS)
    runs = sorted(
        runs, key=lambda r: (envs.index(r["env"]), variants.index(r["variant"]), r["seed"])
    )
    with (out / "runs.csv").open("w", newline="") as f:
        keys = [k for k in runs[0] if k != "curve"]
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in runs:
            w.writerow({k: r[k] for k in keys})
    with (out / "curves.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env", "variant", "seed", "step", "top_samples", "cost", "return"])
        for r in runs:
            for c in r["curve"]:
                w.writerow([r["env"], r["variant"], r["seed"], *c.values()])
    lines = [
        "| chain | variant | top samples to convergence | cost to convergence | final return "
        "| first reaches the top (sample) | ms / step |",
        "|---|---|---|---|---|---|---|",
    ]
    for env_id in dict.fromkeys(r["env"] for r in runs):
        for variant in VARIANTS:
            rs = [r for r in runs if r["env"] == env_id and r["variant"] == variant]
            if not rs:
                continue
            firsts = [r["first_top"] for r in rs if r["first_top"] is not None]
            top = _mean_std([r["top_to_conv"] for r in rs])
            lines.append(
                f"| {env_id.split('/')[1]} | {variant} | {top} "
                f"| {_mean_std([r['cost_to_conv'] for r in rs])} "
                f"| {_mean_std([r['final_return'] for r in rs])} "
                f"| {_mean_std(firsts) if firsts else 'never'} "
                f"| {np.mean([r['ms_per_step'] for r in rs]):.1f} |"
            )
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    plot(runs, out)


def plot(runs: list[dict[str, Any]], out: Path) -> None:
    """Per chain: mean greedy return against top-level samples, one line per variant."""
    import matplotlib.pyplot as plt

    for env_id in dict.fromkeys(r["env"] for r in runs):
        fig, ax = plt.subplots(figsize=(5.5, 3.4), dpi=80)
        for variant in VARIANTS:
            rs = [r for r in runs if r["env"] == env_id and r["variant"] == variant]
            if not rs:
                continue
            grid = np.linspace(0, max(c["top_samples"] for r in rs for c in r["curve"]), 60)
            ys = []
            for r in rs:
                x = np.array([c["top_samples"] for c in r["curve"]], dtype=float)
                y = np.array([c["return"] for c in r["curve"]], dtype=float)
                # the last return seen at or before each top-sample count
                idx = np.searchsorted(x, grid, side="right") - 1
                ys.append(np.where(idx >= 0, y[np.maximum(idx, 0)], np.nan))
            ax.plot(grid, np.nanmean(ys, axis=0), label=variant)
        name = env_id.split("/")[1]
        ax.set(xlabel="top-level samples", ylabel="greedy return at the top", title=name)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"{name.lower()}.png")
        plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("results/cross_fidelity"))
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--chains", nargs="+", default=list(CHAINS), choices=list(CHAINS))
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--budget", type=int, default=None, help="samples per run (default per chain)")
    p.add_argument("--eval-every", type=int, default=100)
    p.add_argument("--eval-steps", type=int, default=None)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--quick", action="store_true", help="1 seed, 200 samples, GridNav only")
    p.add_argument("--summarise", action="store_true", help="only rebuild from runs.jsonl")
    args = p.parse_args(argv)
    log = args.out / "runs.jsonl"
    if args.summarise:
        runs = [json.loads(line) for line in log.read_text().splitlines() if line]
        summarise(runs, args.out)
        print((args.out / "summary.md").read_text())
        return
    if args.quick:
        args.seeds, args.budget, args.chains, args.eval_every = 1, 200, ["mf_gym/GridNav-v0"], 50
    args.out.mkdir(parents=True, exist_ok=True)
    tasks = [
        (env_id, v, s, args.budget or CHAINS[env_id][1], args.eval_every, args.eval_steps)
        for env_id in args.chains
        for s in range(args.seeds)
        for v in args.variants
    ]
    with Pool(args.workers) as pool:
        runs = []
        for r in pool.imap_unordered(run_one, tasks):
            runs.append(r)
            with log.open("a") as f:
                f.write(json.dumps(r) + "\n")
            print(
                f"{r['env']} {r['variant']:>10} seed {r['seed']}: top {r['top_to_conv']}, "
                f"cost {r['cost_to_conv']:.0f}, return {r['final_return']:.0f}, "
                f"{r['wall_s']:.0f} s",
                flush=True,
            )
    summarise(runs, args.out)
    print((args.out / "summary.md").read_text())


if __name__ == "__main__":
    main()
