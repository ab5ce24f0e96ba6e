"""Chains whose levels see the world differently (issue 28) against their same-space versions.

Three measurements, each a pair ``(mixed chain, same-space chain)``:

* ``cost``: CPU seconds of one cheap-level sample (level 0, random actions, through the chain,
  resets included; the median of ``--repeats`` runs of ``--steps`` samples);
* ``value``: GP-VI-MFRL with its defaults on GridNavTabular / GridNav: real (top-level) samples
  until its greedy policy first reaches the goal at the top, checked every ``--check`` samples,
  within ``--budget`` samples in all; 5 seeds;
* ``reward``: GPQ-MFRL with its defaults on LaserNav7Under180 / LaserNav180, ``--laser-budget``
  samples: samples per level and the greedy return at the top (pybullet, 180 beams), one
  episode of at most ``--horizon`` steps; 5 seeds.

Means with 95 % t-intervals over the seeds. CPU time is the process's (``time.process_time``),
one BLAS thread. Run at ``nice`` on a shared machine::

    nice -n 5 python benchmarks/mixed_spaces.py cost value reward --out results/mixed_spaces
"""

from __future__ import annotations

import argparse
import csv
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from threadpoolctl import threadpool_limits

import mf_gym  # noqa: F401  (registers the chains)

COST_PAIRS = (
    ("mf_gym/GridNavTabular-v0", "mf_gym/GridNav-v0"),
    ("mf_gym/LaserNav7Under180-v0", "mf_gym/LaserNav180-v0"),
    ("mf_gym/MountainCarMFCoarse-v0", "mf_gym/MountainCarMF-v0"),
)
T_975 = {2: 12.706, 3: 4.303, 4: 3.182, 5: 2.776, 6: 2.571, 8: 2.365, 10: 2.262}


def mean_ci(values: list[float]) -> tuple[float, float]:
    """Mean and half-width of the 95 % t-interval (NaN half-width for one value)."""
    x = np.asarray(values, dtype=np.float64)
    if len(x) < 2:
        return float(x.mean()), float("nan")
    half = T_975.get(len(x), 1.96) * float(x.std(ddof=1)) / np.sqrt(len(x))
    return float(x.mean()), half


def cheap_sample_seconds(chain_id: str, steps: int, repeats: int) -> float:
    """Median CPU seconds per level-0 sample with random actions."""
    env = gym.make(chain_id)
    env.action_space.seed(0)
    runs = []
    for r in range(repeats):
        env.reset(seed=r, options={"fidelity": 0})
        start = time.process_time()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset(options={"fidelity": 0})
        runs.append((time.process_time() - start) / steps)
    env.close()
    return float(np.median(runs))


def reaches_goal(model: Any, chain_id: str) -> bool:
    """Whether the greedy policy reaches GridNav's goal at the top in one episode."""
    env = gym.make(chain_id)
    top = env.unwrapped.n_fidelities - 1
    obs, _ = env.reset(seed=0, options={"fidelity": top})
    while True:
        obs, reward, done, cut, _ = env.step(int(model.predict(obs, deterministic=True)[0]))
        if done or cut:
            return bool(done) and float(reward) == 100.0


def samples_to_goal(chain_id: str, seed: int, budget: int, check: int) -> tuple[int, int, float]:
    """GP-VI-MFRL: top-level and total samples when the greedy policy first reaches the goal
    (``-1, -1`` within the budget), and the learner's CPU seconds."""
    from mf_agents import GPVIMFRL

    model = GPVIMFRL(gym.make(chain_id), seed=seed)
    cpu = 0.0
    while int(model.samples_per_fidelity.sum()) < budget:
        start = time.process_time()
        model.learn(check, reset_num_timesteps=False)
        cpu += time.process_time() - start
        if reaches_goal(model, chain_id):
            counts = model.samples_per_fidelity
            return int(counts[-1]), int(counts.sum()), cpu
    return -1, -1, cpu


