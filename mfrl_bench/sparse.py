"""The ``sparse`` experiment: GPQ-MFRL with sparse GPs against the full GP on LaserNav180.

As in the paper (Suryan, Gondhalekar & Tokekar, arXiv 1712.06489, §5.2, the sparse-GP figures):
GPQ-MFRL on the 180-beam laser chain with each level's Q̂ a sparse GP whose inducing budget is
5, 15 or 25 % of the level's data, or the exact ("full") GP, the hyperparameters refitted every
10 samples at a level. Two measures against samples: the cumulative reward in the *middle*
level against the middle level's own samples (the paper's reward figure), and the wall-clock of
the run (the paper's running-time figure) against all samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.grid import Row, trial_grid
from mfrl_bench.plotting import (
    save,
    shaded_ragged,
    subplots,
    write_csv,
    write_summary,
)
from mfrl_bench.spec import Experiment, Trial
from mfrl_bench.tables import Result, by_label, fmt, mean_std

__all__ = ["EXPERIMENTS", "FRACTIONS", "LASERNAV180", "MIDDLE", "REFIT_EVERY"]

LASERNAV180 = "mf_gym/LaserNav180-v0"
#: Inducing budgets (fractions of a level's data) and ``None`` for the full GP.
FRACTIONS: tuple[float | None, ...] = (0.05, 0.15, 0.25, None)
#: Samples at a level between two refits of its hyperparameters (the paper's 10).
REFIT_EVERY = 10
#: The level whose reward the paper plots: the middle of the three.
MIDDLE = 1
#: Samples over all levels, top-level samples, samples between evaluations; ``smoke`` and full.
#: The full budget is what 20 trials fit in about 10 CPU minutes on the shared two-core
#: machine: the full GP refits on all of a level's data every 10 samples (O(n³) each), 300
#: samples of it took 15 s CPU with the refits, the 5 % sparse GP 5 s.
BUDGET = {True: (300, 20, 100), False: (600, 100, 200)}
#: Bootstrap resamples of the seed-level differences.
BOOTSTRAP = 2000


def label_of(fraction: float | None) -> str:
    """A trial's label: ``"sparse 5%"`` … or ``"full GP"``."""
    return "full GP" if fraction is None else f"sparse {round(100 * fraction)}%"


def _trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    total, top, every = BUDGET[smoke]
    settings = {"top_steps": top, "eval_every": every, "eval_max_steps": 30 if smoke else 50}
    rows = [
        Row(
            "gpq-mfrl",
            LASERNAV180,
            total,
            label_of(f),
            {
                "inducing_fraction": f,
                "refresh_every": REFIT_EVERY,
                "hyperparameters": "online",
                "fit_every": REFIT_EVERY,
            },
            settings,
        )
        for f in FRACTIONS
    ]
    return trial_grid("sparse", rows, seeds)


def middle_rewards(result: Result) -> np.ndarray:
    """The reward of every middle-level sample of a run, in order."""
    levels = result.get("level_rewards") or []
    if len(levels) <= MIDDLE:
        return np.zeros(0)
    return np.asarray(levels[MIDDLE], dtype=np.float64)


def _top(result: Result) -> int:
    return int(np.asarray(result["samples_per_fidelity"])[-1])


def _wall_at(result: Result, step: int) -> float | None:
    """The run's wall-clock at the evaluation after ``step`` samples (``None`` if it stopped
    before)."""
    curve = result["curve"]
    for s, w in zip(curve["step"], curve["wall"], strict=True):
        if int(s) == step:
            return float(w)
    return None


def _bootstrap_diff(a: Sequence[float], b: Sequence[float], seed: int = 0) -> tuple[float, ...]:
    """Mean of ``b`` minus mean of ``a`` with a 95 % bootstrap interval (seeds resampled)."""
    a_, b_ = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if not (len(a_) and len(b_)):
        return (float("nan"),) * 3
    rng = np.random.default_rng(seed)
    diffs = [
        rng.choice(b_, len(b_)).mean() - rng.choice(a_, len(a_)).mean() for _ in range(BOOTSTRAP)
    ]
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return float(b_.mean() - a_.mean()), float(lo), float(hi)


