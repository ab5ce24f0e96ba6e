"""The model-based experiments on GridNav: switching, heatmap, fidelity, thresholds, value.

All run GP-VI-MFRL (and, for ``value``, its baselines) on ``mf_gym/GridNav-v0``, the paper's
21 × 21 grid world below a pymunk simulator. Budgets count samples at every level; the x-axes
show top-level (real-world) samples unless they say otherwise.

**Which variant.** ``switching``, ``heatmap`` and ``thresholds`` reproduce the paper's figures
with the paper's Algorithm 1 (`PAPER`: no self-correction, the fixed 2.5-cell kernel).
That is also the learner's default (chosen on generated chains: ``random-chains``).
``fidelity`` and ``value`` run the former defaults (`FITTED`: self-correcting, kernels fitted
from the data, beyond the paper) beside it in the same run, labelled ``fitted``; ``kernel``
adds the fitted kernel to its sweep of fixed ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.convergence import trial_convergence
from mfrl_bench.grid import Row, trial_grid
from mfrl_bench.plotting import on_grid, save, shaded, subplots, write_csv, write_summary
from mfrl_bench.registry import VALUE_TOP, VALUE_TOTAL
from mfrl_bench.settings import hyperparams
from mfrl_bench.spec import Experiment, Trial
from mfrl_bench.tables import (
    Result,
    by_label,
    convergence_note,
    convergence_rows,
    fmt,
    markdown_table,
    mean_samples_to_best,
    mean_std,
    ratio_rows,
    top_samples_to_best,
)

__all__ = ["EXPERIMENTS", "FITTED", "GRIDNAV", "PAPER", "value_analyse", "value_trials"]

GRIDNAV = "mf_gym/GridNav-v0"

_GPVI = hyperparams("gpvi")
#: GP-VI-MFRL's options for the paper's Algorithm 1 (`mf_agents.model_based.gpvi.PAPER_ALGORITHM`,
#: written out in ``hyperparams/gpvi.yml`` so that listing the experiments imports no learner).
PAPER: dict[str, Any] = _GPVI["paper"]
#: The label suffix of the paper's variant where an experiment runs both.
PAPER_LABEL = "paper"
#: GP-VI-MFRL's former defaults, beyond the paper: kernels fitted from data and knowledge that
#: corrects itself (`mf_agents.model_based.gpvi.FITTED_SELF_CORRECTING`), run beside the defaults.
FITTED: dict[str, Any] = _GPVI["fitted"]
#: The label suffix of that variant.
FITTED_LABEL = "fitted"

#: The paper's headline for the model-based learner (Suryan et al., abstract).
PAPER_MODEL_BASED = "up to 40% fewer real samples than the baselines"


# ---------------------------------------------------------------------- switching
def _switching_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    steps = 150 if smoke else 3000
    row = Row("gpvi-mfrl", GRIDNAV, steps, params=PAPER, settings={"eval_every": 50}, seeds=1)
    return trial_grid("switching", [row], seeds)


def _switching_analyse(results: Sequence[Result], out: Path) -> list[str]:
    r = results[0]
    curve = r["curve"]
    samples = np.asarray(curve["samples"])
    steps = np.asarray(curve["step"])
    d = samples.shape[1]
    fig, axes = subplots(2, width=4.2)
    ax = axes[0, 0]
    for k in range(d):
        ax.plot(steps, samples[:, k], label=f"level {k}")
    ax.set_xlabel("samples, all levels")
    ax.set_ylabel("samples at the level")
    ax.legend()
    ax = axes[0, 1]
    events = r["switches"]
    t = [0] + [e["step"] for e in events] + [int(steps[-1])]
    lv = [0] + [e["to_level"] for e in events]
    ax.step(t, [*lv, lv[-1]], where="post")
    ax.set_yticks(range(d))
    ax.set_xlabel("samples, all levels")
    ax.set_ylabel("level")
    fig.suptitle("GP-VI-MFRL on GridNav: where the samples go")
    save(fig, out / "switching.png")
    write_csv(
        out / "switching.csv",
        [
            {"step": int(s), **{f"samples_{k}": int(samples[i, k]) for k in range(d)}}
            for i, s in enumerate(steps)
        ],
    )
    write_csv(out / "switches.csv", events, ["step", "from_level", "to_level", "reason"])
    final = np.asarray(r["samples_per_fidelity"])
    rows = [
        {
            "level": str(k),
            "samples": str(int(final[k])),
            "share (%)": fmt(100.0 * final[k] / final.sum(), 1),
        }
        for k in range(d)
    ]
    ups = sum(e["to_level"] > e["from_level"] for e in events)
    notes = [
        f"One run, seed {r['trial']['seed']}, {int(final.sum())} samples: {ups} switches up, "
        f"{len(events) - ups} down. Paper setting: GP-VI-MFRL, 21×21 grid → physics simulator."
    ]
    return write_summary(
        out,
        "switching: samples per level over time",
        rows,
        notes,
        ["switching.png"],
        ["switching.csv", "switches.csv"],
    )


# ---------------------------------------------------------------------- heatmap
def _heatmap_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    steps = 150 if smoke else 3000
    settings = {"eval_every": 50, "extras": ("std_map",)}
    row = Row("gpvi-mfrl", GRIDNAV, steps, params=PAPER, settings=settings, seeds=1)
    return trial_grid("heatmap", [row], seeds)


def _heatmap_analyse(results: Sequence[Result], out: Path) -> list[str]:
    import gymnasium as gym

    import mf_gym  # noqa: F401

    r = results[0]
    curve = r["curve"]
    grid = gym.make(GRIDNAV).unwrapped.grid  # type: ignore[attr-defined]
    maps = np.asarray(curve["std_map"])
    top = np.asarray(curve["top"])
    first = int(np.argmax(top > 0)) if np.any(top > 0) else 0
    pick = {"start": first, "converged": len(maps) - 1}
    fig, axes = subplots(2, width=3.6, height=3.2)
    vmax = float(maps.max())
    for ax, (name, i) in zip(axes[0], pick.items(), strict=True):
        img = maps[i].reshape(grid.shape).T  # C order over (x, y): rows become y
        im = ax.imshow(img, origin="lower", vmin=0.0, vmax=vmax, cmap="viridis")
        ax.set_title(f"{name}: {int(top[i])} top-level samples")
        ax.grid(False)
    fig.colorbar(im, ax=list(axes[0]), shrink=0.8, label="posterior std (cells)")
    fig.suptitle("GP-VI-MFRL: std of the top-level transition model, mean over actions")
    import matplotlib.pyplot as plt

    fig.savefig(out / "heatmap.png", dpi=90)
    plt.close(fig)
    centers = grid.centers()
    write_csv(
        out / "heatmap.csv",
        [
            {
                "x": float(c[0]),
                "y": float(c[1]),
                "std_start": float(maps[pick["start"], j]),
                "std_converged": float(maps[pick["converged"], j]),
            }
            for j, c in enumerate(centers)
        ],
    )
    import inspect

    from mf_agents.model_based import GPVIMFRL

    default = inspect.signature(GPVIMFRL).parameters["sigma_th"].default
    sigma_th = r["trial"]["params"].get("sigma_th", default)  # in cells
    rows = [
        {
            "moment": name,
            "top samples": str(int(top[i])),
            "mean std": fmt(float(maps[i].mean()), 3),
            "cells known (%)": fmt(100.0 * float(np.mean(maps[i] <= sigma_th)), 1),
        }
        for name, i in pick.items()
    ]
    notes = [
        "Start: the first evaluation after the learner reached the top level; converged: the "
        f"end of the run. Cells known: mean std over actions ≤ σ_th = {sigma_th}."
    ]
    return write_summary(
        out, "heatmap: top-level posterior std", rows, notes, ["heatmap.png"], ["heatmap.csv"]
    )


# ---------------------------------------------------------------------- fidelity
NOISES = (0.0, 0.25, 0.5, 0.75, 1.0)
#: A final greedy return at least this reaches GridNav's goal (+100, discounted never).
GOAL_RETURN = 95.0


def _fidelity_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    # GP-VI-MFRL reaches GridNav's goal after about 640 samples without noise, more with noise
    steps, noises = (150, NOISES[::2]) if smoke else (4000, NOISES)
    rows = [
        Row(
            "gpvi-mfrl",
            GRIDNAV,
            steps,
            f"{prefix}noise={x}",
            params,
            {"env_kwargs": {"noise": x}, "eval_every": 50 if smoke else 100},
        )
        for prefix, params in (("", {}), (f"{FITTED_LABEL}, ", FITTED))
        for x in noises
    ]
    return trial_grid("fidelity", rows, seeds)


def _sweep_figure(
    path: Path,
    title: str,
    x_label: str,
    panels: dict[str, dict[str, tuple[list[float], list[list[float]]]]],
    width: float,
    legend: bool = False,
) -> None:
    """One panel per y label: each series' mean ± std over seeds at every swept value."""
    fig, axes = subplots(len(panels), width=width)
    for ax, (y_label, series) in zip(axes[0], panels.items(), strict=True):
        for label, (xs, per_x) in series.items():
            mean = [float(np.mean(v)) for v in per_x]
            std = [float(np.std(v)) for v in per_x]
            ax.errorbar(xs, mean, yerr=std, marker="o", capsize=3, label=label)
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        if legend:
            ax.legend()
    fig.suptitle(title)
    save(fig, path)


