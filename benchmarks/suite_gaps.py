"""Fidelity gaps of the suite's chains: how well a policy trained at each level does at the top.

For each chain of `mf_gym.suite.SUITE` named on the command line, an SB3 learner (see
`GAP_BUDGETS`: PPO for the discrete chains and the MuJoCo ones, SAC for Pendulum, with SB3's
default settings) is trained at every level alone for a fixed number of samples, then its
deterministic policy is evaluated for ``--episodes`` episodes at its own level and at the top
level; the top-trained policy is also evaluated at every lower level. Two numbers say how wrong
the cheap level is: what its policy loses by moving to the top (``lost_at_top``: its return at
its own level minus at the top), and the *gap*, the top-level return of the top-trained policy
minus that of the level-trained one (negative where the cheap level's policy does better at the
top than a policy trained there with the same budget: the cheap level is useful).

Levels that two chains share (the same environment and shift, e.g. the unchanged top) are
trained once, and trained policies are kept under ``--cache``, so a rerun or a second chain of
the same environment evaluates them again without training. Rows of ``gaps.csv`` under
``--out`` for chains not named are kept: measure chains one command at a time.

``--candidates`` sizes a shift before training at it: the top-trained policy is evaluated at
each candidate level (a JSON list of shifts) and the returns are written to
``candidates_<chain>.csv``; a shift under which the top's policy loses much of its return is
one whose own policy is likely wrong at the top.

    python benchmarks/suite_gaps.py CartPoleMF CartPoleMF3 --out docs/img/suite
    python benchmarks/suite_gaps.py CartPoleMF --candidates '[{"length": 1.5}]'
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from mf_gym.shift import Shift, ShiftedLevel
from mf_gym.suite import SUITE

#: Learner and samples per level, by the environment a chain is made from: what one busy CPU
#: core trains in about a minute per level (PPO about 1000 samples/s, SAC about 90).
GAP_BUDGETS: dict[str, tuple[str, int]] = {
    "CartPole-v1": ("PPO", 30_000),
    "MountainCar-v0": ("PPO", 40_000),
    "Acrobot-v1": ("PPO", 40_000),
    "Pendulum-v1": ("SAC", 6_000),
    "LunarLander-v3": ("PPO", 60_000),
    "HalfCheetah-v5": ("PPO", 50_000),
    "Hopper-v5": ("PPO", 50_000),
}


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


def _spec_key(env_id: str, spec: dict[str, Any], algo: str, steps: int, seed: int) -> str:
    text = json.dumps([env_id, spec, algo, steps, seed], sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def trained(
    env_id: str, spec: dict[str, Any], algo: str, steps: int, seed: int, cache: Path
) -> tuple[Any, float]:
    """The policy trained at the level ``spec`` of ``env_id`` (from ``cache`` when there), and
    the seconds its training took (0 when cached)."""
    from stable_baselines3 import PPO, SAC

    cls: Any = {"PPO": PPO, "SAC": SAC}[algo]
    level = ShiftedLevel(env_id, spec)
    path = cache / f"{env_id}-{_spec_key(env_id, spec, algo, steps, seed)}.zip"
    if path.exists():
        return cls.load(path, env=level), 0.0
    start = time.perf_counter()
    model = cls("MlpPolicy", level, seed=seed, verbose=0).learn(steps, progress_bar=True)
    seconds = time.perf_counter() - start
    cache.mkdir(parents=True, exist_ok=True)
    model.save(path)
    return model, seconds


def measure(
    name: str, steps: int | None, episodes: int, seed: int, cache: Path
) -> list[dict[str, Any]]:
    """One row per level of chain ``name``: return at its own level and at the top."""
    entry = SUITE[name]
    algo, default_steps = GAP_BUDGETS[entry.env_id]
    steps = steps or default_steps
    top_spec = entry.levels[-1]
    top = ShiftedLevel(entry.env_id, top_spec)
    top_model, _ = trained(entry.env_id, top_spec, algo, steps, seed, cache)
    rows: list[dict[str, Any]] = []
    for k, spec in enumerate(entry.levels):
        model, seconds = trained(entry.env_id, spec, algo, steps, seed, cache)
        level = ShiftedLevel(entry.env_id, spec)
        rows.append(
            {
                "chain": name,
                "level": k,
                "algorithm": algo,
                "steps": steps,
                "return_at_own_level": round(evaluate(model, level, episodes, 1000), 2),
                "return_at_top": round(evaluate(model, top, episodes, 1000), 2),
                "top_trained_at_this_level": round(evaluate(top_model, level, episodes, 1000), 2),
                "train_seconds": round(seconds, 1),
            }
        )
        print(rows[-1], flush=True)
    best = float(rows[-1]["return_at_top"])
    for row in rows:
        row["gap_to_top_trained"] = round(best - float(row["return_at_top"]), 2)
    return rows


def candidates(
    name: str, specs: list[dict[str, Any]], steps: int | None, episodes: int, seed: int, cache: Path
) -> list[dict[str, Any]]:
    """The top-trained policy's return at each candidate level of chain ``name``'s env."""
    entry = SUITE[name]
    algo, default_steps = GAP_BUDGETS[entry.env_id]
    model, _ = trained(entry.env_id, entry.levels[-1], algo, steps or default_steps, seed, cache)
    rows = []
    for spec in [entry.levels[-1], *specs]:
        Shift.of(spec)  # refuse a bad one before evaluating
        level = ShiftedLevel(entry.env_id, spec)
        rows.append(
            {
                "chain": name,
                "candidate": json.dumps(spec),
                "top_trained_return": round(evaluate(model, level, episodes, 1000), 2),
            }
        )
        print(rows[-1], flush=True)
    return rows


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _read_rows(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def write_outputs(out: Path, rows: list[dict[str, Any]], episodes: int) -> None:
    """``gaps.csv``, ``gaps.md`` (the table and the command of each chain) and ``gaps.png``."""
    for row in rows:  # what the level's own policy loses by moving to the top
        row["lost_at_top"] = round(
            float(row["return_at_own_level"]) - float(row["return_at_top"]), 2
        )
    _write_csv(out / "gaps.csv", rows)
    keys = [
        "chain",
        "level",
        "algorithm",
        "steps",
        "return_at_own_level",
        "return_at_top",
        "lost_at_top",
        "top_trained_at_this_level",
        "gap_to_top_trained",
        "train_seconds",
    ]
    header = "| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n"
    body = "".join("| " + " | ".join(str(r.get(k, "")) for k in keys) + " |\n" for r in rows)
    chains = list(dict.fromkeys(r["chain"] for r in rows))
    commands = "".join(
        f"- `python benchmarks/suite_gaps.py {c} --episodes {episodes} --out docs/img/suite`\n"
        for c in chains
    )
    (out / "gaps.md").write_text(f"{header}{body}\nEach chain's rows come from:\n\n{commands}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(chains), figsize=(1.6 + 1.5 * len(chains), 2.8), squeeze=False)
    for ax, chain in zip(axes[0], chains, strict=True):
        mine = [r for r in rows if r["chain"] == chain]
        x = np.arange(len(mine))
        own = [float(r["return_at_own_level"]) for r in mine]
        at_top = [float(r["return_at_top"]) for r in mine]
        ax.bar(x - 0.2, own, 0.4, label="at its own level")
        ax.bar(x + 0.2, at_top, 0.4, label="at the top level")
        ax.set_xticks(x, [f"L{r['level']}" for r in mine], fontsize=7)
        ax.set_title(chain, fontsize=7)
        ax.tick_params(labelsize=6)
    axes[0, 0].set_ylabel("return of the policy trained at level", fontsize=7)
    axes[0, 0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "gaps.png", dpi=90)
    print(f"wrote gaps.csv, gaps.md and gaps.png under {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("chains", nargs="*", default=list(SUITE), help="suite names")
    parser.add_argument("--steps", type=int, default=None, help="default: GAP_BUDGETS")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/suite_gaps"))
    parser.add_argument("--cache", type=Path, default=Path("results/suite_gaps/models"))
    parser.add_argument("--candidates", type=str, default=None, help="JSON list of shifts")
    args = parser.parse_args()
    unknown = [c for c in args.chains if c not in SUITE]
    if unknown:
        parser.error(f"unknown chains {unknown}; the suite has: {', '.join(SUITE)}")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.candidates is not None:
        specs = json.loads(args.candidates)
        for name in args.chains:
            found = candidates(name, specs, args.steps, args.episodes, args.seed, args.cache)
            _write_csv(args.out / f"candidates_{name}.csv", found)
        return
    new = [
        r
        for name in args.chains
        for r in measure(name, args.steps, args.episodes, args.seed, args.cache)
    ]
    kept = [r for r in _read_rows(args.out / "gaps.csv") if r["chain"] not in args.chains]
    order = {name: i for i, name in enumerate(SUITE)}
    rows = sorted([*kept, *new], key=lambda r: (order.get(r["chain"], 99), int(r["level"])))
    write_outputs(args.out, rows, args.episodes)


if __name__ == "__main__":
    main()
