"""The ``cross-fidelity`` experiment: cross-fidelity GPs and cost-aware switching.

Each chain's learner runs in four variants over seeds: ``paper`` (each level's GP on its own
samples, the paper's up rule), ``cross`` (``cross_fidelity=True``: each level's GP is the AR1 GP
over its own and every lower level's samples), ``cost`` (``cost_aware=True``: going up from level
``i`` needs the window's std sum at most ``σ_th^sum · (c_i / c_{i+1})^0.5``) and ``cross+cost``.
GP-VI-MFRL runs on GridNav and GridNav3 (pose observations), GPQ-MFRL on LaserNav (laser
readings). From each run's greedy-return curve (the convergence definition of
:mod:`mfrl_bench.convergence`):

* **top samples to convergence**: top-level samples at the evaluation where the run converged;
* **cost to convergence**: ``Σ_k samples_k · c_k`` (the chain's costs) at that evaluation;
* **total cost**: the same sum at the end of the run (the whole budget);
* the final greedy return, the sample at which the learner first reached the top, and the wall
  time per sample (evaluations included).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.convergence import convergence_index, trial_convergence
from mfrl_bench.grid import Row, trial_grid
from mfrl_bench.plotting import on_grid, save, shaded, subplots, write_csv, write_summary
from mfrl_bench.settings import hyperparams
from mfrl_bench.spec import Experiment, Trial
from mfrl_bench.tables import (
    Result,
    by_label,
    censored_note,
    convergence_note,
    fmt,
    markdown_table,
    mean_std,
    top_samples_to_best,
)

__all__ = ["CROSS_CHAINS", "EXPERIMENTS", "VARIANTS", "cross_fidelity_trials"]

_SETTINGS = hyperparams("cross_fidelity")
#: Variant name → learner parameters over the defaults (``hyperparams/cross_fidelity.yml``).
VARIANTS: dict[str, dict[str, Any]] = _SETTINGS["variants"]

#: GridNav3's short kernel (``hyperparams/cross_fidelity.yml`` says why: with the default one
#: the learner settles at the top on a model with no way to the goal).
_SHORT_KERNEL: dict[str, Any] = _SETTINGS["short_kernel"]

#: Chain id → (learner, budget over all levels, greedy-evaluation cap per episode, parameters).
CROSS_CHAINS: dict[str, tuple[str, int, int | None, dict[str, Any]]] = {
    "mf_gym/GridNav-v0": ("gpvi-mfrl", 3000, None, {}),
    "mf_gym/GridNav3-v0": ("gpvi-mfrl", 3000, None, _SHORT_KERNEL),
    "mf_gym/LaserNav-v0": ("gpq-mfrl", 1000, None, {}),
}

#: Budget, evaluation interval and evaluation cap of ``--smoke``.
_SMOKE = (100, 50, 30)


def _short(env_id: str) -> str:
    return env_id.split("/")[-1].removesuffix("-v0")


def _params(chain_params: dict[str, Any]) -> dict[str, Any]:
    """The chain's learner parameters, with ``kernel_lengthscale`` made into a kernel."""
    out = dict(chain_params)
    if "kernel_lengthscale" in out:
        from mf_agents.gp import SEKernel

        out["kernel"] = SEKernel(out.pop("kernel_lengthscale"), 1.0, 1e-2)
    return out


def cross_fidelity_trials(
    seeds: Sequence[int],
    smoke: bool,
    chains: Sequence[str] = tuple(CROSS_CHAINS),
    variants: Sequence[str] = tuple(VARIANTS),
) -> list[Trial]:
    """Every (chain, variant, seed) trial; labels are ``"<chain> <variant>"``."""
    rows = []
    for env_id in chains:
        learner, budget, cap, chain_params = CROSS_CHAINS[env_id]
        every = 100
        if smoke:
            budget, every, cap = _SMOKE
        rows += [
            Row(
                learner,
                env_id,
                budget,
                f"{_short(env_id)} {variant}",
                {**_params(chain_params), **VARIANTS[variant]},
                {"eval_every": every, "eval_max_steps": cap},
            )
            for variant in variants
        ]
    return trial_grid("cross-fidelity", rows, seeds)


def _costs(env_id: str) -> Any:
    import gymnasium as gym

    import mf_gym  # noqa: F401  (registers the chains)

    env = gym.make(env_id)
    costs = np.asarray(env.unwrapped.costs, dtype=np.float64)  # type: ignore[attr-defined]
    env.close()
    return costs


def run_stats(result: Result, costs: Any) -> dict[str, Any]:
    """One run's numbers: convergence, costs, first top-level sample, time per sample."""
    curve = result["curve"]
    samples = np.asarray(curve["samples"], dtype=np.float64)
    j = convergence_index(np.asarray(curve["greedy_return"], dtype=np.float64))
    final = np.asarray(result["samples_per_fidelity"], dtype=np.float64)
    top = len(final) - 1
    first = next((e["step"] for e in result["switches"] if e["to_level"] == top), None)
    conv = trial_convergence(result)
    return {
        "env": result["trial"]["env_id"],
        "variant": result["trial"]["label"].split(" ", 1)[1],
        "seed": result["trial"]["seed"],
        "top_to_conv": conv["top"],
        "cost_to_conv": float(samples[j] @ costs),
        "total_cost": float(final @ costs),
        "final_return": conv["final_return"],
        "first_top": first,
        "samples": [int(x) for x in final],
        "wall_s": float(result["wall_time"]),
        "ms_per_sample": 1e3 * float(result["wall_time"]) / max(float(final.sum()), 1.0),
    }