def _gain_line(name: str, diff: tuple[float, ...], at: int) -> str:
    d, lo, hi = diff
    if not np.isfinite(d):
        return f"{name}: no middle-level samples to compare."
    clear = lo > 0 or hi < 0
    word = "a clear difference" if clear else "no clear difference (the 95 % interval spans 0)"
    return (
        f"{name}: {fmt(d, 1)} in cumulative middle-level reward over the first {at} middle "
        f"samples, 95 % bootstrap interval [{fmt(lo, 1)}, {fmt(hi, 1)}]: {word}."
    )


def _analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    fig, axes = subplots(2, width=4.4)
    reward_rows: list[dict[str, Any]] = []
    wall_rows: list[dict[str, Any]] = []
    lengths = [len(middle_rewards(r)) for r in results]
    at = min([n for n in lengths if n], default=0)
    table: list[dict[str, str]] = []
    cum_at: dict[str, list[float]] = {}
    for k, (label, rs) in enumerate(groups.items()):
        colour = f"C{k}"
        cums = [np.cumsum(middle_rewards(r)) for r in rs]
        shaded_ragged(axes[0, 0], cums, label, color=colour)
        for j, r in enumerate(rs):  # every run: its evaluations are few and runs stop early
            axes[0, 1].plot(
                r["curve"]["step"], r["curve"]["wall"], color=colour, marker="o", ms=2.5,
                lw=0.8, alpha=0.7, label=f"{label} (n={len(rs)})" if j == 0 else None,
            )  # fmt: skip
        for r, c in zip(rs, cums, strict=True):
            every = max(1, len(c) // 200)
            reward_rows += [
                {
                    "gp": label,
                    "seed": r["trial"]["seed"],
                    "middle_samples": i + 1,
                    "cumulative_reward": float(c[i]),
                }
                for i in range(0, len(c), every)
            ]
            curve = r["curve"]
            wall_rows += [
                {
                    "gp": label,
                    "seed": r["trial"]["seed"],
                    "samples": int(s),
                    "samples_per_level": " ".join(map(str, np.asarray(sl).tolist())),
                    "wall_s": float(w),
                }
                for s, sl, w in zip(curve["step"], curve["samples"], curve["wall"], strict=True)
            ]
        cum_at[label] = [float(c[at - 1]) for c in cums if at and len(c) >= at]
        row = {
            "GP": label,
            "runs reaching the middle level": f"{sum(len(c) > 0 for c in cums)}/{len(rs)}",
            "runs reaching the top": f"{sum(_top(r) > 0 for r in rs)}/{len(rs)}",
            "middle-level samples": mean_std([len(c) for c in cums], 0),
            f"cumulative middle reward, first {at} middle samples": (
                mean_std(cum_at[label], 1) if cum_at[label] else "nan"
            ),
            "samples": mean_std([int(np.sum(r["samples_per_fidelity"])) for r in rs], 0),
            "wall-clock (s)": mean_std([float(r["wall_time"]) for r in rs], 1),
        }
        for step in sorted({int(x) for r in rs for x in r["curve"]["step"] if int(x) > 0}):
            walls = [_wall_at(r, step) for r in rs]
            got = [w for w in walls if w is not None]
            if len(got) > 1 or len(rs) == 1:
                note = "" if len(got) == len(rs) else f" ({len(got)} runs)"
                row[f"wall-clock at {step} samples (s)"] = mean_std(got, 1) + note
        table.append(row)
    # runs that stop early evaluate at different steps: every row gets every column
    columns = list(dict.fromkeys(key for row in table for key in row))
    table = [{key: row.get(key, "—") for key in columns} for row in table]
    axes[0, 0].set_xlabel("middle-level samples")
    axes[0, 0].set_ylabel("cumulative reward in the middle level")
    axes[0, 1].set_xlabel("samples, all levels")
    axes[0, 1].set_ylabel("wall-clock of the run (s)")
    if axes[0, 1].get_legend_handles_labels()[0]:
        axes[0, 1].legend(fontsize=7)
    fig.suptitle("LaserNav180, GPQ-MFRL: sparse GPs against the full GP")
    save(fig, out / "sparse.png")
    # with the header even when no run reached the middle level
    write_csv(
        out / "sparse.csv", reward_rows, ["gp", "seed", "middle_samples", "cumulative_reward"]
    )
    write_csv(
        out / "sparse_wall.csv", wall_rows, ["gp", "seed", "samples", "samples_per_level", "wall_s"]
    )
    notes = [
        "GPQ-MFRL on LaserNav180 with sparse GPs (inducing budget 5 / 15 / 25 % of a level's "
        "data; an input becomes an inducing point while under budget and poorly covered) and "
        f"the full GP; hyperparameters refitted every {REFIT_EVERY} samples at a level "
        "(`hyperparameters='online'`). Left: cumulative reward in the middle level against its "
        "own samples (the paper's measure), compared over the first middle samples every run "
        "took. Right: the run's wall-clock against samples (GP updates, refits and queries, "
        "the simulators and the greedy evaluations).",
    ]
    stuck = [label for label, rs in groups.items() if not any(len(middle_rewards(r)) for r in rs)]
    if stuck:
        notes.append(
            f"{', '.join(stuck)}: no run left the lowest level within {BUDGET[False][0]} "
            "samples (the window's sum of posterior stds never fell to σ_th^sum), so the "
            "paper's middle-level comparison cannot be made for them."
        )
    labels = [label_of(f) for f in FRACTIONS]
    if all(lb in cum_at for lb in labels[:3]):
        notes.append(
            _gain_line("5 % → 15 %", _bootstrap_diff(cum_at[labels[0]], cum_at[labels[1]]), at)
        )
        notes.append(
            _gain_line("15 % → 25 %", _bootstrap_diff(cum_at[labels[1]], cum_at[labels[2]]), at)
        )
        notes.append("The paper finds a clear gain from 5 % to 15 % and little from 15 % to 25 %.")
    return write_summary(
        out,
        "sparse: inducing points vs the full GP (LaserNav180)",
        table,
        notes,
        ["sparse.png"],
        ["sparse.csv", "sparse_wall.csv"],
    )


#: The experiments of this module, in ``mfrl list`` order.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "sparse",
        "middle-level reward and wall-clock for 5/15/25% inducing points and the full GP, "
        "hyperparameters refitted every 10 samples (GPQ-MFRL, LaserNav180)",
        _trials,
        _analyse,
        5,
    ),
)


