"""The fidelity-switching rules shared by the multi-fidelity learners (DESIGN.md §3).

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
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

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

    Raises:
        ValueError: On a negative threshold or a window shorter than one.
    """

    def __init__(
        self, n_fidelities: int, sigma_th: float, sigma_sum_th: float, window: int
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

    def after_action(self, level: int, std_executed: float) -> int | None:
        """Record the executed pair's std; returns ``level + 1`` to go up, else ``None``."""
        self.steps_at_level += 1
        self._recent.append(float(std_executed))
        if (
            self.steps_at_level > self.window
            and level < self.n_fidelities - 1
            and sum(self._recent) <= self.sigma_sum_th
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
