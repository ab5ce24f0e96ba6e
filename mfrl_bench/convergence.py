"""When a learner has converged: the one definition every experiment and table uses.

**Definition.** Every ``eval_every`` samples the learner's greedy policy is run on a separate copy
of the chain pinned at the top level (those evaluation samples are not counted). Its return
``G_j`` after ``n_j`` top-level samples forms a curve. The *final* return ``G*`` is the mean of the
last ``tail`` evaluations. The run has converged at the first evaluation ``j`` from which every
later return stays within ``tol`` (5%) of ``G*``: ``|G_k - G*| <= tol * |G*|`` for all
``k >= j`` (when ``G* = 0``, ``tol`` times the range of the curve instead). The samples to
convergence are ``n_j``. A run that only settles at its last evaluations therefore reports (nearly)
its whole budget, a lower bound on what it would need.

A run can also converge to a poor policy (on GridNav: one that never reaches the goal), so the
tables add a second figure, **samples to the target**: the samples at the first evaluation from
which every later return stays at or above ``target - tol * |target|``, where the target is the
best final return of any run in the table; a run that never gets there counts its whole budget
(a lower bound, flagged as censored).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "CONVERGENCE_TAIL",
    "CONVERGENCE_TOL",
    "convergence_index",
    "samples_to_convergence",
    "samples_to_target",
    "trial_convergence",
]

#: Fraction of the final return the greedy return must stay within.
CONVERGENCE_TOL = 0.05
#: Evaluations averaged into the final return.
CONVERGENCE_TAIL = 3


def convergence_index(
    returns: ArrayLike, tol: float = CONVERGENCE_TOL, tail: int = CONVERGENCE_TAIL
) -> int:
    """Index of the first evaluation from which the returns stay near their final value.

    Args:
        returns: Greedy returns, one per evaluation, in order, shape ``(m,)``.
        tol: Allowed deviation, as a fraction of ``|final|`` (of the range when ``final = 0``).
        tail: Evaluations averaged into the final value.

    Returns:
        The index ``j`` (``0 <= j < m``).

    Raises:
        ValueError: When ``returns`` is empty.

    Example:
        >>> convergence_index([0.0, 50.0, 100.0, 100.0, 100.0])
        2
    """
    g = np.asarray(returns, dtype=np.float64).reshape(-1)
    if g.size == 0:
        raise ValueError("no evaluations to judge convergence from")
    final = float(np.mean(g[-min(tail, g.size) :]))
    band = tol * (abs(final) if final != 0.0 else float(g.max() - g.min()))
    outside = np.flatnonzero(np.abs(g - final) > band + 1e-12)
    if outside.size == 0:
        return 0
    # the last evaluation itself off the final mean: not settled, report the whole budget
    return int(min(outside[-1] + 1, g.size - 1))


def samples_to_convergence(
    samples: Sequence[float] | ArrayLike,
    returns: ArrayLike,
    tol: float = CONVERGENCE_TOL,
    tail: int = CONVERGENCE_TAIL,
) -> float:
    """Samples (e.g. top-level ones) at the evaluation where the run converged.

    Args:
        samples: Sample count at each evaluation, shape ``(m,)``.
        returns: Greedy return at each evaluation, shape ``(m,)``.
        tol: See :func:`convergence_index`.
        tail: See :func:`convergence_index`.

    Returns:
        ``samples[convergence_index(returns)]``.

    Example:
        >>> samples_to_convergence([0, 10, 20, 30, 40], [0.0, 50.0, 100.0, 100.0, 100.0])
        20.0
    """
    n = np.asarray(samples, dtype=np.float64).reshape(-1)
    return float(n[convergence_index(returns, tol, tail)])


def samples_to_target(
    samples: Sequence[float] | ArrayLike,
    returns: ArrayLike,
    target: float,
    tol: float = CONVERGENCE_TOL,
) -> tuple[float, bool]:
    """Samples from which the greedy return stays at or above ``target`` (within ``tol``).

    Args:
        samples: Sample count at each evaluation, shape ``(m,)``.
        returns: Greedy return at each evaluation, shape ``(m,)``.
        target: The return to reach, e.g. the best final return of any run compared.
        tol: Allowed shortfall, as a fraction of ``|target|``.

    Returns:
        ``(n, reached)``: the samples at the first evaluation from which every later return is
        at least ``target - tol * |target|``, and ``True``; or the last evaluation's samples (the
        whole budget, a lower bound) and ``False`` when the last return falls short.

    Raises:
        ValueError: When ``samples`` and ``returns`` are empty or differ in length.

    Example:
        >>> samples_to_target([0, 10, 20, 30], [0.0, 100.0, 0.0, 100.0], target=100.0)
        (30.0, True)
        >>> samples_to_target([0, 10, 20, 30], [0.0, 100.0, 0.0, 0.0], target=100.0)
        (30.0, False)
    """
    n = np.asarray(samples, dtype=np.float64).reshape(-1)
    g = np.asarray(returns, dtype=np.float64).reshape(-1)
    if g.size == 0 or g.size != n.size:
        raise ValueError(f"need as many samples as returns (> 0), got {n.size} and {g.size}")
    short = np.flatnonzero(g < target - tol * abs(target) - 1e-12)
    if short.size == 0:
        return float(n[0]), True
    if short[-1] == g.size - 1:
        return float(n[-1]), False
    return float(n[short[-1] + 1]), True


def trial_convergence(result: dict[str, Any]) -> dict[str, float]:
    """Convergence of one trial's greedy-return curve.

    Args:
        result: What :func:`~mfrl_bench.trials.run_trial` returned.

    Returns:
        ``top`` (top-level samples to convergence), ``total`` (samples at every level by then),
        ``top_share`` (``top / total`` then), ``final_return`` (the final value ``G*``) and
        ``final_value`` (``V(s0)`` at the last evaluation).
    """
    curve = result["curve"]
    g = np.asarray(curve["greedy_return"], dtype=np.float64)
    j = convergence_index(g)
    top, total = float(curve["top"][j]), float(curve["step"][j])
    return {
        "top": top,
        "total": total,
        "top_share": top / total if total > 0 else float("nan"),
        "final_return": float(np.mean(g[-min(CONVERGENCE_TAIL, g.size) :])),
        "final_value": float(np.asarray(curve["value"], dtype=np.float64)[-1]),
    }
