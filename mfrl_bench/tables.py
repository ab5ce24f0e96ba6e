"""The numbers the experiments' tables print, formatted one way everywhere.

Every experiment module builds its ``summary.md`` rows from these helpers: numbers (:func:`fmt`,
:func:`mean_std`), markdown tables (:func:`markdown_table`), and the convergence figures that
several experiments compare learners by (:func:`convergence_rows`, :func:`top_samples_to_best`,
:func:`ratio_rows`), and the reward-level figures of the model-free tables with their bootstrap
confidence intervals (:func:`running_level`, :func:`samples_to_level`, :func:`bootstrap_ratio`).
A result is what
:func:`~mfrl_bench.trials.run_trial` returns.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from mfrl_bench import convergence
from mfrl_bench.convergence import (
    CONVERGENCE_TOL,
    samples_to_target,
    trial_convergence,
)
from mfrl_bench.spec import Result

__all__ = [
    "Result",
    "bootstrap_ratio",
    "by_label",
    "censored_note",
    "chain_costs",
    "convergence_note",
    "convergence_rows",
    "fmt",
    "markdown_table",
    "mean_samples_to_best",
    "mean_std",
    "ratio_rows",
    "row_name",
    "running_level",
    "samples_to_level",
    "top_samples_to_best",
]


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
            [`samples_to_target`][mfrl_bench.convergence.samples_to_target] returns.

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
    """The convergence definition of :mod:`mfrl_bench.convergence`, on one line."""
    return "Convergence: " + " ".join(
        (convergence.__doc__ or "").split("**Definition.**")[-1].split()
    )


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
    ``groups``; see [`samples_to_target`][mfrl_bench.convergence.samples_to_target]. A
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


def running_level(rewards: Sequence[float] | np.ndarray, window: int) -> np.ndarray:
    """The running reward per step: the mean of each ``window`` consecutive rewards.

    Args:
        rewards: Rewards in the order they were earned, shape ``(n,)``.
        window: Samples per mean, ``>= 1``.

    Returns:
        Shape ``(max(n - window + 1, 0),)``; entry ``i`` is the mean of samples ``i … i +
        window - 1``, the level reached after ``i + window`` samples.

    Raises:
        ValueError: When ``window`` is below 1.

    Example:
        >>> running_level([0.0, 2.0, 4.0, 6.0], 2).tolist()
        [1.0, 3.0, 5.0]
    """
    if int(window) < 1:
        raise ValueError(f"window must be at least 1, got {window}")
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    if r.size < window:
        return np.zeros(0)
    c = np.concatenate([[0.0], np.cumsum(r)])
    return (c[window:] - c[:-window]) / window


def samples_to_level(
    rewards: Sequence[float] | np.ndarray, target: float, window: int
) -> tuple[float, bool]:
    """Samples taken until the running reward per step (:func:`running_level`) first reaches
    ``target``, and whether it did.

    A run that never reaches it counts every sample it took (a lower bound on the samples it
    needs); one with fewer than ``window`` samples counts those.

    Raises:
        ValueError: When ``window`` is below 1 or ``target`` is not finite.

    Example:
        >>> samples_to_level([0.0, 2.0, 4.0, 6.0], 3.0, 2)
        (3.0, True)
        >>> samples_to_level([0.0, 2.0], 3.0, 2)
        (2.0, False)
    """
    if not np.isfinite(target):
        raise ValueError(f"target must be a finite reward level, got {target}")
    level = running_level(rewards, window)
    hit = np.flatnonzero(level >= target)
    if hit.size:
        return float(hit[0] + window), True
    return float(len(np.asarray(rewards).reshape(-1))), False


def bootstrap_ratio(
    numerator: Sequence[float],
    denominator: Sequence[float],
    n_boot: int = 10_000,
    level: float = 0.95,
    paired: bool = True,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``mean(numerator) / mean(denominator)`` with a percentile bootstrap confidence interval.

    Each replicate resamples the seeds with replacement: with ``paired=True`` one draw of seed
    indices serves both sides (the runs of both learners share their seeds), else each side is
    resampled on its own. A replicate whose denominator mean is not positive is dropped.

    Args:
        numerator: One value per seed (e.g. a learner's real samples to a reward level).
        denominator: One value per seed (the baseline's).
        n_boot: Bootstrap replicates, ``>= 1``.
        level: Coverage of the interval, in ``(0, 1)``.
        paired: Resample the seeds of both sides together (needs equal lengths).
        seed: Seeds the resampling, so the table is reproducible.

    Returns:
        ``(ratio, low, high)``; NaN for all three when the denominator's mean is not positive.

    Raises:
        ValueError: Naming the culprit, for an empty or non-finite side, unequal lengths when
            paired, ``n_boot < 1`` or ``level`` outside ``(0, 1)``.

    Example:
        >>> ratio, low, high = bootstrap_ratio([40, 50, 60], [100, 100, 100])
        >>> ratio, bool(0.4 <= low <= ratio <= high <= 0.6)
        (0.5, True)
    """
    num = np.asarray(numerator, dtype=np.float64).reshape(-1)
    den = np.asarray(denominator, dtype=np.float64).reshape(-1)
    for name, side in (("numerator", num), ("denominator", den)):
        if side.size == 0:
            raise ValueError(f"bootstrap_ratio: the {name} has no values")
        if not np.all(np.isfinite(side)):
            raise ValueError(f"bootstrap_ratio: the {name} has non-finite values: {side}")
    if paired and num.size != den.size:
        raise ValueError(
            f"bootstrap_ratio: paired sides need one value per seed each, got {num.size} and "
            f"{den.size} (paired=False resamples them independently)"
        )
    if int(n_boot) < 1:
        raise ValueError(f"n_boot must be at least 1, got {n_boot}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    nan = float("nan")
    if den.mean() <= 0:
        return nan, nan, nan
    rng = np.random.default_rng(seed)
    i = rng.integers(num.size, size=(int(n_boot), num.size))
    j = i if paired else rng.integers(den.size, size=(int(n_boot), den.size))
    n_mean, d_mean = num[i].mean(axis=1), den[j].mean(axis=1)
    ratios = n_mean[d_mean > 0] / d_mean[d_mean > 0]
    tail = 50.0 * (1.0 - level)
    low, high = np.percentile(ratios, [tail, 100.0 - tail])
    return float(num.mean() / den.mean()), float(low), float(high)


def row_name(label: str) -> str:
    """A trial label's learner part: ``"LaserNav: MF-DQN"`` → ``"MF-DQN"`` (labels of experiments
    over several chains are ``"<chain>: <row>"``).

    Example:
        >>> row_name("LaserNav: MF-DQN"), row_name("GPQ")
        ('MF-DQN', 'GPQ')
    """
    return label.split(": ", 1)[-1]


def chain_costs(env_id: str) -> NDArray[np.float64]:
    """The cost per sample of each level of a registered chain, lowest first."""
    import gymnasium as gym

    import mf_gym  # noqa: F401

    env = gym.make(env_id)
    costs = np.asarray(env.unwrapped.costs, dtype=np.float64)  # type: ignore[attr-defined]
    env.close()
    return costs
