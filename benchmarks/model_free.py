"""GPQ-MFRL benchmarks: time per step against data size, and reward against real samples.

Two parts (Suryan, Gondhalekar & Tokekar, arXiv 1712.06489, §5.2):

* ``step-time``: one level's GPQ step (absorb a transition, retrain all targets, value the 19
  actions of the next observation) at ``n`` samples, exact GP against 5/15/25 % inducing
  points, 7 laser beams. The first ``n`` samples are loaded in one block; the next
  ``--steps`` are timed one by one (median and mean).
* ``reward``: average cumulative reward against real (top-level) samples on LaserNav for
  GPQ-MFRL and for Direct, Frozen and Transferred with DQN and with GPQ inside, over seeds.

Writes ``step_time.csv``, ``reward.csv`` and ``reward.png`` (matplotlib) to ``--out``.

Example:
    python benchmarks/model_free.py --out results/model_free --quick
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small solves: threads only contend
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse
import csv
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.model_free import GPQ, GPQMFRL, LASERNAV_KERNEL, QFunctionGP
from mfrl_bench.trials import TopRewards

LASERNAV = "mf_gym/LaserNav-v0"


# ---------------------------------------------------------------------- step time
def _random_transitions(n: int, seed: int) -> dict[str, np.ndarray]:
    env = gym.make(LASERNAV)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out: dict[str, list[Any]] = {"obs": [], "a": [], "r": [], "next": [], "done": []}
    for _ in range(n):
        a = int(rng.integers(19))
        nxt, r, term, trunc, _ = env.step(a)
        for k, v in zip(out, (obs, a, r, nxt, term), strict=True):
            out[k].append(v)
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
    return {k: np.asarray(v) for k, v in out.items()}


def step_time(sizes: list[int], fractions: list[float | None], steps: int) -> list[dict[str, Any]]:
    """Seconds per GPQ step at each data size, per GP kind."""
    data = _random_transitions(max(sizes) + steps, seed=0)
    rows = []
    for frac in fractions:
        for n in sizes:
            kernel = LASERNAV_KERNEL
            q = QFunctionGP(7, 19, kernel, q_init=200.0, gamma=0.9, inducing_fraction=frac)
            t0 = time.perf_counter()
            q.add_batch(data["obs"][:n], data["a"][:n], data["r"][:n], data["next"][:n],
                        data["done"][:n])  # fmt: skip
            load = time.perf_counter() - t0
            times = []
            for j in range(n, n + steps):
                t = time.perf_counter()
                q.add(data["obs"][j], data["a"][j], data["r"][j], data["next"][j], data["done"][j])
                q.predict_all(data["next"][j])
                times.append(time.perf_counter() - t)
            gp_kind = "exact" if frac is None else f"sparse {round(frac * 100)}%"
            row = {
                "gp": gp_kind,
                "n": n,
                "ms_per_step": 1e3 * float(np.median(times)),
                # the mean, with whatever a step pays now and then (a new inducing point)
                "ms_mean": 1e3 * float(np.mean(times)),
                "load_s": load,
                "inducing": getattr(q.gp, "num_inducing", n),
            }
            print(row, flush=True)
            rows.append(row)
    return rows


# ---------------------------------------------------------------------- reward
def _gpq_mfrl(env: TopRewards, top: int, sim: int, seed: int) -> None:
    from stable_baselines3.common.callbacks import BaseCallback

    class Enough(BaseCallback):
        def _on_step(self) -> bool:
            return len(env.rewards) < top

    # counts all levels: allow many cheap samples per real one
    GPQMFRL(env, seed=seed).learn(top + 10 * sim, callback=Enough())


def _baseline(kind: str, learner: str) -> Callable[[TopRewards, int, int, int], None]:
    def run(env: TopRewards, top: int, sim: int, seed: int) -> None:
        from stable_baselines3 import DQN

        from mf_agents.baselines import Direct, Frozen, Transferred

        cls: Any = {"Direct": Direct, "Frozen": Frozen, "Transferred": Transferred}[kind]
        inner: Any = DQN if learner == "DQN" else GPQ
        kwargs: dict[str, Any] = {"seed": seed}
        if learner == "DQN":
            kwargs.update(learning_starts=50, buffer_size=20_000, exploration_fraction=0.3)
        if kind != "Direct":
            kwargs["sim_samples"] = sim
        cls(inner, env, **kwargs).learn(top)

    return run


def reward(top: int, sim: int, seeds: int) -> list[dict[str, Any]]:
    """Cumulative top-level reward per sample, per method and seed."""
    methods: dict[str, Callable[[TopRewards, int, int, int], None]] = {"GPQ-MFRL": _gpq_mfrl}
    for learner in ("DQN", "GPQ"):
        for kind in ("Direct", "Frozen", "Transferred"):
            methods[f"{kind}({learner})"] = _baseline(kind, learner)
    rows = []
    for name, run in methods.items():
        for seed in range(seeds):
            env = TopRewards(gym.make(LASERNAV))
            t = time.perf_counter()
            run(env, top, sim, seed)
            cum = np.cumsum(env.rewards[:top])
            print(f"{name} seed {seed}: {len(cum)} real samples, cumulative reward "
                  f"{cum[-1] if len(cum) else float('nan'):.0f}, {time.perf_counter() - t:.1f} s",
                  flush=True)  # fmt: skip
            rows += [
                {"method": name, "seed": seed, "sample": i + 1, "cumulative_reward": float(c)}
                for i, c in enumerate(cum)
            ]
    return rows


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Mean ± std of the cumulative reward against real samples, one line per method."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name in dict.fromkeys(r["method"] for r in rows):
        by_seed: dict[int, list[float]] = {}
        for r in rows:
            if r["method"] == name:
                by_seed.setdefault(r["seed"], []).append(r["cumulative_reward"])
        length = max(len(v) for v in by_seed.values())
        curves = np.full((len(by_seed), length), np.nan)
        for i, v in enumerate(by_seed.values()):
            curves[i, : len(v)] = v  # a run that reached fewer real samples stops early
        x = np.arange(1, length + 1)
        mean, std = np.nanmean(curves, axis=0), np.nanstd(curves, axis=0)
        ax.plot(x, mean, label=name)
        ax.fill_between(x, mean - std, mean + std, alpha=0.15)
    ax.set_xlabel("real (top-level) samples")
    ax.set_ylabel("cumulative reward")
    ax.set_title("LaserNav: cumulative reward against real samples")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _write(rows: list[dict[str, Any]], path: Path) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments and run the chosen parts."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/model_free"))
    parser.add_argument("--quick", action="store_true", help="small sizes (minutes)")
    parser.add_argument("--part", choices=["all", "step-time", "reward"], default="all")
    parser.add_argument("--seeds", type=int, default=None)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.part in ("all", "step-time"):
        sizes = [250, 500, 1000] if args.quick else [250, 500, 1000, 1500, 2000]
        fractions: list[float | None] = [None, 0.05, 0.15, 0.25]
        rows = step_time(sizes, fractions, steps=3 if args.quick else 5)
        _write(rows, args.out / "step_time.csv")
    if args.part in ("all", "reward"):
        seeds = args.seeds or (3 if args.quick else 5)
        top, sim = (150, 150) if args.quick else (500, 500)
        curves = reward(top, sim, seeds)
        _write(curves, args.out / "reward.csv")
        plot(curves, args.out / "reward.png")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