def fixed_kernel_runs(seeds: Sequence[int], samples: int = 600) -> list[dict[str, Any]]:
    """GPQ-MFRL on LaserNav180 with every GP of `FRACTIONS` and the learner's own default
    kernel (the reach derived from its first 200 samples, no refits): the samples each run took
    per level and its CPU time. The experiment's trials refit every 10 samples as the paper
    does; this is the same comparison without the refits.

    Args:
        seeds: The seeds.
        samples: Samples over all levels per run.
    """
    import time

    import gymnasium as gym

    from mf_agents.model_free import GPQMFRL

    rows = []
    for fraction in FRACTIONS:
        for seed in seeds:
            start = time.process_time()
            model = GPQMFRL(gym.make(LASERNAV180), inducing_fraction=fraction, seed=seed)
            model.learn(samples)
            up = next((e.step for e in model.switch_history if e.to_level > e.from_level), None)
            rows.append(
                {
                    "gp": label_of(fraction),
                    "seed": seed,
                    "samples_per_level": model.samples_per_fidelity.tolist(),
                    "first_switch_up": up,
                    "cpu_s": round(time.process_time() - start, 1),
                }
            )
    return rows


if __name__ == "__main__":  # python -m mfrl_bench.sparse [seeds] [samples]
    import sys

    n_seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    budget = int(sys.argv[2]) if len(sys.argv) > 2 else 600
    for row in fixed_kernel_runs(range(n_seeds), budget):
        print(row, flush=True)