def _variant(r: Result) -> str:
    """``"fitted"`` for the former defaults (`FITTED`), ``"default"`` for the default learner
    (the paper's Algorithm 1)."""
    params = r["trial"]["params"]
    return FITTED_LABEL if all(params.get(k) == v for k, v in FITTED.items()) else "default"


def _fidelity_analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    rows, csv_rows = [], []
    series: dict[str, dict[str, tuple[list[float], list[list[float]]]]] = {
        "samples to convergence": {},
        "top-level share (%)": {},
        "runs at the goal": {},
    }
    for rs in groups.values():
        x = float(rs[0]["trial"]["env_kwargs"]["noise"])
        variant = _variant(rs[0])
        conv = [trial_convergence(r) for r in rs]
        total = [c["total"] for c in conv]
        share = [100.0 * c["top_share"] for c in conv]
        goal = [float(c["final_return"] >= GOAL_RETURN) for c in conv]
        for key, values in zip(series, (total, share, goal), strict=True):
            xs, ys = series[key].setdefault(variant, ([], []))
            xs.append(x)
            ys.append([sum(values)] if key == "runs at the goal" else values)
        for r, c in zip(rs, conv, strict=True):
            csv_rows.append({"variant": variant, "noise": x, "seed": r["trial"]["seed"], **c})
        rows.append(
            {
                "variant": variant,
                "noise (cells)": fmt(x, 2),
                "seeds": str(len(rs)),
                "runs at the goal": f"{int(sum(goal))}/{len(rs)}",
                "samples to convergence": mean_std(total, 0),
                "top-level share (%)": mean_std(share, 1),
            }
        )
    _sweep_figure(
        out / "fidelity.png",
        "GP-VI-MFRL on GridNav: samples against the noise in Σ1",
        "noise added to Σ1 (cells)",
        series,
        width=3.8,
        legend=True,
    )
    write_csv(out / "fidelity.csv", csv_rows)
    notes = [
        "Samples to convergence (all levels) and the top-level share of them, against the "
        "standard deviation of the displacement noise added to the grid level "
        "(`gym.make('mf_gym/GridNav-v0', noise=x)`). Mean ± std over seeds. Runs at the goal: "
        f"final greedy return ≥ {GOAL_RETURN:g}. `default`: GP-VI-MFRL's defaults, the paper's "
        "Algorithm 1 (the fixed 2.5-cell kernel, no self-correction); `fitted`: the former "
        "defaults (`self_correcting=True, fit_kernel=True`)."
    ]
    return write_summary(
        out, "fidelity: samples vs simulator noise", rows, notes, ["fidelity.png"], ["fidelity.csv"]
    )


