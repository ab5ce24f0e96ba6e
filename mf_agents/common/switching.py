"""The fidelity-switching rules shared by the multi-fidelity learners (docs/algorithms.md).

At level ``i``, for the chosen action ``a_t``:

* if ``std_i(s_t, a_t) <= sigma_th``, set ``model_changed``;
* if ``i > 0``, ``model_changed`` and ``std_{i-1}(ρ_i(s_t), a_t) >= sigma_th``: go **down** to
  ``i - 1`` without acting (the cheaper level does not know this pair yet);
* after acting: if more than ``window`` steps were taken at this level since arriving, ``i`` is not
  the top, and the sum of ``std_i`` over the last ``window`` executed pairs (each as it was when
  the pair was chosen, before its sample was absorbed) is at most ``sigma_sum_th``: go **up** to
  ``i + 1``.

Arriving at a level clears ``model_changed`` and the window. σ is the posterior **standard
deviation** throughout. Tabular learners use the same rule with ``std = 0`` for a known pair and
``1`` for an unknown one.

**Cost-aware switching** (beyond the paper; ``costs`` given): going up from ``i`` to ``i + 1``
needs the window's sum at most ``sigma_sum_th · (c_i / c_{i+1})^κ`` instead, with ``c`` the
chain's cost per sample of each level and ``κ = cost_exponent``. A level ten times dearer than
the one below is entered once the window's uncertainty has fallen to ``10^-κ`` of the usual
threshold, so the learner spends more cheap samples before each expensive one. ``κ = 0`` is the
paper's rule; the down rule is unchanged.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["SwitchEvent", "SwitchingRule"]


@dataclass(frozen=True)
class SwitchEvent:
    """One change of level: at sample ``step`` (all levels counted), ``from_level → to_level``."""

    step: int
    from_level: int
    to_level: int
    reason: str


class SwitchingRule:
    """Decides when a learner moves down or up the chain.

    Args:
        n_fidelities: Number of levels ``d``.
        sigma_th: σ_th, a pair is known at a level when its posterior std is at most this.
        sigma_sum_th: σ_th^sum, go up when the last ``window`` stds sum to at most this.
        window: L, the length of that window.
        costs: Cost per sample of each level, lowest first, shape ``(n_fidelities,)``: makes the
            up rule cost-aware (see the module); ``None`` for the paper's rule.
        cost_exponent: κ of the cost-aware rule.

    Raises:
        ValueError: On a negative threshold, a window shorter than one, costs that are not one
            positive entry per level, or a negative ``cost_exponent``.

    Example:
        >>> rule = SwitchingRule(3, 0.3, 1.0, 5, costs=[1.0, 10.0, 100.0], cost_exponent=0.5)
        >>> round(rule.up_threshold(0), 3)
        0.316
    """

    def __init__(
        self,
        n_fidelities: int,
        sigma_th: float,
        sigma_sum_th: float,
        window: int,
        costs: Sequence[float] | NDArray[np.float64] | None = None,
        cost_exponent: float = 0.5,
    ) -> None:
        if sigma_th < 0:
            raise ValueError(f"sigma_th must be >= 0, got {sigma_th}")
        if sigma_sum_th < 0:
            raise ValueError(f"sigma_sum_th must be >= 0, got {sigma_sum_th}")
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.n_fidelities = int(n_fidelities)
        self.sigma_th = float(sigma_th)
        self.sigma_sum_th = float(sigma_sum_th)
        self.window = int(window)
        if not (np.isfinite(cost_exponent) and cost_exponent >= 0):
            raise ValueError(f"cost_exponent must be finite and >= 0, got {cost_exponent}")
        self.cost_exponent = float(cost_exponent)
        self.costs: NDArray[np.float64] | None = None
        if costs is not None:
            arr = np.asarray(costs, dtype=np.float64).reshape(-1)
            if arr.shape != (self.n_fidelities,) or not np.all(np.isfinite(arr) & (arr > 0)):
                raise ValueError(
                    f"cost-aware switching needs one positive cost per level "
                    f"({self.n_fidelities}), got {np.asarray(costs).tolist()}"
                )
            self.costs = arr
        self.model_changed = False
        self.steps_at_level = 0
        self._recent: deque[float] = deque(maxlen=self.window)
        self.history: list[SwitchEvent] = []

    def before_action(self, level: int, std_here: float, std_below: float | None) -> int | None:
        """Check the chosen pair before acting; returns ``level - 1`` to go down, else ``None``.

        Args:
            level: The current level ``i``.
            std_here: ``std_i(s_t, a_t)``.
            std_below: ``std_{i-1}(ρ_i(s_t), a_t)``, or ``None`` at level 0.
        """
        if std_here <= self.sigma_th:
            self.model_changed = True
        if level > 0 and self.model_changed and std_below is not None:
            if std_below >= self.sigma_th:
                return level - 1
        return None

    def up_threshold(self, level: int) -> float:
        """The bound on the window's sum for going up from ``level``.

        ``sigma_sum_th``, or ``sigma_sum_th · (c_level / c_{level+1})^κ`` when cost-aware.
        """
        if self.costs is None or level >= self.n_fidelities - 1:
            return self.sigma_sum_th
        ratio = float(self.costs[level] / self.costs[level + 1])
        return self.sigma_sum_th * ratio**self.cost_exponent

    def after_action(self, level: int, std_executed: float) -> int | None:
        """Record the executed pair's std; returns ``level + 1`` to go up, else ``None``."""
        self.steps_at_level += 1
        self._recent.append(float(std_executed))
        if (
            self.steps_at_level > self.window
            and level < self.n_fidelities - 1
            and sum(self._recent) <= self.up_threshold(level)
        ):
            return level + 1
        return None

    def record(self, step: int, from_level: int, to_level: int, reason: str) -> None:
        """Note a switch in the history and start afresh at the new level."""
        self.history.append(SwitchEvent(step, from_level, to_level, reason))
        self.arrive()

    def arrive(self) -> None:
        """Clear ``model_changed`` and the window, as on arriving at a level."""
        self.model_changed = False
        self.steps_at_level = 0
        self._recent.clear()
