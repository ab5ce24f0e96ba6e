"""The model-based experiments on GridNav: switching, heatmap, fidelity, thresholds, value.

All run GP-VI-MFRL (and, for ``value``, its baselines) on ``mf_gym/GridNav-v0``, the paper's
21 × 21 grid world below a pymunk simulator. Budgets count samples at every level; the x-axes
show top-level (real-world) samples unless they say otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mf_agents.experiments.convergence import (
    CONVERGENCE_TOL,
    samples_to_target,
    trial_convergence,
)
from mf_agents.experiments.plotting import (
    fmt,
    on_grid,
    save,
    shaded,
    subplots,
    write_csv,
    write_summary,
)
from mf_agents.experiments.registry import VALUE_TOP, VALUE_TOTAL
from mf_agents.experiments.trials import Experiment, Trial

__all__ = [
    "EXPERIMENTS",
    "by_label",
    "convergence_rows",
    "mean_samples_to_best",
    "ratio_rows",
    "top_samples_to_best",
]

GRIDNAV = "mf_gym/GridNav-v0"
Result = dict[str, Any]

#: The paper's headline for the model-based learner (Suryan et al., abstract).
PAPER_MODEL_BASED = "up to 40% fewer real samples than the baselines"


def by_label(results: Sequence[Result]) -> dict[str, list[Result]]:
    """Results grouped by their trial's label, in first-seen order."""
    out: dict[str, list[Result]] = {}
    for r in results:
        out.setdefault(r["trial"]["label"] or r["trial"]["learner"], []).append(r)
    return out


def _ms(values: Sequence[float], digits: int = 1) -> str:
    v = np.asarray(values, dtype=np.float64)
    return f"{fmt(float(np.mean(v)), digits)} ± {fmt(float(np.std(v)), digits)}"


def top_samples_to_best(groups: dict[str, list[Result]]) -> dict[str, list[tuple[float, bool]]]:
    """Per label and run: top-level samples to the best final return of the table, and reached.

    The target is the best final greedy return (the mean of the last evaluations) of any run in
    ``groups``; see [`samples_to_target`][mf_agents.experiments.convergence.samples_to_target]. A
    run that never reaches it counts its whole top-level budget.
    """
    finals = [trial_convergence(r)["final_return"] for rs in groups.values() for r in rs]
    best = max(finals, default=float("nan"))
    return {
        label: [samples_to_target(r["curve"]["top"], r["curve"]["greedy_return"], best) for r in rs]
        for label, rs in groups.items()
    }


def mean_samples_to_best(groups: dict[str, list[Result]]) -> dict[str, float]:
    """Per label, the mean of `top_samples_to_best` (a run that never reaches the best return
    counts the top-level samples it took)."""
    return {
        label: float(np.mean([n for n, _ in runs]))
        for label, runs in top_samples_to_best(groups).items()
    }


def convergence_rows(
    groups: dict[str, list[Result]],
) -> tuple[list[dict[str, str]], dict[str, float]]:
    """One table row per learner: samples to convergence (top, total), final return and value.

    A learner can "converge" to a poor policy, so each row also counts the runs whose final
    greedy return is within the convergence tolerance (5%) of the best final return of any run in
    the table (on GridNav: the runs that reach the goal).

    Returns:
        The rows (formatted strings) and each label's mean top-level samples to convergence.
    """
    conv_of = {label: [trial_convergence(r) for r in rs] for label, rs in groups.items()}
    to_best = top_samples_to_best(groups)
    finals = [c["final_return"] for conv in conv_of.values() for c in conv]
    best = max(finals, default=float("nan"))
    band = CONVERGENCE_TOL * abs(best)
    rows, means = [], {}
    for label, conv in conv_of.items():
        top = [c["top"] for c in conv]
        means[label] = float(np.mean(top))
        good = sum(c["final_return"] >= best - band - 1e-12 for c in conv)
        rows.append(
            {
                "learner": label,
                "seeds": str(len(conv)),
                "top samples to convergence": _ms(top, 0),
                "all samples to convergence": _ms([c["total"] for c in conv], 0),
                "top samples to the best return": _ms([n for n, _ in to_best[label]], 0)
                + _censored(to_best[label]),
                "final greedy return": _ms([c["final_return"] for c in conv]),
                f"runs within {CONVERGENCE_TOL:.0%} of the best return": f"{good}/{len(conv)}",
                "final V(s0)": _ms([c["final_value"] for c in conv]),
            }
        )
    return rows, means


