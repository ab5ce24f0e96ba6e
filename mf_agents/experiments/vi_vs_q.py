"""vi-vs-q: GP-VI-MFRL against GPQ-MFRL (DESIGN.md §4).

Runs on GridNav: GP-VI-MFRL plans over a grid of *states* and treats the observation as the
state, while LaserNav's observation is seven laser readings, not the pose its grid covers.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mf_agents.experiments.model_based import GRIDNAV
from mf_agents.experiments.model_free import _cum_rows, _reward_figure
from mf_agents.experiments.plotting import write_csv, write_summary
from mf_agents.experiments.tables import (
    Result,
    by_label,
    convergence_note,
    convergence_rows,
    markdown_table,
    mean_samples_to_best,
    ratio_rows,
)
from mf_agents.experiments.trials import Experiment, Trial

__all__ = ["EXPERIMENTS"]


def _vi_vs_q_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    # GP-VI-MFRL reaches GridNav's goal after about 600 top-level samples (2500 in all)
    top, total, every = (30, 150, 30) if smoke else (1000, 5000, 100)
    return [
        Trial("vi-vs-q", learner, GRIDNAV, total, s, top_steps=top, eval_every=every)
        for learner in ("gpvi-mfrl", "gpq-mfrl")
        for s in seeds
    ]


def _vi_vs_q_analyse(results: Sequence[Result], out: Path) -> list[str]:
    groups = by_label(results)
    _reward_figure(groups, out, "vi_vs_q", "GridNav: GP-VI-MFRL against GPQ-MFRL")
    top = min(len(r["top_rewards"]) for r in results)
    rows = _cum_rows(groups, top)
    conv, _ = convergence_rows(groups)
    # a learner that settles on a poor policy "converges" early: compare samples to the best return
    ratios = ratio_rows(
        mean_samples_to_best(groups), [("gpvi-mfrl", "gpq-mfrl")], "model-based needs fewer samples"
    )
    write_csv(out / "convergence.csv", conv)
    notes = [
        "Run on GridNav, not on the laser chain: GP-VI-MFRL plans on a grid over the states and "
        "takes the observation as the state, but LaserNav's observation is seven laser "
        "readings, not the pose its grid covers, so GP-VI-MFRL cannot run there. GridNav is "
        "the chain both learners can run.",
        markdown_table(conv),
        "Ratio of the mean top-level samples to the best return (a run that never reaches it "
        "counts its whole top-level budget, so a lower bound for that learner):",
        markdown_table(ratios),
        convergence_note(),
    ]
    return write_summary(
        out,
        "vi-vs-q: GP-VI-MFRL vs GPQ-MFRL",
        rows,
        notes,
        ["vi_vs_q.png"],
        ["vi_vs_q.csv", "convergence.csv"],
    )


#: The experiments of this module.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "vi-vs-q",
        "GP-VI-MFRL vs GPQ-MFRL cumulative reward (GridNav: GP-VI needs pose observations)",
        _vi_vs_q_trials,
        _vi_vs_q_analyse,
        5,
    ),
)
