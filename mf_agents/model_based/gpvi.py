"""GP-VI-MFRL (Algorithm 1 of Suryan, Gondhalekar & Tokekar, arXiv 1712.06489) and GP-VI."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from mf_agents.gp import SEKernel
from mf_agents.gp.ar1 import check_cross_fidelity_options
from mf_agents.model_based.base import ModelBasedAlgorithm
from mf_agents.model_based.cross_fidelity import (
    CrossFidelityTransitionModel,
    CrossFidelityTransitionModels,
)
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

    **Defaults in the grid's cell units.** The transition model measures every state dimension
    in that dimension's cell width (``grid.width``), its inputs and its outputs alike, so every
    default below is a number of cells and means, in the state's own units, that many widths
    of each dimension: on GridNav (1 m cells) what the numbers say, on LaserNav's reading grid
    (2.35 m bins, `mf_gym.envs.lasernav.readings`) 2.35 times as much. σ_th = 0.5: a pair is
    known once the model places the next state within half a cell (GridNav 0.5 m, readings
    1.18 m). σ_th^sum = 1.5 = 3 σ_th: over the window of L = 5 pairs, the last ones may average
    0.3 cells. Kernel: length scale 2.5 cells, output scale 1 (the prior std: one cell), noise
    1e-2 (0.1 cells std). Pass your own to set them in cells; the planner's grid (the chain's)
    fixes the unit.

    On LaserNav the state is the 7 laser readings: the chain's grid has 3 bins per beam
    (2187 cells × 19 actions), its reward is the sum of the next readings or −50 in the
    collision region (the smallest reading below 0.3 m), and each action's GP predicts the
    next reading of every beam (one output per beam, sharing the inputs and the Cholesky
    factor). A grid too large to plan on (LaserNav180: 3^180 cells) is refused with its size.

    With ``cross_fidelity=True`` (beyond the paper) level ``k``'s model is instead the
    autoregressive GP ``f_k = ρ_k f_{k-1} + δ_k`` over the samples of levels ``0 … k``
    ([`CrossFidelityTransitionModels`][mf_agents.model_based.cross_fidelity.CrossFidelityTransitionModels]):
    the top level borrows every cheaper sample, and a sample at level ``j`` replans levels ``j`` and
    above. The switching rules are unchanged (one level at a time).

    Args:
        env: The chain, e.g. ``gym.make("mf_gym/GridNav-v0")``.
        sigma_th: σ_th, in cells (default 0.5: half a cell of each dimension).
        sigma_sum_th: σ_th^sum, in cells (default 1.5).
        window: L.
        beta: β_i (one float or one per level).
        gamma: Discount γ.
        kernel: Kernel of the transition GPs in cell units (default
            [`default_transition_kernel`][mf_agents.model_based.models.default_transition_kernel]:
            length scale 2.5, output scale 1, noise 1e-2).
        convergence_tol: Stop when the mean top-level value changes by less than this fraction
            between checks (the paper uses 10%). Default ``None``, the whole budget: while
            unknown pairs keep their optimistic value the mean can stall long before the policy
            is good, so the experiments judge convergence from the learning curves instead.
        cross_fidelity: Model each level with the AR1 GP over its own and all lower levels'
            samples.
        delta_kernel: Cross-fidelity: kernel of each discrepancy ``δ_k`` in cell units (default
            ``kernel``'s length scales and noise with a tenth of its output scale).
        rho: Cross-fidelity: ``ρ_k``, one float or one per level above the lowest (default 1).
        fit_every: Cross-fidelity: refit ``ρ`` and the kernels of an action's GPs by marginal
            likelihood every so many samples of that action (``None``: fixed).
        **kwargs: See [`ModelBasedAlgorithm`][mf_agents.model_based.base.ModelBasedAlgorithm] (e.g.
            ``cost_aware``, ``cost_exponent``, your own ``switching_rule`` object or
            ``transition_model`` factory).

    Raises:
        ValueError: On bad options, e.g. cross-fidelity options without ``cross_fidelity``,
            ``cross_fidelity`` with ``top_only`` or a one-level chain, a bad ``rho``.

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
        sigma_th: float = 0.5,
        sigma_sum_th: float = 1.5,
        window: int = 5,
        beta: float | Sequence[float] = 0.0,
        gamma: float = 0.95,
        kernel: SEKernel | None = None,
        convergence_tol: float | None = None,
        cross_fidelity: bool = False,
        delta_kernel: SEKernel | None = None,
        rho: float | Sequence[float] = 1.0,
        fit_every: int | None = None,
        **kwargs: Any,
    ) -> None:
        self.kernel = kernel
        self.cross_fidelity = bool(cross_fidelity)
        if not self.cross_fidelity and (
            delta_kernel is not None or fit_every is not None or np.any(np.asarray(rho) != 1.0)
        ):
            raise ValueError("delta_kernel, rho and fit_every need cross_fidelity=True")
        self.delta_kernel = delta_kernel
        self.rho = rho
        self.fit_every = fit_every
        self._joint: CrossFidelityTransitionModels | None = None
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

    def _setup_model(self) -> None:
        if self.cross_fidelity and self.env is not None:
            n = 1 if self.top_only else self.n_fidelities
            check_cross_fidelity_options(n, self.rho, self.fit_every)
        super()._setup_model()

    def _live(self) -> list[str]:
        return [*super()._live(), "_joint"]

    def _default_model(self, level: int) -> GPTransitionModel | CrossFidelityTransitionModel:
        assert self.grid is not None
        n_actions = int(self.action_space.n)  # type: ignore[attr-defined]
        if not self.cross_fidelity:
            return GPTransitionModel(self.grid, n_actions, kernel=self.kernel)
        if level == 0:
            self._joint = CrossFidelityTransitionModels(
                self.grid,
                n_actions,
                self.n_fidelities,
                kernel=self.kernel,
                delta_kernel=self.delta_kernel,
                rho=self.rho,
                fit_every=self.fit_every,
            )
        assert self._joint is not None
        return self._joint.view(level)


class GPVI(ModelBasedAlgorithm):
    """GP-VI: GP-VI-MFRL's transition GPs and planner at the top level only (a baseline).

    The same learner as [`GPVIMFRL`][mf_agents.model_based.GPVIMFRL] with ``top_only=True``: it
    never leaves the top level, so it has no switching thresholds of its own to set.

    Args:
        env: The chain; only its top level is used.
        sigma_th: σ_th, in cells (which pairs the greedy policy counts as known).
        gamma: Discount γ.
        kernel: Kernel of the transition GPs in cell units (default
            [`default_transition_kernel`][mf_agents.model_based.models.default_transition_kernel]).
        **kwargs: See [`ModelBasedAlgorithm`][mf_agents.model_based.base.ModelBasedAlgorithm].

    Raises:
        ValueError: When ``top_only=False`` or ``cross_fidelity=True`` is asked for (use
            ``GPVIMFRL``).
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        sigma_th: float = 0.5,
        gamma: float = 0.95,
        kernel: SEKernel | None = None,
        **kwargs: Any,
    ) -> None:
        if not kwargs.pop("top_only", True):
            raise ValueError("GPVI learns at the top level only; GPVIMFRL uses the whole chain")
        if kwargs.pop("cross_fidelity", False):
            raise ValueError(
                "cross_fidelity needs at least two levels to share data across; GPVI plans the "
                "top level only (use GPVIMFRL(cross_fidelity=True))"
            )
        self.kernel = kernel
        kwargs.setdefault("sigma_sum_th", 1.5)
        kwargs.setdefault("window", 5)
        super().__init__(env, sigma_th=sigma_th, gamma=gamma, top_only=True, **kwargs)

    def _default_model(self, level: int) -> GPTransitionModel:
        assert self.grid is not None
        n_actions = int(self.action_space.n)  # type: ignore[attr-defined]
        return GPTransitionModel(self.grid, n_actions, kernel=self.kernel)
