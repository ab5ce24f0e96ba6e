"""MF-PPO: Stable-Baselines3's PPO up a chain of simulators, with a control variate from paired
cheap-level episodes at every level above the lowest. Beyond Suryan, Gondhalekar & Tokekar
(arXiv 1712.06489); the estimator follows the multi-fidelity policy gradients (MFPG) of Liu,
Neary, Gupta, Suttle, Ellis, Topcu & Fridovich-Keil (arXiv 2503.05696).

**Schedule.** PPO learns at the lowest level until the return of its episodes there stops
improving (``patience`` updates in a row in which the mean return of its last ``return_window``
episodes does not beat that of the ``return_window`` before them by ``min_improvement``), then
at the next level, and so on; the top is never left. One policy and
one value network serve every level: what a level learnt is where the next one starts.

**Estimator.** At a level ``k > 0`` each update's real batch ``H`` (whole episodes at level
``k``) comes with two batches at level ``k - 1``: ``P``, one *paired* episode per real episode,
started in the real episode's start state mapped down (``chain.map_state``) and driven by the
same random numbers (the uniform draw of a discrete action, the Gaussian noise of a continuous
one), so that it stays close to its partner while the dynamics allow; and ``R``, a reference
batch of ``reference_ratio × |H|`` samples from the cheap level's own starts with fresh noise.
The policy gradient is

    g = g_H − c (g_P − g_R),

the gradient of PPO's clipped surrogate on each batch (``g_P`` and ``g_R`` have the same
expectation, so ``g`` is unbiased when the mapped real start states are distributed as the cheap
level's own starts); ``c = max(ρ, 0) σ_H / σ_P`` minimises its variance, with ρ, σ_H and σ_P
the correlation and standard deviations of ``A log π`` over the paired samples, smoothed over
updates by an exponential average (``c_ema``; MFPG's estimate: arXiv 2503.05696, Sec. 4 and
its code). With fewer than ``min_pairs`` pairs, on a chain whose levels cannot be placed, or
when the budget ends inside the paired batches, the update is SB3's own ``PPO.train``.

**What is SB3's and what is ours.** The policy, its optimiser, the learning-rate and clip
schedules, the rollout buffers and their GAE, and the update without a control variate are
those of an SB3 ``PPO`` object (``model.ppo``), which never holds the chain. Written here: the
episode collection (it draws the random numbers itself so that a paired episode can replay
them, and it must end each rollout at an episode's end: the chain returns to the real level
only by starting an episode there) and the update with the control variate, because
``PPO.train`` draws its own minibatches and has no place for a second loss term, while a paired
sample must sit in the minibatch of its partner.

**Counting.** Every sample, real, paired or reference, is a step of the chain, counted at its
level; ``learn(n)`` takes exactly ``n`` samples over all levels, and a callback's ``on_step``
sees each of them.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import MaybeCallback, RolloutBufferSamples
from stable_baselines3.common.utils import explained_variance

from mf_agents.common.base import MultiFidelityAlgorithm
from mf_agents.common.checkpoint import at_step_boundary
from mf_agents.common.validation import check_finite, check_integer, check_integers

__all__ = ["MFPPO", "Episodes"]

SelfMFPPO = TypeVar("SelfMFPPO", bound="MFPPO")
#: Activation functions by name (``activation_fn="tanh"``), as SB3's policies take them.
ACTIVATIONS: dict[str, type[th.nn.Module]] = {
    "tanh": th.nn.Tanh,
    "relu": th.nn.ReLU,
    "elu": th.nn.ELU,
    "leaky_relu": th.nn.LeakyReLU,
}


@dataclass
class Episodes:
    """Samples of one batch at one level, in the order they were taken, as a rollout buffer
    takes them; ``noise`` holds each step's random numbers and ``starts`` each episode's start
    state (``None`` where unknown) and first index."""

    level: int
    obs: list[Any] = field(default_factory=list)
    actions: list[Any] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    episode_starts: list[bool] = field(default_factory=list)
    values: list[th.Tensor] = field(default_factory=list)
    log_probs: list[th.Tensor] = field(default_factory=list)
    noise: list[NDArray[np.float64]] = field(default_factory=list)
    starts: list[tuple[int, NDArray[np.float64] | None]] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)  # of the episodes that ended
    last_value: th.Tensor | None = None
    ended: bool = True  # the last sample ends an episode
    complete: bool = True  # not cut short by the budget or a callback

    def __len__(self) -> int:
        return len(self.rewards)


class MFPPO(MultiFidelityAlgorithm):
    """MF-PPO: SB3's PPO up the chain, with a control variate from paired cheap episodes (see
    the module for the schedule and the estimator).

    It drives the chain itself: `learn` replaces the per-step loop of
    [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm] (an on-policy
    learner collects a rollout, then updates; it moves up a level by the return of its
    episodes, not by a posterior σ), and keeps the rest of it: the chain as the only counter,
    ``save`` / ``load``, ``set_env``, ``predict``, SB3's logger, callbacks and progress bar.

    Args:
        env: The chain (``Discrete`` or ``Box`` actions, ``Box`` observations), e.g.
            ``gym.make("mf_gym/Solve-v0", task="CartPole", chain="mild")``.
        learning_rate: Adam's step size, or a schedule ``f(progress_remaining)`` (SB3's).
        n_steps: Real samples per update at least: a rollout holds whole episodes, so it ends
            at the first episode's end after ``n_steps`` samples.
        batch_size: Minibatch size (of real samples) of PPO's epochs.
        n_epochs: Passes over each rollout.
        gamma: Discount γ.
        gae_lambda: λ of the generalised advantage estimate.
        clip_range: PPO's clip ε, or a schedule.
        ent_coef: Weight of the entropy bonus.
        vf_coef: Weight of the value loss.
        max_grad_norm: Gradient-norm clip.
        target_kl: Stop an update's epochs past this KL (``None``: never).
        normalize_advantage: Normalise advantages per minibatch (SB3's default).
        net_arch: Hidden widths of the policy and value networks.
        activation_fn: ``"tanh"`` (SB3's default), ``"relu"``, ``"elu"`` or ``"leaky_relu"``.
        patience: Updates at a level without improvement before going up.
        min_improvement: An update improves when the mean return of the level's last
            ``return_window`` episodes beats the reference (``plateau``) by this fraction of
            ``max(|reference|, 1)``.
        return_window: Episodes in that mean.
        plateau: ``"windows"``: improving means beating the mean of the ``return_window``
            episodes before; ``"best"``: the best such mean so far (noisier: the best of noisy
            means is biased up).
        control_variate: Use the paired and reference batches above the lowest level
            (``False``: plain PPO after the lowest level, the transfer baseline).
        reference_ratio: Reference samples per real sample of an update.
        c_ema: Weight of the past in the exponential averages of ρ, σ_H and σ_P.
        min_pairs: Paired samples an update needs to use the control variate.
        **kwargs: Options of
            [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm]
            (``seed``, ``verbose``, ``stats_window_size``, ``tensorboard_log``, ``top_only``
            for PPO at the top alone, ...).

    Raises:
        ValueError: On a non-Box observation space or a bad option, named (``batch_size`` < 2,
            ``n_steps`` < 1, a ``clip_range`` that is neither a positive number nor a
            schedule, ``c_ema`` outside ``[0, 1)``, an unknown ``activation_fn``, ...).

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents.deep.mfppo import MFPPO
        >>> model = MFPPO(gym.make("mf_gym/ChainWalk-v0"), n_steps=32, batch_size=16, seed=0)
        >>> int(model.learn(100).samples_per_fidelity.sum())
        100
    """

    action_spaces: ClassVar[tuple[type[spaces.Space[Any]], ...]] = (spaces.Discrete, spaces.Box)

    def __init__(
        self,
        env: gym.Env | str | None,
        learning_rate: float | Callable[[float], float] = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Callable[[float], float] = 0.2,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        target_kl: float | None = None,
        normalize_advantage: bool = True,
        net_arch: Sequence[int] = (64, 64),
        activation_fn: str = "tanh",
        patience: int = 30,
        min_improvement: float = 0.01,
        return_window: int = 20,
        plateau: str = "windows",
        control_variate: bool = True,
        reference_ratio: float = 2.0,
        c_ema: float = 0.95,
        min_pairs: int = 20,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        self.lr_value = _number_or_schedule("learning_rate", learning_rate)
        self.clip_value = _number_or_schedule("clip_range", clip_range)
        self.n_steps = check_integer("n_steps", n_steps, minimum=1)
        self.batch_size = check_integer("batch_size", batch_size, minimum=2)
        self.n_epochs = check_integer("n_epochs", n_epochs, minimum=1)
        self.gae_lambda = check_finite("gae_lambda", gae_lambda, minimum=0.0, maximum=1.0)
        self.ent_coef = check_finite("ent_coef", ent_coef)
        self.vf_coef = check_finite("vf_coef", vf_coef, minimum=0.0)
        self.max_grad_norm = check_finite("max_grad_norm", max_grad_norm, minimum=0.0, strict=True)
        self.target_kl = (
            None
            if target_kl is None
            else check_finite("target_kl", target_kl, minimum=0.0, strict=True)
        )
        for flag, value in (
            ("normalize_advantage", normalize_advantage),
            ("control_variate", control_variate),
        ):
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"{flag} must be True or False, got {value!r}")
        self.normalize_advantage = bool(normalize_advantage)
        self.control_variate = bool(control_variate)
        self.net_arch = check_integers("net_arch", net_arch, minimum=1)
        if not isinstance(activation_fn, str) or activation_fn not in ACTIVATIONS:
            raise ValueError(
                f"activation_fn must be one of {', '.join(ACTIVATIONS)}, got {activation_fn!r}"
            )
        self.activation_fn = activation_fn
        self.patience = check_integer("patience", patience, minimum=1)
        self.min_improvement = check_finite("min_improvement", min_improvement, minimum=0.0)
        self.return_window = check_integer("return_window", return_window, minimum=1)
        if plateau not in ("windows", "best"):
            raise ValueError(f"plateau must be 'windows' or 'best', got {plateau!r}")
        self.plateau = plateau
        self.reference_ratio = check_finite(
            "reference_ratio", reference_ratio, minimum=0.0, strict=True
        )
        self.c_ema = check_finite("c_ema", c_ema, minimum=0.0)
        if self.c_ema >= 1.0:
            raise ValueError(f"c_ema must be in [0, 1), got {c_ema}")
        self.min_pairs = check_integer("min_pairs", min_pairs, minimum=2)
        # the schedule's state (saved with the learner)
        self.learning_level = 0
        self.best_return = -math.inf
        self.stale_updates = 0
        self.level_returns: dict[int, list[float]] = {}
        self.cv_stats: dict[str, float] = {}
        self.last_c = 0.0
        super().__init__(
            env,
            sigma_th=0.0,
            sigma_sum_th=0.0,
            window=1,
            gamma=gamma,
            _init_setup_model=False,
            **kwargs,
        )
        if self.env is not None and not isinstance(self.observation_space, spaces.Box):
            raise ValueError(f"MFPPO needs Box observations, got {self.observation_space}")
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ models
    @property
    def levels(self) -> list[int]:
        """The levels it learns at (only the top with ``top_only``)."""
        return [self.top] if self.top_only else list(range(self.n_fidelities))

    def _live(self) -> list[str]:
        return ["ppo"]

    def _build_models(self) -> None:
        """The SB3 PPO that holds the policy, its optimiser, the schedules and the update; it
        is given the spaces, never the chain."""
        ppo = PPO(
            "MlpPolicy",
            None,  # type: ignore[arg-type]
            learning_rate=self.lr_value,
            n_steps=self.n_steps,
            batch_size=self.batch_size,
            n_epochs=self.n_epochs,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            clip_range=self.clip_value,
            ent_coef=self.ent_coef,
            vf_coef=self.vf_coef,
            max_grad_norm=self.max_grad_norm,
            target_kl=self.target_kl,
            normalize_advantage=self.normalize_advantage,
            policy_kwargs={
                "net_arch": list(self.net_arch),
                "activation_fn": ACTIVATIONS[self.activation_fn],
            },
            seed=self.seed,
            device="cpu",
            _init_setup_model=False,
        )
        ppo.observation_space, ppo.action_space, ppo.n_envs = (
            self.observation_space,
            self.action_space,
            1,
        )
        ppo._setup_model()
        self.ppo = ppo
        if self.top_only:
            self.learning_level = self.top

    # ------------------------------------------------------------------ acting
    def _noise(self) -> NDArray[np.float64]:
        """One step's random numbers: a uniform draw (discrete) or standard normals (Box)."""
        if isinstance(self.action_space, spaces.Discrete):
            return self._rng.random(1)
        assert isinstance(self.action_space, spaces.Box)
        return self._rng.standard_normal(int(np.prod(self.action_space.shape)))

    def _policy_step(
        self, obs: Any, noise: NDArray[np.float64]
    ) -> tuple[Any, NDArray[Any], th.Tensor, th.Tensor]:
        """``(action for the chain, action as stored, value, log π)`` with the policy's sample
        made from ``noise`` (inverse CDF of a discrete policy, mean + std · noise of a Gaussian
        one), so that another level can replay it."""
        policy = self.ppo.policy
        with th.no_grad():
            obs_t, _ = policy.obs_to_tensor(np.asarray(obs))
            dist = policy.get_distribution(obs_t)
            value = policy.predict_values(obs_t)
            if isinstance(self.action_space, spaces.Discrete):
                probs = dist.distribution.probs[0]  # type: ignore[union-attr]
                index = int((th.cumsum(probs, 0) < float(noise[0])).sum())
                action_t = th.as_tensor([min(index, probs.numel() - 1)])
            else:
                normal = dist.distribution
                eps = th.as_tensor(noise, dtype=th.float32).reshape(normal.mean.shape)  # type: ignore[union-attr]
                action_t = normal.mean + normal.stddev * eps  # type: ignore[union-attr]
            log_prob = dist.log_prob(action_t)
        stored = action_t.numpy()
        if isinstance(self.action_space, spaces.Discrete):
            return int(stored[0]), stored.reshape(1, 1), value, log_prob
        assert isinstance(self.action_space, spaces.Box)
        act = np.clip(stored[0], self.action_space.low, self.action_space.high)
        return act.astype(self.action_space.dtype), stored, value, log_prob

    def _select_action(self, obs: Any, level: int) -> Any:
        """A sample of the policy (the same at every level)."""
        return self._policy_step(obs, self._noise())[0]

    def _uncertainty(self, obs: Any, action: Any, level: int) -> float:
        raise NotImplementedError(
            "MF-PPO reads no posterior σ: it goes up a level when the return there stops "
            "improving (see mf_agents.deep.mfppo)"
        )

    def _absorb(
        self, level: int, obs: Any, action: Any, reward: float, next_obs: Any, terminated: bool
    ) -> None:
        raise NotImplementedError(
            "MF-PPO learns from whole rollouts in its own learn(), not one transition at a time"
        )

    def _greedy_action(self, obs: Any, deterministic: bool = True) -> Any:
        action, _ = self.ppo.policy.predict(np.asarray(obs), deterministic=deterministic)
        return action

    def value(self, obs: Any, level: int | None = None) -> float:
        """The value network's ``V(s)`` (one network for every level)."""
        with th.no_grad():
            obs_t, _ = self.ppo.policy.obs_to_tensor(np.asarray(obs))
            return float(self.ppo.policy.predict_values(obs_t)[0, 0])

    def level_stats(self, probe_obs: Any = None) -> dict[str, list[float]]:
        """Σ ``V`` over the probe observations per level (one value network: the same for
        every level) and ``nan`` for the std (MF-PPO has no posterior).

        Raises:
            ValueError: Without probe observations, shape ``(k, obs_dim)``.
        """
        if probe_obs is None or len(probe_obs) == 0:
            raise ValueError("MF-PPO's level_stats needs probe observations, shape (k, obs_dim)")
        total = float(sum(self.value(o) for o in np.asarray(probe_obs)))
        return {"sum_v": [total] * len(self.levels), "mean_std": [math.nan] * len(self.levels)}

    # ------------------------------------------------------------------ learning
    def learn(
        self: SelfMFPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MFPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMFPPO:
        """Learn for ``total_timesteps`` more samples, counted over all levels.

        Args:
            total_timesteps: Samples to take (real, paired and reference, every level).
            callback: SB3 callback(s); ``on_step`` runs after every sample, at every level,
                and one returning ``False`` stops learning at once.
            log_interval: Dump the logger every this many updates.
            tb_log_name: Name of the tensorboard run.
            reset_num_timesteps: Start a new episode, tensorboard run and schedule (the
                sample count goes on either way: it is the chain's).
            progress_bar: Show SB3's progress bar.

        Returns:
            The learner itself.

        Raises:
            ValueError: When ``total_timesteps`` is not a whole number ≥ 0.
        """
        n = check_integer("total_timesteps", total_timesteps, minimum=0)
        log_interval = check_integer("log_interval", log_interval, minimum=0)
        if self.env is None:
            raise ValueError("MFPPO has no chain to learn in: call set_env first")
        self._last_obs = self._obs
        _, cb = self._setup_learn(n, callback, reset_num_timesteps, tb_log_name, progress_bar)
        self._last_obs = None
        self.ppo.set_logger(self.logger)
        chain = self.chain
        self.num_timesteps = chain.total_samples
        self._num_timesteps_at_start = self.num_timesteps
        self._total_timesteps = self.num_timesteps + n
        cb.on_training_start(locals(), globals())
        if self._obs is None or reset_num_timesteps:
            self._obs = None
            self._first_reset = True
        updates, self._stopped = 0, False
        while self.num_timesteps < self._total_timesteps:
            cb.on_rollout_start()
            real = self._collect(self.learning_level, cb, min_samples=self.n_steps, real=True)
            paired = reference = None
            if real.complete:
                paired, reference = self._cheap_batches(real, cb)
            cb.on_rollout_end()
            if self._stopped or len(real) < 2:
                break  # as SB3: a callback's stop ends learning without an update
            self._update(real, paired, reference)
            updates += 1
            self._climb(self.learning_level, real)
            if log_interval and updates % log_interval == 0:
                self._dump_logs()
            at_step_boundary(cb)  # between two updates: where a checkpoint may be taken
        cb.on_training_end()
        return self

    def _collect(
        self,
        level: int,
        cb: BaseCallback,
        *,
        min_samples: int = 0,
        plan: Sequence[tuple[NDArray[np.float64], list[NDArray[np.float64]]]] | None = None,
        real: bool = False,
    ) -> Episodes:
        """Whole episodes at ``level``: until at least ``min_samples`` samples, or one episode
        per ``(start state, noise)`` of ``plan``, placed there and replaying the noise while it
        lasts (then fresh noise to the episode's end). ``real``: the learning level's rollout,
        which goes on with the episode in progress, records each episode's start state and is
        what the logger's episodes count."""
        out = Episodes(level)
        todo = list(plan) if plan is not None else None
        while True:
            noise: list[NDArray[np.float64]] = []
            state: NDArray[np.float64] | None = None
            if todo is not None:
                if not todo:
                    break
                state, noise = todo.pop(0)
                obs = self._reset(level, state)
            elif real and not out.starts and self._obs is not None and self.chain.fidelity == level:
                obs = self._obs  # the episode in progress goes on (its start state unknown)
            elif len(out) >= min_samples:
                break
            else:
                obs = self._reset(level, None)
                state = self._start_state(level) if real else None
            out.starts.append((len(out), state))
            if not self._run_episode(out, obs, noise, cb, real):
                break
        return out

    def _run_episode(
        self,
        out: Episodes,
        obs: Any,
        noise: list[NDArray[np.float64]],
        cb: BaseCallback,
        real: bool,
    ) -> bool:
        """Act to the episode's end (``True``), or until the budget ends or a callback stops
        learning (``False``; ``out`` then is incomplete)."""
        env, chain = self.gym_env, self.chain
        t, ep_return = 0, 0.0
        while self.num_timesteps < self._total_timesteps:
            eps = noise[t] if t < len(noise) else self._noise()
            action, stored, value, log_prob = self._policy_step(obs, eps)
            next_obs, reward, terminated, truncated, info = env.step(action)
            self.num_timesteps = chain.total_samples
            ep_return += float(reward)
            target = float(reward)
            if truncated and not terminated:  # SB3's bootstrap of a time-limit end
                target += self.gamma * float(self._value_tensor(next_obs)[0, 0])
            out.obs.append(np.asarray(obs))
            out.actions.append(stored)
            out.rewards.append(target)
            out.episode_starts.append(t == 0)
            out.values.append(value)
            out.log_probs.append(log_prob)
            out.noise.append(np.asarray(eps))
            t, obs, done = t + 1, next_obs, bool(terminated or truncated)
            if done:
                out.returns.append(ep_return)
                if real:
                    self._ep_reward, self._ep_len = ep_return, t
                    self._end_episode(info, log_interval=0)
            cb.update_locals(locals())
            if not cb.on_step():
                self._stopped = True
                return self._cut(out, obs, done, real)
            if done:
                out.last_value, out.ended = self._value_tensor(obs), True
                if real:
                    self._obs = None
                return True
        return self._cut(out, obs, False, real)

    def _cut(self, out: Episodes, obs: Any, done: bool, real: bool) -> bool:
        """Mark ``out`` as cut short; a real episode in progress goes on in the next ``learn``."""
        out.complete, out.ended, out.last_value = False, done, self._value_tensor(obs)
        if real:
            self._obs = None if done else obs
        return False

    def _reset(self, level: int, state: NDArray[np.float64] | None) -> Any:
        options: dict[str, Any] = {"fidelity": level}
        if state is not None:
            options["state"] = state
        seed = None
        if getattr(self, "_first_reset", False):
            seed, self._first_reset = self.seed, False
        obs, _ = self.gym_env.reset(seed=seed, options=options)
        return obs

    def _start_state(self, level: int) -> NDArray[np.float64] | None:
        """The state the level's episode starts in, where the level and the one below can be
        placed (a paired episode starts there)."""
        chain = self.chain
        if level == 0 or not (chain.placeable[level] and chain.placeable[level - 1]):
            return None
        return chain.get_state()

    def _value_tensor(self, obs: Any) -> th.Tensor:
        with th.no_grad():
            obs_t, _ = self.ppo.policy.obs_to_tensor(np.asarray(obs))
            return self.ppo.policy.predict_values(obs_t)

    def _cheap_batches(
        self, real: Episodes, cb: BaseCallback
    ) -> tuple[Episodes | None, Episodes | None]:
        """The paired and reference batches one level below (``None``: none this update)."""
        k = real.level
        if k == 0 or not self.control_variate or self.top_only or not real.ended:
            return None, None
        chain = self.chain
        plan = []
        for j, (first, state) in enumerate(real.starts):
            end = real.starts[j + 1][0] if j + 1 < len(real.starts) else len(real)
            mapped = None if state is None else chain.map_state(state, k, k - 1)
            plan.append((mapped, real.noise[first:end]))
        known = [p for p in plan if p[0] is not None]
        if not known:
            if not getattr(self, "_warned_unpaired", False):
                warnings.warn(
                    "MF-PPO: the chain's levels cannot be placed in a state, so no paired "
                    "episodes: plain PPO above the lowest level",
                    stacklevel=3,
                )
                self._warned_unpaired = True
            return None, None
        self._paired_of = [p[0] is not None for p in plan]
        paired = self._collect(k - 1, cb, plan=known)  # type: ignore[arg-type]
        if not paired.complete:
            return None, None
        n_ref = max(math.ceil(self.reference_ratio * len(real)), 1)
        reference = self._collect(k - 1, cb, min_samples=n_ref)
        if not reference.complete:
            return None, None
        return paired, reference

    # ------------------------------------------------------------------ the update
    def _buffer(self, batch: Episodes) -> RolloutBuffer:
        """The batch as an SB3 rollout buffer, with its GAE."""
        buf = RolloutBuffer(
            len(batch),
            self.observation_space,
            self.action_space,
            device="cpu",
            gae_lambda=self.gae_lambda,
            gamma=self.gamma,
            n_envs=1,
        )
        for i in range(len(batch)):
            buf.add(
                batch.obs[i][None],
                batch.actions[i],
                np.asarray([batch.rewards[i]], dtype=np.float32),
                np.asarray([batch.episode_starts[i]]),
                batch.values[i],
                batch.log_probs[i],
            )
        assert batch.last_value is not None
        buf.compute_returns_and_advantage(batch.last_value, np.asarray([batch.ended]))
        return buf

    def _update(self, real: Episodes, paired: Episodes | None, reference: Episodes | None) -> None:
        """One PPO update on the real batch: SB3's ``PPO.train``, or with the control variate
        when the paired and reference batches are there."""
        ppo = self.ppo
        ppo.num_timesteps = self.num_timesteps
        ppo._current_progress_remaining = self._progress_remaining()
        buf = self._buffer(real)
        pairs = self._pairs(real, paired) if paired is not None else np.zeros((0, 2), int)
        c = 0.0
        if paired is not None and reference is not None and len(pairs) >= self.min_pairs:
            lo = self._buffer(paired)
            c = self._coefficient(buf, lo, pairs)
            if c > 0.0:
                self._train_with_control_variate(buf, lo, self._buffer(reference), pairs, c)
        if c == 0.0:
            ppo.rollout_buffer = buf
            ppo.train()
        self.last_c = c
        self.logger.record("train/control_variate_c", c)
        self.logger.record("train/pairs", len(pairs))

    def _progress_remaining(self) -> float:
        span = max(self._total_timesteps - self._num_timesteps_at_start, 1)
        done = self.num_timesteps - self._num_timesteps_at_start
        return float(np.clip(1.0 - done / span, 0.0, 1.0))

    def _pairs(self, real: Episodes, paired: Episodes) -> NDArray[np.int64]:
        """``(real index, paired index)`` of the samples taken at the same step of partner
        episodes (while both last)."""
        rows: list[tuple[int, int]] = []
        known = [j for j, ok in enumerate(self._paired_of) if ok]
        for p, j in enumerate(known):
            r0 = real.starts[j][0]
            r1 = real.starts[j + 1][0] if j + 1 < len(real.starts) else len(real)
            p0 = paired.starts[p][0]
            p1 = paired.starts[p + 1][0] if p + 1 < len(paired.starts) else len(paired)
            m = min(r1 - r0, p1 - p0)
            rows.extend((r0 + t, p0 + t) for t in range(m))
        return np.asarray(rows, dtype=np.int64).reshape(-1, 2)

    def _coefficient(self, hi: RolloutBuffer, lo: RolloutBuffer, pairs: NDArray[np.int64]) -> float:
        """``c = max(ρ, 0) σ_H / σ_P`` of ``A log π`` over the pairs, averaged over updates."""
        x = (hi.advantages[:, 0] * hi.log_probs[:, 0])[pairs[:, 0]]
        y = (lo.advantages[:, 0] * lo.log_probs[:, 0])[pairs[:, 1]]
        sx, sy = float(x.std()), float(y.std())
        if sx == 0.0 or sy == 0.0:
            return 0.0
        rho = float(np.corrcoef(x, y)[0, 1])
        s = self.cv_stats
        if not s:
            s.update(rho=rho, sx=sx, sy=sy)
        else:
            a = self.c_ema
            s["rho"] = a * s["rho"] + (1 - a) * rho
            s["sx"] = a * s["sx"] + (1 - a) * sx
            s["sy"] = a * s["sy"] + (1 - a) * sy
        self.logger.record("train/rho", rho)
        return max(s["rho"], 0.0) * s["sx"] / s["sy"]

    def _train_with_control_variate(
        self,
        hi: RolloutBuffer,
        lo: RolloutBuffer,
        ref: RolloutBuffer,
        pairs: NDArray[np.int64],
        c: float,
    ) -> None:
        """PPO's epochs on ``g_H − c (g_P − g_R)``: each minibatch of real samples takes the
        partners of its samples, a share of the unpaired paired samples and a share of the
        reference batch; the value network learns from the real samples only."""
        ppo = self.ppo
        policy = ppo.policy
        policy.set_training_mode(True)
        ppo._update_learning_rate(policy.optimizer)
        clip = float(ppo.clip_range(ppo._current_progress_remaining))  # type: ignore[operator]
        n = hi.buffer_size
        for b in (hi, lo, ref):  # flatten once, as RolloutBuffer.get does
            next(b.get(batch_size=b.buffer_size))
        partner = np.full(n, -1, dtype=np.int64)
        partner[pairs[:, 0]] = pairs[:, 1]
        unpaired = np.setdiff1d(np.arange(lo.buffer_size), pairs[:, 1])
        cheap = np.concatenate([lo.advantages, ref.advantages])
        mean, std = float(cheap.mean()), float(cheap.std()) + 1e-8
        n_batches = max(math.ceil(n / self.batch_size), 1)
        stats: dict[str, list[float]] = {"pg": [], "value": [], "kl": [], "clip": []}
        for _ in range(self.n_epochs):
            order = self._rng.permutation(n)
            extra = np.array_split(self._rng.permutation(unpaired), n_batches)
            refs = np.array_split(self._rng.permutation(ref.buffer_size), n_batches)
            stop = False
            for j, idx in enumerate(np.array_split(order, n_batches)):
                mine = partner[idx]
                lo_idx = np.concatenate([mine[mine >= 0], extra[j]])
                data = hi._get_samples(idx)
                values, log_prob, entropy = policy.evaluate_actions(
                    data.observations, self._actions(data)
                )
                adv = data.advantages
                if self.normalize_advantage and len(adv) > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                pg_hi, ratio = _clipped(adv, log_prob, data.old_log_prob, clip)
                loss_cv = th.zeros(())
                for buf, rows in ((lo, lo_idx), (ref, refs[j])):
                    if len(rows) == 0:
                        continue
                    d = buf._get_samples(rows)
                    _, lp, _ = policy.evaluate_actions(d.observations, self._actions(d))
                    term, _ = _clipped((d.advantages - mean) / std, lp, d.old_log_prob, clip)
                    loss_cv = loss_cv + (term if buf is lo else -term)
                value_loss = th.nn.functional.mse_loss(data.returns, values.flatten())
                ent = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                loss = pg_hi - c * loss_cv + self.ent_coef * ent + self.vf_coef * value_loss
                with th.no_grad():
                    log_ratio = log_prob - data.old_log_prob
                    kl = float(th.mean(th.exp(log_ratio) - 1 - log_ratio))
                stats["pg"].append(pg_hi.item())
                stats["value"].append(value_loss.item())
                stats["kl"].append(kl)
                stats["clip"].append(float(th.mean((th.abs(ratio - 1) > clip).float())))
                if self.target_kl is not None and kl > 1.5 * self.target_kl:
                    stop = True
                    break
                policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
                policy.optimizer.step()
            ppo._n_updates += 1
            if stop:
                break
        log = self.logger.record
        log("train/policy_gradient_loss", float(np.mean(stats["pg"])))
        log("train/value_loss", float(np.mean(stats["value"])))
        log("train/approx_kl", float(np.mean(stats["kl"])))
        log("train/clip_fraction", float(np.mean(stats["clip"])))
        log(
            "train/explained_variance",
            explained_variance(hi.values.flatten(), hi.returns.flatten()),
        )
        log("train/n_updates", ppo._n_updates, exclude="tensorboard")
        log("train/clip_range", clip)

    def _actions(self, data: RolloutBufferSamples) -> th.Tensor:
        if isinstance(self.action_space, spaces.Discrete):
            return data.actions.long().flatten()
        return data.actions

    # ------------------------------------------------------------------ the schedule
    def _climb(self, level: int, real: Episodes) -> None:
        """Go up a level once the return there has stopped improving for ``patience``
        updates (updates that finished no episode do not count): ``plateau="windows"``
        compares the mean return of the level's last ``return_window`` episodes with that of
        the ``return_window`` before them, ``"best"`` with the best such mean so far."""
        if not real.returns:
            return
        history = self.level_returns.setdefault(level, [])
        history.extend(real.returns)
        w = self.return_window
        del history[: -2 * w]
        if level >= self.top:
            return
        mean = float(np.mean(history[-w:]))
        if self.plateau == "best":
            reference = self.best_return
        elif len(history) < 2 * w:
            return  # not two windows yet: still learning
        else:
            reference = float(np.mean(history[:w]))
        if mean > reference + self.min_improvement * max(abs(reference), 1.0):
            self.stale_updates = 0
        else:
            self.stale_updates += 1
        self.best_return = max(self.best_return, mean)
        if self.stale_updates >= self.patience:
            self.learning_level = level + 1
            self.best_return, self.stale_updates = -math.inf, 0
            self._switching.record(self.num_timesteps, level, level + 1, "up: return settled")
            self.switch_history = list(self._switching.history)
            self._obs = None

    def _train_stats(self) -> dict[str, float]:
        stats = {
            "learning_level": float(self.learning_level),
            "control_variate_c": self.last_c,
            "stale_updates": float(self.stale_updates),
        }
        if self.cv_stats:
            stats["rho_ema"] = self.cv_stats["rho"]
        return stats

    # ------------------------------------------------------------------ save / load
    def _learned_state(self) -> dict[str, Any]:
        policy = self.ppo.policy
        return {
            "policy": {k: v.detach().cpu().numpy().copy() for k, v in policy.state_dict().items()},
            "optimizer": policy.optimizer.state_dict(),
            "n_updates": self.ppo._n_updates,
        }

    def _restore_learned(self, state: dict[str, Any]) -> None:
        policy = self.ppo.policy
        policy.load_state_dict({k: th.as_tensor(v) for k, v in state["policy"].items()})
        policy.optimizer.load_state_dict(state["optimizer"])
        self.ppo._n_updates = int(state["n_updates"])


def _clipped(
    advantages: th.Tensor, log_prob: th.Tensor, old_log_prob: th.Tensor, clip: float
) -> tuple[th.Tensor, th.Tensor]:
    """PPO's clipped surrogate loss (as ``PPO.train`` computes it) and the ratios."""
    ratio = th.exp(log_prob - old_log_prob)
    loss = -th.min(advantages * ratio, advantages * th.clamp(ratio, 1 - clip, 1 + clip)).mean()
    return loss, ratio


def _number_or_schedule(name: str, value: Any) -> float | Callable[[float], float]:
    """A positive finite number, or a schedule ``f(progress_remaining)`` (a callable)."""
    if callable(value):
        return value
    return check_finite(name, value, minimum=0.0, strict=True)
