"""What MF-DQN and MF-SAC share: per-level replay buffers, the Q scale, the thresholds from the
ensemble's spread, and save / load of networks as plain arrays.

A deep learner keeps, per level, an ensemble of Q networks with randomised priors
([`PriorEnsemble`][mf_agents.deep.ensemble.PriorEnsemble]) and an SB3
[`ReplayBuffer`](https://stable-baselines3.readthedocs.io/en/master/common/buffers.html). The Q
function of level ``i`` is the level below's mean plus β plus the level's own ensemble,
``Q_i^k = mean_j Q_{i-1}^j + β_i + f_i^k`` (the lowest level: ``f_0^k`` alone), so a pair the level
has no data about is worth ``Q_{i-1} + β_i`` (the paper's prior from below) and carries the
level's own, still large, spread: the switching rule reads level ``i``'s uncertainty, not the
level below's. The level's training fits ``f_i`` (the residual) and leaves the lower levels alone.

**Scale.** Networks work in units of the Q span ``(r_max - r_min) / (1 - γ)``
([`QScale`][mf_agents.model_free.scales.QScale]) of the chain's declared reward range, or, for a
chain that declares none, of the range of the rewards in the first ``learning_starts`` samples
(random actions at the lowest level, as DQN's ``learning_starts`` takes them anyway; no extra
samples). σ is reported in Q units: the members' std times the span.

**What is invariant to the reward scale.** Multiplying every reward and the declared range by
``c > 0`` multiplies the span by ``c``, so the networks see the same inputs and targets (rewards
over the span; on PondWalk × 10 and × 0.1 the very same float32 numbers) and train as they do
on the original chain, Huber loss and Adam included; σ and the thresholds from the spread scale
with ``c``, so the MF-DQN and MF-SAC decisions are unchanged
(`tests/agents/test_reward_invariance.py`, slow). Not invariant: rewards whose quotient by the
span rounds differently in float32 (decisions can part after a near tie), a ``beta``,
``sigma_th`` or ``sigma_sum_th`` you pass (reward units), and SB3's own learners in the
baselines (``Direct(DQN)`` trains on raw rewards: on PondWalk × 10 its decisions part within 200
samples).

**Switching.** The default ``rule="plateau"``
([`PlateauSwitching`][mf_agents.deep.switching.PlateauSwitching]) goes up once a level's
returns stop improving (or the levels below the top hold ``cheap_share`` of the ``learn`` call)
and down where the level below is unsure of the pairs the level executes, with a minimum stay of
``min_stay`` of the ``learn`` call; the learner acts greedily on its own level's Q, which starts
as the level below's (centred priors, zero heads:
[`PriorEnsemble`][mf_agents.deep.ensemble.PriorEnsemble]).
``rule="paper"`` keeps the paper's [`SwitchingRule`][mf_agents.common.SwitchingRule] and
GPQ-MFRL's ``chooseAction`` on the thresholds below.

**Thresholds.** At that moment, before the first gradient step, the learner measures ``σ_0``, the
mean std of the lowest level's ensemble over the pairs in its buffer, and sets σ_th and
σ_th^sum from it ([`thresholds_from_spread`][mf_agents.deep.ensemble.thresholds_from_spread]):
nothing is set per chain. Until then both are 0, so the learner does not switch.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from mf_agents.common.base import MultiFidelityAlgorithm
from mf_agents.common.validation import check_finite, check_integer, check_integers
from mf_agents.deep.ensemble import thresholds_from_spread
from mf_agents.deep.switching import PlateauSwitching
from mf_agents.model_free.scales import QScale

__all__ = ["DEEP_RULES", "DeepMultiFidelity", "LevelBuffer"]

#: The switching rules a deep learner takes by name (see the module).
DEEP_RULES = ("plateau", "paper")
#: Pairs of a level's buffer (the newest) whose σ sets its reference as the learner leaves it.
REFERENCE_PAIRS = 2_000


class LevelBuffer:
    """One level's transitions: an SB3 ``ReplayBuffer`` and each transition's bootstrap mask.

    Args:
        buffer_size: Transitions kept (the oldest are overwritten).
        observation_space: The chain's observations.
        action_space: The actions as stored (discrete, or a ``Box`` in ``[-1, 1]``).
        n_members: ``K``: one mask bit per member.
        bootstrap: Probability that a member trains on a transition (1: every member on all).
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space[Any],
        action_space: spaces.Space[Any],
        n_members: int,
        bootstrap: float,
    ) -> None:
        self.buffer = ReplayBuffer(
            buffer_size, observation_space, action_space, device="cpu", n_envs=1
        )
        self.masks = np.ones((buffer_size, n_members), dtype=np.float32)
        self.bootstrap = float(bootstrap)
        self.n_members = int(n_members)
        self.n = 0  # transitions absorbed (all time)

    def __len__(self) -> int:
        return self.buffer.size()

    def add(
        self,
        obs: Any,
        action: Any,
        reward: float,
        next_obs: Any,
        terminated: bool,
        rng: np.random.Generator,
    ) -> None:
        """Store one transition and draw its mask (every member keeps at least one of its
        transitions: a mask of zeros is redrawn as all ones)."""
        mask = (rng.random(self.n_members) < self.bootstrap).astype(np.float32)
        self.masks[self.buffer.pos] = mask if mask.any() else 1.0
        self.buffer.add(
            np.asarray(obs)[None],
            np.asarray(next_obs)[None],
            np.asarray(action)[None],
            np.asarray([reward], dtype=np.float32),
            np.asarray([terminated]),
            [{}],
        )
        self.n += 1

    def sample(
        self, batch_size: int, rng: np.random.Generator
    ) -> tuple[ReplayBufferSamples, th.Tensor]:
        """A batch, drawn with the learner's own generator, and its masks ``(K, B, 1)``."""
        idx = rng.integers(0, len(self), size=batch_size)
        masks = th.as_tensor(self.masks[idx].T[:, :, None])
        return self.buffer._get_samples(idx), masks

    def rewards(self) -> NDArray[np.float32]:
        """Every stored reward."""
        return self.buffer.rewards[: len(self), 0].copy()

    def observations(self) -> NDArray[Any]:
        """Every stored observation, shape ``(n, *obs_shape)``."""
        return self.buffer.observations[: len(self), 0].copy()

    def actions(self) -> NDArray[Any]:
        """Every stored action, shape ``(n, action_dim)``."""
        return self.buffer.actions[: len(self), 0].copy()

    def state_dict(self) -> dict[str, Any]:
        """The stored transitions, masks and counters, as arrays."""
        b, n = self.buffer, len(self)
        return {
            "observations": b.observations[:n].copy(),
            "next_observations": b.next_observations[:n].copy(),
            "actions": b.actions[:n].copy(),
            "rewards": b.rewards[:n].copy(),
            "dones": b.dones[:n].copy(),
            "masks": self.masks[:n].copy(),
            "pos": int(b.pos),
            "full": bool(b.full),
            "n": self.n,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` returned."""
        b = self.buffer
        n = len(state["rewards"])
        for name in ("observations", "next_observations", "actions", "rewards", "dones"):
            getattr(b, name)[:n] = state[name]
        self.masks[:n] = state["masks"]
        b.pos, b.full, self.n = int(state["pos"]), bool(state["full"]), int(state["n"])


class DeepMultiFidelity(MultiFidelityAlgorithm):
    """Base of MF-DQN and MF-SAC (see the module for the Q functions, scale and thresholds).

    Args:
        env: The chain.
        sigma_th: σ_th in Q units (default: from the ensemble's initial spread).
        sigma_sum_th: σ_th^sum in Q units (default: likewise).
        window: L.
        beta: β_i in Q units, one float or one per level (``beta[0]`` unused).
        gamma: Discount γ.
        n_members: Ensemble members ``K`` per level.
        prior_scale: Weight of the randomised prior functions (in units of the Q span).
        bootstrap: Probability that a member trains on a transition.
        net_arch: Hidden widths of every network.
        learning_rate: Adam's step size.
        buffer_size: Transitions kept per level.
        batch_size: Transitions per gradient step.
        learning_starts: Random-action samples at the lowest level before the first gradient
            step (they calibrate the scale and thresholds); a higher level trains once it holds
            ``batch_size`` transitions.
        train_freq: Samples at a level between two rounds of gradient steps there.
        gradient_steps: Gradient steps per round.
        reward_range: ``(r_min, r_max)`` of one step (default: the chain's, else measured).
        rule: ``"plateau"`` (default) or ``"paper"`` (see the module).
        min_stay: Plateau rule: the shortest stay at a level, as a share of the ``learn`` call's
            samples, in ``(0, 1]``.
        patience: Plateau rule: episodes without a better mean return that make a plateau.
        cheap_share: Plateau rule: share of the ``learn`` call's samples below the top after
            which it goes up whatever the returns, in ``(0, 1]``.
        down_fraction: Plateau rule: share of a stay's recent pairs unknown below that sends it
            down, in ``(0, 1]`` (1: never).
        down_quantile: Plateau rule: the quantile of the level below's σ over its own pairs
            above which a pair is unknown there, in ``(0, 1)``.
        shared_torso: Ensemble members as heads on one torso (default) rather than ``K``
            networks ([`PriorEnsemble`][mf_agents.deep.ensemble.PriorEnsemble]).
        **kwargs: Options of
            [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm]
            (``top_only``, ``seed``, ``switching_rule``, ``cost_aware``, ...).

    Raises:
        ValueError: On a non-Box observation space or a bad option (named): ``net_arch`` not a
            list of whole numbers >= 1 (``net_arch=64``), ``batch_size`` larger than
            ``buffer_size``, an unknown ``rule``, a share outside ``(0, 1]``, a string or NaN
            where a number belongs.
    """

    #: MF-SAC acts in a ``Box``; MF-DQN checks for ``Discrete`` itself.
    action_spaces = (spaces.Discrete, spaces.Box)

    def __init__(
        self,
        env: gym.Env | str | None,
        sigma_th: float | None = None,
        sigma_sum_th: float | None = None,
        window: int = 5,
        beta: float | Sequence[float] = 0.0,
        gamma: float = 0.99,
        n_members: int = 5,
        prior_scale: float = 1.0,
        bootstrap: float = 0.5,
        net_arch: Sequence[int] = (64, 64),
        learning_rate: float = 1e-3,
        buffer_size: int = 20_000,
        batch_size: int = 64,
        learning_starts: int = 200,
        train_freq: int = 4,
        gradient_steps: int = 1,
        reward_range: tuple[float, float] | None = None,
        rule: str = "plateau",
        min_stay: float = 0.02,
        patience: int = 10,
        cheap_share: float = 0.5,
        down_fraction: float = 0.5,
        down_quantile: float = 0.9,
        shared_torso: bool = True,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        if rule not in DEEP_RULES:
            raise ValueError(f"rule must be one of {', '.join(DEEP_RULES)}, got {rule!r}")
        if not isinstance(shared_torso, bool | np.bool_):
            raise ValueError(f"shared_torso must be True or False, got {shared_torso!r}")
        self.rule = str(rule)
        self.shared_torso = bool(shared_torso)
        self.min_stay = check_finite("min_stay", min_stay, minimum=0.0, maximum=1.0)
        if self.min_stay == 0.0:
            raise ValueError("min_stay must be in (0, 1], got 0.0")
        self.rule_args: dict[str, Any] = {
            "patience": patience,
            "cheap_share": cheap_share,
            "down_fraction": down_fraction,
            "down_quantile": down_quantile,
        }
        PlateauSwitching(2, 1, **self.rule_args)  # validates, naming the option
        self.threshold_args = {
            "sigma_th": None
            if sigma_th is None
            else check_finite("sigma_th", sigma_th, minimum=0.0),
            "sigma_sum_th": None
            if sigma_sum_th is None
            else check_finite("sigma_sum_th", sigma_sum_th, minimum=0.0),
        }
        self.n_members = check_integer("n_members", n_members, minimum=2)
        self.prior_scale = check_finite("prior_scale", prior_scale, minimum=0.0)
        self.bootstrap = check_finite("bootstrap", bootstrap, minimum=0.0, maximum=1.0)
        if self.bootstrap == 0.0:
            raise ValueError("bootstrap must be in (0, 1], got 0.0")
        self.net_arch = check_integers("net_arch", net_arch, minimum=1)
        self.learning_rate_value = check_finite(
            "learning_rate", learning_rate, minimum=0.0, strict=True
        )
        self.buffer_size = check_integer("buffer_size", buffer_size, minimum=1)
        self.batch_size = check_integer("batch_size", batch_size, minimum=1)
        self.learning_starts = check_integer("learning_starts", learning_starts, minimum=1)
        self.train_freq = check_integer("train_freq", train_freq, minimum=1)
        self.gradient_steps = check_integer("gradient_steps", gradient_steps, minimum=1)
        if self.batch_size > self.buffer_size:
            raise ValueError(
                f"batch_size ({self.batch_size}) must be <= buffer_size ({self.buffer_size}): a "
                "level trains once its buffer holds batch_size transitions, which it never would"
            )
        if reward_range is not None:
            if isinstance(reward_range, str | bytes) or not isinstance(
                reward_range, Sequence | np.ndarray
            ):
                raise ValueError(f"reward_range must be (low, high), got {reward_range!r}")
            if len(reward_range) != 2:
                raise ValueError(f"reward_range must be (low, high), got {reward_range!r}")
            lo, hi = (check_finite(f"reward_range[{i}]", v) for i, v in enumerate(reward_range))
            QScale(lo, hi, 0.0)  # validates the bounds
            reward_range = (lo, hi)
        self.reward_range = reward_range
        self.beta_arg = beta
        # set once, by `_calibrate` (saved with the learner)
        self.q_span = 1.0
        self.initial_spread = float("nan")
        self.calibrated = False
        kwargs.setdefault("gamma", gamma)
        super().__init__(
            env,
            sigma_th=self.threshold_args["sigma_th"] or 0.0,
            sigma_sum_th=self.threshold_args["sigma_sum_th"] or 0.0,
            window=window,
            _init_setup_model=False,
            **kwargs,
        )
        if self.env is not None:
            if not isinstance(self.observation_space, spaces.Box):
                name = type(self).__name__
                raise ValueError(f"{name} needs Box observations, got {self.observation_space}")
            self.beta = self._beta_array(beta)
            declared = self.reward_range or self.chain.reward_range
            if declared is not None:
                self.q_span = QScale(*declared, self.gamma).span
            self.obs_dim = int(np.prod(self.observation_space.shape))
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ levels
    @property
    def levels(self) -> list[int]:
        """Levels holding networks (only the top with ``top_only``)."""
        return [self.top] if self.top_only else list(range(self.n_fidelities))

    @property
    def first_level(self) -> int:
        """The level learning starts at (and calibrates on)."""
        return self.levels[0]

    def _level_of(self, level: int) -> int:
        """The networks used at ``level`` (one set, the top's, with ``top_only``)."""
        return self.top if self.top_only else int(level)

    def _live(self) -> list[str]:
        return ["nets", "buffers", "_cache"]

    # ------------------------------------------------------------------ switching
    @property
    def plateau(self) -> bool:
        """Whether the plateau rule decides (not the paper's, nor a rule object passed)."""
        return self.switching_rule is None and self.rule == "plateau"

    def _make_switching(self) -> Any:
        if not self.plateau:
            return super()._make_switching()
        return PlateauSwitching(max(self.n_fidelities, 1), 1, **self.rule_args)

    def _exploring(self, level: int) -> bool:
        """Whether ``level`` still explores on a schedule (it has not plateaued then)."""
        return not self.calibrated

    def learn(self, total_timesteps: int, *args: Any, **kwargs: Any) -> Any:
        """As [`MultiFidelityAlgorithm.learn`][mf_agents.common.base.MultiFidelityAlgorithm.learn];
        the plateau rule's minimum stay is ``min_stay`` of this call's samples."""
        rule = self._switching
        if isinstance(rule, PlateauSwitching) and isinstance(total_timesteps, int | np.integer):
            rule.set_min_stay(max(1, round(self.min_stay * int(total_timesteps))))
        self._stay_return, self._cut = 0.0, True  # the first episode may go on from before
        return super().learn(total_timesteps, *args, **kwargs)

    def _switch(self, chain: Any, level: int, target: int, reason: str) -> None:
        rule = self._switching
        if isinstance(rule, PlateauSwitching) and target > level and len(self.buffers[level]):
            rule.set_reference(level, self._sigma_reference(level, rule.down_quantile))
        self._cut = True
        if isinstance(rule, PlateauSwitching):
            reason = rule.reason
        super()._switch(chain, level, target, reason)

    def _sigma_reference(self, level: int, quantile: float) -> float:
        """The ``quantile`` of σ (Q units) over the newest pairs of ``level``'s buffer."""
        buf = self.buffers[level]
        obs = th.as_tensor(buf.observations(), dtype=th.float32).reshape(len(buf), -1)
        acts = th.as_tensor(buf.actions())
        newest = slice(max(0, len(buf) - REFERENCE_PAIRS), None)
        with th.no_grad():
            std = self._member_std(level, obs[newest], acts[newest])
        return float(th.quantile(std.double(), quantile)) * self.q_span

    def _end_episode(self, info: dict[str, Any], log_interval: int) -> None:
        rule = self._switching
        if isinstance(rule, PlateauSwitching) and not self._cut:
            rule.note_episode(self.chain.fidelity, self._stay_return)
        self._stay_return, self._cut = 0.0, False
        super()._end_episode(info, log_interval)

    @abstractmethod
    def _stored_action_space(self) -> spaces.Space[Any]:
        """The action space the buffers store."""

    @abstractmethod
    def _make_level(self, level: int) -> Any:
        """The networks and optimisers of one level (an object with ``state_dict`` /
        ``load_state_dict``)."""

    @abstractmethod
    def _member_std(self, level: int, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """Std across members of ``Q_level`` at the pairs, in network units, shape ``(B,)``."""

    @abstractmethod
    def _train_level(self, level: int) -> float:
        """One gradient step at ``level``; returns the critic's loss."""

    def _build_models(self) -> None:
        self.nets: dict[int, Any] = {k: self._make_level(k) for k in self.levels}
        space = self._stored_action_space()
        self.buffers = {
            k: LevelBuffer(
                self.buffer_size, self.observation_space, space, self.n_members, self.bootstrap
            )
            for k in self.levels
        }
        self._cache: dict[Any, Any] = {}
        self.revision = 0
        self.losses: dict[int, float] = {}

    # ------------------------------------------------------------------ learning
    def _store_action(self, action: Any) -> Any:
        """The action as the buffer stores it."""
        return action

    def _absorb(
        self, level: int, obs: Any, action: Any, reward: float, next_obs: Any, terminated: bool
    ) -> None:
        k = self._level_of(level)
        buf = self.buffers[k]
        buf.add(obs, self._store_action(action), reward, next_obs, terminated, self._rng)
        self._stay_return = getattr(self, "_stay_return", 0.0) + reward
        rule = self._switching
        if isinstance(rule, PlateauSwitching):
            cheap = int(np.sum(self.chain.samples_per_fidelity[: self.top]))
            # uncalibrated (no gradient step yet): no budget to spend, so no switch
            budget = int(getattr(self, "_total_timesteps", 0)) if self.calibrated else 0
            rule.note_progress(self._exploring(k), cheap, budget)
        if not self.calibrated:
            if k == self.first_level and buf.n >= self.learning_starts:
                self._calibrate()
            else:
                return
        if len(buf) >= self.batch_size and buf.n % self.train_freq == 0:
            self._start_round(k)
            for _ in range(self.gradient_steps):
                self.losses[k] = self._train_level(k)
            self.revision += 1
            self._cache.clear()

    def _start_round(self, level: int) -> None:
        """Before a round of gradient steps at ``level`` (MF-DQN refreshes its target here)."""

    def _calibrate(self) -> None:
        """Set the Q span (when the chain declares no reward range) and the thresholds from
        the first level's data and the untrained ensemble (see the module)."""
        buf = self.buffers[self.first_level]
        if self.reward_range is None and self.chain.reward_range is None:
            rewards = buf.rewards()
            self.q_span = QScale(float(rewards.min()), float(rewards.max()), self.gamma).span
        obs = th.as_tensor(buf.observations(), dtype=th.float32).reshape(len(buf), -1)
        acts = th.as_tensor(buf.actions())
        with th.no_grad():
            spread = float(self._member_std(self.first_level, obs, acts).mean()) * self.q_span
        self.initial_spread = spread
        if math.isfinite(spread) and spread > 0:
            sigma_th, sigma_sum_th = thresholds_from_spread(spread)
        else:  # no prior and identical members: nothing can be told apart
            sigma_th = sigma_sum_th = 0.0
        args = self.threshold_args
        self.sigma_th = sigma_th if args["sigma_th"] is None else args["sigma_th"]
        self.sigma_sum_th = sigma_sum_th if args["sigma_sum_th"] is None else args["sigma_sum_th"]
        if self.switching_rule is None and not self.plateau:
            history = list(self._switching.history)
            self._switching = self._make_switching()
            self._switching.history = history
        self.calibrated = True

    def _obs_tensor(self, obs: Any) -> th.Tensor:
        """One observation or a batch as a float tensor ``(B, obs_dim)``."""
        x = th.as_tensor(np.asarray(obs, dtype=np.float32))
        return x.reshape(-1, self.obs_dim)

    def _train_stats(self) -> dict[str, float]:
        stats: dict[str, float] = {f"data_{k}": float(self.buffers[k].n) for k in self.levels}
        stats.update({f"loss_{k}": v for k, v in self.losses.items()})
        if self.calibrated:
            stats["initial_spread"] = self.initial_spread
            stats["sigma_th"] = self.sigma_th
            stats["q_span"] = self.q_span
        return stats

    # ------------------------------------------------------------------ save / load
    def _learned_state(self) -> dict[str, Any]:
        return {
            "nets": {k: n.state_dict() for k, n in self.nets.items()},
            "buffers": {k: b.state_dict() for k, b in self.buffers.items()},
            "revision": self.revision,
            "losses": dict(self.losses),
            "rule": self._switching.state_dict()
            if isinstance(self._switching, PlateauSwitching)
            else None,
        }

    def _restore_learned(self, state: dict[str, Any]) -> None:
        for k, s in state["nets"].items():
            self.nets[int(k)].load_state_dict(s)
        for k, s in state["buffers"].items():
            self.buffers[int(k)].load_state_dict(s)
        self.revision = int(state["revision"])
        self.losses = {int(k): float(v) for k, v in state["losses"].items()}
        if isinstance(self._switching, PlateauSwitching) and state.get("rule") is not None:
            self._switching.load_state_dict(state["rule"])
        self._cache.clear()
