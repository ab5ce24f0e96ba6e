"""Q functions that share data across fidelities: an AR1 GP over (state, action) per level.

The paper's GPQ-MFRL fits each level's ``Q̂_i`` to that level's transitions only. Here level
``k``'s ``Q̂_k`` is the Kennedy–O'Hagan autoregressive GP ([`AR1GP`][mf_agents.gp.AR1GP]),
``Q_k = ρ_k Q_{k-1} + δ_k``, conditioned on the transitions of levels ``0 … k``, so the top
level borrows every cheaper sample and a level never sees the data of a level above it.

Targets are recomputed per level as in [`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP]:
level ``j``'s transitions carry ``y = r + γ max_a Q̂_j(s', a)`` (``y = r`` at a terminal), computed
with level ``j``'s own posterior, and appear with those targets in the GPs of every level ``k >=
j``. A sample at level ``j`` therefore retrains levels ``j, j+1, …`` in that order, each one sweep.

The cost. Level ``k``'s GP holds ``N_k`` samples (levels ``≤ k``), ``n_k`` of them its own.
Reading ``Q̂_k(s'_i, a)`` for its own ``n_k`` next states and ``A`` actions uses the SE kernel's
product structure as ``QFunctionGP`` does, with one cached matrix ``M_{k,l} = k_l^s(S'_k, S)``
of shape ``(n_k, N_k)`` per kernel ``l ≤ k`` (grown by a row and a column per sample):
O(n_k·N_k·A·(k+1)) per retraining, plus O(N_k²) for the factor and the targets.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mf_agents.gp import AR1GP, SEKernel
from mf_agents.gp.ar1 import check_cross_fidelity_options, default_delta_kernel
from mf_agents.model_free.q_functions import QFunctionSet, QSetting
from mf_agents.model_free.qmodel import bootstrap_targets

__all__ = ["CrossFidelityGPs", "CrossFidelityQFunction", "CrossFidelityQFunctions"]

FloatArray = NDArray[np.float64]


class CrossFidelityQFunctions:
    """``Q̂_k`` of every level ``k``: an AR1 GP over the transitions of levels ``0 … k``.

    Args:
        obs_dim: Length ``d`` of a (flat) observation.
        n_actions: Number of discrete actions ``A``.
        n_levels: Number of levels ``L`` (at least two).
        kernel: SE kernel of ``Q_0`` over the ``d + 1`` inputs (observation, then action).
        q_init: Constant prior mean of every ``Q̂_k`` (optimistic).
        gamma: Discount γ of the targets.
        action_scale: The action input is ``a · action_scale``.
        delta_kernel: Kernel of every discrepancy ``δ_k`` (its noise is level ``k``'s); default
            ``kernel``'s length scales and noise with a tenth of its output scale.
        rho: ``ρ_k``, one float or one per level above the lowest (default 1).
        fit_every: Refit ``ρ`` and the kernels by maximising the joint marginal likelihood of the
            top level's GP (every transition, current targets) every so many samples over all
            levels (``None``: fixed).

    Raises:
        ValueError: On bad options.

    Example:
        >>> q = CrossFidelityQFunctions(1, 2, 2, SEKernel([1.0, 0.5], 100.0, 1.0), 0.0, 0.9)
        >>> q.view(0).add(np.array([0.0]), 1, 1.0, np.array([1.0]), terminated=True)
        >>> top_mean, _ = q.view(1).predict_all(np.array([0.0]))
        >>> bool(top_mean[1] > top_mean[0])  # the top borrowed the cheap sample
        True
    """

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        n_levels: int,
        kernel: SEKernel,
        q_init: float,
        gamma: float,
        action_scale: float = 1.0,
        delta_kernel: SEKernel | None = None,
        rho: float | Sequence[float] = 1.0,
        fit_every: int | None = None,
    ) -> None:
        rho_arr = check_cross_fidelity_options(n_levels, rho, fit_every)
        self.obs_dim, self.n_actions, self.n_levels = int(obs_dim), int(n_actions), int(n_levels)
        self.q_init, self.gamma = float(q_init), float(gamma)
        self.action_scale = float(action_scale)
        self.fit_every = None if fit_every is None else int(fit_every)
        delta = delta_kernel if delta_kernel is not None else default_delta_kernel(kernel)
        self._kernels = [kernel, *[delta] * (self.n_levels - 1)]
        self._rho = rho_arr
        L = self.n_levels
        # per level j: its own transitions and their current targets
        self._obs: list[list[FloatArray]] = [[] for _ in range(L)]
        self._rewards: list[list[float]] = [[] for _ in range(L)]
        self._terminal: list[list[bool]] = [[] for _ in range(L)]
        self._next_obs: list[list[FloatArray]] = [[] for _ in range(L)]
        self._targets: list[FloatArray] = [np.zeros(0) for _ in range(L)]
        # per level k: its GP; which level and index each of its rows is; the M_{k,l} caches
        self.gps: list[AR1GP] = [self._new_gp(k) for k in range(L)]
        self._row_level: list[list[int]] = [[] for _ in range(L)]
        self._row_index: list[list[int]] = [[] for _ in range(L)]
        self._M: list[FloatArray] = [np.zeros((k + 1, 0, 0)) for k in range(L)]
        self._M_valid = [True] * L
        self._since_fit = 0
        self._views = [CrossFidelityQFunction(self, k) for k in range(L)]

    # ------------------------------------------------------------------ structure
    @property
    def input_dim(self) -> int:
        """``d + 1``: the observation and the action."""
        return self.obs_dim + 1

    @property
    def kernels(self) -> list[SEKernel]:
        """``k_0 … k_{L-1}`` (``k_0`` of ``Q_0``, then the discrepancies)."""
        return list(self._kernels)

    @property
    def rho(self) -> FloatArray:
        """``ρ_1 … ρ_{L-1}``."""
        return self._rho.copy()

    def _new_gp(self, level: int) -> AR1GP:
        kernels = [SEKernel.from_dict(k.to_dict()) for k in self._kernels[: level + 1]]
        return AR1GP(
            level + 1, self.input_dim, 1, kernels=kernels, rho=self._rho[:level], mean=self.q_init
        )

    def view(self, level: int) -> CrossFidelityQFunction:
        """The Q function of one level, with `QFunctionGP`'s interface."""
        if not 0 <= level < self.n_levels:
            raise ValueError(f"level must be in [0, {self.n_levels}), got {level}")
        return self._views[level]

    def n_at(self, level: int) -> int:
        """Transitions taken at ``level``."""
        return len(self._rewards[level])

    def inputs(self, obs: Any) -> FloatArray:
        """The ``A`` GP inputs ``(s, a)`` for every action at one observation, ``(A, d + 1)``."""
        s = np.asarray(obs, dtype=np.float64).reshape(-1)
        acts = np.arange(self.n_actions, dtype=np.float64) * self.action_scale
        return np.column_stack([np.repeat(s[None], self.n_actions, axis=0), acts])

    # ------------------------------------------------------------------ learning
    def add(
        self, level: int, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool
    ) -> None:
        """Absorb one transition taken at ``level`` and retrain the levels ``level`` and above."""
        j = int(level)
        x = self.inputs(obs)[int(action)]
        idx = self.n_at(j)
        self._obs[j].append(np.asarray(obs, dtype=np.float64).reshape(-1))
        self._rewards[j].append(float(reward))
        self._terminal[j].append(bool(terminated))
        self._next_obs[j].append(np.asarray(next_obs, dtype=np.float64).reshape(-1))
        self._targets[j] = np.append(self._targets[j], float(reward))
        for k in range(j, self.n_levels):
            self.gps[k].add(x, float(reward), level=j)
            self._row_level[k].append(j)
            self._row_index[k].append(idx)
            if self._M_valid[k]:
                self._extend_M(k, own=k == j)
        self._since_fit += 1
        if self.fit_every is not None and self._since_fit >= self.fit_every:
            self._since_fit = 0
            self.fit()
            j = 0
        for k in range(j, self.n_levels):
            self.retarget(k, lower_changed=k > j)

    def fit(self) -> None:
        """Refit ``ρ`` and the kernels on the top level's GP; every level takes them.

        A failed fit keeps the old hyperparameters (with a warning).
        """
        try:
            kernels, rho = self.gps[-1].fit_hyperparameters()
        except Exception as exc:  # a Cholesky failure, an optimiser error
            warnings.warn(f"fitting the cross-fidelity Q GP failed ({exc}); kept it", stacklevel=2)
            return
        self._kernels, self._rho = list(kernels), np.asarray(rho, dtype=np.float64)
        for k in range(self.n_levels - 1):
            self.gps[k].set_hyperparameters(self._kernels[: k + 1], self._rho[:k])
        self._M_valid = [False] * self.n_levels

    def set_kernels(self, kernels: Sequence[SEKernel], rho: Sequence[float] | FloatArray) -> None:
        """New kernels ``k_0 … k_{L-1}`` and ``ρ``: refactorise every level and retrain."""
        self._kernels = [SEKernel.from_dict(k.to_dict()) for k in kernels]
        self._rho = check_cross_fidelity_options(self.n_levels, list(rho), None)
        for k in range(self.n_levels):
            self.gps[k].set_hyperparameters(self._kernels[: k + 1], self._rho[:k])
        self._M_valid = [False] * self.n_levels
        for k in range(self.n_levels):
            self.retarget(k, lower_changed=k > 0)

    # ------------------------------------------------------------------ targets
    def _obs_kernel(self, level: int) -> tuple[SEKernel, float]:
        kernel = self._kernels[level]
        ls = kernel.lengthscales(self.input_dim)
        return SEKernel(ls[: self.obs_dim], kernel.outputscale, kernel.noise), float(ls[-1])

    def _extend_M(self, k: int, own: bool) -> None:
        """Add the GP's newest row as a column of ``M_k`` (and, for an own sample, a row)."""
        n_k, N_k = self.n_at(k), self.gps[k].n
        M = self._M[k]
        if M.shape[1] < n_k or M.shape[2] < N_k:
            grown = np.zeros(
                (k + 1, max(n_k, int(M.shape[1] * 1.5) + 32), max(N_k, int(M.shape[2] * 1.5) + 64))
            )
            grown[:, : M.shape[1], : M.shape[2]] = M
            self._M[k] = M = grown
        S = self.gps[k].X[:N_k, : self.obs_dim]
        S2 = np.asarray(self._next_obs[k], dtype=np.float64).reshape(n_k, self.obs_dim)
        old = n_k - 1 if own else n_k
        for l_ in range(k + 1):
            k_s, _ = self._obs_kernel(l_)
            if old:
                M[l_, :old, N_k - 1] = k_s(S2[:old], S[N_k - 1 :])[:, 0]
            if own:
                M[l_, n_k - 1, :N_k] = k_s(S2[n_k - 1 :], S)[0]

    def _rebuild_M(self, k: int) -> None:
        n_k, N_k = self.n_at(k), self.gps[k].n
        self._M[k] = np.zeros((k + 1, n_k, N_k))
        if n_k and N_k:
            S = self.gps[k].X[:, : self.obs_dim]
            S2 = np.asarray(self._next_obs[k], dtype=np.float64).reshape(n_k, self.obs_dim)
            for l_ in range(k + 1):
                self._M[k][l_] = self._obs_kernel(l_)[0](S2, S)
        self._M_valid[k] = True

    def next_values(self, level: int) -> FloatArray:
        """``Q̂_level(s'_i, a)`` for each own sample ``i`` and action ``a``, ``(n, A)``."""
        k = int(level)
        if not self._M_valid[k]:
            self._rebuild_M(k)
        n_k, N_k = self.n_at(k), self.gps[k].n
        out = np.full((n_k, self.n_actions), self.q_init)
        if not n_k:
            return out
        gp = self.gps[k]
        w = gp.weights()[:, 0]  # mean = q_init + K w
        C = gp.rho_products
        rows = np.asarray(self._row_level[k], dtype=np.int64)
        acts = np.arange(self.n_actions, dtype=np.float64) * self.action_scale
        data_acts = gp.X[:, self.obs_dim]
        for l_ in range(k + 1):
            coef = C[k, l_] * C[rows, l_]
            if not np.any(coef):
                continue
            l_a = self._obs_kernel(l_)[1]
            K_a = np.exp(-0.5 * ((acts[:, None] - data_acts[None, :]) / l_a) ** 2)  # (A, N_k)
            out += self._M[k][l_, :n_k, :N_k] @ ((w * coef)[:, None] * K_a.T)
        return out

    def _assemble(self, k: int) -> FloatArray:
        levels = np.asarray(self._row_level[k], dtype=np.int64)
        index = np.asarray(self._row_index[k], dtype=np.int64)
        Y = np.empty(len(levels))
        for j in range(k + 1):
            sel = levels == j
            if np.any(sel):
                Y[sel] = self._targets[j][index[sel]]
        return Y

    def retarget(self, level: int, lower_changed: bool = False) -> None:
        """One sweep of batch retraining of ``level``'s own targets.

        Args:
            level: The level ``k``.
            lower_changed: The targets of a level below moved since ``k``'s GP last saw them:
                pass them to its GP first.
        """
        k = int(level)
        gp = self.gps[k]
        if not gp.n:
            return
        if lower_changed:
            gp.set_targets(self._assemble(k)[:, None])
        if self.n_at(k):
            self._targets[k] = bootstrap_targets(
                self._rewards[k], self._terminal[k], self.next_values(k), self.gamma
            )
            gp.set_targets(self._assemble(k)[:, None])

    # ------------------------------------------------------------------ persistence
    def level_state_dict(self, level: int) -> dict[str, Any]:
        """Level ``level``'s transitions and GP (which holds the samples of levels ``≤ level``)."""
        k = int(level)
        return {
            "level": k,
            "gp": self.gps[k].state_dict(),
            "obs": np.asarray(self._obs[k], dtype=np.float64).reshape(-1, self.obs_dim),
            "rewards": np.asarray(self._rewards[k], dtype=np.float64),
            "terminal": np.asarray(self._terminal[k], dtype=bool),
            "next_obs": np.asarray(self._next_obs[k], dtype=np.float64).reshape(-1, self.obs_dim),
            "targets": self._targets[k].copy(),
            "row_level": np.asarray(self._row_level[k], dtype=np.int64),
            "row_index": np.asarray(self._row_index[k], dtype=np.int64),
            "since_fit": self._since_fit,
        }

    def load_level_state_dict(self, state: dict[str, Any]) -> None:
        """Restore one level from `level_state_dict` (factor and caches recomputed)."""
        k = int(state["level"])
        self.gps[k] = AR1GP.from_state_dict(state["gp"])
        self._obs[k] = [np.array(s) for s in state["obs"]]
        self._rewards[k] = [float(r) for r in state["rewards"]]
        self._terminal[k] = [bool(t) for t in state["terminal"]]
        self._next_obs[k] = [np.array(s) for s in state["next_obs"]]
        self._targets[k] = np.asarray(state["targets"], dtype=np.float64).copy()
        self._row_level[k] = [int(v) for v in state["row_level"]]
        self._row_index[k] = [int(v) for v in state["row_index"]]
        self._since_fit = int(state["since_fit"])
        if k == self.n_levels - 1:
            self._kernels, self._rho = self.gps[k].kernels, self.gps[k].rho
        self._M_valid[k] = False


class CrossFidelityQFunction:
    """One level's view of `CrossFidelityQFunctions`, with
    [`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP]'s interface.

    Args:
        models: The Q functions of every level.
        level: This view's level.
    """

    def __init__(self, models: CrossFidelityQFunctions, level: int) -> None:
        self.models, self.level = models, int(level)
        self.obs_dim, self.n_actions = models.obs_dim, models.n_actions

    @property
    def input_dim(self) -> int:
        """``d + 1``: the observation and the action."""
        return self.models.input_dim

    @property
    def n(self) -> int:
        """Samples this level's GP holds (its own and every lower level's); it changes whenever
        this level's ``Q̂`` does."""
        return self.models.gps[self.level].n

    @property
    def kernel(self) -> SEKernel:
        """The kernel of the lowest level (the discrepancies have their own)."""
        return self.models.kernels[0]

    def inputs(self, obs: Any) -> FloatArray:
        """The ``A`` GP inputs ``(s, a)`` at one observation, ``(A, d + 1)``."""
        return self.models.inputs(obs)

    def predict_all(self, obs: Any) -> tuple[FloatArray, FloatArray]:
        """Posterior mean ``Q̂_level(s, ·)`` and latent std of every action, each ``(A,)``."""
        mean, std = self.models.gps[self.level].predict(self.inputs(obs), self.level)
        return np.asarray(mean)[:, 0], np.asarray(std)

    def predict_many(self, obs: Any) -> tuple[FloatArray, FloatArray]:
        """`predict_all` at many observations ``(k, d)`` in one GP call, each ``(k, A)``."""
        S = np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)
        X = np.concatenate([self.inputs(s) for s in S])
        mean, std = self.models.gps[self.level].predict(X, self.level)
        shape = (len(S), -1)
        return np.asarray(mean)[:, 0].reshape(shape), np.asarray(std).reshape(shape)

    def add(self, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool) -> None:
        """Absorb one transition of this level (retrains this level and those above)."""
        self.models.add(self.level, obs, action, reward, next_obs, terminated)

    def set_kernel(self, kernel: SEKernel) -> None:
        """Use ``kernel`` for ``Q_0`` and its default discrepancy kernels (refactorises once).

        Every view sets the same shared kernels, so calling it on each level is a no-op after
        the first.
        """
        models = self.models
        delta = default_delta_kernel(kernel)
        new = [kernel, *[delta] * (models.n_levels - 1)]
        if [k.to_dict() for k in new] != [k.to_dict() for k in models.kernels]:
            models.set_kernels(new, models.rho)

    def state_dict(self) -> dict[str, Any]:
        """This level's transitions and GP."""
        return self.models.level_state_dict(self.level)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Rebuild this level from `state_dict`.

        Raises:
            ValueError: When the state belongs to another level.
        """
        if int(state["level"]) != self.level:
            raise ValueError(f"state of level {state['level']} loaded into level {self.level}")
        self.models.load_level_state_dict(state)


@dataclass(frozen=True)
class CrossFidelityGPs:
    """GPQ-MFRL's ``q_function`` with ``Q̂_k`` the AR1 GP over the transitions of levels
    ``0 … k`` (`CrossFidelityQFunctions`; beyond the paper). Exact GPs only; switching is
    unchanged (one level at a time), and there are no pessimistic twins (``up_when_settled``
    then goes up as the paper's rule does).

    Args:
        kernel: SE kernel of ``Q_0`` (default: the learner's `default_kernel`).
        delta_kernel: Kernel of each discrepancy ``δ_k`` (default ``kernel``'s length scales
            and noise with a tenth of its output scale).
        rho: ``ρ_k``, one float or one per level above the lowest (default 1).
        action_scale: Scale of the action input.

    Raises:
        ValueError: From `check`, on a chain of one level (or a ``top_only`` learner) or a
            ``rho`` of the wrong length or sign.
    """

    kernel: SEKernel | None = None
    delta_kernel: SEKernel | None = None
    rho: float | Sequence[float] = 1.0
    action_scale: float = 1.0

    @property
    def fits_kernel(self) -> bool:
        """ρ and the kernels take fitted values (``"online"``: by the joint likelihood)."""
        return True

    def check(self, n_levels: int, fit_every: int | None) -> None:
        """Refuse fewer than two levels, or a bad ``rho`` or ``fit_every``."""
        check_cross_fidelity_options(n_levels, self.rho, fit_every)

    def build(self, setting: QSetting) -> QFunctionSet:
        """The joint Q functions of every level of the chain, one view per level."""
        assert setting.kernel is not None
        joint = CrossFidelityQFunctions(
            setting.obs_dim,
            setting.n_actions,
            setting.n_levels,
            setting.kernel.copy(),
            q_init=setting.q_init,
            gamma=setting.gamma,
            action_scale=self.action_scale,
            delta_kernel=self.delta_kernel,
            rho=self.rho,
            fit_every=setting.fit_every,
        )
        return QFunctionSet({k: joint.view(k) for k in setting.levels}, joint=joint)
