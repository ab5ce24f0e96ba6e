"""MF-DQN: DQN with one randomised-prior ensemble per level and the paper's switching rule.

Beyond Suryan, Gondhalekar & Tokekar (arXiv 1712.06489): GPQ-MFRL's algorithm with the GP of
each level replaced by an ensemble of Q networks, its posterior std by the members' spread.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from mf_agents.common.validation import check_finite, check_integer
from mf_agents.deep.base import DeepMultiFidelity
from mf_agents.deep.ensemble import PriorEnsemble, from_numpy_state, to_numpy_state

__all__ = ["MFDQN", "QLevel"]


class QLevel:
    """One level's Q ensemble ``f_i`` (online and target) and its optimiser.

    Args:
        obs_dim: Flat observation width.
        n_actions: Discrete actions ``A``.
        n_members: ``K``.
        net_arch: Hidden widths.
        prior_scale: Weight of the prior functions.
        learning_rate: Adam's step size.
        shared_torso: Members as heads on one torso.
    """

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        n_members: int,
        net_arch: list[int],
        prior_scale: float,
        learning_rate: float,
        shared_torso: bool = True,
    ) -> None:
        self.online = PriorEnsemble(
            n_members, obs_dim, n_actions, net_arch, prior_scale, shared_torso
        )
        self.target = copy.deepcopy(self.online)
        self.target.requires_grad_(False)
        self.optimizer = th.optim.Adam(self.online.trainable.parameters(), lr=learning_rate)
        self.updates = 0
        self.refreshed_at = 0  # the level's sample count at the last copy into the target

    def state_dict(self) -> dict[str, Any]:
        """Weights (numpy), the optimiser's state and the update count."""
        return {
            "online": to_numpy_state(self.online),
            "target": to_numpy_state(self.target),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
            "refreshed_at": self.refreshed_at,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` returned."""
        from_numpy_state(self.online, state["online"])
        from_numpy_state(self.target, state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state["updates"])
        self.refreshed_at = int(state.get("refreshed_at", 0))


class MFDQN(DeepMultiFidelity):
    """MF-DQN: per-level Q ensembles, values carried up as a prior, the paper's switching rule.

    Level ``i`` holds a [`PriorEnsemble`][mf_agents.deep.ensemble.PriorEnsemble] ``f_i`` of
    ``K`` Q networks over the observation (one output per action) and its own replay buffer. Its
    Q function is ``Q_i^k(s, ·) = mean_j Q_{i-1}^j(s, ·) + β_i + f_i^k(s, ·)`` (see
    [`DeepMultiFidelity`][mf_agents.deep.base.DeepMultiFidelity]): a pair the level does not know
    is valued from the level below plus β, and the level fine-tunes the residual ``f_i`` with DQN
    (each member its own TD target ``r + γ max_a' Q_i^{k,target}(s', a')``, Huber loss, on the
    transitions its bootstrap mask gives it; a target copy of ``f_i`` refreshed every
    ``target_update_interval`` samples at the level). ``σ_i(s, a)`` is the members' std.

    Acting follows GPQ-MFRL's ``chooseAction``: at level ``i`` an action is valued with the mean
    of the highest level ``k >= i`` that knows it (σ ≤ σ_th); failing that, of the highest level
    ``j < i`` that knows it plus ``β_{j+1} + … + β_i``; failing that, with level ``i``'s own
    mean. ε-greedy on those values: ε falls from ``exploration_initial_eps`` to
    ``exploration_final_eps`` over ``exploration_fraction`` of each ``learn`` call at the lowest
    level (random actions until ``learning_starts``), and is ``exploration_final_eps`` above it,
    where the values carried up do the exploring. The same
    [`SwitchingRule`][mf_agents.common.SwitchingRule] object as the GP learners' reads σ (down
    when a pair known here is unknown below, up when the last ``window`` pairs are known in sum),
    with σ_th and σ_th^sum from the ensemble's initial spread. ``predict`` takes the best action
    among those some level knows (the values above at the top when none is).

    Args:
        env: The chain (discrete actions, Box observations), e.g.
            ``gym.make("mf_gym/CartPoleMF-v0")``.
        target_update_interval: Samples at a level between copies of ``f_i`` into its target.
        exploration_fraction: Fraction of each ``learn`` call over which ε falls.
        exploration_initial_eps: ε at the start of that schedule.
        exploration_final_eps: ε at its end, and at every level above the lowest.
        max_grad_norm: Gradient clipping (as SB3's DQN).
        **kwargs: Options of [`DeepMultiFidelity`][mf_agents.deep.base.DeepMultiFidelity]
            (``n_members``, ``prior_scale``, ``beta``, ``learning_starts``, ...) and
            [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm]
            (``top_only``, ``seed``, ``switching_rule``, ``cost_aware``, ...).

    Raises:
        ValueError: On non-discrete actions, non-Box observations or a bad option (named).

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents.deep import MFDQN
        >>> model = MFDQN(gym.make("mf_gym/ChainWalk-v0"), learning_starts=50, seed=0)
        >>> int(model.learn(100).samples_per_fidelity.sum())
        100
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        target_update_interval: int = 250,
        exploration_fraction: float = 0.2,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        max_grad_norm: float = 10.0,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        self.target_update_interval = check_integer(
            "target_update_interval", target_update_interval, minimum=1
        )
        self.exploration_fraction = check_finite(
            "exploration_fraction", exploration_fraction, minimum=0.0, maximum=1.0
        )
        self.exploration_initial_eps = check_finite(
            "exploration_initial_eps", exploration_initial_eps, minimum=0.0, maximum=1.0
        )
        self.exploration_final_eps = check_finite(
            "exploration_final_eps", exploration_final_eps, minimum=0.0, maximum=1.0
        )
        self.max_grad_norm = check_finite("max_grad_norm", max_grad_norm, minimum=0.0, strict=True)
        super().__init__(env, _init_setup_model=False, **kwargs)
        if self.env is not None and not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(f"MF-DQN needs discrete actions, got {self.action_space}")
        if _init_setup_model:
            self._setup_model()

    @property
    def n_actions(self) -> int:
        """Number of discrete actions."""
        assert isinstance(self.action_space, spaces.Discrete)
        return int(self.action_space.n)

    def _stored_action_space(self) -> spaces.Space[Any]:
        assert self.action_space is not None
        return self.action_space

    def _make_level(self, level: int) -> QLevel:
        return QLevel(
            self.obs_dim,
            self.n_actions,
            self.n_members,
            self.net_arch,
            self.prior_scale,
            self.learning_rate_value,
            self.shared_torso,
        )

    # ------------------------------------------------------------------ Q functions
    def _members(self, level: int, obs: th.Tensor, target: bool = False) -> th.Tensor:
        """``Q_level^k(s, ·)`` in network units, shape ``(K, B, A)``; the lower levels enter
        without gradient."""
        net = self.nets[level]
        own = (net.target if target else net.online)(obs)
        return own if level - 1 not in self.nets else own + self._base(level, obs)

    def _base(self, level: int, obs: th.Tensor) -> th.Tensor:
        """``mean Q_{level-1}(s, ·) + β_level`` in network units, shape ``(B, A)``, no gradient
        (the priors cancel in a mean: only the trained parts of the levels below run)."""
        with th.no_grad():
            return self._mean(level - 1, obs) + float(self.beta[level]) / self.q_span

    def _mean(self, level: int, obs: th.Tensor, target: bool = False) -> th.Tensor:
        """The members' mean of ``Q_level(s, ·)`` in network units, shape ``(B, A)``."""
        net = self.nets[level]
        own = (net.target if target else net.online).mean(obs)
        return own if level - 1 not in self.nets else own + self._base(level, obs)

    def _member_std(self, level: int, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        q = self._members(level, obs)
        idx = actions.long().reshape(1, -1, 1).expand(q.shape[0], -1, 1)
        return q.gather(2, idx).squeeze(2).std(dim=0)

    def _predict_levels(self, obs: Any) -> dict[int, tuple[NDArray[np.float64], ...]]:
        """Per level: mean and std of ``Q_level(s, ·)`` in Q units, each ``(A,)`` (cached until
        the next gradient step)."""
        key = (np.asarray(obs, dtype=np.float32).tobytes(), self.revision)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        x = self._obs_tensor(obs)
        out: dict[int, tuple[NDArray[np.float64], ...]] = {}
        with th.no_grad():
            base = None
            for k in self.levels:
                own = self.nets[k].online(x)[:, 0]
                q = own if base is None else own + base + float(self.beta[k]) / self.q_span
                out[k] = (
                    q.mean(dim=0).double().numpy() * self.q_span,
                    q.std(dim=0).double().numpy() * self.q_span,
                )
                base = q.mean(dim=0)
        self._cache.clear()
        self._cache[key] = out
        return out

    def q_values(self, obs: Any, level: int | None = None) -> NDArray[np.float64]:
        """The mean ``Q_level(s, ·)`` in Q units (default the top), shape ``(A,)``."""
        return self._predict_levels(obs)[self._level_of(self.top if level is None else level)][
            0
        ].copy()

    def q_estimate(self, obs: Any, level: int) -> NDArray[np.float64]:
        """The values the learner acts on at ``level``, shape ``(A,)``: the level's own mean
        (plateau rule), ``chooseAction``'s (paper's rule; see the class)."""
        if self.plateau:
            return self.q_values(obs, level)
        return self._q_and_known(obs, level)[0]

    def _q_and_known(self, obs: Any, level: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        stats = self._predict_levels(obs)
        if self.top_only:
            mean, std = stats[self.top]
            return mean.copy(), std <= self.sigma_th
        q = np.empty(self.n_actions)
        done = np.zeros(self.n_actions, dtype=bool)
        for k in range(self.top, level - 1, -1):
            mean, std = stats[k]
            known = (std <= self.sigma_th) & ~done
            q[known] = mean[known]
            done |= known
        bonus = 0.0
        for j in range(level - 1, -1, -1):
            bonus += float(self.beta[j + 1])
            mean, std = stats[j]
            known = (std <= self.sigma_th) & ~done
            q[known] = mean[known] + bonus
            done |= known
        q[~done] = stats[level][0][~done]
        return q, done

    # ------------------------------------------------------------------ acting
    @property
    def exploration_rate(self) -> float:
        """ε at the lowest level now (its schedule runs over the current ``learn`` call)."""
        final = self.exploration_final_eps
        if self.exploration_fraction <= 0.0:
            return final
        start = getattr(self, "_num_timesteps_at_start", 0)
        total = getattr(self, "_total_timesteps", start)
        progress = (self.num_timesteps - start) / max(total - start, 1)
        frac = min(progress / self.exploration_fraction, 1.0)
        return self.exploration_initial_eps + frac * (final - self.exploration_initial_eps)

    def _select_action(self, obs: Any, level: int) -> int:
        k = self._level_of(level)
        lowest = k == self.first_level
        if lowest and not self.calibrated:
            return int(self._rng.integers(self.n_actions))
        eps = self.exploration_rate if lowest else self.exploration_final_eps
        if eps > 0.0 and self._rng.random() < eps:
            return int(self._rng.integers(self.n_actions))
        return self._argmax(self.q_estimate(obs, level), deterministic=False)

    def _argmax(self, q: NDArray[np.float64], deterministic: bool) -> int:
        best = np.flatnonzero(q >= q.max() - 1e-9)
        if deterministic or len(best) == 1:
            return int(best[0])
        return int(self._rng.choice(best))

    def _uncertainty(self, obs: Any, action: int, level: int) -> float:
        return float(self._predict_levels(obs)[self._level_of(level)][1][int(action)])

    def _greedy_action(self, obs: Any, deterministic: bool = True) -> int:
        if self.plateau:
            return self._argmax(self.q_values(obs), deterministic=deterministic)
        q, known = self._q_and_known(obs, self.top)
        if known.any():
            q = np.where(known, q, -np.inf)
        return self._argmax(q, deterministic=deterministic)

    def value(self, obs: Any, level: int | None = None) -> float:
        """``max_a`` of `q_estimate` at a level (default the top)."""
        return float(self.q_estimate(obs, self.top if level is None else level).max())

    def level_stats(self, probe_obs: Any = None) -> dict[str, list[float]]:
        """Σ over the probe observations of ``max_a Q_k`` and the mean σ of ``Q_k``, per level.

        Raises:
            ValueError: Without probe observations, shape ``(k, obs_dim)``.
        """
        if probe_obs is None or len(probe_obs) == 0:
            raise ValueError("MF-DQN's level_stats needs probe observations, shape (k, obs_dim)")
        stats = [self._predict_levels(o) for o in np.asarray(probe_obs)]
        return {
            "sum_v": [float(sum(s[k][0].max() for s in stats)) for k in self.levels],
            "mean_std": [float(np.mean([s[k][1] for s in stats])) for k in self.levels],
        }

    # ------------------------------------------------------------------ training
    def _exploring(self, level: int) -> bool:
        if not self.calibrated:
            return True
        return level == self.first_level and self.exploration_rate > self.exploration_final_eps

    def _start_round(self, level: int) -> None:
        """Copy ``f_level`` into its target once ``target_update_interval`` samples have come in
        at the level since the last copy (as SB3's DQN counts them: never within a round)."""
        net, n = self.nets[level], self.buffers[level].n
        if n - net.refreshed_at >= self.target_update_interval:
            polyak_update(net.online.parameters(), net.target.parameters(), 1.0)
            net.refreshed_at = n

    def _train_level(self, level: int) -> float:
        net = self.nets[level]
        b = self.batch_size
        data, masks = self.buffers[level].sample(b, self._rng)
        obs = data.observations.float().reshape(b, -1)
        next_obs = data.next_observations.float().reshape(b, -1)
        base = None
        if level - 1 in self.nets:  # the levels below, once for both halves of the batch
            base = self._base(level, th.cat([obs, next_obs]))
        with th.no_grad():
            next_q = net.target.mean(next_obs)
            if base is not None:
                next_q = next_q + base[b:]
            next_v = next_q.max(dim=1).values
            y = data.rewards / self.q_span + (1.0 - data.dones) * self.gamma * next_v[:, None]
        q = net.online(obs)
        if base is not None:
            q = q + base[:b]
        idx = data.actions.long().reshape(1, -1, 1).expand(q.shape[0], -1, 1)
        q = q.gather(2, idx)
        loss = (F.smooth_l1_loss(q, y.expand_as(q), reduction="none") * masks).sum() / masks.sum()
        net.optimizer.zero_grad()
        loss.backward()
        th.nn.utils.clip_grad_norm_(net.online.trainable.parameters(), self.max_grad_norm)
        net.optimizer.step()
        net.updates += 1
        return float(loss.item())

    def _train_stats(self) -> dict[str, float]:
        return {**super()._train_stats(), "exploration_rate": self.exploration_rate}
