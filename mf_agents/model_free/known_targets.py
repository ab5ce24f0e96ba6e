"""Bootstrapped targets that value an unknown next pair as ``chooseAction`` does.

GPQ-MFRL's batch retraining (Algorithm 2) sets ``y_j = r_j + γ max_a Q̂_i(s'_j, a)`` with the
level's posterior mean at every next pair. ``chooseAction`` values a pair the level does not know
(posterior std above σ_th) from the level below instead, ``Q̂_{i-1} + β_i`` (the optimistic
prior ``q_init`` at the lowest level), as RMax-MFRL (Cutler et al.) and GP-VI-MFRL's planner do.
The two disagree wherever the GP *extrapolates*: next to the region a level has explored, its
posterior mean carries that region's values a length scale or more beyond the data, with a std
above σ_th. On PondWalk's three-level chain (seed 3) the top level learned, along the walls it
had walked, that the goal could not be reached (Q ≈ -9.6 against -10 for never arriving), and
its kernel (length scale 3.5 steps) carried that verdict into the unexplored north-east, where
the level below believed the goal within reach. Every frontier pair bootstrapped from the
extrapolated verdict, so no frontier action ever looked better than the walls and the top level
walked them for 2662 samples without reaching the goal.

[`KnownTargetsQFunctionGP`][mf_agents.model_free.known_targets.KnownTargetsQFunctionGP] values
each next pair ``(s'_j, a)`` with the level's own posterior mean only where the level knows it
(std ≤ σ_th) and with its prior (the level below plus β, or ``q_init``) where it does not, so the
targets and ``chooseAction`` agree: the optimism of the unknown reaches the frontier through the
targets, and a level's values at its known pairs say what it believes of the pairs it knows,
and what the level below believes of the others.

**Cost.** Whether a next pair is known needs the posterior variance at all ``n · A`` next pairs.
Adding one sample ``x_n`` lowers the variance at a query ``q`` by ``c(q)² / s`` with ``c`` the
posterior covariance of ``q`` and ``x_n`` before the sample and ``s = var(x_n) + ω²``. With
``u = K_new⁻¹ e_n`` (the representer weights of the unit target at the new sample) this is
``(K(q, X) u)² / u_n``, and ``K(q, X) u`` for every next pair is one product with the
``k_s(S', S)`` matrix the level already keeps: O(n²·A) a sample, the same order as one
retraining sweep. A new kernel (the reach derived from the data, fitted hyperparameters)
recomputes every variance once, O(n³·A).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mf_agents.model_free.qmodel import QFunctionGP

__all__ = ["KnownTargetsQFunctionGP"]


class KnownTargetsQFunctionGP(QFunctionGP):
    """A level's exact-GP ``Q̂`` whose targets value each next pair it does not know by its prior.

    ``y_j = r_j + γ max_a Q̃(s'_j, a)`` with ``Q̃ = Q̂`` where the level's posterior std at
    ``(s'_j, a)`` is at most ``sigma_th`` and ``Q̃`` = the prior mean (``Q̂_{i-1} + β_i`` with a
    [`LowerLevelPrior`][mf_agents.model_free.qmodel.LowerLevelPrior], else ``q_init``) where it
    is above (see the module). Everything else is
    [`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP]'s.

    Args:
        *args: As for [`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP].
        sigma_th: σ_th: a next pair is known when its posterior std is at most this.
        known_from: A level's Q function over the same transitions and kernel whose
            variances to read instead of computing them (the variance does not depend on
            the targets or the prior; GPQ-MFRL's pessimistic twins share their level's).
        **kwargs: As for `QFunctionGP` (``inducing_fraction`` must stay ``None``).

    Raises:
        ValueError: With a sparse GP (``inducing_fraction``) or a negative ``sigma_th``.

    Example:
        >>> from mf_agents.gp import SEKernel
        >>> q = KnownTargetsQFunctionGP(
        ...     1, 2, SEKernel([0.1, 0.5], 100.0, 0.01), q_init=0.0, gamma=0.9, sigma_th=1.0
        ... )
        >>> q.add(np.array([0.0]), 0, -1.0, np.array([1.0]), terminated=False)
        >>> q.next_known().tolist()  # s' = 1 lies ten length scales from the data
        [[False, False]]
        >>> float(q.targets()[0])  # -1 + 0.9 · q_init, not the GP's -1 carried to s'
        -1.0
    """

    def __init__(
        self,
        *args: Any,
        sigma_th: float,
        known_from: KnownTargetsQFunctionGP | None = None,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("inducing_fraction") is not None:
            raise ValueError("KnownTargetsQFunctionGP needs an exact GP (inducing_fraction=None)")
        if not sigma_th >= 0.0:
            raise ValueError(f"sigma_th must be >= 0, got {sigma_th}")
        self.sigma_th = float(sigma_th)
        self.known_from = known_from
        self._loaded_var: np.ndarray | None = None
        super().__init__(*args, **kwargs)
        self._var_next = np.zeros((0, self.n_actions))

    @property
    def values_unknown_by_prior(self) -> bool:
        """``True``: the targets value a next pair the level does not know by its prior, so
        ``chooseAction`` values a pair no level from here up knows by that prior too
        ([`PriorValuedQFunction`][mf_agents.model_free.q_functions.PriorValuedQFunction])."""
        return True

    # ------------------------------------------------------------------ the variances
    def next_known(self) -> np.ndarray:
        """Whether the level knows each next pair ``(s'_j, a)``, shape ``(n, A)`` (``known_from``'s,
        which holds the same data, or a sample more while this one catches up)."""
        if self.known_from is not None:
            return self.known_from.next_known()[: self.n]
        return np.asarray(self._var_next[: self.n] <= self.sigma_th**2)

    def _next_inputs(self, start: int = 0) -> np.ndarray:
        S2 = np.asarray(self._next_obs[start:], dtype=np.float64).reshape(-1, self.obs_dim)
        return np.concatenate([self.inputs(s) for s in S2]) if len(S2) else np.zeros((0, 0))

    def _full_variances(self, start: int = 0) -> np.ndarray:
        """The posterior variance at the next pairs of samples ``start …``, ``(n - start, A)``."""
        X = self._next_inputs(start)
        if not len(X):
            return np.zeros((0, self.n_actions))
        _, std = self.gp.predict(X)
        return np.asarray(std, dtype=np.float64).reshape(-1, self.n_actions) ** 2

    def _extend_next_states(self, k: int) -> None:
        super()._extend_next_states(k)
        if self.known_from is not None:  # its variances are known_from's
            return
        n = self.n
        if k != 1 or n == 1:  # a batch (or the first sample): every variance afresh
            self._var_next = self._full_variances()
            return
        # One sample x_n: var(q) falls by (K(q, X) u)² / u_n, u = K⁻¹ e_n (see the module).
        targets = self.gp.Y[:, 0].copy()
        unit = np.full(n, self._base)
        unit[-1] += 1.0
        self.gp.set_targets(unit)
        u = np.asarray(self.gp.weights())[:, 0]
        self.gp.set_targets(targets)
        K_a = self._action_kernel()
        cov = self._M[: n - 1, :n] @ (u[:, None] * K_a.T)  # (n - 1, A)
        old = np.maximum(self._var_next[: n - 1] - cov**2 / u[-1], 0.0)
        self._var_next = np.concatenate([old, self._full_variances(n - 1)])

    def _action_kernel(self) -> np.ndarray:
        """``k_a(a, a_i)`` for every action and sample, shape ``(A, n)``."""
        _, l_a = self._split_kernel()
        acts = np.arange(self.n_actions, dtype=np.float64) * self.action_scale
        data_acts = self.gp.X[: self.n, self.obs_dim]
        return np.asarray(np.exp(-0.5 * ((acts[:, None] - data_acts[None, :]) / l_a) ** 2))

    def _rebuild_next_states(self) -> None:
        super()._rebuild_next_states()
        if self.known_from is not None:
            return
        loaded, self._loaded_var = self._loaded_var, None
        if loaded is not None and loaded.shape == (self.n, self.n_actions):
            self._var_next = loaded
        else:
            self._var_next = self._full_variances()

    # ------------------------------------------------------------------ the targets
    def next_values(self) -> np.ndarray:
        """``Q̃(s'_j, a)``: the posterior mean where the level knows the next pair, its prior
        where it does not, shape ``(n, A)``."""
        mean = super().next_values()
        n = self.n
        prior = self._prior_next[:n] if self.prior is not None else np.full_like(mean, self.q_init)
        return np.asarray(np.where(self.next_known(), mean, prior))

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["var_next"] = self._var_next[: self.n].copy()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        var = state.get("var_next")
        self._loaded_var = None if var is None else np.asarray(var, dtype=np.float64)
        super().load_state_dict(state)
