"""GPQ-MFRL's default kind of Q function: one GP per level, each learning from its own samples.

Level ``i``'s ``Q̂_i`` is a [`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP] over its own
transitions (exact, or sparse with ``inducing_fraction``). Above the lowest level its prior mean
is, by default, the level below's estimate plus β (``prior_from_below``), and with exact GPs its
targets value a next pair it does not know by that prior
([`KnownTargetsQFunctionGP`][mf_agents.model_free.known_targets.KnownTargetsQFunctionGP],
``known_targets``). For GPQ-MFRL's ``up_when_settled`` each level below the top also gets a
pessimistic twin: the same data and kernel with the prior mean ``q_low`` below every return.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mf_agents.common.validation import check_finite, check_integer
from mf_agents.gp import SEKernel
from mf_agents.model_free.known_targets import KnownTargetsQFunctionGP
from mf_agents.model_free.q_functions import QFunctionSet, QSetting
from mf_agents.model_free.qmodel import LowerLevelPrior, QFunctionGP

__all__ = ["LevelGPs"]


@dataclass(frozen=True)
class LevelGPs:
    """One GP ``Q̂_i`` per level (GPQ-MFRL's default ``q_function``).

    Args:
        kernel: SE kernel over ``(observation, action · action_scale)`` (default: the learner's
            `default_kernel` at the chain's Q scale, whose reach it stretches once, see
            ``reach_samples``).
        prior_from_below: Above the lowest level the prior mean is the level below's estimate
            plus β, ``Q̂_{i-1} + β_i``; ``False``: the constant ``q_init`` at every level (the
            paper's Algorithm 2, with the paper's targets whatever ``known_targets`` says).
        known_targets: Above the lowest level (with ``prior_from_below`` and exact GPs) the
            targets value a next pair the level does not know (std > σ_th) by its prior
            ([`KnownTargetsQFunctionGP`][mf_agents.model_free.known_targets.KnownTargetsQFunctionGP]);
            ``False``: the posterior mean in every target.
        action_scale: Scale of the action input.
        reach_samples: Samples at the lowest level (the top for GPQ) after which the default
            kernel's observation length scales are stretched (GPQ-MFRL's `derive_reach`);
            ``None``: keep the width default. Unused with a given ``kernel``.
        inducing_fraction: ``None`` for exact GPs; e.g. 0.05, 0.15, 0.25 for sparse GPs keeping
            that fraction of a level's data as inducing points.
        refresh_every: Sparse GPs: samples between refits of the hyperparameters (paper: 10;
            with online fitting).
        local_std: Sparse GPs: a pair is known by the exact GP's std given its ``local_std``
            nearest samples (`QFunctionGP`); ``None``: the sparse GP's std.
        max_inducing: Sparse GPs: a hard cap on each level's inducing points.
        retrain_every: Sweep a level's targets every so many samples or prior changes (1: the
            paper's batch retraining after every sample).
        factored: Sparse GPs: read means through the SE kernel's product structure.

    Raises:
        ValueError: Naming the option, on a value out of range, or ``max_inducing`` /
            ``factored`` without ``inducing_fraction``.

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents.model_free import GPQMFRL
        >>> model = GPQMFRL(gym.make("mf_gym/ChainWalk-v0"), LevelGPs(known_targets=False))
        >>> type(model.models[1]).__name__
        'QFunctionGP'
    """

    kernel: SEKernel | None = None
    prior_from_below: bool = True
    known_targets: bool = True
    action_scale: float = 1.0
    reach_samples: int | None = 200
    inducing_fraction: float | None = None
    refresh_every: int = 10
    local_std: int | None = 50
    max_inducing: int | None = None
    retrain_every: int = 1
    factored: bool = False

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("prior_from_below", bool(self.prior_from_below))
        put("known_targets", bool(self.known_targets))
        put("factored", bool(self.factored))
        put(
            "action_scale",
            check_finite("action_scale", self.action_scale, minimum=0.0, strict=True),
        )
        if self.reach_samples is not None:
            put("reach_samples", check_integer("reach_samples", self.reach_samples, minimum=2))
        if self.inducing_fraction is not None:
            put(
                "inducing_fraction",
                check_finite(
                    "inducing_fraction",
                    self.inducing_fraction,
                    minimum=0.0,
                    maximum=1.0,
                    strict=True,
                ),
            )
        put("refresh_every", check_integer("refresh_every", self.refresh_every, minimum=1))
        for name in ("local_std", "max_inducing"):
            if getattr(self, name) is not None:
                put(name, check_integer(name, getattr(self, name), minimum=1))
        put("retrain_every", check_integer("retrain_every", self.retrain_every, minimum=1))
        if self.inducing_fraction is None and (self.max_inducing is not None or self.factored):
            raise ValueError(
                "max_inducing and factored apply to sparse GPs: set inducing_fraction too"
            )

    @property
    def fits_kernel(self) -> bool:
        """GPs take fitted kernels."""
        return True

    def check(self, n_levels: int, fit_every: int | None) -> None:
        """Any number of levels."""

    def build(self, setting: QSetting) -> QFunctionSet:
        """An empty GP per level, lowest first (each level's prior is the one below), and the
        pessimistic twins when ``setting.twins``."""
        models: dict[int, QFunctionGP] = {}
        twins: dict[int, QFunctionGP] = {}
        top = setting.levels[-1]
        for k in setting.levels:
            models[k] = self._level(setting, k, models, setting.q_init, None)
            if setting.twins and k < top:
                twins[k] = self._level(setting, k, twins, setting.q_low, models[k])
        reach = self.reach_samples if self.kernel is None else None
        return QFunctionSet(models, twins, reach_samples=reach)

    def _level(
        self,
        setting: QSetting,
        level: int,
        below: dict[int, QFunctionGP],
        q_init: float,
        twin_of: QFunctionGP | None,
    ) -> QFunctionGP:
        """An empty ``Q̂`` for ``level`` with the constant prior mean ``q_init``, or above the
        lowest level (``prior_from_below``) the prior ``below[level - 1] + β_level`` (a twin's
        prior is the twin below, its variances its level's)."""
        lower = below.get(level - 1)
        prior = None
        if self.prior_from_below and lower is not None:
            prior = LowerLevelPrior(lower, float(setting.beta[level]))
        options: dict[str, Any] = {}
        cls: type[QFunctionGP] = QFunctionGP
        # above the lowest level only (the lowest has no estimate below it, just the bound)
        if self.known_targets and prior is not None and self.inducing_fraction is None:
            cls, options = KnownTargetsQFunctionGP, {"sigma_th": setting.sigma_th}
            if isinstance(twin_of, KnownTargetsQFunctionGP):
                options["known_from"] = twin_of
        assert setting.kernel is not None
        return cls(
            setting.obs_dim,
            setting.n_actions,
            setting.kernel.copy(),
            q_init=q_init,
            gamma=setting.gamma,
            action_scale=self.action_scale,
            inducing_fraction=self.inducing_fraction,
            refresh_every=self.refresh_every,
            fit_every=setting.fit_every,
            prior=prior,
            local_std=self.local_std,
            max_inducing=self.max_inducing,
            retrain_every=self.retrain_every,
            factored=self.factored,
            **options,
        )
