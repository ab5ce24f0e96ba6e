"""MF-PPO against SB3's PPO with rl-baselines3-zoo's CartPole-v1 settings: real samples to 475.

The chain is ``gym.make("mf_gym/Solve-v0", task="CartPole", chain="mild")`` (the cheap level at
half the gravity, cost 1; the top CartPole-v1, cost 100). Every run is evaluated every
``budget / 40`` real samples with 10 deterministic episodes on a separate CartPole-v1 (not
counted; SB3's ``evaluate_policy``, the environment seeded 10 000 + seed once); it solves the
task at the first of 2 consecutive evaluations with a mean return ≥ 475 and stops there. A
run that never gets there within ``budget`` real samples is censored (it counts them all).

Learners (``--learners``):

* ``ppo``: SB3's PPO with the zoo's CartPole-v1 entry, read from the installed ``rl_zoo3``
  package's ``hyperparams/ppo.yml`` (``lin_x``: SB3's linear schedule from x to 0 over the
  budget), on the zoo's 8 copies of CartPole-v1 (``n_envs``) for its ``n_timesteps``.
* ``mfppo``: MF-PPO with the zoo's settings where they apply and its own defaults for the
  rest; one chain instead of 8 environments, so ``n_steps`` is 8 × 32 = 256 (the same samples
  per update); its schedules run over ``5 × budget`` samples at all levels (it stops at
  ``budget`` real samples).
* ``mfppo-nocv``: the same without the control variate (pretrain at the cheap level until the
  return settles, then PPO at the top: the transfer schedule).

Run: ``OMP_NUM_THREADS=1 nice -n 15 python benchmarks/mfppo_cartpole.py --seeds 0 1 2
--out /tmp/mfppo_cartpole`` (one run at a time; ``--jobs`` runs more in parallel); each run
appends one JSON line to ``OUT/runs.jsonl`` and is skipped when it is already there.
"""

from __future__ import annotations

import argparse
import ast
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

TARGET, HOLD, EVAL_EPISODES, EVALS_PER_BUDGET = 475.0, 2, 10, 40
LEARNERS = ("ppo", "mfppo", "mfppo-nocv")


def zoo_ppo() -> tuple[int, dict[str, Any]]:
    """``(n_timesteps, settings)`` of the zoo's PPO CartPole-v1 entry (schedules as callables;
    ``n_envs`` and ``policy`` kept for the caller)."""
    import importlib.resources

    import yaml

    text = (importlib.resources.files("rl_zoo3") / "hyperparams" / "ppo.yml").read_text()
    entry = dict(yaml.safe_load(text)["CartPole-v1"])
    out: dict[str, Any] = {}
    for key, value in entry.items():
        if isinstance(value, str) and value.startswith("lin_"):
            start = float(value[4:])
            out[key] = _Linear(start)
        else:
            out[key] = value
    return int(out.pop("n_timesteps")), out


class _Linear:
    """The zoo's ``lin_x``: ``x · progress_remaining`` (picklable)."""

    def __init__(self, start: float) -> None:
        self.start = start

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining

    def __repr__(self) -> str:
        return f"lin_{self.start}"


def tuning_factor(chain_seed: int) -> float:
    """The cheap level's gravity factor of tuning chain ``chain_seed``: uniform in [0.2, 0.9]
    from ``numpy.random.default_rng(chain_seed)``."""
    return float(np.random.default_rng(chain_seed).uniform(0.2, 0.9))


def make_chain(chain_seed: int | None, solve_chain: str = "mild") -> Any:
    """The benchmark's chain ``solve_chain`` (``chain_seed`` ``None``), or tuning chain
    ``chain_seed``: CartPole-v1 under a cheap level at `tuning_factor` of the gravity, costs
    (1, 100)."""
    import gymnasium as gym

    import mf_gym
    from mf_gym.shift import shifted_chain

    if chain_seed is None:
        return gym.make("mf_gym/Solve-v0", task="CartPole", chain=solve_chain)
    assert mf_gym
    gravity = 9.8 * tuning_factor(chain_seed)
    return shifted_chain("CartPole-v1", [{"gravity": gravity}, {}], costs=(1.0, 100.0))