def _censored(runs: Sequence[tuple[float, bool]]) -> str:
    missed = sum(not reached for _, reached in runs)
    return f" ({missed} never: a lower bound)" if missed else ""


def ratio_rows(
    means: dict[str, float], pairs: Sequence[tuple[str, str]], paper: str
) -> list[dict[str, str]]:
    """``learner / baseline`` of the mean top-level samples to convergence, with the paper's."""
    rows = []
    for learner, baseline in pairs:
        if learner not in means or baseline not in means:
            continue
        ratio = means[learner] / means[baseline] if means[baseline] > 0 else float("nan")
        rows.append(
            {
                "learner": learner,
                "baseline": baseline,
                "ratio of top samples": fmt(ratio, 2),
                "fewer real samples (%)": fmt(100.0 * (1.0 - ratio), 0),
                "paper": paper,
            }
        )
    return rows


def _table(rows: list[dict[str, str]]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    head = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    return "\n".join(head + ["| " + " | ".join(r[k] for k in keys) + " |" for r in rows])


# ---------------------------------------------------------------------- switching
def _switching_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    steps = 150 if smoke else 3000
    return [Trial("switching", "gpvi-mfrl", GRIDNAV, steps, seeds[0], eval_every=50)]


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
    write_summary(out, "switching: samples per level over time", rows, notes, ["switching.png"])
    return ["switching.png", "switching.csv", "switches.csv", "summary.md"]


# ---------------------------------------------------------------------- heatmap
def _heatmap_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    steps = 150 if smoke else 3000
    return [
        Trial("heatmap", "gpvi-mfrl", GRIDNAV, steps, seeds[0], eval_every=50, extras=("std_map",))
    ]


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
    write_summary(out, "heatmap: top-level posterior std", rows, notes, ["heatmap.png"])
    return ["heatmap.png", "heatmap.csv", "summary.md"]


# ---------------------------------------------------------------------- fidelity
NOISES = (0.0, 0.25, 0.5, 0.75, 1.0)


def _fidelity_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    # GP-VI-MFRL reaches GridNav's goal after about 640 samples without noise, more with noise
    steps, noises = (150, NOISES[::2]) if smoke else (4000, NOISES)
    return [
        Trial(
            "fidelity",
            "gpvi-mfrl",
            GRIDNAV,
            steps,
            s,
            env_kwargs={"noise": x},
            label=f"noise={x}",
            eval_every=50 if smoke else 100,
        )
        for x in noises
        for s in seeds
    ]


def _sweep_plot(
    out: Path,
    name: str,
    x_label: str,
    series: dict[str, tuple[list[float], list[list[float]]]],
    y_label: str,
    ax: Any,
) -> None:
    for label, (xs, per_x) in series.items():
        mean = [float(np.mean(v)) for v in per_x]
        std = [float(np.std(v)) for v in per_x]
        ax.errorbar(xs, mean, yerr=std, marker="o", capsize=3, label=label)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)


