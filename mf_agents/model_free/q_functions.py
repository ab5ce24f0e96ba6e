"""What GPQ-MFRL asks of a kind of Q function, and the kind that wraps your own factory.

GPQ-MFRL takes its Q functions as one object, ``q_function=``: a *kind* that builds one Q
function per level once the learner knows the chain (`QFunctionKind`). The kinds shipped, one
file each:

* [`LevelGPs`][mf_agents.model_free.level_gps.LevelGPs] (the default): a GP per level
  ([`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP], exact or sparse), above the lowest
  level with the level below plus β as its prior and targets that value unknown pairs by that
  prior ([`KnownTargetsQFunctionGP`][mf_agents.model_free.known_targets.KnownTargetsQFunctionGP]);
* [`CrossFidelityGPs`][mf_agents.model_free.cross_fidelity.CrossFidelityGPs]: the AR1 GP over
  every level's transitions;
* `FactoryQFunctions`: your own Q function, from a factory
  ``factory(level, obs_dim, n_actions)`` (a plain callable passed as ``q_function=`` is
  wrapped in it).

What the learner reads of a built Q function beyond
[`QFunction`][mf_agents.common.protocols.QFunction]: ``values_unknown_by_prior``
(`PriorValuedQFunction`; absent means ``False``), ``revision`` (a cache key, default ``n``) and
``predict_many`` (many observations at once, default one `predict_all` each).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from mf_agents.common.protocols import QFunction, QFunctionFactory
from mf_agents.gp import SEKernel

__all__ = [
    "FactoryQFunctions",
    "PriorValuedQFunction",
    "QFunctionKind",
    "QFunctionSet",
    "QSetting",
    "values_unknown_by_prior",
]


@dataclass(frozen=True)
class QSetting:
    """What a kind of Q function is built for: the chain and the learner's numbers.

    Attributes:
        levels: The levels that hold a Q function (only the top for GPQ).
        n_levels: The chain's number of levels.
        obs_dim: Length ``d`` of a flat observation.
        n_actions: Number of discrete actions ``A``.
        gamma: Discount γ.
        beta: β_i per level, shape ``(n_levels,)`` (``beta[0]`` unused).
        q_init: Optimistic constant prior mean (the lowest level's).
        q_low: Pessimistic constant prior mean (below every return), for the twins.
        sigma_th: σ_th: a pair is known where the std is at most this.
        kernel: The learner's kernel (``None`` for a kind without one).
        fit_every: Samples between online refits of the kernel (``None``: fixed).
        twins: Whether to build pessimistic twins of the levels below the top
            (GPQ-MFRL's ``up_when_settled``).
    """

    levels: list[int]
    n_levels: int
    obs_dim: int
    n_actions: int
    gamma: float
    beta: NDArray[np.float64]
    q_init: float
    q_low: float
    sigma_th: float
    kernel: SEKernel | None
    fit_every: int | None
    twins: bool


@dataclass
class QFunctionSet:
    """The Q functions a kind built, per level.

    Attributes:
        models: ``Q̂_k`` per level ``k`` of ``levels``.
        twins: Pessimistic twins per level below the top (empty when the kind has none: then
            every pair counts as settled).
        joint: The object the levels share, if any (the cross-fidelity GP).
        reach_samples: The learner stretches the kernel's observation length scales once the
            lowest level holds this many samples (``None``: never); the kind sets it only for
            a kernel it derived.
    """

    models: dict[int, Any]
    twins: dict[int, Any] = field(default_factory=dict)
    joint: Any = None
    reach_samples: int | None = None


@runtime_checkable
class QFunctionKind(Protocol):
    """A kind of Q function: builds one per level when GPQ-MFRL knows the chain."""

    @property
    def kernel(self) -> SEKernel | None:
        """The kernel you gave (``None``: the learner derives `default_kernel`; a kind
        without a kernel says ``None`` and ignores the one it is given)."""
        ...

    @property
    def fits_kernel(self) -> bool:
        """Whether its Q functions take a fitted kernel (``"batch"``, ``"online"``)."""
        ...

    def check(self, n_levels: int, fit_every: int | None) -> None:
        """Raise ``ValueError`` when it cannot serve ``n_levels`` levels (or that schedule)."""
        ...

    def build(self, setting: QSetting) -> QFunctionSet:
        """Empty Q functions for ``setting.levels``."""
        ...


@runtime_checkable
class PriorValuedQFunction(Protocol):
    """A Q function that may value the pairs it does not know by its prior.

    ``values_unknown_by_prior``: its bootstrapped targets value a next pair the level does not
    know (std > σ_th) by the level's prior, ``Q̂_{i-1} + β_i``. ``chooseAction`` then takes the
    same value for a pair no level from here up knows, so the values the targets rest on are
    those of the actions the learner takes.
    """

    @property
    def values_unknown_by_prior(self) -> bool:
        """Whether the targets value unknown next pairs by the prior."""
        ...


def values_unknown_by_prior(model: Any) -> bool:
    """``model.values_unknown_by_prior`` where it has one (`PriorValuedQFunction`), else
    ``False``."""
    return isinstance(model, PriorValuedQFunction) and bool(model.values_unknown_by_prior)


@dataclass(frozen=True)
class FactoryQFunctions:
    """Your own Q function per level: ``factory(level, obs_dim, n_actions)`` returns an empty
    [`QFunction`][mf_agents.common.protocols.QFunction].

    It takes no kernel (the learner's is unused) and no fitted hyperparameters.

    Args:
        factory: Called once per level of ``levels``.

    Raises:
        TypeError: From `build`, when the factory returns something without the methods of
            ``QFunction``.
    """

    factory: QFunctionFactory

    @property
    def kernel(self) -> SEKernel | None:
        """No kernel."""
        return None

    @property
    def fits_kernel(self) -> bool:
        """Your Q function's hyperparameters are its own business."""
        return False

    def check(self, n_levels: int, fit_every: int | None) -> None:
        """Any number of levels."""

    def build(self, setting: QSetting) -> QFunctionSet:
        """One Q function per level from the factory."""
        models = {}
        for level in setting.levels:
            model = self.factory(level, setting.obs_dim, setting.n_actions)
            if not isinstance(model, QFunction):
                raise TypeError(
                    f"q_function({level}, ...) returned a {type(model).__name__}, which lacks "
                    "the methods of QFunction (predict_all, add, state_dict, ...)"
                )
            models[level] = model
        return QFunctionSet(models)
