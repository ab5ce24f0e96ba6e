"""The model-free experiments: reward, value-change and sparse (LaserNav).

They run on the paper's 3-level laser chain (``mf_gym/LaserNav-v0``, 7 beams;
``LaserNav180-v0`` for ``sparse``). ``vi-vs-q`` lives in :mod:`mf_agents.experiments.vi_vs_q`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mf_agents.experiments.plotting import on_grid, save, shaded, subplots, write_csv, write_summary
from mf_agents.experiments.tables import (
    Result,
    by_label,
    convergence_note,
    convergence_rows,
    markdown_table,
    mean_std,
    ratio_rows,
)
from mf_agents.experiments.trials import Experiment, Trial

__all__ = ["EXPERIMENTS"]

LASERNAV = "mf_gym/LaserNav-v0"
LASERNAV180 = "mf_gym/LaserNav180-v0"

#: The paper's headline for the model-free learner (Suryan et al., abstract).
PAPER_MODEL_FREE = "up to 60% fewer real samples than the baselines"


def _reward_figure(
    groups: dict[str, list[Result]], out: Path, name: str, title: str
) -> list[dict[str, Any]]:
    """Cumulative reward of the real samples and the greedy return, against real samples."""
    fig, axes = subplots(2, width=4.2)
    csv_rows: list[dict[str, Any]] = []
    for label, rs in groups.items():
        cums = [np.cumsum(r["top_rewards"]) for r in rs]
        length = max(len(c) for c in cums)
        runs = np.full((len(rs), length), np.nan)
        for i, c in enumerate(cums):
            runs[i, : len(c)] = c
        shaded(axes[0, 0], np.arange(1, length + 1), runs, label)
        x, g = on_grid(
            [np.asarray(r["curve"]["top"]) for r in rs],
            [np.asarray(r["curve"]["greedy_return"]) for r in rs],
        )
        shaded(axes[0, 1], x, g, label)
        for r, c in zip(rs, cums, strict=True):
            every = max(1, len(c) // 200)
            csv_rows += [
                {
                    "learner": label,
                    "seed": r["trial"]["seed"],
                    "real_samples": i + 1,
                    "cumulative_reward": float(c[i]),
                }
                for i in range(0, len(c), every)
            ]
    axes[0, 0].set_ylabel("cumulative reward of the real samples")
    axes[0, 1].set_ylabel("greedy return at the top")
    for ax in axes[0]:
        ax.set_xlabel("real (top-level) samples")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title)
    save(fig, out / f"{name}.png")
    header = ["learner", "seed", "real_samples", "cumulative_reward"]
    write_csv(out / f"{name}.csv", csv_rows, header)
    return csv_rows


def _cum_rows(groups: dict[str, list[Result]], at: int) -> list[dict[str, str]]:
    rows = []
    for label, rs in groups.items():
        cum = [float(np.sum(r["top_rewards"][:at])) for r in rs]
        n = [len(r["top_rewards"]) for r in rs]
        per = [float(np.mean(r["top_rewards"])) for r in rs if len(r["top_rewards"])]
        rows.append(
            {
                "learner": label,
                "real samples": mean_std(n, 0),
                f"cumulative reward, first {at} real samples": mean_std(cum, 0),
                "mean reward per real sample": mean_std(per, 1) if per else "nan",
                "wall-clock (s)": mean_std([r["wall_time"] for r in rs], 1),
            }
        )
    return rows


# ---------------------------------------------------------------------- reward
REWARD_LEARNERS = ("gpq-mfrl", "direct", "frozen", "transferred")


def _reward_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    top, total, sim = (40, 200, 40) if smoke else (600, 4000, 300)
    every, cap = (20, 30) if smoke else (50, 200)
    trials = []
    for learner in REWARD_LEARNERS:
        for s in seeds:
            mf = learner == "gpq-mfrl"
            params = {} if learner in ("gpq-mfrl", "direct") else {"sim_samples": sim}
            trials.append(
                Trial(
                    "reward",
                    learner,
                    LASERNAV,
                    total if mf else top,
                    s,
                    params=params,
                    top_steps=top if mf else None,
                    eval_every=every,
                    eval_max_steps=cap,
                )
            )
    return trials


def _reward_analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    _reward_figure(groups, out, "reward", "LaserNav: GPQ-MFRL against the baselines (GPQ inside)")
    rows, means = convergence_rows(groups)
    top = min(len(r["top_rewards"]) for r in results)
    pairs = [("gpq-mfrl", b) for b in ("direct", "frozen", "transferred")]
    ratios = ratio_rows(means, pairs, PAPER_MODEL_FREE)
    write_csv(out / "ratios.csv", ratios)
    write_csv(out / "cumulative.csv", _cum_rows(groups, top))
    notes = [
        "Baselines hold GPQ (one GP Q function); Frozen and Transferred first learn in the "
        "kinematic level (not counted as real samples).",
        markdown_table(_cum_rows(groups, top)),
        markdown_table(ratios),
        convergence_note(),
    ]
    return write_summary(
        out,
        "reward: GPQ-MFRL vs Direct, Frozen, Transferred",
        rows,
        notes,
        ["reward.png"],
        ["reward.csv", "ratios.csv", "cumulative.csv"],
    )


# ---------------------------------------------------------------------- value-change
def _value_change_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    total, every = (150, 30) if smoke else (2000, 100)
    return [
        Trial(
            "value-change",
            "gpq-mfrl",
            LASERNAV,
            total,
            s,
            eval_every=every,
            eval_max_steps=30 if smoke else 200,
            extras=("levels",),
        )
        for s in seeds
    ]


def _value_change_analyse(results: Sequence[Result], out: Path) -> list[str]:
    sum_v = [np.asarray(r["curve"]["sum_v"]) for r in results]  # (m, d)
    std = [np.asarray(r["curve"]["mean_std"]) for r in results]
    steps = [np.asarray(r["curve"]["step"]) for r in results]
    d = sum_v[0].shape[1]
    fig, axes = subplots(2, width=4.2)
    csv_rows: list[dict[str, Any]] = []
    rows = []
    for k in range(d):
        change = []
        for v in sum_v:
            prev = np.abs(v[:-1, k])
            with np.errstate(divide="ignore", invalid="ignore"):
                pct = 100.0 * np.abs(np.diff(v[:, k])) / np.where(prev > 0, prev, np.nan)
            change.append(np.concatenate([[np.nan], pct]))
        x, runs = on_grid(steps, change)
        shaded(axes[0, 0], x, runs, f"level {k}")
        x, runs_std = on_grid(steps, [s[:, k] for s in std])
        shaded(axes[0, 1], x, runs_std, f"level {k}")
        for r, c, s in zip(results, change, std, strict=True):
            for i, t in enumerate(r["curve"]["step"]):
                csv_rows.append(
                    {
                        "level": k,
                        "seed": r["trial"]["seed"],
                        "step": int(t),
                        "pct_change_sum_v": float(c[i]),
                        "mean_std": float(s[i, k]),
                    }
                )
        last = [float(c[-1]) for c in change]
        rows.append(
            {
                "level": str(k),
                "seeds": str(len(results)),
                "last % change of ΣV": mean_std(last, 2),
                "final mean std": mean_std([float(s[-1, k]) for s in std], 2),
                "initial mean std": mean_std([float(s[0, k]) for s in std], 2),
            }
        )
    axes[0, 0].set_ylabel("% change of ΣV between evaluations")
    axes[0, 0].set_yscale("symlog", linthresh=1.0)
    axes[0, 1].set_ylabel("mean posterior std of Q")
    for ax in axes[0]:
        ax.set_xlabel("samples, all levels")
    axes[0, 0].legend()
    fig.suptitle("GPQ-MFRL on LaserNav: how each level's Q settles")
    save(fig, out / "value_change.png")
    write_csv(out / "value_change.csv", csv_rows)
    notes = [
        "ΣV and the mean std are over 32 fixed probe observations (a seeded random walk at the "
        "lowest level), evaluated for every level's GP at each evaluation."
    ]
    return write_summary(
        out,
        "value-change: GPQ-MFRL per level",
        rows,
        notes,
        ["value_change.png"],
        ["value_change.csv"],
    )


# ---------------------------------------------------------------------- sparse
FRACTIONS = (0.05, 0.15, 0.25, None)


def _sparse_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    top, total, every = (20, 150, 30) if smoke else (150, 2000, 100)
    return [
        Trial(
            "sparse",
            "gpq-mfrl",
            LASERNAV180,
            total,
            s,
            params={"inducing_fraction": f},
            label="full GP" if f is None else f"sparse {round(100 * f)}%",
            top_steps=top,
            eval_every=every,
            eval_max_steps=30 if smoke else 200,
        )
        for f in FRACTIONS
        for s in seeds
    ]


def _sparse_analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    _reward_figure(groups, out, "sparse", "LaserNav180: sparse GPs against the full GP")
    reached = [len(r["top_rewards"]) for r in results if len(r["top_rewards"])]
    cum = _cum_rows(groups, min(reached, default=0))
    conv, _ = convergence_rows(groups)
    write_csv(out / "cumulative.csv", cum)
    notes = [
        "GPQ-MFRL with inducing points a fraction of each level's data (refreshed every 10 "
        "samples) against the exact GP. The cumulative reward is over the real samples that "
        "every run which reached the top level took; a run that never went up has none.",
        markdown_table(conv),
        convergence_note(),
    ]
    return write_summary(
        out,
        "sparse: inducing points vs the full GP",
        cum,
        notes,
        ["sparse.png"],
        ["sparse.csv", "cumulative.csv"],
    )


#: The experiments of this module, in ``mfrl list`` order.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "reward",
        "cumulative reward vs real samples: GPQ-MFRL, Direct, Frozen, Transferred, LaserNav",
        _reward_trials,
        _reward_analyse,
        5,
    ),
    Experiment(
        "value-change",
        "% change of sum V and mean std over time, per level (GPQ-MFRL, LaserNav)",
        _value_change_trials,
        _value_change_analyse,
        3,
    ),
    Experiment(
        "sparse",
        "reward and wall-clock for 5/15/25% inducing points and the full GP (LaserNav180)",
        _sparse_trials,
        _sparse_analyse,
        2,
    ),
)
