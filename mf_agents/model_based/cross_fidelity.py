"""Transition models that share data across fidelities: an AR1 GP per level and action.

The paper's GP-VI-MFRL trains each level's GP on that level's samples only. Here level ``k``'s
model of the displacement ``s' - s`` under action ``a`` is the Kennedy–O'Hagan autoregressive GP
([`AR1GP`][mf_agents.gp.AR1GP]), ``f_k = ρ_k f_{k-1} + δ_k``, conditioned on the samples of
levels ``0 … k``: the top level borrows every cheaper sample, and a level never sees the data of
a level above it (so the down rule still asks what the cheaper simulator itself has seen).

`CrossFidelityTransitionModels` holds those GPs for every level; its `view` of one
level has the interface of [`GPTransitionModel`][mf_agents.model_based.models.GPTransitionModel]
(``add``, ``probabilities()``, ``std()``, ``state_dict``), so the planner is unchanged. A sample at
level ``j`` changes the models of every level ``k >= j``; the view says which in ``changed_levels``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mf_agents.gp import AR1GP, SEKernel
from mf_agents.gp.ar1 import check_cross_fidelity_options, default_delta_kernel
from mf_agents.model_based.models import default_transition_kernel
from mf_agents.model_based.planner import gaussian_cell_probabilities
from mf_gym import Grid

__all__ = [
    "CrossFidelityTransitionModel",
    "CrossFidelityTransitionModels",
    "check_cross_fidelity_options",
    "default_delta_kernel",
]

FloatArray = NDArray[np.float64]


class CrossFidelityTransitionModels:
    """Per level ``k`` and action ``a``, an AR1 GP over the samples of levels ``0 … k``.

    Inputs and outputs are in cells as in
    [`GPTransitionModel`][mf_agents.model_based.models.GPTransitionModel] (the state divided by the
    grid's cell width; the output is the displacement). Every level's GP keeps the cell centres
    registered as a query set of its own level, so absorbing a sample at level ``j`` costs O(N_k²)
    for each level ``k >= j`` (``N_k``: samples of levels ``≤ k`` for that action) and refreshing
    that level's row of the planner O(N_k·m).

    Args:
        grid: The planner's grid.
        n_actions: Number of discrete actions.
        n_levels: Number of levels ``L`` (at least two).
        kernel: Kernel of the lowest level ``f_0``, in cell units (default
            [`default_transition_kernel`][mf_agents.model_based.models.default_transition_kernel],
            as GP-VI-MFRL's).
        delta_kernel: Kernel of every discrepancy ``δ_k`` (its noise is level ``k``'s); default
            `default_delta_kernel` of ``kernel``.
        rho: ``ρ_k``, one float or one per level above the lowest (default 1).
        fit_every: Refit ``ρ`` and the kernels of an action's GPs by maximising the joint
            marginal likelihood of its top-level GP (all its samples) every so many samples of
            that action (``None``: keep them fixed).

    Raises:
        ValueError: On bad options (see `check_cross_fidelity_options`).

    Example:
        >>> from mf_gym.envs.testing import chainwalk_grid
        >>> models = CrossFidelityTransitionModels(chainwalk_grid(), 2, 2)
        >>> top = models.view(1)
        >>> models.view(0).add(np.array([3.0]), 0, np.array([2.0]))
        >>> bool(top.std()[3, 0] < models.view(1).std()[8, 0])  # the top borrowed it
        True
    """

    def __init__(
        self,
        grid: Grid,
        n_actions: int,
        n_levels: int,
        kernel: SEKernel | None = None,
        delta_kernel: SEKernel | None = None,
        rho: float | Sequence[float] = 1.0,
        fit_every: int | None = None,
    ) -> None:
        self.rho = check_cross_fidelity_options(n_levels, rho, fit_every)
        self.grid, self.n_actions, self.n_levels = grid, int(n_actions), int(n_levels)
        base = kernel if kernel is not None else default_transition_kernel()
        delta = delta_kernel if delta_kernel is not None else default_delta_kernel(base)
        self.fit_every = None if fit_every is None else int(fit_every)
        self._centers = grid.centers()
        self._query = (self._centers - grid.low) / grid.width
        n, L, A = grid.n_cells, self.n_levels, self.n_actions
        self._std = np.zeros((L, n, A))
        self._P = np.zeros((L, n, A, n))
        self._since_fit = np.zeros(A, dtype=np.int64)
        self._kernels = [[base, *[delta] * (L - 1)] for _ in range(A)]
        self._rhos = [self.rho.copy() for _ in range(A)]
        # gps[k][a]: level k's GP for action a (levels 0 … k); qids[k][a] its cell centres.
        self.gps: list[list[AR1GP]] = []
        self.qids: list[list[int]] = []
        for k in range(L):
            self.gps.append([self._new_gp(k, a) for a in range(A)])
            self.qids.append([gp.register_queries(self._query, k) for gp in self.gps[k]])
        for k in range(L):
            for a in range(A):
                self._refresh(k, a)
        self._views = [CrossFidelityTransitionModel(self, k) for k in range(L)]

    def _new_gp(self, level: int, action: int) -> AR1GP:
        d = self.grid.ndim
        kernels = [SEKernel.from_dict(k.to_dict()) for k in self._kernels[action][: level + 1]]
        return AR1GP(level + 1, d, d, kernels=kernels, rho=self._rhos[action][:level])

    def view(self, level: int) -> CrossFidelityTransitionModel:
        """The model of one level, with `GPTransitionModel`'s interface."""
        if not 0 <= level < self.n_levels:
            raise ValueError(f"level must be in [0, {self.n_levels}), got {level}")
        return self._views[level]

    def kernels(self, action: int) -> list[SEKernel]:
        """The kernels ``k_0 … k_{L-1}`` of ``action``'s GPs."""
        return list(self._kernels[int(action)])

    def rhos(self, action: int) -> FloatArray:
        """``ρ_1 … ρ_{L-1}`` of ``action``'s GPs."""
        return self._rhos[int(action)].copy()

    def _scaled(self, states: ArrayLike) -> FloatArray:
        out: FloatArray = (np.asarray(states, dtype=np.float64) - self.grid.low) / self.grid.width
        return out

    def add(self, level: int, state: FloatArray, action: int, next_state: FloatArray) -> list[int]:
        """Absorb one transition taken at ``level``; returns the levels whose model changed."""
        a = int(action)
        x = self._scaled(state)
        y = self._scaled(next_state) - x
        changed = list(range(int(level), self.n_levels))
        for k in changed:
            self.gps[k][a].add(x, y, level=int(level))
        self._since_fit[a] += 1
        if self.fit_every is not None and self._since_fit[a] >= self.fit_every:
            self._since_fit[a] = 0
            self.fit(a)
            changed = list(range(self.n_levels))
        for k in changed:
            self._refresh(k, a)
        return changed

    def fit(self, action: int) -> None:
        """Refit ``ρ`` and the kernels of one action on all its samples (top-level GP).

        The fit maximises the joint marginal likelihood of the top-level GP (every level's data);
        the lower levels' GPs take the same kernels and ``ρ``. A failed fit keeps the old ones
        (with a warning).
        """
        a = int(action)
        top = self.gps[-1][a]
        try:
            kernels, rho = top.fit_hyperparameters()
        except Exception as exc:  # a Cholesky failure, an optimiser error
            warnings.warn(f"fitting the cross-fidelity GP failed ({exc}); kept it", stacklevel=2)
            return
        self._kernels[a], self._rhos[a] = list(kernels), np.asarray(rho, dtype=np.float64)
        for k in range(self.n_levels - 1):
            self.gps[k][a].set_hyperparameters(self._kernels[a][: k + 1], self._rhos[a][:k])

    def _refresh(self, level: int, a: int) -> None:
        mean, std = self.gps[level][a].predict_registered(self.qids[level][a])
        self._std[level, :, a] = std
        noise = self._kernels[a][level].noise
        predictive = np.sqrt(std**2 + noise)
        next_cells = self._centers + mean * self.grid.width
        scaled_std = predictive[:, None] * self.grid.width
        self._P[level, :, a, :] = gaussian_cell_probabilities(self.grid, next_cells, scaled_std)

    def level_state_dict(self, level: int) -> dict[str, Any]:
        """Level ``level``'s GPs (each with the samples of levels ``≤ level``), plain values."""
        return {
            "level": int(level),
            "gps": [gp.state_dict() for gp in self.gps[level]],
            "since_fit": self._since_fit.copy(),
        }

    def load_level_state_dict(self, state: dict[str, Any]) -> None:
        """Restore one level's GPs from `level_state_dict` (factors recomputed)."""
        k = int(state["level"])
        self.gps[k] = [AR1GP.from_state_dict(s) for s in state["gps"]]
        self.qids[k] = [int(s["queries"][0][0]) for s in state["gps"]]
        self._since_fit = np.asarray(state["since_fit"], dtype=np.int64).copy()
        if k == self.n_levels - 1:
            for a, gp in enumerate(self.gps[k]):
                self._kernels[a], self._rhos[a] = gp.kernels, gp.rho
        for a in range(self.n_actions):
            self._refresh(k, a)


class CrossFidelityTransitionModel:
    """One level's view of `CrossFidelityTransitionModels`.

    It has the interface the planner reads from
    [`GPTransitionModel`][mf_agents.model_based.models.GPTransitionModel]; ``std()`` is the
    posterior standard deviation of the latent displacement of this level, in cells.

    Args:
        models: The models of every level.
        level: This view's level.
    """

    def __init__(self, models: CrossFidelityTransitionModels, level: int) -> None:
        self.models, self.level = models, int(level)
        self.grid, self.n_actions = models.grid, models.n_actions
        self.changed_levels: list[int] = [self.level]

    def add(self, state: FloatArray, action: int, next_state: FloatArray) -> None:
        """Absorb one transition of this level; ``changed_levels`` then lists the levels whose
        model moved (this one and every level above)."""
        self.changed_levels = self.models.add(self.level, state, action, next_state)

    def probabilities(self) -> FloatArray:
        """Next-cell distribution per pair, shape ``(n_cells, n_actions, n_cells)``."""
        return self.models._P[self.level]

    def std(self) -> FloatArray:
        """Posterior std of the displacement per pair (cell units), ``(n_cells, n_actions)``."""
        return self.models._std[self.level]

    def state_dict(self) -> dict[str, Any]:
        """This level's GPs (each with the samples of this level and those below)."""
        return self.models.level_state_dict(self.level)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Rebuild this level's GPs from `state_dict`.

        Raises:
            ValueError: When the state belongs to another level.
        """
        if int(state["level"]) != self.level:
            raise ValueError(f"state of level {state['level']} loaded into level {self.level}")
        self.models.load_level_state_dict(state)

    @property
    def n(self) -> int:
        """Samples taken at this level, all actions together."""
        return sum(gp.n_at(self.level) for gp in self.models.gps[self.level])