def run(
    learner: str,
    seed: int,
    budget_scale: float = 1.0,
    chain_seed: int | None = None,
    overrides: dict[str, Any] | None = None,
    solve_chain: str = "mild",
) -> dict[str, Any]:
    """One run; returns its record."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    import mf_gym  # noqa: F401  (registers the chain)
    from mf_agents.deep.mfppo import MFPPO

    th.set_num_threads(1)
    n, zoo = zoo_ppo()
    budget = int(n * budget_scale)
    every = max(budget // EVALS_PER_BUDGET, 1)
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    eval_env = DummyVecEnv([lambda: gym.make("CartPole-v1")])
    eval_env.seed(10_000 + seed)
    curve: list[tuple[int, int, float]] = []  # (real, cheap, greedy return)
    state = {"next": every, "ok": 0, "solved": False}

    class Evaluate(BaseCallback):
        def __init__(self, real: Any, cheap: Any) -> None:
            super().__init__()
            self.real, self.cheap = real, cheap

        def _on_step(self) -> bool:
            real = self.real()
            if real >= state["next"]:
                state["next"] = (real // every + 1) * every
                mean, _ = evaluate_policy(
                    self.model, eval_env, n_eval_episodes=EVAL_EPISODES, deterministic=True
                )
                score = float(mean)
                curve.append((real, self.cheap(), score))
                state["ok"] = state["ok"] + 1 if score >= TARGET else 0
                if state["ok"] >= HOLD:
                    state["solved"] = True
                    return False
            return real < budget

    settings = {k: v for k, v in zoo.items() if k not in ("n_envs", "policy")}
    start_cpu, start_wall = time.process_time(), time.time()
    if learner == "ppo":
        env = make_vec_env("CartPole-v1", n_envs=int(zoo["n_envs"]), seed=seed)
        model: Any = PPO(zoo["policy"], env, seed=seed, device="cpu", **settings)
        cb = Evaluate(lambda: model.num_timesteps, lambda: 0)
        model.learn(budget, callback=cb)
        real, cheap = model.num_timesteps, 0
    else:
        chain_env = make_chain(chain_seed, solve_chain)
        settings["n_steps"] = int(zoo["n_steps"]) * int(zoo["n_envs"])
        settings.update(overrides or {})
        model = MFPPO(chain_env, seed=seed, control_variate=learner == "mfppo", **settings)
        chain = model.chain
        cb = Evaluate(
            lambda: int(chain.samples_per_fidelity[-1]), lambda: int(chain.samples_per_fidelity[0])
        )
        model.learn(5 * budget, callback=cb)
        real, cheap = int(chain.samples_per_fidelity[-1]), int(chain.samples_per_fidelity[0])
    solved_at = real
    if state["solved"]:
        solved_at = curve[-1][0]
    return {
        "learner": learner,
        "seed": seed,
        "solved": state["solved"],
        "real_samples_to_target": solved_at,
        "cheap_samples": curve[-1][1] if state["solved"] else cheap,
        "curve": curve,
        "cpu_s": time.process_time() - start_cpu,
        "wall_s": time.time() - start_wall,
        "budget": budget,
        "chain_seed": chain_seed,
        "solve_chain": solve_chain,
        "overrides": dict(overrides or {}),
        "settings": {k: repr(v) for k, v in settings.items()},
    }


def bootstrap_mean(values: list[float], n_boot: int = 10_000) -> tuple[float, float, float]:
    """Mean and 95 % percentile bootstrap interval over seeds."""
    v = np.asarray(values, dtype=np.float64)
    rng = np.random.default_rng(0)
    means = v[rng.integers(v.size, size=(n_boot, v.size))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(v.mean()), float(low), float(high)


def bootstrap_ratio(num: list[float], den: list[float], n_boot: int = 10_000) -> tuple[float, ...]:
    """Ratio of means, paired by seed, with a 95 % percentile bootstrap interval."""
    a, b = np.asarray(num, dtype=np.float64), np.asarray(den, dtype=np.float64)
    rng = np.random.default_rng(0)
    idx = rng.integers(a.size, size=(n_boot, a.size))
    ratios = a[idx].mean(axis=1) / b[idx].mean(axis=1)
    low, high = np.percentile(ratios, [2.5, 97.5])
    return float(a.mean() / b.mean()), float(low), float(high)


def _label(r: dict[str, Any]) -> str:
    extra = " ".join(f"{k}={v}" for k, v in sorted(r.get("overrides", {}).items()))
    return f"{r['learner']} {extra}".strip()


def summarise(records: list[dict[str, Any]]) -> str:
    """The table: per chain and learner (with its options), real samples to the target with a
    95 % CI, and the ratio to PPO's paired by (chain, seed)."""
    lines = [
        "| chain | learner | seeds | solved | real samples to 475 | 95% CI | cheap samples | "
        "CPU min per run | real / PPO's [95% CI] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    base = {
        (r.get("chain_seed"), r["seed"]): float(r["real_samples_to_target"])
        for r in records
        if r["learner"] == "ppo"
    }
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        c = r.get("chain_seed")
        solve = r.get("solve_chain", "mild") if r["learner"] != "ppo" else "mild"
        chain = (
            f"Solve CartPole {solve}" if c is None else f"tuning {c} (g x {tuning_factor(c):.3f})"
        )
        groups.setdefault((chain, _label(r)), []).append(r)
    for (chain, label), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["seed"])
        real = [float(r["real_samples_to_target"]) for r in rs]
        mean, low, high = bootstrap_mean(real)
        solved = sum(r["solved"] for r in rs)
        censored = "" if solved == len(rs) else " (censored: ≥)"
        common = [r for r in rs if (r.get("chain_seed"), r["seed"]) in base]
        ratio = "n/a"
        if not label.startswith("ppo") and common:
            q = bootstrap_ratio(
                [float(r["real_samples_to_target"]) for r in common],
                [base[(r.get("chain_seed"), r["seed"])] for r in common],
            )
            ratio = f"{q[0]:.2f} [{q[1]:.2f}, {q[2]:.2f}] ({len(common)} seeds paired)"
        cheap = np.mean([r["cheap_samples"] for r in rs])
        cpu = np.mean([r["cpu_s"] for r in rs]) / 60
        lines.append(
            f"| {chain} | {label} | {len(rs)} | {solved}/{len(rs)} | {mean:.0f}{censored} | "
            f"[{low:.0f}, {high:.0f}] | {cheap:.0f} | {cpu:.1f} | {ratio} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=LEARNERS)
    parser.add_argument("--out", type=Path, default=Path("results/mfppo_cartpole"))
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--budget-scale", type=float, default=1.0, help="of the zoo's budget")
    parser.add_argument(
        "--tune",
        type=int,
        nargs="+",
        default=None,
        metavar="CHAIN_SEED",
        help="run on the tuning chains of these seeds (see tuning_factor), not the benchmark's",
    )
    parser.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="MF-PPO options over its defaults (values read as Python literals)",
    )
    parser.add_argument(
        "--chain", default="mild", choices=("mild", "strong"), help="the solve chain (CartPole)"
    )
    args = parser.parse_args()
    overrides = {k: ast.literal_eval(v) for k, v in (item.split("=", 1) for item in args.set)}
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "runs.jsonl"
    done = [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []

    def key(name: str, seed: int, chain_seed: int | None, extra: dict[str, Any], solve: str) -> str:
        solve = "mild" if name == "ppo" or chain_seed is not None else solve
        return json.dumps([name, seed, chain_seed, sorted(extra.items()), solve])

    have = {
        key(
            r["learner"],
            r["seed"],
            r.get("chain_seed"),
            r.get("overrides", {}),
            r.get("solve_chain", "mild"),
        )
        for r in done
    }
    chains = args.tune or [None]
    todo = [
        (name, s, c)
        for c in chains
        for s in args.seeds
        for name in args.learners
        if key(name, s, c, overrides if name != "ppo" else {}, args.chain) not in have
    ]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [
            pool.submit(
                run,
                name,
                s,
                args.budget_scale,
                c,
                overrides if name != "ppo" else {},
                args.chain,
            )
            for name, s, c in todo
        ]
        for future in futures:
            record = future.result()
            done.append(record)
            with path.open("a") as f:
                f.write(json.dumps(record) + "\n")
            print(
                record["learner"],
                record["seed"],
                record["solved"],
                record["real_samples_to_target"],
                record["cheap_samples"],
                f"{record['cpu_s'] / 60:.1f} CPU min",
                flush=True,
            )
    table = summarise(done)
    (args.out / "summary.md").write_text(table + "\n")
    print(table)


if __name__ == "__main__":
    main()