# ---------------------------------------------------------------------- thresholds
SIGMA_TH = (0.2, 0.3, 0.5, 0.7)
SIGMA_SUM_TH = (0.5, 1.0, 2.0, 4.0)


def _thresholds_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    steps = 120 if smoke else 1000
    sig = SIGMA_TH[::3] if smoke else SIGMA_TH
    sums = SIGMA_SUM_TH[::3] if smoke else SIGMA_SUM_TH
    rows = [
        Row(
            "gpvi-mfrl",
            GRIDNAV,
            steps,
            f"sigma_th={a},sigma_sum_th={b}",
            {**PAPER, "sigma_th": a, "sigma_sum_th": b},
            {"eval_every": 100},
        )
        for b in sums
        for a in sig
    ]
    return trial_grid("thresholds", rows, seeds)


def _thresholds_analyse(results: Sequence[Result], out: Path) -> list[str]:
    series: dict[str, tuple[list[float], list[list[float]]]] = {}
    rows, csv_rows = [], []
    for rs in by_label(results).values():
        p = {k: v for k, v in rs[0]["trial"]["params"].items() if k not in PAPER}
        shares = []
        for r in rs:
            spf = np.asarray(r["samples_per_fidelity"], dtype=np.float64)
            shares.append(100.0 * spf[-1] / spf.sum())
            csv_rows.append({**p, "seed": r["trial"]["seed"], "top_share_pct": shares[-1]})
        key = f"σ_th^sum = {p['sigma_sum_th']}"
        xs, ys = series.setdefault(key, ([], []))
        xs.append(float(p["sigma_th"]))
        ys.append(shares)
        rows.append(
            {
                "sigma_sum_th": fmt(p["sigma_sum_th"], 1),
                "sigma_th": fmt(p["sigma_th"], 2),
                "seeds": str(len(rs)),
                "top-level share (%)": mean_std(shares, 1),
            }
        )
    _sweep_figure(
        out / "thresholds.png",
        "GP-VI-MFRL on GridNav: share of samples at the top",
        "σ_th (cells)",
        {"top-level share (%)": series},
        width=4.6,
        legend=True,
    )
    write_csv(out / "thresholds.csv", csv_rows)
    notes = ["Top-level share of all samples over the whole budget, mean ± std over seeds."]
    return write_summary(
        out,
        "thresholds: top-level share vs σ_th",
        rows,
        notes,
        ["thresholds.png"],
        ["thresholds.csv"],
    )