def _fidelity_analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    noises, total, share, rows, csv_rows = [], [], [], [], []
    for rs in groups.values():
        x = float(rs[0]["trial"]["env_kwargs"]["noise"])
        conv = [trial_convergence(r) for r in rs]
        noises.append(x)
        total.append([c["total"] for c in conv])
        share.append([100.0 * c["top_share"] for c in conv])
        for r, c in zip(rs, conv, strict=True):
            csv_rows.append({"noise": x, "seed": r["trial"]["seed"], **c})
        rows.append(
            {
                "noise (cells)": fmt(x, 2),
                "seeds": str(len(rs)),
                "samples to convergence": _ms(total[-1], 0),
                "top-level share (%)": _ms(share[-1], 1),
            }
        )
    fig, axes = subplots(2, width=3.8)
    _sweep_plot(
        out,
        "fidelity",
        "noise added to Σ1 (cells)",
        {"all levels": (noises, total)},
        "samples to convergence",
        axes[0, 0],
    )
    _sweep_plot(
        out,
        "fidelity",
        "noise added to Σ1 (cells)",
        {"top level": (noises, share)},
        "top-level share (%)",
        axes[0, 1],
    )
    fig.suptitle("GP-VI-MFRL on GridNav: samples against the noise in Σ1")
    save(fig, out / "fidelity.png")
    write_csv(out / "fidelity.csv", csv_rows)
    notes = [
        "Samples to convergence (all levels) and the top-level share of them, against the "
        "standard deviation of the displacement noise added to the grid level "
        "(`gym.make('mf_gym/GridNav-v0', noise=x)`). Mean ± std over seeds."
    ]
    write_summary(out, "fidelity: samples vs simulator noise", rows, notes, ["fidelity.png"])
    return ["fidelity.png", "fidelity.csv", "summary.md"]


# ---------------------------------------------------------------------- thresholds
SIGMA_TH = (0.2, 0.3, 0.5, 0.7)
SIGMA_SUM_TH = (0.5, 1.0, 2.0, 4.0)


def _thresholds_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    steps = 120 if smoke else 1000
    sig = SIGMA_TH[::3] if smoke else SIGMA_TH
    sums = SIGMA_SUM_TH[::3] if smoke else SIGMA_SUM_TH
    return [
        Trial(
            "thresholds",
            "gpvi-mfrl",
            GRIDNAV,
            steps,
            s,
            params={"sigma_th": a, "sigma_sum_th": b},
            label=f"sigma_th={a},sigma_sum_th={b}",
            eval_every=100,
        )
        for b in sums
        for a in sig
        for s in seeds
    ]


def _thresholds_analyse(results: Sequence[Result], out: Path) -> list[str]:
    series: dict[str, tuple[list[float], list[list[float]]]] = {}
    rows, csv_rows = [], []
    for rs in by_label(results).values():
        p = rs[0]["trial"]["params"]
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
                "top-level share (%)": _ms(shares, 1),
            }
        )
    fig, axes = subplots(1, width=4.6)
    _sweep_plot(out, "thresholds", "σ_th (cells)", series, "top-level share (%)", axes[0, 0])
    axes[0, 0].legend()
    fig.suptitle("GP-VI-MFRL on GridNav: share of samples at the top")
    save(fig, out / "thresholds.png")
    write_csv(out / "thresholds.csv", csv_rows)
    notes = ["Top-level share of all samples over the whole budget, mean ± std over seeds."]
    write_summary(out, "thresholds: top-level share vs σ_th", rows, notes, ["thresholds.png"])
    return ["thresholds.png", "thresholds.csv", "summary.md"]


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
    trials = []
    runs: list[tuple[str, dict[str, Any], str]] = [(learner, {}, "") for learner in VALUE_LEARNERS]
    runs.insert(2, ("rmax-mfrl", {"m": 2}, "rmax-mfrl m=2"))  # is a pair known after one visit?
    for learner, params, label in runs:
        mf = learner.endswith("-mfrl")
        for s in seeds:
            trials.append(
                Trial(
                    name,
                    learner,
                    GRIDNAV,
                    total if mf else top,
                    s,
                    params=params,
                    label=label,
                    top_steps=top if mf else None,
                    eval_every=every,
                )
            )
    return trials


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
    pairs = [
        ("gpvi-mfrl", "gpvi"),
        ("gpvi-mfrl", "rmax"),
        ("gpvi-mfrl", "rmax-mfrl"),
        ("gpvi-mfrl", "rmax-mfrl m=2"),
        ("rmax-mfrl", "rmax"),
    ]
    ratios = ratio_rows(means, pairs, PAPER_MODEL_BASED)
    to_best = ratio_rows(mean_samples_to_best(groups), pairs, PAPER_MODEL_BASED)
    write_csv(
        out / "ratios.csv",
        [{"metric": "to convergence", **r} for r in ratios]
        + [{"metric": "to the best return", **r} for r in to_best],
    )
    from mf_agents.experiments.convergence import __doc__ as conv_doc

    notes = [
        "Top-level samples to convergence: see the definition below. Ratios are of the mean "
        "top-level samples to convergence (learner / baseline).",
        _table(ratios),
        "Ratios of the mean top-level samples to the best return (runs that never reach it count "
        "their whole top-level budget):",
        _table(to_best),
        "Convergence: " + " ".join((conv_doc or "").split("**Definition.**")[-1].split()),
    ]
    write_summary(out, f"{name}: V(s0) vs top-level samples", rows, notes, [f"{name}.png"])
    return [f"{name}.png", f"{name}.csv", "ratios.csv", "summary.md"]


