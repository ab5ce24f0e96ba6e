"""Fidelity gaps of the suite's chains: how well a policy trained at each level does at the top.

For each chain of `mf_gym.suite.SUITE` named on the command line, an SB3 learner (PPO for
discrete actions, SAC for continuous ones, default settings) is trained at every level alone for
``--steps`` samples, then its deterministic policy is evaluated for ``--episodes`` episodes at its
own level and at the top level. The gap of a level is the top-level return of the top-trained
policy minus that of the level-trained one. Writes ``gaps.csv``, ``gaps.png`` and ``gaps.md``
(the table) under ``--out``.

    python benchmarks/suite_gaps.py CartPoleMF --steps 40000 --out docs/img/suite
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from mf_gym.suite import SUITE, make_suite_chain


def evaluate(model: Any, env: Any, episodes: int, seed: int) -> float:
    """Mean undiscounted return of the deterministic policy over ``episodes`` episodes."""
    returns = []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        total, done = 0.0, False
        while not done:
            obs, r, terminated, truncated, _ = env.step(model.predict(obs, deterministic=True)[0])
            total += float(r)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def measure(name: str, steps: int, episodes: int, seed: int) -> list[dict[str, Any]]:
    """One row per level of chain ``name``: return at its own level and at the top."""
    from stable_baselines3 import PPO, SAC

    chain = make_suite_chain(name)
    algo = PPO if isinstance(chain.action_space, spaces.Discrete) else SAC
    top = make_suite_chain(name).envs[-1]
    rows = []
    for k, level in enumerate(chain.envs):
        start = time.perf_counter()
        model = algo("MlpPolicy", level, seed=seed, verbose=0).learn(steps)
        rows.append(
            {
                "chain": name,
                "level": k,
                "algorithm": algo.__name__,
                "steps": steps,
                "return_at_own_level": round(evaluate(model, level, episodes, 1000), 2),
                "return_at_top": round(evaluate(model, top, episodes, 1000), 2),
                "train_seconds": round(time.perf_counter() - start, 1),
            }
        )
        print(rows[-1], flush=True)
    best = rows[-1]["return_at_top"]
    for row in rows:
        row["gap_to_top_trained"] = round(best - row["return_at_top"], 2)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("chains", nargs="*", default=list(SUITE), help="suite names")
    parser.add_argument("--steps", type=int, default=40_000)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/suite_gaps"))
    args = parser.parse_args()
    rows = [r for name in args.chains for r in measure(name, args.steps, args.episodes, args.seed)]
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "gaps.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    header = "| " + " | ".join(rows[0]) + " |\n|" + "---|" * len(rows[0]) + "\n"
    body = "".join("| " + " | ".join(str(v) for v in r.values()) + " |\n" for r in rows)
    command = f"python benchmarks/suite_gaps.py {' '.join(args.chains)} --steps {args.steps}"
    (args.out / "gaps.md").write_text(f"`{command}`:\n\n{header}{body}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(rows), 3.2))
    labels = [f"{r['chain']}\nlevel {r['level']}" for r in rows]
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [r["return_at_own_level"] for r in rows], 0.4, label="at its own level")
    ax.bar(x + 0.2, [r["return_at_top"] for r in rows], 0.4, label="at the top level")
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel(f"return after {args.steps} training samples")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "gaps.png", dpi=120)
    print(f"wrote gaps.csv, gaps.md and gaps.png under {args.out}")


if __name__ == "__main__":
    main()
