"""RMax and RMax-MFRL (Cutler, Walsh & How, ICRA 2014), the tabular baselines."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from mf_agents.common.validation import check_integer
from mf_agents.model_based.base import ModelBasedAlgorithm
from mf_agents.model_based.models import TabularTransitionModel

__all__ = ["RMax", "RMaxMFRL"]


class RMaxMFRL(ModelBasedAlgorithm):
    """Tabular RMax at each level of the chain, linked as in Cutler, Walsh & How (2014).

    A (cell, action) pair is known at a level after ``m`` visits. The planner backs up known pairs
    with the highest level that knows them and gives unknown ones ``Q̂_{i-1} + β_i`` (``v_max`` at
    the lowest level). The learner goes up after ``m_known`` consecutive known steps and down when
    the pair it chose is unknown below while the model changed since it arrived. These are the GP
    learners' switching rules with std 0 for a known pair and 1 for an unknown one.

    Args:
        env: The chain.
        m: Visits after which a pair is known.
        m_known: Consecutive known steps before moving up.
        beta: β_i.
        gamma: Discount γ.
        **kwargs: See [`ModelBasedAlgorithm`][mf_agents.model_based.base.ModelBasedAlgorithm].
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        m: int = 1,
        m_known: int = 5,
        beta: float | Sequence[float] = 0.0,
        gamma: float = 0.95,
        convergence_tol: float | None = None,
        **kwargs: Any,
    ) -> None:
        self.m = check_integer("m", m, minimum=1)
        self.m_known = check_integer("m_known", m_known, minimum=1)
        super().__init__(
            env,
            sigma_th=0.5,
            sigma_sum_th=0.5,
            window=m_known,
            beta=beta,
            gamma=gamma,
            convergence_tol=convergence_tol,
            **kwargs,
        )

    def _default_model(self, level: int) -> TabularTransitionModel:
        assert self.grid is not None
        return TabularTransitionModel(self.grid, int(self.action_space.n), m=self.m)  # type: ignore[attr-defined]


class RMax(ModelBasedAlgorithm):
    """RMax at the top level only (Brafman & Tennenholtz, 2002): RMax-MFRL with
    ``top_only=True``.

    Args:
        env: The chain; only its top level is used.
        m: Visits after which a pair is known.
        gamma: Discount γ.
        **kwargs: See [`ModelBasedAlgorithm`][mf_agents.model_based.base.ModelBasedAlgorithm].

    Raises:
        ValueError: When ``m`` is not a whole number ≥ 1 or ``top_only=False`` is asked for.
    """

    def __init__(
        self, env: gym.Env | str | None, m: int = 1, gamma: float = 0.95, **kwargs: Any
    ) -> None:
        if not kwargs.pop("top_only", True):
            raise ValueError("RMax learns at the top level only; RMaxMFRL uses the whole chain")
        self.m = check_integer("m", m, minimum=1)
        kwargs.setdefault("window", 5)
        super().__init__(env, sigma_th=0.5, sigma_sum_th=0.5, gamma=gamma, top_only=True, **kwargs)

    def _default_model(self, level: int) -> TabularTransitionModel:
        assert self.grid is not None
        return TabularTransitionModel(self.grid, int(self.action_space.n), m=self.m)  # type: ignore[attr-defined]