# ---------------------------------------------------------------------- value
VALUE_LEARNERS = ("gpvi-mfrl", "rmax-mfrl", "gpvi", "rmax")


def value_trials(
    seeds: Sequence[int],
    smoke: bool,
    top: int = VALUE_TOP,
    total: int = VALUE_TOTAL,
    name: str = "value",
) -> list[Trial]:
    """GP-VI-MFRL, RMax-MFRL (``total`` samples, at most ``top`` at the top), GP-VI and RMax."""
    if smoke:
        top, total = 60, 200
    every = 20 if smoke else 100
    runs: list[tuple[str, dict[str, Any], str]] = [(learner, {}, "") for learner in VALUE_LEARNERS]
    runs.insert(2, ("rmax-mfrl", {"m": 2}, "rmax-mfrl m=2"))  # is a pair known after one visit?
    # the former defaults (fitted kernels, self-correction) beside the defaults (the paper's)
    runs.insert(1, ("gpvi-mfrl", FITTED, f"gpvi-mfrl {FITTED_LABEL}"))
    runs.insert(5, ("gpvi", FITTED, f"gpvi {FITTED_LABEL}"))
    rows = [
        Row(
            learner,
            GRIDNAV,
            total if learner.endswith("-mfrl") else top,
            label,
            params,
            {"top_steps": top if learner.endswith("-mfrl") else None, "eval_every": every},
        )
        for learner, params, label in runs
    ]
    return trial_grid(name, rows, seeds)


