"""MF-SAC: SAC with an ensemble of randomised-prior critics per level and the paper's switching
rule, for chains with continuous (``Box``) actions. Beyond Suryan, Gondhalekar & Tokekar
(arXiv 1712.06489)."""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import Actor

from mf_agents.common.validation import check_finite
from mf_agents.deep.base import DeepMultiFidelity
from mf_agents.deep.ensemble import PriorEnsemble, from_numpy_state, to_numpy_state

__all__ = ["MFSAC", "CriticLevel"]


class CriticLevel:
    """One level's critic ensemble ``f_i`` over (observation, action), its target, an SB3 SAC
    actor and the entropy coefficient, with their optimisers.

    Args:
        observation_space: The chain's observations.
        action_space: The chain's actions (a ``Box``).
        n_members: ``K``.
        net_arch: Hidden widths of critics and actor.
        prior_scale: Weight of the critics' prior functions.
        learning_rate: Adam's step size.
        shared_torso: Critic members as heads on one torso.
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        n_members: int,
        net_arch: list[int],
        prior_scale: float,
        learning_rate: float,
        shared_torso: bool = True,
    ) -> None:
        obs_dim = int(np.prod(observation_space.shape))
        act_dim = int(np.prod(action_space.shape))
        self.critic = PriorEnsemble(
            n_members, obs_dim + act_dim, 1, net_arch, prior_scale, shared_torso
        )
        self.critic_target = copy.deepcopy(self.critic)
        self.critic_target.requires_grad_(False)
        extractor = FlattenExtractor(observation_space)
        self.actor = Actor(observation_space, action_space, list(net_arch), extractor, obs_dim)
        self.log_ent_coef = th.zeros(1, requires_grad=True)
        self.critic_optimizer = th.optim.Adam(self.critic.trainable.parameters(), lr=learning_rate)
        self.actor_optimizer = th.optim.Adam(self.actor.parameters(), lr=learning_rate)
        self.ent_optimizer = th.optim.Adam([self.log_ent_coef], lr=learning_rate)
        self.updates = 0
        self.started = False  # acted at or trained (the actor of the level below is copied in)

    def state_dict(self) -> dict[str, Any]:
        """Weights (numpy), optimiser states and counters."""
        return {
            "critic": to_numpy_state(self.critic),
            "critic_target": to_numpy_state(self.critic_target),
            "actor": to_numpy_state(self.actor),
            "log_ent_coef": self.log_ent_coef.detach().numpy().copy(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "ent_optimizer": self.ent_optimizer.state_dict(),
            "updates": self.updates,
            "started": self.started,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` returned."""
        from_numpy_state(self.critic, state["critic"])
        from_numpy_state(self.critic_target, state["critic_target"])
        from_numpy_state(self.actor, state["actor"])
        with th.no_grad():
            self.log_ent_coef.copy_(th.as_tensor(state["log_ent_coef"]))
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.ent_optimizer.load_state_dict(state["ent_optimizer"])
        self.updates = int(state["updates"])
        self.started = bool(state["started"])