def _pct_fewer(value: float, base: float) -> str:
    return fmt(100.0 * (1.0 - value / base), 0) if base > 0 else "nan"


def _analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    envs = list(dict.fromkeys(r["trial"]["env_id"] for r in results))
    costs = {e: _costs(e) for e in envs}
    stats = {
        label: [run_stats(r, costs[r["trial"]["env_id"]]) for r in rs]
        for label, rs in groups.items()
    }
    # per chain, top samples until the greedy return reaches the chain's best final return
    to_best: dict[str, list[tuple[float, bool]]] = {}
    for env_id in envs:
        of_env = {k: rs for k, rs in groups.items() if rs[0]["trial"]["env_id"] == env_id}
        to_best.update(top_samples_to_best(of_env))
    rows, runs_rows, ratio_rows = [], [], []
    for label, st in stats.items():
        firsts = [s["first_top"] for s in st if s["first_top"] is not None]
        reached = f"{len(firsts)}/{len(st)}"
        rows.append(
            {
                "chain": _short(st[0]["env"]),
                "variant": st[0]["variant"],
                "seeds": str(len(st)),
                "top samples to convergence": mean_std([s["top_to_conv"] for s in st], 0),
                "top samples to the chain's best return": mean_std(
                    [n for n, _ in to_best[label]], 0
                )
                + censored_note(to_best[label]),
                "cost to convergence": mean_std([s["cost_to_conv"] for s in st], 0),
                "total cost": mean_std([s["total_cost"] for s in st], 0),
                "final greedy return": mean_std([s["final_return"] for s in st], 1),
                "first top-level sample (runs)": (
                    f"{mean_std(firsts, 0)} ({reached})" if firsts else f"never ({reached})"
                ),
                "ms / sample": fmt(float(np.mean([s["ms_per_sample"] for s in st])), 1),
            }
        )
        runs_rows += [{**s, "samples": " ".join(map(str, s["samples"]))} for s in st]
    for env_id in envs:
        base = stats.get(f"{_short(env_id)} paper")
        if not base:
            continue
        b_top = float(np.mean([s["top_to_conv"] for s in base]))
        b_cost = float(np.mean([s["cost_to_conv"] for s in base]))
        b_total = float(np.mean([s["total_cost"] for s in base]))
        for variant in VARIANTS:
            other = stats.get(f"{_short(env_id)} {variant}")
            if not other or variant == "paper":
                continue
            ratio_rows.append(
                {
                    "chain": _short(env_id),
                    "variant": variant,
                    "fewer top samples to convergence (%)": _pct_fewer(
                        float(np.mean([s["top_to_conv"] for s in other])), b_top
                    ),
                    "lower cost to convergence (%)": _pct_fewer(
                        float(np.mean([s["cost_to_conv"] for s in other])), b_cost
                    ),
                    "lower total cost (%)": _pct_fewer(
                        float(np.mean([s["total_cost"] for s in other])), b_total
                    ),
                }
            )
    fig, axes = subplots(len(envs), width=3.6)
    csv_rows = []
    for ax, env_id in zip(axes[0], envs, strict=True):
        for label, rs in groups.items():
            if rs[0]["trial"]["env_id"] != env_id:
                continue
            x, runs = on_grid(
                [np.asarray(r["curve"]["top"]) for r in rs],
                [np.asarray(r["curve"]["greedy_return"]) for r in rs],
            )
            shaded(ax, x, runs, label.split(" ", 1)[1])
            for r in rs:
                c = r["curve"]
                csv_rows += [
                    {
                        "chain": _short(env_id),
                        "variant": label.split(" ", 1)[1],
                        "seed": r["trial"]["seed"],
                        "all_samples": int(c["step"][i]),
                        "top_samples": int(c["top"][i]),
                        "cost": float(np.asarray(c["samples"][i]) @ costs[env_id]),
                        "greedy_return": float(c["greedy_return"][i]),
                    }
                    for i in range(len(c["step"]))
                ]
        ax.set_title(_short(env_id))
        ax.set_xlabel("top-level samples")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("greedy return at the top")
    fig.suptitle("Cross-fidelity GPs and cost-aware switching against the paper's learners")
    save(fig, out / "cross_fidelity.png")
    write_csv(out / "cross_fidelity.csv", csv_rows)
    write_csv(out / "runs.csv", runs_rows)
    write_csv(out / "ratios.csv", ratio_rows)
    notes = [
        "Mean ± std over seeds. GP-VI-MFRL on the GridNav chains, GPQ-MFRL on LaserNav, learner "
        "defaults otherwise. Cost: Σ_k samples_k · c_k with the chain's costs per sample. "
        "First top-level sample: the sample (all levels) at which the learner first went to the "
        "top, over the runs that did (how many in brackets). ms / sample includes the greedy "
        "evaluations.",
        "Against the `paper` variant of the same chain (of the means):",
        markdown_table(ratio_rows),
        convergence_note(),
    ]
    return write_summary(
        out,
        "cross-fidelity: cross-fidelity GPs and cost-aware switching",
        rows,
        notes,
        ["cross_fidelity.png"],
        ["cross_fidelity.csv", "runs.csv", "ratios.csv"],
    )


#: The experiments of this module, in ``mfrl list`` order.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "cross-fidelity",
        "cross-fidelity GPs, cost-aware switching (GridNav, GridNav3, LaserNav)",
        cross_fidelity_trials,
        _analyse,
        3,
    ),
)
