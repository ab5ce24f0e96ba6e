"""The numbers the experiments' tables print, formatted one way everywhere.

Every experiment module builds its ``summary.md`` rows from these helpers: numbers (:func:`fmt`,
:func:`mean_std`), markdown tables (:func:`markdown_table`), and the convergence figures that
several experiments compare learners by (:func:`convergence_rows`, :func:`top_samples_to_best`,
:func:`ratio_rows`). A result is what
:func:`~mf_agents.experiments.trials.run_trial` returns.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mf_agents.experiments.convergence import (
    CONVERGENCE_TOL,
    samples_to_target,
    trial_convergence,
)

__all__ = [
    "Result",
    "by_label",
    "censored_note",
    "convergence_note",
    "convergence_rows",
    "fmt",
    "markdown_table",
    "mean_samples_to_best",
    "mean_std",
    "ratio_rows",
    "top_samples_to_best",
]

#: One trial's result, as :func:`~mf_agents.experiments.trials.run_trial` returns it.
Result = dict[str, Any]


def fmt(value: float, digits: int = 1) -> str:
    """A number as the tables print it (``"nan"`` for a missing one, ``1.2e+30`` for a huge one).

    Example:
        >>> fmt(3.14159, 2), fmt(float("nan")), fmt(2.5e7)
        ('3.14', 'nan', '2.50e+07')
    """
    if value is None or not np.isfinite(value):
        return "nan"
    return f"{value:.2e}" if abs(value) >= 1e6 else f"{value:.{digits}f}"


def mean_std(values: Sequence[float], digits: int = 1) -> str:
    """``"mean ± std"`` of ``values`` (population std, over seeds), both with ``digits`` decimals.

    Example:
        >>> mean_std([1.0, 2.0, 3.0])
        '2.0 ± 0.8'
        >>> mean_std([10, 20], 0)
        '15 ± 5'
    """
    v = np.asarray(values, dtype=np.float64)
    return f"{fmt(float(np.mean(v)), digits)} ± {fmt(float(np.std(v)), digits)}"


def markdown_table(rows: Sequence[dict[str, str]]) -> str:
    """``rows`` (formatted strings, the first row's keys as header) as a markdown table.

    Example:
        >>> print(markdown_table([{"a": "1", "b": "2"}]))
        | a | b |
        |---|---|
        | 1 | 2 |
        >>> markdown_table([])
        ''
    """
    if not rows:
        return ""
    keys = list(rows[0])
    head = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    return "\n".join(head + ["| " + " | ".join(r[k] for k in keys) + " |" for r in rows])


def censored_note(runs: Sequence[tuple[float, bool]]) -> str:
    """What a table adds after samples to a target when some runs never reached it.

    Args:
        runs: ``(samples, reached)`` per run, as
            [`samples_to_target`][mf_agents.experiments.convergence.samples_to_target] returns.

    Returns:
        ``""`` when every run reached the target, else how many did not (a lower bound).

    Example:
        >>> censored_note([(10.0, True), (40.0, False)])
        ' (1 never: a lower bound)'
        >>> censored_note([(10.0, True)])
        ''
    """
    missed = sum(not reached for _, reached in runs)
    return f" ({missed} never: a lower bound)" if missed else ""


def convergence_note() -> str:
    """The convergence definition of :mod:`mf_agents.experiments.convergence`, on one line."""
    from mf_agents.experiments.convergence import __doc__ as doc

    return "Convergence: " + " ".join((doc or "").split("**Definition.**")[-1].split())


def by_label(results: Sequence[Result]) -> dict[str, list[Result]]:
    """Results grouped by their trial's label (the learner's name when unlabelled), in order.

    Example:
        >>> rs = [{"trial": {"label": "", "learner": "gpq"}}, {"trial": {"label": "x"}}]
        >>> list(by_label(rs))
        ['gpq', 'x']
    """
    out: dict[str, list[Result]] = {}
    for r in results:
        out.setdefault(r["trial"]["label"] or r["trial"]["learner"], []).append(r)
    return out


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
    """Per label, the mean of :func:`top_samples_to_best` (a run that never reaches the best
    return counts the top-level samples it took)."""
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
                "top samples to convergence": mean_std(top, 0),
                "all samples to convergence": mean_std([c["total"] for c in conv], 0),
                "top samples to the best return": mean_std([n for n, _ in to_best[label]], 0)
                + censored_note(to_best[label]),
                "final greedy return": mean_std([c["final_return"] for c in conv]),
                f"runs within {CONVERGENCE_TOL:.0%} of the best return": f"{good}/{len(conv)}",
                "final V(s0)": mean_std([c["final_value"] for c in conv]),
            }
        )
    return rows, means


def ratio_rows(
    means: dict[str, float], pairs: Sequence[tuple[str, str]], paper: str
) -> list[dict[str, str]]:
    """``learner / baseline`` of a per-label mean (e.g. top-level samples), with the paper's claim.

    Args:
        means: Label → the mean to compare (e.g. from :func:`convergence_rows` or
            :func:`mean_samples_to_best`).
        pairs: ``(learner, baseline)`` labels; a pair with a label missing from ``means`` is
            skipped.
        paper: What the paper reports, for the last column.

    Example:
        >>> ratio_rows({"a": 30.0, "b": 60.0}, [("a", "b")], "40%")[0]["fewer real samples (%)"]
        '50'
    """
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
