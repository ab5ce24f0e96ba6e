"""GP-VI-MFRL (Algorithm 1 of Suryan, Gondhalekar & Tokekar, arXiv 1712.06489) and GP-VI."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from mf_agents.gp import SEKernel
from mf_agents.model_based.base import ModelBasedAlgorithm
from mf_agents.model_based.models import GPTransitionModel

__all__ = ["GPVI", "GPVIMFRL"]


class GPVIMFRL(ModelBasedAlgorithm):
    """Model-based multi-fidelity RL with GP transition models and value iteration.

    Each level learns its transition ``s' = f(s, a)`` with GPs (one per action, the state
    dimensions sharing a kernel) from its own samples only. After every sample the level's GP
    absorbs it in O(n²) and the planner recomputes ``Q̂_i`` for every level: pairs a level ``k >= i``
    knows (posterior std ≤ ``sigma_th``) are backed up with the highest such level's model, the
    others take ``Q̂_{i-1} + β_i``. The learner moves down the chain when it meets a pair the level
    below does not know, and up when the last ``window`` pairs it tried are known in sum
    (DESIGN.md §3). σ is the posterior standard deviation, in cells.

    Args:
        env: The chain, e.g. ``gym.make("mf_gym/GridNav-v0")``.
        sigma_th: σ_th, in cells.
        sigma_sum_th: σ_th^sum, in cells.
        window: L.
        beta: β_i (one float or one per level).
        gamma: Discount γ.
        kernel: Kernel of the transition GPs in cell units (default length scale 0.7, output
            scale 1, noise 1e-2).
        convergence_tol: Stop when the mean top-level value changes by less than this fraction
            between checks (the paper uses 10%). Default ``None``, the whole budget: while
            unknown pairs keep their optimistic value the mean can stall long before the policy
            is good, so the experiments judge convergence from the learning curves instead.
        **kwargs: See :class:`~mf_agents.model_based.base.ModelBasedAlgorithm`.

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents import GPVIMFRL
        >>> model = GPVIMFRL(gym.make("mf_gym/ChainWalk-v0"), seed=0).learn(300)
        >>> int(model.predict(np.array([2.0], dtype=np.float32))[0])
        0
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        sigma_th: float = 0.3,
        sigma_sum_th: float = 1.0,
        window: int = 5,
        beta: float | Sequence[float] = 0.0,
        gamma: float = 0.95,
        kernel: SEKernel | None = None,
        convergence_tol: float | None = None,
        **kwargs: Any,
    ) -> None:
        self.kernel = kernel
        super().__init__(
            env,
            sigma_th=sigma_th,
            sigma_sum_th=sigma_sum_th,
            window=window,
            beta=beta,
            gamma=gamma,
            convergence_tol=convergence_tol,
            **kwargs,
        )

    def _make_model(self, level: int) -> GPTransitionModel:
        assert self.grid is not None
        return GPTransitionModel(self.grid, int(self.action_space.n), kernel=self.kernel)  # type: ignore[attr-defined]


class GPVI(GPVIMFRL):
    """GP-VI: GP-VI-MFRL's model learner and planner at the top level only (a baseline)."""

    def __init__(self, env: gym.Env | str | None, **kwargs: Any) -> None:
        kwargs.setdefault("top_only", True)
        super().__init__(env, **kwargs)