# ---------------------------------------------------------------------- kernel
#: (length scale, σ_th, σ_th^sum) in cells: the old default (0.7, 0.3, 1.0), then the longer ones
#: with the thresholds the default uses.
KERNELS = ((0.7, 0.3, 1.0), (1.5, 0.5, 1.5), (2.5, 0.5, 1.5), (3.5, 0.5, 1.5), (5.0, 0.5, 1.5))


def _kernel_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    from mf_agents.gp import SEKernel

    top, total, kernels = (60, 200, KERNELS[::2]) if smoke else (1500, 6000, KERNELS)
    return [
        Trial(
            "kernel",
            "gpvi-mfrl",
            GRIDNAV,
            total,
            s,
            params={"kernel": SEKernel(ls, 1.0, 1e-2), "sigma_th": th, "sigma_sum_th": th_sum},
            label=f"length scale {ls}, sigma_th {th}",
            top_steps=top,
            eval_every=20 if smoke else 100,
        )
        for ls, th, th_sum in kernels
        for s in seeds
    ]


def _kernel_analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    rows, _ = convergence_rows(groups)
    to_best = top_samples_to_best(groups)
    lengths, top_runs, csv_rows = [], [], []
    for label, rs in groups.items():
        # a recorded trial holds its parameters as plain data: the kernel is a dict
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
    fig, axes = subplots(1, width=4.6)
    _sweep_plot(
        out,
        "kernel",
        "length scale of the transition kernel (cells)",
        {"GP-VI-MFRL": (lengths, top_runs)},
        "top-level samples to the best return",
        axes[0, 0],
    )
    fig.suptitle("GP-VI-MFRL on GridNav: how far one sample reaches")
    save(fig, out / "kernel.png")
    write_csv(out / "kernel.csv", csv_rows)
    notes = [
        "Top-level samples until the greedy policy reaches the best return of the table (the "
        "goal) and stays there; a run that never does counts the top-level samples it took, a "
        "lower bound. SE kernels in cell units, output scale 1, noise 1e-2; the shortest one "
        "comes with the thresholds it was used with (σ_th = 0.3, σ_th^sum = 1), the others with "
        "σ_th = 0.5, σ_th^sum = 1.5. Mean ± std over seeds."
    ]
    write_summary(out, "kernel: samples vs the GP's length scale", rows, notes, ["kernel.png"])
    return ["kernel.png", "kernel.csv", "summary.md"]


EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        Experiment(
            "switching", "samples per level over time", _switching_trials, _switching_analyse, 1
        ),
        Experiment("heatmap", "top-level posterior std", _heatmap_trials, _heatmap_analyse, 1),
        Experiment("fidelity", "samples vs noise in Σ1", _fidelity_trials, _fidelity_analyse, 2),
        Experiment(
            "thresholds", "top share vs thresholds", _thresholds_trials, _thresholds_analyse, 1
        ),
        Experiment("value", "V(s0) vs top samples", value_trials, value_analyse, 3),
        Experiment("kernel", "samples vs kernel length scale", _kernel_trials, _kernel_analyse, 3),
    )
}