def greedy_return(model: Any, chain_id: str, horizon: int, seed: int) -> float:
    env = gym.make(chain_id)
    top = env.unwrapped.n_fidelities - 1
    obs, _ = env.reset(seed=10_000 + seed, options={"fidelity": top})
    total = 0.0
    for _ in range(horizon):
        obs, reward, done, cut, _ = env.step(int(model.predict(obs, deterministic=True)[0]))
        total += float(reward)
        if done or cut:
            break
    env.close()
    return total


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("what", nargs="+", choices=["cost", "value", "reward"])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--steps", type=int, default=2000, help="cost: samples per run")
    p.add_argument("--repeats", type=int, default=3, help="cost: runs (median)")
    p.add_argument("--budget", type=int, default=1500, help="value: samples in all, at most")
    p.add_argument("--check", type=int, default=50, help="value: samples between checks")
    p.add_argument("--laser-budget", type=int, default=300, help="reward: samples in all")
    p.add_argument("--horizon", type=int, default=200, help="reward: steps of the greedy episode")
    p.add_argument("--out", type=Path, default=None, help="folder for the CSV files")
    args = p.parse_args()
    warnings.simplefilter("ignore")
    rows: dict[str, list[dict[str, Any]]] = {}
    with threadpool_limits(1):
        if "cost" in args.what:
            rows["cost"] = []
            for pair in COST_PAIRS:
                for chain_id in pair:
                    sec = cheap_sample_seconds(chain_id, args.steps, args.repeats)
                    rows["cost"].append({"chain": chain_id, "us_per_cheap_sample": sec * 1e6})
                    print(f"cost   {chain_id:32s} {sec * 1e6:9.1f} us per level-0 sample")
        if "value" in args.what:
            rows["value"] = []
            for chain_id in ("mf_gym/GridNavTabular-v0", "mf_gym/GridNav-v0"):
                tops, totals, cpus = [], [], []
                for seed in range(args.seeds):
                    top, total, cpu = samples_to_goal(chain_id, seed, args.budget, args.check)
                    rows["value"].append(
                        {"chain": chain_id, "seed": seed, "top": top, "total": total, "cpu": cpu}
                    )
                    print(
                        f"value  {chain_id:32s} seed {seed}: top {top}, total {total}, "
                        f"{cpu:.1f} s CPU"
                    )
                    tops.append(top)
                    totals.append(total)
                    cpus.append(cpu)
                (mt, ht), (ma, ha) = mean_ci(tops), mean_ci(totals)
                print(
                    f"value  {chain_id:32s} real samples to the goal {mt:.0f} ± {ht:.0f}, "
                    f"all samples {ma:.0f} ± {ha:.0f} (95 % t, {args.seeds} seeds)"
                )
        if "reward" in args.what:
            from mf_agents import GPQMFRL

            rows["reward"] = []
            for chain_id in ("mf_gym/LaserNav7Under180-v0", "mf_gym/LaserNav180-v0"):
                rets, cpus = [], []
                for seed in range(args.seeds):
                    start = time.process_time()
                    model = GPQMFRL(gym.make(chain_id), seed=seed).learn(args.laser_budget)
                    cpu = time.process_time() - start
                    ret = greedy_return(model, chain_id, args.horizon, seed)
                    counts = model.samples_per_fidelity.tolist()
                    rows["reward"].append(
                        {
                            "chain": chain_id,
                            "seed": seed,
                            "samples": counts,
                            "return": ret,
                            "cpu": cpu,
                        }
                    )
                    print(
                        f"reward {chain_id:32s} seed {seed}: samples {counts}, greedy return "
                        f"{ret:.1f}, {cpu:.1f} s CPU"
                    )
                    rets.append(ret)
                    cpus.append(cpu)
                (mr, hr), (mc, hc) = mean_ci(rets), mean_ci(cpus)
                print(
                    f"reward {chain_id:32s} greedy return at the top {mr:.1f} ± {hr:.1f}, "
                    f"learner CPU {mc:.1f} ± {hc:.1f} s (95 % t, {args.seeds} seeds)"
                )
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        for name, table in rows.items():
            with (args.out / f"{name}.csv").open("w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(table[0]))
                writer.writeheader()
                writer.writerows(table)


if __name__ == "__main__":
    main()