class MFSAC(DeepMultiFidelity):
    """MF-SAC: per-level ensembles of critics and SAC actors, the paper's switching rule.

    Level ``i`` holds an ensemble ``f_i`` of ``K`` critics with randomised priors over
    (observation, action), ``Q_i^k(s, a) = mean_j Q_{i-1}^j(s, a) + β_i + f_i^k(s, a)`` (see
    [`DeepMultiFidelity`][mf_agents.deep.base.DeepMultiFidelity]), an SB3 SAC actor
    (``stable_baselines3.sac.policies.Actor``, a squashed Gaussian) and its entropy coefficient,
    tuned to the target entropy ``-dim(A)`` as SB3's SAC does. The critics learn one target for
    every member, ``r + γ (min of two random target members at (s', ã') - α log π(ã' | s'))``
    (the two-critic minimum of SAC, drawn from the ensemble as in REDQ, Chen et al. 2021), each
    on the transitions its bootstrap mask gives it; the actor maximises the members' mean minus
    ``α log π``. A level first used starts from a copy of the actor (and α) of the level below,
    which it then fine-tunes against its own critics: the policy is carried up with the values.

    σ at ``(s, a)`` is the members' std; the same
    [`SwitchingRule`][mf_agents.common.SwitchingRule] as the GP learners' reads it for the
    action the level's actor samples, with σ_th and σ_th^sum from the ensemble's initial spread.
    ``predict`` returns the mean action of the actor of the highest level used so far.

    Args:
        env: The chain (``Box`` actions and observations), e.g.
            ``gym.make("mf_gym/PendulumMF-v0")``.
        tau: Polyak coefficient of the target critics.
        **kwargs: Options of [`DeepMultiFidelity`][mf_agents.deep.base.DeepMultiFidelity]
            (``n_members``, ``prior_scale``, ``beta``, ``learning_starts``, ``train_freq``
            (default 1 here), ...) and
            [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm].

    Raises:
        ValueError: On non-Box actions or observations, or a bad option (named).

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents.deep import MFSAC
        >>> model = MFSAC(gym.make("mf_gym/PendulumMF-v0"), learning_starts=50, seed=0)
        >>> int(model.learn(80).samples_per_fidelity.sum())
        80
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        tau: float = 0.005,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        self.tau = check_finite("tau", tau, minimum=0.0, maximum=1.0, strict=True)
        kwargs.setdefault("train_freq", 1)
        super().__init__(env, _init_setup_model=False, **kwargs)
        if self.env is not None:
            if not isinstance(self.action_space, spaces.Box):
                raise ValueError(f"MF-SAC needs Box actions, got {self.action_space}")
            self.act_dim = int(np.prod(self.action_space.shape))
        if _init_setup_model:
            self._setup_model()

    def _stored_action_space(self) -> spaces.Space[Any]:
        assert isinstance(self.action_space, spaces.Box)
        return spaces.Box(-1.0, 1.0, self.action_space.shape, np.float32)

    def _make_level(self, level: int) -> CriticLevel:
        assert isinstance(self.observation_space, spaces.Box)
        assert isinstance(self.action_space, spaces.Box)
        return CriticLevel(
            self.observation_space,
            self.action_space,
            self.n_members,
            self.net_arch,
            self.prior_scale,
            self.learning_rate_value,
            self.shared_torso,
        )

    # ------------------------------------------------------------------ actions
    def _to_env(self, scaled: NDArray[np.float32]) -> NDArray[np.float32]:
        """An action in ``[-1, 1]`` as the chain takes it."""
        assert isinstance(self.action_space, spaces.Box)
        low, high = self.action_space.low, self.action_space.high
        out = low + 0.5 * (np.clip(scaled, -1.0, 1.0) + 1.0) * (high - low)
        return out.astype(self.action_space.dtype)

    def _store_action(self, action: Any) -> Any:
        assert isinstance(self.action_space, spaces.Box)
        low, high = self.action_space.low, self.action_space.high
        a = np.asarray(action, dtype=np.float64).reshape(self.action_space.shape)
        return (2.0 * (a - low) / (high - low) - 1.0).astype(np.float32)

    def _acting_level(self, level: int) -> int:
        """Start ``level`` (copy the actor below in) the first time it is used."""
        k = self._level_of(level)
        net = self.nets[k]
        if not net.started:
            below = self.nets.get(k - 1)
            if below is not None and below.started:
                net.actor.load_state_dict(below.actor.state_dict())
                with th.no_grad():
                    net.log_ent_coef.copy_(below.log_ent_coef)
            net.started = True
        return k

    def _select_action(self, obs: Any, level: int) -> NDArray[np.float32]:  # type: ignore[override]
        k = self._acting_level(level)
        if k == self.first_level and not self.calibrated:
            scaled = self._rng.uniform(-1.0, 1.0, size=self.act_dim).astype(np.float32)
        else:
            with th.no_grad():
                scaled = self.nets[k].actor(self._obs_tensor(obs), deterministic=False)[0].numpy()
        return self._to_env(scaled)

    def _greedy_action(  # type: ignore[override]
        self, obs: Any, deterministic: bool = True
    ) -> NDArray[np.float32]:
        started = [k for k in self.levels if self.nets[k].started]
        k = started[-1] if started else self.levels[-1]
        with th.no_grad():
            a = self.nets[k].actor(self._obs_tensor(obs), deterministic=deterministic)[0]
        return self._to_env(a.numpy())

    # ------------------------------------------------------------------ critics
    def _members(
        self, level: int, obs: th.Tensor, actions: th.Tensor, target: bool = False
    ) -> th.Tensor:
        """``Q_level^k(s, a)`` in network units, shape ``(K, B, 1)``; the levels below add their
        mean (no gradient into their weights)."""
        net = self.nets[level]
        own = (net.critic_target if target else net.critic)(th.cat([obs, actions], dim=1))
        return own if level - 1 not in self.nets else own + self._base(level, obs, actions)

    def _base(self, level: int, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``mean Q_{level-1}(s, a) + β_level`` in network units, shape ``(B, 1)``: the trained
        parts of the levels below (the centred priors cancel in a mean), differentiable in the
        actions only (no gradient reaches the lower levels' weights: they take none)."""
        return self._mean(level - 1, obs, actions) + float(self.beta[level]) / self.q_span

    def _mean(self, level: int, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """The members' mean of ``Q_level(s, a)`` in network units, shape ``(B, 1)``."""
        own = self.nets[level].critic.mean(th.cat([obs, actions], dim=1))
        return own if level - 1 not in self.nets else own + self._base(level, obs, actions)

    def _member_std(self, level: int, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self._members(level, obs, actions.float()).squeeze(2).std(dim=0)

    def _uncertainty(self, obs: Any, action: Any, level: int) -> float:
        a = th.as_tensor(self._store_action(action)).reshape(1, -1)
        with th.no_grad():
            std = self._member_std(self._level_of(level), self._obs_tensor(obs), a)
        return float(std[0]) * self.q_span

    def q_values(self, obs: Any, action: Any, level: int | None = None) -> tuple[float, float]:
        """Mean and std of ``Q_level(s, a)`` in Q units (default the top)."""
        k = self._level_of(self.top if level is None else level)
        a = th.as_tensor(self._store_action(action)).reshape(1, -1)
        with th.no_grad():
            q = self._members(k, self._obs_tensor(obs), a)[:, 0, 0]
        return float(q.mean()) * self.q_span, float(q.std()) * self.q_span

    def value(self, obs: Any, level: int | None = None) -> float:
        """``Q_level(s, μ(s))`` at the actor's mean action (default the top)."""
        k = self._level_of(self.top if level is None else level)
        with th.no_grad():
            a = self.nets[k].actor(self._obs_tensor(obs), deterministic=True)
        return self.q_values(obs, self._to_env(a[0].numpy()), k)[0]

    def level_stats(self, probe_obs: Any = None) -> dict[str, list[float]]:
        """Σ over the probe observations of ``V_k`` (at the actor's mean action) and the mean
        σ there, per level.

        Raises:
            ValueError: Without probe observations, shape ``(k, obs_dim)``.
        """
        if probe_obs is None or len(probe_obs) == 0:
            raise ValueError("MF-SAC's level_stats needs probe observations, shape (k, obs_dim)")
        sum_v, mean_std = [], []
        for k in self.levels:
            x = self._obs_tensor(probe_obs)
            with th.no_grad():
                a = self.nets[k].actor(x, deterministic=True)
                q = self._members(k, x, a)[:, :, 0]
            sum_v.append(float(q.mean(dim=0).sum()) * self.q_span)
            mean_std.append(float(q.std(dim=0).mean()) * self.q_span)
        return {"sum_v": sum_v, "mean_std": mean_std}

    # ------------------------------------------------------------------ training
    def _train_level(self, level: int) -> float:
        net = self.nets[level]
        data, masks = self.buffers[level].sample(self.batch_size, self._rng)
        obs = data.observations.float().reshape(self.batch_size, -1)
        next_obs = data.next_observations.float().reshape(self.batch_size, -1)
        actions = data.actions.float()
        alpha = th.exp(net.log_ent_coef.detach())
        b, below = self.batch_size, level - 1 in self.nets
        with th.no_grad():
            next_a, next_logp = net.actor.action_log_prob(next_obs)
            # the levels below once, for both halves of the batch
            both = (th.cat([obs, next_obs]), th.cat([actions, next_a]))
            base = self._base(level, *both) if below else None
            next_q = net.critic_target(th.cat([next_obs, next_a], dim=1))[:, :, 0]
            if base is not None:
                next_q = next_q + base[b:, 0]
            pair = self._rng.choice(self.n_members, size=2, replace=False)
            next_v = next_q[th.as_tensor(pair)].min(dim=0).values - alpha * next_logp
            y = data.rewards[:, 0] / self.q_span + (1.0 - data.dones[:, 0]) * self.gamma * next_v
        q = net.critic(th.cat([obs, actions], dim=1))[:, :, 0]
        if base is not None:
            q = q + base[:b, 0]
        m = masks[:, :, 0]
        critic_loss = (((q - y) ** 2) * m).sum() / m.sum()
        net.critic_optimizer.zero_grad()
        critic_loss.backward()
        net.critic_optimizer.step()

        a_pi, logp = net.actor.action_log_prob(obs)
        q_pi = self._mean(level, obs, a_pi)[:, 0]
        actor_loss = (alpha * logp - q_pi).mean()
        net.actor_optimizer.zero_grad()
        actor_loss.backward()
        net.actor_optimizer.step()
        ent_loss = -(net.log_ent_coef * (logp.detach() - self.act_dim)).mean()
        net.ent_optimizer.zero_grad()
        ent_loss.backward()
        net.ent_optimizer.step()
        polyak_update(net.critic.parameters(), net.critic_target.parameters(), self.tau)
        net.updates += 1
        net.started = True
        return float(critic_loss.item())

    def _train_stats(self) -> dict[str, float]:
        stats = super()._train_stats()
        for k in self.levels:
            stats[f"ent_coef_{k}"] = float(th.exp(self.nets[k].log_ent_coef.detach()))
        return stats
