"""What a learner asks of its collaborators, as small typed ``Protocol``s.

A learner is assembled from pieces passed in rather than from flags: the rule that decides when
to switch level, one model per level (a transition model for the model-based learners, a Q
function for the model-free ones) and, for the model-based ones, a planner. Each constructor
takes an instance or a factory beside the scalar shortcuts (``sigma_th=...``, ``kernel=...``);
anything with these methods fits, so a user can bring their own without subclassing.

Shapes: ``n_cells`` cells of the planner's grid, ``A`` discrete actions.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from mf_agents.common.switching import SwitchEvent

__all__ = [
    "Planner",
    "PlannerFactory",
    "QFunction",
    "QFunctionFactory",
    "SwitchingRuleLike",
    "TransitionModel",
    "TransitionModelFactory",
]


@runtime_checkable
class SwitchingRuleLike(Protocol):
    """Decides when to move down or up the chain (docs/algorithms.md, Switching rules); see
    [`SwitchingRule`][mf_agents.common.SwitchingRule] for the paper's rule.

    The learner calls `before_action` with the chosen pair's std here and below, acts unless
    told to go down, calls `after_action` with the executed pair's std, and calls `record`
    after every switch it makes.
    """

    history: list[SwitchEvent]

    def before_action(self, level: int, std_here: float, std_below: float | None) -> int | None:
        """``level - 1`` to go down before acting, else ``None``."""
        ...

    def after_action(self, level: int, std_executed: float) -> int | None:
        """``level + 1`` to go up after acting, else ``None``."""
        ...

    def record(self, step: int, from_level: int, to_level: int, reason: str) -> None:
        """Note a switch and start afresh at the new level."""
        ...

    def arrive(self) -> None:
        """Start afresh at a level (a new episode of learning)."""
        ...


@runtime_checkable
class TransitionModel(Protocol):
    """One level's model of the transitions, over the planner's grid (model-based learners)."""

    @property
    def n(self) -> int:
        """Samples absorbed."""
        ...

    def add(self, state: NDArray[np.float64], action: int, next_state: NDArray[np.float64]) -> None:
        """Absorb one transition ``(s, a, s')``."""
        ...

    def probabilities(self) -> NDArray[np.float64]:
        """Next-cell distribution per pair, shape ``(n_cells, A, n_cells)``."""
        ...

    def std(self) -> NDArray[np.float64]:
        """Uncertainty per pair, shape ``(n_cells, A)`` (a pair is known when ≤ σ_th)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything learned, as plain values (saved with the learner)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` returned."""
        ...


@runtime_checkable
class QFunction(Protocol):
    """One level's Q function over (observation, action) (model-free learners)."""

    @property
    def n(self) -> int:
        """Transitions absorbed."""
        ...

    def predict_all(self, obs: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and std of ``Q(obs, a)`` for every action, each of shape ``(A,)``."""
        ...

    def add(self, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool) -> None:
        """Absorb one transition and retrain (GPQ: all targets recomputed)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything learned, as plain values (saved with the learner)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` returned."""
        ...


@runtime_checkable
class Planner(Protocol):
    """Multi-fidelity value iteration or an equivalent (model-based learners).

    ``Q[j]`` is the Q table ``(n_cells, A)`` of the ``j``-th planned level (lowest first).
    """

    Q: list[NDArray[np.float64]]

    def plan(
        self,
        P: Sequence[NDArray[np.float64]],
        known: Sequence[NDArray[np.bool_]],
        changed: Mapping[int, list[int] | None] | None = None,
    ) -> Any:
        """Update ``Q`` from every level's transition probabilities and known pairs;
        ``changed`` names the levels (and actions) whose model changed (``None``: all)."""
        ...

    def values(self, index: int) -> NDArray[np.float64]:
        """``V`` of the ``index``-th planned level per cell, shape ``(n_cells,)``."""
        ...


#: ``factory(level, grid, n_actions)``: an empty transition model for ``level``.
TransitionModelFactory = Callable[[int, Any, int], TransitionModel]
#: ``factory(level, obs_dim, n_actions)``: an empty Q function for ``level``.
QFunctionFactory = Callable[[int, int, int], QFunction]
#: ``factory(grid, n_actions, reward_table, terminal, gamma, beta, v_max)``: a planner.
PlannerFactory = Callable[..., Planner]
