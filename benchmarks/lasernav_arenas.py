"""LaserNav's arenas: steps per second per level, and whether they separate floor and ceiling.

For each arena (``mf_gym/LaserNav-v0``, cluttered, and ``mf_gym/LaserNavOpen-v0``, the open
four-box arena of earlier releases):

* the steps per second of each level (random actions, ``--seconds`` per level, one process);
* the reward per step and the collisions of a random policy and of the scripted obstacle
  avoider (``mf_agents.baselines.RandomPolicy`` and ``ObstacleAvoider``, the floor and ceiling
  rows of ``mfrl reproduce reward``) at the top level, ``--seeds`` seeds of ``--steps`` steps
  each (an episode ends at a collision or after 500 steps and the next starts at the centre).

Writes ``arenas.csv`` to ``--out`` and prints a table.

Example:
    python benchmarks/lasernav_arenas.py --out results/lasernav_arenas
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import csv
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.baselines import ObstacleAvoider, PinnedFidelity, RandomPolicy

CHAINS = ("mf_gym/LaserNav-v0", "mf_gym/LaserNavOpen-v0")


def steps_per_second(env_id: str, level: int, seconds: float) -> float:
    """Random-action steps per second of one level of the chain."""
    env = PinnedFidelity(gym.make(env_id), level)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(int(rng.integers(19)))
        n += 1
        if terminated or truncated:
            env.reset()
    rate = n / (time.perf_counter() - start)
    env.close()
    return rate


def policy_reward(env_id: str, cls: type, seed: int, steps: int) -> tuple[float, int]:
    """Reward per step and collisions of a scripted policy at the top level."""
    env = PinnedFidelity(gym.make(env_id), 2)
    policy = cls(env=PinnedFidelity(gym.make(env_id), 2), seed=seed)
    obs, _ = env.reset(seed=seed)
    total, collisions = 0.0, 0
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(int(policy.predict(obs)[0]))
        total += float(reward)
        if terminated or truncated:
            collisions += int(terminated)
            obs, _ = env.reset()
    env.close()
    return total / steps, collisions


def main(argv: list[str] | None = None) -> None:
    """Measure every arena; write ``arenas.csv``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/lasernav_arenas"))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args(argv)
    rows = []
    for env_id in CHAINS:
        rates = [steps_per_second(env_id, k, args.seconds) for k in range(3)]
        row: dict[str, object] = {"chain": env_id}
        row.update({f"level {k} steps/s": round(r) for k, r in enumerate(rates)})
        for name, cls in (("random", RandomPolicy), ("avoider", ObstacleAvoider)):
            runs = [policy_reward(env_id, cls, s, args.steps) for s in range(args.seeds)]
            per = [r for r, _ in runs]
            hits = sum(c for _, c in runs)
            row[f"{name} reward/step"] = f"{np.mean(per):.2f} ± {np.std(per):.2f}"
            row[f"{name} steps per collision"] = (
                f"{args.seeds * args.steps / hits:.0f}" if hits else "none"
            )
        rows.append(row)
        print(" | ".join(f"{k}: {v}" for k, v in row.items()), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "arenas.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()
