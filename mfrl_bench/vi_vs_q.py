"""vi-vs-q: GP-VI-MFRL against GPQ-MFRL (docs/algorithms.md), on LaserNav and on GridNav.

On LaserNav (the paper's chain, 7 beams) GP-VI-MFRL plans on the laser readings: the chain's
planning inputs are `mf_gym.envs.lasernav.readings` (3 bins per beam, the lowest the collision
region), its GPs learn the next reading of each beam. GridNav, where GP-VI-MFRL plans on the
states, is kept as a second table. Every trial is labelled with its chain.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.grid import Row, trial_grid
from mfrl_bench.model_based import GRIDNAV
from mfrl_bench.model_free import LASERNAV, _cum_rows, _reward_figure
from mfrl_bench.plotting import (
    on_grid,
    save,
    shaded,
    shaded_ragged,
    subplots,
    write_csv,
    write_summary,
)
from mfrl_bench.spec import Experiment, Trial
from mfrl_bench.tables import (
    Result,
    by_label,
    convergence_note,
    convergence_rows,
    markdown_table,
    mean_samples_to_best,
    mean_std,
    ratio_rows,
)

__all__ = ["CHAINS", "EXPERIMENTS", "LASER_BUDGET", "LEARNERS"]

#: The two learners compared.
LEARNERS = ("gpvi-mfrl", "gpq-mfrl")
#: The chains, by the name their trials' labels carry: LaserNav first (the paper's table).
CHAINS = {"LaserNav": LASERNAV, "GridNav": GRIDNAV}
#: LaserNav: samples over all levels, top-level cap, samples between greedy evaluations, cap
#: on an evaluation episode. Every run stops at 100 real samples: GP-VI-MFRL gets there after
#: about 380 samples below the top (10 seeds; about 85 s a run, its planner's cost), GPQ-MFRL
#: after about 1700 (1164 / 518 per level; with 1000 in all seed 0 stays below: 693 / 307 / 0).
LASER_BUDGET = (3000, 100, 50, 200)


def _label(learner: str, chain: str) -> str:
    return f"{learner}, {chain}"


def _vi_vs_q_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    total, top, every, cap = (40, 10, 20, 20) if smoke else LASER_BUDGET
    laser = {"top_steps": top, "eval_every": every, "eval_max_steps": cap}
    rows = [
        Row(learner, LASERNAV, total, _label(learner, "LaserNav"), settings=laser)
        for learner in LEARNERS
    ]
    # GP-VI-MFRL reaches GridNav's goal after about 600 top-level samples (2500 in all)
    top, total, every = (30, 150, 30) if smoke else (1000, 5000, 100)
    grid = {"top_steps": top, "eval_every": every}
    rows += [
        Row(learner, GRIDNAV, total, _label(learner, "GridNav"), settings=grid)
        for learner in LEARNERS
    ]
    return trial_grid("vi-vs-q", rows, seeds)


def _chain_groups(results: Sequence[Result], chain: str) -> dict[str, list[Result]]:
    return by_label([r for r in results if r["trial"]["env_id"] == CHAINS[chain]])


def _laser_rows(groups: dict[str, list[Result]]) -> list[dict[str, str]]:
    """Per learner: where its samples went, the reward of its real samples, its greedy return.

    The cumulative reward is over the first ``N`` real samples, ``N`` the fewest any run that
    reached the top level took; runs that never reached it are counted in the first column. The
    middle level's (the paper's measure) is over the first ``M`` samples there, ``M`` the fewest
    any run took.
    A collision is a negative reward (LaserNav pays the sum of the readings, −50 on one).
    """
    reached = [len(r["top_rewards"]) for rs in groups.values() for r in rs if len(r["top_rewards"])]
    at = min(reached, default=0)
    mids = [r["level_rewards"][1] for rs in groups.values() for r in rs if "level_rewards" in r]
    mid_at = min((len(m) for m in mids), default=0)
    rows = []
    for label, rs in groups.items():
        up = [r for r in rs if len(r["top_rewards"])]
        samples = np.asarray([r["samples_per_fidelity"] for r in rs], dtype=np.float64)
        rows.append(
            {
                "learner": label,
                "runs reaching the top": f"{len(up)}/{len(rs)}",
                "samples per level": " / ".join(f"{m:.0f}" for m in samples.mean(axis=0)),
                f"cumulative reward, first {at} real samples": (
                    mean_std([float(np.sum(r["top_rewards"][:at])) for r in up], 0) if up else "nan"
                ),
                f"collisions in the first {at}": (
                    mean_std([float(np.sum(r["top_rewards"][:at] < 0)) for r in up], 1)
                    if up
                    else "nan"
                ),
                f"cumulative reward, first {mid_at} middle-level samples": (
                    mean_std([float(np.sum(r["level_rewards"][1][:mid_at])) for r in rs], 0)
                    if mids and all("level_rewards" in r for r in rs)
                    else "not recorded"
                ),
                "mean reward per real sample": (
                    mean_std([float(np.mean(r["top_rewards"])) for r in up], 1) if up else "nan"
                ),
                "final greedy return": mean_std(
                    [float(r["curve"]["greedy_return"][-1]) for r in rs], 0
                ),
                "wall-clock (s)": mean_std([r["wall_time"] for r in rs], 1),
            }
        )
    return rows


def _laser_figure(groups: dict[str, list[Result]], out: Path) -> list[dict[str, Any]]:
    """The greedy top-level return against the samples of the middle level and of all levels,
    and the cumulative reward of the real samples; the plotted curves as CSV rows."""
    fig, axes = subplots(4, width=3.6)
    rows: list[dict[str, Any]] = []
    for label, rs in groups.items():
        middle = [np.asarray(r["curve"]["samples"])[:, 1] for r in rs]
        every = [np.asarray(r["curve"]["step"]) for r in rs]
        greedy = [np.asarray(r["curve"]["greedy_return"]) for r in rs]
        for ax, xs in ((axes[0, 0], middle), (axes[0, 1], every)):
            # a run keeps its last value once its budget is spent: no curve to the right of it
            x, g = on_grid(xs, greedy)
            shaded(ax, x, g, label)
        shaded_ragged(axes[0, 2], [np.cumsum(r["top_rewards"]) for r in rs], label)
        # the paper's measure: cumulative reward in the middle level against its samples
        mids = [np.cumsum(r["level_rewards"][1]) for r in rs if "level_rewards" in r]
        shaded_ragged(axes[0, 3], mids, label)
        for r, m, a, g in zip(rs, middle, every, greedy, strict=True):
            rows += [
                {
                    "learner": label,
                    "seed": r["trial"]["seed"],
                    "samples": int(a[j]),
                    "middle_samples": int(m[j]),
                    "top_samples": int(r["curve"]["top"][j]),
                    "greedy_return": float(g[j]),
                }
                for j in range(len(a))
            ]
    axes[0, 0].set_xlabel("samples in the middle level (pymunk)")
    axes[0, 1].set_xlabel("samples, all levels")
    for ax in axes[0, :2]:
        ax.set_ylabel("greedy return at the top level")
    axes[0, 2].set_xlabel("real (top-level) samples")
    axes[0, 2].set_ylabel("cumulative reward of the real samples")
    axes[0, 3].set_xlabel("samples in the middle level (pymunk)")
    axes[0, 3].set_ylabel("cumulative reward in the middle level")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("LaserNav: GP-VI-MFRL (planning on readings) against GPQ-MFRL")
    save(fig, out / "vi_vs_q_lasernav.png")
    header = ["learner", "seed", "samples", "middle_samples", "top_samples", "greedy_return"]
    write_csv(out / "vi_vs_q_lasernav.csv", rows, header)
    return rows


def _vi_vs_q_analyse(results: Sequence[Result], out: Path) -> list[str]:
    laser = _chain_groups(results, "LaserNav")
    grid = _chain_groups(results, "GridNav")
    cap = next(iter(laser.values()))[0]["trial"]["eval_max_steps"] if laser else None
    _laser_figure(laser, out)
    _reward_figure(grid, out, "vi_vs_q_gridnav", "GridNav: GP-VI-MFRL against GPQ-MFRL")
    laser_rows = _laser_rows(laser)
    top = min((len(r["top_rewards"]) for rs in grid.values() for r in rs), default=0)
    grid_rows = _cum_rows(grid, top)
    conv, _ = convergence_rows(grid)
    # a learner that settles on a poor policy "converges" early: compare samples to the best return
    pairs = [(_label("gpvi-mfrl", "GridNav"), _label("gpq-mfrl", "GridNav"))]
    ratios = ratio_rows(mean_samples_to_best(grid), pairs, "model-based needs fewer samples")
    write_csv(out / "gridnav.csv", grid_rows)
    write_csv(out / "convergence.csv", conv)
    notes = [
        "LaserNav (kinematic → pymunk → pybullet, 7 beams): GP-VI-MFRL plans on the readings, "
        "3 bins per beam (2187 cells × 19 actions), the lowest bin the collision region "
        "(a reading below 0.3 m); GPQ-MFRL learns Q on the readings. Samples per level are "
        "kinematic / physics / bullet; the real samples are the bullet level's, the cumulative "
        "reward is theirs. The greedy return is one episode at the top level, at most "
        f"{cap} steps.",
        "GridNav (the second table): GP-VI-MFRL plans on the grid of states.",
        markdown_table(grid_rows),
        markdown_table(conv),
        "Ratio of the mean top-level samples to the best return on GridNav (a run that never "
        "reaches it counts its whole top-level budget, so a lower bound for that learner):",
        markdown_table(ratios),
        convergence_note(),
    ]
    return write_summary(
        out,
        "vi-vs-q: GP-VI-MFRL vs GPQ-MFRL",
        laser_rows,
        notes,
        ["vi_vs_q_lasernav.png", "vi_vs_q_gridnav.png"],
        ["vi_vs_q_lasernav.csv", "vi_vs_q_gridnav.csv", "gridnav.csv", "convergence.csv"],
    )


#: The experiments of this module.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "vi-vs-q",
        "GP-VI-MFRL vs GPQ-MFRL cumulative reward on LaserNav (planning on laser readings) "
        "and GridNav",
        _vi_vs_q_trials,
        _vi_vs_q_analyse,
        10,
    ),
)