def value_analyse(results: Sequence[Result], out: Path, name: str = "value") -> list[str]:
    """V(s0) and the greedy return against top-level samples; the convergence table."""
    groups = by_label(results)
    fig, axes = subplots(2, width=4.2)
    csv_rows = []
    for label, rs in groups.items():
        xs = [np.asarray(r["curve"]["top"]) for r in rs]
        for ax, key in zip(axes[0], ("value", "greedy_return"), strict=True):
            x, runs = on_grid(xs, [np.asarray(r["curve"][key]) for r in rs])
            shaded(ax, x, runs, label)
        for r in rs:
            c = r["curve"]
            csv_rows += [
                {
                    "learner": label,
                    "seed": r["trial"]["seed"],
                    "top_samples": int(c["top"][i]),
                    "all_samples": int(c["step"][i]),
                    "value_s0": float(c["value"][i]),
                    "greedy_return": float(c["greedy_return"][i]),
                }
                for i in range(len(c["top"]))
            ]
    axes[0, 0].set_ylabel("V(s0)")
    axes[0, 1].set_ylabel("greedy return at the top")
    for ax in axes[0]:
        ax.set_xlabel("top-level samples")
    axes[0, 0].legend()
    fig.suptitle("GridNav: the model-based learners")
    save(fig, out / f"{name}.png")
    write_csv(out / f"{name}.csv", csv_rows)
    rows, means = convergence_rows(groups)
    fitted = f"gpvi-mfrl {FITTED_LABEL}"
    pairs = [
        (learner, baseline)
        for learner in ("gpvi-mfrl", fitted)
        for baseline in ("gpvi", "rmax", "rmax-mfrl", "rmax-mfrl m=2")
    ]
    pairs += [("gpvi-mfrl", fitted), (fitted, f"gpvi {FITTED_LABEL}"), ("rmax-mfrl", "rmax")]
    pairs = [(a, b) for a, b in pairs if a in groups and b in groups]
    ratios = ratio_rows(means, pairs, PAPER_MODEL_BASED)
    to_best = ratio_rows(mean_samples_to_best(groups), pairs, PAPER_MODEL_BASED)
    write_csv(
        out / "ratios.csv",
        [{"metric": "to convergence", **r} for r in ratios]
        + [{"metric": "to the best return", **r} for r in to_best],
    )
    notes = [
        "Top-level samples to convergence: see the definition below. Ratios are of the mean "
        "top-level samples to convergence (learner / baseline).",
        markdown_table(ratios),
        "Ratios of the mean top-level samples to the best return (runs that never reach it count "
        "their whole top-level budget):",
        markdown_table(to_best),
        convergence_note(),
    ]
    return write_summary(
        out,
        f"{name}: V(s0) vs top-level samples",
        rows,
        notes,
        [f"{name}.png"],
        [f"{name}.csv", "ratios.csv"],
    )


# ---------------------------------------------------------------------- gridnav3
GRIDNAV3 = "mf_gym/GridNav3-v0"


def _gridnav3_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    """GP-VI-MFRL (``steps`` over the three levels) and GP-VI (``steps`` at the top), defaults."""
    steps, every = (60, 20) if smoke else (3000, 100)
    rows = [
        Row(learner, GRIDNAV3, steps, settings={"eval_every": every})
        for learner in ("gpvi-mfrl", "gpvi")
    ]
    return trial_grid("gridnav3", rows, seeds)


def _gridnav3_analyse(results: Sequence[Result], out: Path) -> list[str]:
    files = value_analyse(results, out, name="gridnav3")
    rows = []
    for label, rs in by_label(results).items():
        spf = np.array([r["samples_per_fidelity"] for r in rs], dtype=np.float64)
        share = 100.0 * spf / spf.sum(axis=1, keepdims=True)
        rows.append(
            {
                "learner": label,
                **{f"level {k} share (%)": mean_std(share[:, k], 1) for k in range(spf.shape[1])},
            }
        )
    with (out / "summary.md").open("a") as f:
        f.write("\nShare of each level's samples over the whole budget, mean ± std over seeds:\n\n")
        f.write(markdown_table(rows) + "\n")
    return files


# ---------------------------------------------------------------------- kernel
#: (length scale, σ_th, σ_th^sum) in cells: the old default (0.7, 0.3, 1.0), then the longer ones
#: with the thresholds the default uses.
KERNELS = ((0.7, 0.3, 1.0), (1.5, 0.5, 1.5), (2.5, 0.5, 1.5), (3.5, 0.5, 1.5), (5.0, 0.5, 1.5))


def _kernel_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    from mf_agents.gp import SEKernel

    top, total, kernels = (60, 200, KERNELS[::2]) if smoke else (1500, 6000, KERNELS)
    settings = {"top_steps": top, "eval_every": 20 if smoke else 100}
    fixed = [
        (
            f"length scale {ls}, sigma_th {th}",
            {**PAPER, "kernel": SEKernel(ls, 1.0, 1e-2), "sigma_th": th, "sigma_sum_th": th_sum},
        )
        for ls, th, th_sum in kernels
    ]
    # the fitted kernel, with and without self-correction
    fitted = [("fitted, sigma_th 0.5", {"fit_kernel": True}), ("fitted, self-correcting", FITTED)]
    rows = [Row("gpvi-mfrl", GRIDNAV, total, label, p, settings) for label, p in fixed + fitted]
    return trial_grid("kernel", rows, seeds)


