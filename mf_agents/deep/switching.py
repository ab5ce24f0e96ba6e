"""The deep learners' default switching rule: up once a level stops improving, down where the
level below does not know what the level is doing, with a minimum stay (``rule="plateau"``).

The paper's rule ([`SwitchingRule`][mf_agents.common.SwitchingRule], MF-DQN's and MF-SAC's
``rule="paper"``) reads σ against thresholds that, for an ensemble, can only come from its
untrained spread. On a CartPole chain that made MF-DQN ping-pong: a window of pairs "known" at
the cheap level sent it up, the first pair the cheap level did not know sent it down, every few
dozen samples (3 671 and 5 265 switches in two runs of 100 000 samples, half of them real). This
rule decides on what the level has learnt instead:

* **up** from level ``i`` once it has stayed ``min_stay`` samples, its exploration schedule is
  over (the lowest level's ε has reached its final value) and it has **stopped improving**: the
  mean return of its last ``patience`` whole episodes has not beaten the best such mean of this
  stay for ``patience`` episodes in a row; or, whatever the returns, once the levels below the
  top hold ``cheap_share`` of the ``learn`` call's samples (the top keeps the rest of the
  budget);
* **down** from level ``i > 0`` once it has stayed ``min_stay`` samples and more than
  ``down_fraction`` of its last ``min_stay`` executed pairs lie where the level below is
  uncertain: σ_{i-1} above the ``down_quantile`` quantile of σ_{i-1} over the level below's own
  recent pairs (its reference, measured as the learner left it). The reference follows what that
  level has learnt; no threshold comes from the untrained ensemble.

Every stay lasts at least ``min_stay`` samples, so a ``learn`` call of ``n`` samples switches at
most ``n / min_stay`` times: the rule cannot ping-pong. It compares returns only with returns and
σ only with σ, so multiplying every reward by ``c > 0`` changes none of its decisions.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from mf_agents.common.switching import SwitchEvent
from mf_agents.common.validation import check_finite, check_integer

__all__ = ["PlateauSwitching"]


def _share(name: str, value: Any) -> float:
    """``value`` as a float in ``(0, 1]``, or a ValueError naming ``name``."""
    x = check_finite(name, value, minimum=0.0, maximum=1.0)
    if x == 0.0:
        raise ValueError(f"{name} must be in (0, 1], got 0.0")
    return x


class PlateauSwitching:
    """Up on a plateau of returns, down where the level below is unsure (see the module).

    Has the methods of [`SwitchingRuleLike`][mf_agents.common.protocols.SwitchingRuleLike];
    the learner also tells it each whole episode's return (`note_episode`), its progress
    through the ``learn`` call (`note_progress`) and the level below's σ reference
    (`set_reference`).

    Args:
        n_fidelities: Levels ``d``.
        min_stay: Samples at a level before the rule may leave it (>= 1).
        patience: Episodes without a better mean (over the last ``patience``) that make a
            plateau (>= 1).
        cheap_share: Share of the ``learn`` call's samples below the top after which the rule
            goes up whatever the returns, in ``(0, 1]``.
        down_fraction: Share of a stay's last ``min_stay`` pairs unknown below that sends the
            learner down, in ``(0, 1]`` (1: never down).
        down_quantile: The quantile of the level below's σ that a pair must exceed to be
            unknown there, in ``(0, 1)``.

    Raises:
        ValueError: On an option out of range (named).

    Example:
        >>> rule = PlateauSwitching(2, min_stay=3, patience=2)
        >>> rule.note_progress(exploring=False, cheap=0, budget=100)
        >>> for ret in (1.0, 5.0, 5.0, 4.0, 5.0):
        ...     rule.note_episode(0, ret)
        >>> [rule.after_action(0, 0.0) for _ in range(3)]
        [None, None, 1]
    """

    def __init__(
        self,
        n_fidelities: int,
        min_stay: int,
        patience: int = 10,
        cheap_share: float = 0.5,
        down_fraction: float = 0.5,
        down_quantile: float = 0.9,
    ) -> None:
        self.n_fidelities = check_integer("n_fidelities", n_fidelities, minimum=1)
        self.min_stay = check_integer("min_stay", min_stay, minimum=1)
        self.patience = check_integer("patience", patience, minimum=1)
        self.cheap_share = _share("cheap_share", cheap_share)
        self.down_fraction = _share("down_fraction", down_fraction)
        self.down_quantile = check_finite(
            "down_quantile", down_quantile, minimum=0.0, maximum=1.0, strict=True
        )
        self.history: list[SwitchEvent] = []
        #: σ reference per level (``nan``: none yet), set as the learner leaves a level
        self.reference = [math.nan] * self.n_fidelities
        self.exploring = True
        self.reason = ""  # why the last switch the rule asked for
        self.cheap = 0
        self.budget = 0
        self.steps_at_level = 0
        self.returns: list[float] = []
        self.best = -math.inf
        self.since_best = 0
        self._unknown_below: deque[bool] = deque(maxlen=self.min_stay)

    # ------------------------------------------------------------------ what the learner says
    def note_episode(self, level: int, episode_return: float) -> None:
        """A whole episode at ``level`` (one that no switch cut) returned ``episode_return``."""
        self.returns.append(float(episode_return))
        if len(self.returns) < self.patience:
            return
        mean = float(np.mean(self.returns[-self.patience :]))
        if mean > self.best:
            self.best, self.since_best = mean, 0
        else:
            self.since_best += 1

    def note_progress(self, exploring: bool, cheap: int, budget: int) -> None:
        """Whether the level still explores on a schedule, the samples taken below the top so
        far and the samples the ``learn`` call will have taken in all when it ends."""
        self.exploring, self.cheap, self.budget = bool(exploring), int(cheap), int(budget)

    def set_min_stay(self, min_stay: int) -> None:
        """Set the minimum stay in samples (the learner does at each ``learn`` call)."""
        self.min_stay = check_integer("min_stay", min_stay, minimum=1)
        self._unknown_below = deque(self._unknown_below, maxlen=self.min_stay)

    def set_reference(self, level: int, sigma: float) -> None:
        """σ of ``level`` above which a pair counts as unknown there."""
        self.reference[int(level)] = float(sigma)

    # ------------------------------------------------------------------ SwitchingRuleLike
    @property
    def plateaued(self) -> bool:
        """The stay's returns have stopped improving (see the module)."""
        return self.since_best >= self.patience

    def before_action(self, level: int, std_here: float, std_below: float | None) -> int | None:
        """``level - 1`` when the stay's recent pairs are mostly unknown below, else ``None``."""
        ref = self.reference[level - 1] if level > 0 else math.nan
        if std_below is None or not math.isfinite(ref) or self.down_fraction >= 1.0:
            return None
        self._unknown_below.append(bool(std_below > ref))
        if (
            self.steps_at_level >= self.min_stay
            and len(self._unknown_below) == self.min_stay
            and sum(self._unknown_below) > self.down_fraction * self.min_stay
        ):
            self.reason = "down: pairs unknown below"
            return level - 1
        return None

    def after_action(self, level: int, std_executed: float) -> int | None:
        """``level + 1`` once the level has plateaued or the cheap share is spent (see the
        module), else ``None``."""
        self.steps_at_level += 1
        if level >= self.n_fidelities - 1 or self.steps_at_level < self.min_stay:
            return None
        spent = self.budget > 0 and self.cheap >= self.cheap_share * self.budget
        if spent or (not self.exploring and self.plateaued):
            self.reason = "up: cheap share spent" if spent else "up: returns plateaued"
            return level + 1
        return None

    def record(self, step: int, from_level: int, to_level: int, reason: str) -> None:
        """Note a switch and start a new stay."""
        self.history.append(SwitchEvent(step, from_level, to_level, reason))
        self.arrive()

    def arrive(self) -> None:
        """Start a new stay: no samples, returns or unknown pairs counted yet."""
        self.steps_at_level = 0
        self.returns = []
        self.best = -math.inf
        self.since_best = 0
        self._unknown_below = deque(maxlen=self.min_stay)

    # ------------------------------------------------------------------ save / load
    def state_dict(self) -> dict[str, Any]:
        """The stay's counters, returns and references (saved with the learner)."""
        return {
            "min_stay": self.min_stay,
            "steps_at_level": self.steps_at_level,
            "returns": list(self.returns),
            "best": self.best,
            "since_best": self.since_best,
            "unknown_below": [bool(u) for u in self._unknown_below],
            "reference": list(self.reference),
            "exploring": self.exploring,
            "cheap": self.cheap,
            "budget": self.budget,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` returned."""
        self.min_stay = int(state["min_stay"])
        self.steps_at_level = int(state["steps_at_level"])
        self.returns = [float(r) for r in state["returns"]]
        self.best = float(state["best"])
        self.since_best = int(state["since_best"])
        self._unknown_below = deque((bool(u) for u in state["unknown_below"]), self.min_stay)
        self.reference = [float(r) for r in state["reference"]]
        self.exploring = bool(state["exploring"])
        self.cheap, self.budget = int(state["cheap"]), int(state["budget"])