def _kernel_csv_rows(
    csv_rows: list[dict[str, Any]],
    label: str,
    rs: Sequence[Result],
    to_best: Sequence[tuple[float, bool]],
) -> None:
    """The fitted-kernel runs' CSV rows (length scale "fitted")."""
    for r, (n, reached) in zip(rs, to_best, strict=True):
        conv = trial_convergence(r)
        csv_rows.append(
            {
                "lengthscale": label,
                "sigma_th": 0.5,
                "seed": r["trial"]["seed"],
                "top_to_best": n,
                "reached_best": reached,
                "final_return": conv["final_return"],
                "all_samples_to_convergence": conv["total"],
            }
        )


def _kernel_analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    rows, _ = convergence_rows(groups)
    to_best = top_samples_to_best(groups)
    lengths: list[float] = []
    top_runs: list[list[float]] = []
    csv_rows: list[dict[str, Any]] = []
    for label, rs in groups.items():
        # a recorded trial holds its parameters as plain data: the kernel is a dict
        if "kernel" not in rs[0]["trial"]["params"]:
            _kernel_csv_rows(csv_rows, label, rs, to_best[label])
            continue
        ls = float(np.atleast_1d(rs[0]["trial"]["params"]["kernel"]["lengthscale"])[0])
        lengths.append(ls)
        top_runs.append([n for n, _ in to_best[label]])
        for r, (n, reached) in zip(rs, to_best[label], strict=True):
            conv = trial_convergence(r)
            csv_rows.append(
                {
                    "lengthscale": ls,
                    "sigma_th": rs[0]["trial"]["params"]["sigma_th"],
                    "seed": r["trial"]["seed"],
                    "top_to_best": n,
                    "reached_best": reached,
                    "final_return": conv["final_return"],
                    "all_samples_to_convergence": conv["total"],
                }
            )
    _sweep_figure(
        out / "kernel.png",
        "GP-VI-MFRL on GridNav: how far one sample reaches",
        "length scale of the transition kernel (cells)",
        {"top-level samples to the best return": {"GP-VI-MFRL": (lengths, top_runs)}},
        width=4.6,
    )
    write_csv(out / "kernel.csv", csv_rows)
    notes = [
        "Top-level samples until the greedy policy reaches the best return of the table (the "
        "goal) and stays there; a run that never does counts the top-level samples it took, a "
        "lower bound. SE kernels in cell units, output scale 1, noise 1e-2; the shortest one "
        "comes with the thresholds it was used with (σ_th = 0.3, σ_th^sum = 1), the others with "
        "σ_th = 0.5, σ_th^sum = 1.5, all without self-correction (the paper's Algorithm 1). "
        "The `fitted` rows fit each action's length scales and noise by marginal likelihood "
        "from the grid level's samples up (starting from 1 cell; σ_th = 0.5, σ_th^sum = 1.5), "
        "without and with self-correction (the default learner). Mean ± std over seeds."
    ]
    return write_summary(
        out, "kernel: samples vs the GP's length scale", rows, notes, ["kernel.png"], ["kernel.csv"]
    )


#: The experiments of this module, in ``mfrl list`` order.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "switching",
        "samples per level over time, one GP-VI-MFRL run on GridNav",
        _switching_trials,
        _switching_analyse,
        1,
    ),
    Experiment(
        "heatmap",
        "posterior std of the top-level transition model, start vs converged (GP-VI-MFRL)",
        _heatmap_trials,
        _heatmap_analyse,
        1,
    ),
    Experiment(
        "fidelity",
        "samples to convergence and top-level share vs noise added to GridNav's grid",
        _fidelity_trials,
        _fidelity_analyse,
        2,
    ),
    Experiment(
        "thresholds",
        "top-level share vs sigma_th for four sigma_sum_th values (GP-VI-MFRL)",
        _thresholds_trials,
        _thresholds_analyse,
        1,
    ),
    Experiment(
        "value",
        "V(s0) vs top-level samples: GP-VI-MFRL, RMax-MFRL, RMax, GP-VI on GridNav",
        value_trials,
        value_analyse,
        3,
    ),
    Experiment(
        "gridnav3",
        "GP-VI-MFRL vs GP-VI on GridNav3 (grid, pymunk, pybullet): top-level samples to the goal",
        _gridnav3_trials,
        _gridnav3_analyse,
        5,
    ),
    Experiment(
        "kernel",
        "top-level samples to the goal vs the GP's length scale (GP-VI-MFRL, GridNav)",
        _kernel_trials,
        _kernel_analyse,
        3,
    ),
)
