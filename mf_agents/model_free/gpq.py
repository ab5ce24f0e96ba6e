"""GPQ-MFRL (Algorithm 2 of Suryan, Gondhalekar & Tokekar, arXiv 1712.06489) and GPQ.

The learner is built from parts: its Q functions (``q_function=``, a kind of Q function:
[`LevelGPs`][mf_agents.model_free.level_gps.LevelGPs] by default), when its kernel is fitted
(``fitting=``, [`KernelFitting`][mf_agents.model_free.fitting.KernelFitting]) and where its
numbers on the scale of Q come from (``reward_scale=``,
[`RewardScale`][mf_agents.model_free.scales.RewardScale]). The flat keywords of the learner
before it took parts (``prior_from_below=False``, ``hyperparameters="online"``, ...) still build
them ([`mf_agents.model_free.options`][mf_agents.model_free.options]).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.type_aliases import MaybeCallback

from mf_agents.common.base import MultiFidelityAlgorithm
from mf_agents.common.protocols import QFunctionFactory
from mf_agents.common.validation import check_finite
from mf_agents.gp import SEKernel
from mf_agents.model_free.fitting import KernelFitting, fit_on_returns
from mf_agents.model_free.options import (
    OPTIONS,
    options_from_archive,
    resolve_parts,
    with_options,
)
from mf_agents.model_free.q_functions import QFunctionKind, QSetting, values_unknown_by_prior
from mf_agents.model_free.scales import QScale, RewardScale, reach_factor

__all__ = [
    "GPQ",
    "GPQMFRL",
    "LASERNAV_KERNEL",
    "TIE_DIVISOR",
    "default_kernel",
    "uses_paper_kernel",
]

SelfGPQ = TypeVar("SelfGPQ", bound="GPQMFRL")

#: The paper's kernel for the 7-beam laser chain: length scales of the 7 beams and the action,
#: σ = 102.74 read as the signal **standard deviation** (outputscale σ² ≈ 10555.5), noise
#: variance ω² = 20.
LASERNAV_KERNEL = SEKernel(
    lengthscale=[2.1, 5.1, 14.0, 6.2, 15.0, 2.0, 2.0, 1.0], outputscale=102.74**2, noise=20.0
)

#: Two actions whose values are closer than the Q span (`QScale.span`) over this tie:
#: PondWalk's span of 100 gives 1e-9, the absolute tolerance GPQ-MFRL had.
TIE_DIVISOR = 1e11

#: The Q scale of the paper's laser chain (rewards in ``[-50, 35]``, γ = 0.9): its values are
#: the paper's table values.
PAPER_SCALE = QScale(-50.0, 35.0, 0.9)


def uses_paper_kernel(observation_space: spaces.Space[Any], n_actions: int) -> bool:
    """Whether `default_kernel` is the paper's `LASERNAV_KERNEL` (7 observations, 19 actions)."""
    return int(np.prod(observation_space.shape or (0,))) == 7 and n_actions == 19


def default_kernel(
    observation_space: spaces.Space[Any], n_actions: int, scale: QScale | None = None
) -> SEKernel:
    """The kernel GPQ-MFRL uses when none is given.

    Length scales: for 7-dimensional observations with 19 actions (the paper's laser chain)
    those of `LASERNAV_KERNEL`; otherwise ``0.25 · (high - low) · sqrt(d)`` per observation
    dimension (so the kernel's reach does not shrink as beams are added) and 1 for the action
    (actions one step apart correlate at ``exp(-1/2)``). Signal and noise standard deviations:
    the paper's σ = 102.74 and ω = √20 as fractions of its Q span, applied to ``scale``'s span
    (see [`QScale`][mf_agents.model_free.scales.QScale]); without ``scale`` the paper's own values.

    Args:
        observation_space: A flat ``Box``.
        n_actions: Number of discrete actions.
        scale: The Q scale of the chain (default: the paper's laser chain).
    """
    assert isinstance(observation_space, spaces.Box)
    scale = scale or PAPER_SCALE
    d = int(np.prod(observation_space.shape))
    if uses_paper_kernel(observation_space, n_actions):
        ls = np.asarray(LASERNAV_KERNEL.lengthscale, dtype=np.float64)
    else:
        low = np.asarray(observation_space.low, dtype=np.float64).reshape(-1)
        high = np.asarray(observation_space.high, dtype=np.float64).reshape(-1)
        width = np.where(np.isfinite(high - low), high - low, 1.0)
        ls = np.append(np.maximum(0.25 * width * np.sqrt(d), 1e-3), 1.0)
    return SEKernel(ls, scale.signal_std**2, scale.noise_std**2)


class GPQMFRL(MultiFidelityAlgorithm):
    """Model-free multi-fidelity RL with one GP Q function per level (GPQ-MFRL).

    Each level ``i`` keeps its transitions ``D_i`` and a Q function ``Q̂_i`` over (observation,
    action), built by ``q_function`` (default [`LevelGPs`][mf_agents.model_free.level_gps.LevelGPs]:
    a [`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP] per level). ``chooseAction`` at
    level ``i`` values every action with ``Q̂_k(s, a)`` of the highest level ``k >= i`` that knows
    the pair (posterior std ≤ ``sigma_th``); failing that, with the level below,
    ``Q̂_{i-1}(s, a) + β_i``, recursively down to ``Q̂_0`` whose constant prior mean ``q_init`` is
    optimistic. A level whose Q function values unknown pairs by its prior in its targets
    (``values_unknown_by_prior``,
    [`PriorValuedQFunction`][mf_agents.model_free.q_functions.PriorValuedQFunction]; `LevelGPs`'
    default above the lowest level) has ``chooseAction`` value a pair no level from
    ``i`` up knows by that prior too, ``Q̂_{i-1}(s, a) + β_i``. It acts greedily on those values
    (ties broken at random), with optional ε-greedy exploration. After each step the level
    retrains all its targets ``y_j = r_j + γ max_a Q̂_i(s'_j, a)`` (``y = r`` at a terminal). The
    switching rules (down when a pair is unknown below, up when the last ``window`` pairs are
    known in sum) are the base class's; σ is the posterior standard deviation throughout.
    ``predict`` exploits: it takes the best action among those some level knows
    (``chooseAction``'s values when none is known).

    **Going up once a level has settled** (``up_when_settled=True``; beyond the paper, not the
    default). The paper's up rule fires when the last L executed pairs are known. On a sparse
    goal that says little: the agent walks through the explored interior toward its frontier
    along known pairs, so on generated navigation chains the lowest level went up after 6 of
    its steps, every time it came down, having met the goal 0–2 times in 74–232 samples, and
    the top then explored on a prior that had never seen the goal. With this option each
    level below the top also keeps a pessimistic twin of its ``Q̂`` (the same data, the prior
    mean ``q_low`` below every return in place of the optimistic ``q_init``), and a pair
    counts as known in the window only where the level has settled how to act: the chosen
    action's pessimistic value is at least the level's value of every other action, so no
    optimism about unexplored pairs could change the choice (the action-elimination test of
    Even-Dar, Mannor & Mansour, 2006). The cheap level then explores until its decisions
    along the route are settled, and the top inherits them. On the 32 tuning chains of
    ``mfrl reproduce random-chains-tune`` it beat the paper's rule (21 chains reached
    near-optimal against 18, fails where GPQ succeeds 9 % against 12 %); on the 32 held-out
    chains it did not: a lower median of real samples where it got there (0.18 of GPQ's
    against 0.37) but 17 chains reached against 22 and fails on 22 % against 6 %, so the
    default stays the paper's rule (docs/results.md).

    **The default Q functions** (`LevelGPs`). Above the lowest level the GP's prior mean is, by
    default, the level below's estimate plus
    β (``prior_from_below``): a pair without data of its own at level ``i`` is worth ``Q̂_{i-1} +
    β_i`` in the targets as in ``chooseAction`` (with the paper's constant prior the targets
    value every untried action at ``q_init`` while ``chooseAction`` values it from below, so the
    tried actions look better than they are and the others are never tried). With
    ``known_targets`` (default) the targets and ``chooseAction`` also agree on the pairs a level
    has data near but does not know: both value them by the prior, not by the GP's mean, which
    there extrapolates the explored region's values (on PondWalk's three-level chain the top
    level carried "the goal is out of reach" from the walls it had walked into the unexplored
    part, and walked the walls for 2662 samples).

    With ``q_function=CrossFidelityGPs()`` (``cross_fidelity=True``; beyond the paper) ``Q̂_k`` is
    instead the autoregressive GP
    ``Q_k = ρ_k Q_{k-1} + δ_k`` over the transitions of levels ``0 … k``
    ([`CrossFidelityQFunctions`][mf_agents.model_free.cross_fidelity.CrossFidelityQFunctions]), each
    level's targets still computed with its own posterior; a sample at level ``j`` retrains levels
    ``j`` and above. Switching is unchanged (one level at a time).

    **Defaults fit the chain.** ``q_init``, ``sigma_th``, ``sigma_sum_th`` and the kernel's signal
    and noise scales are derived from the reward range ``[r_min, r_max]`` of one step and γ
    ([`QScale`][mf_agents.model_free.scales.QScale]) unless given: ``q_init = max(r_max, r_max /
    (1 - γ))`` (optimistic: above every return), and σ_th, σ_th^sum, σ, ω the paper's values as
    the same fractions of the Q span ``(r_max - r_min) / (1 - γ)`` as on the paper's chain
    (rewards in ``[-50, 35]``, γ = 0.9, span 850: σ_th = 0.0176, σ_th^sum = 0.0706, σ = 0.121,
    ω = 0.00526 of the span). So on ``mf_gym/LaserNav-v0`` they are the paper's values (with
    ``q_init = 350``), and a chain with rewards on another scale gets thresholds on that scale.
    The reward range is ``reward_scale``'s, else the chain's
    (``MultiFidelityEnv.reward_range``, declared by every shipped chain); a chain that declares
    none gets it estimated on the first ``learn`` from ``reward_scale.reward_probe``
    random-policy samples at the lowest level (the top for GPQ), which are real samples,
    counted by the chain and kept as learning data (logged as ``train/probe_samples``). L = 5
    as in the paper. The default kernel's length scales are stretched once the lowest level
    holds ``LevelGPs.reach_samples`` samples, so that they lie as densely in length scales as
    the paper's chain's do under its kernel
    (`derive_reach`; LaserNav180 climbs with it and never did without).

    **Reward units.** With the derived defaults, multiplying every reward and the declared
    range by ``c > 0`` scales the prior, thresholds, kernel signal and noise std and the
    tie-break between actions (the span / `TIE_DIVISOR`) with it, so the decisions are the same
    (declared or probed range, cross-fidelity included; `tests/agents/test_reward_invariance.py`).
    What you pass yourself (``sigma_th``, ``q_init``, ``kernel``, ``beta``) is in reward units,
    and fitted hyperparameters (``"batch"``, ``"online"``) are not checked for it.

    **Defaults in one place.** The learner's own defaults are the keyword defaults below
    (``window=5``, the paper's up rule, β = 0, γ = 0.9, greedy); those of its parts are the
    fields of `LevelGPs`, `KernelFitting` and `RewardScale`. The flat keywords set nothing of
    their own.

    Args:
        env: The chain, e.g. ``gym.make("mf_gym/LaserNav-v0")``.
        q_function: The kind of Q function (a
            [`QFunctionKind`][mf_agents.model_free.q_functions.QFunctionKind]):
            [`LevelGPs`][mf_agents.model_free.level_gps.LevelGPs] (default),
            [`CrossFidelityGPs`][mf_agents.model_free.cross_fidelity.CrossFidelityGPs], or your
            own, e.g. a factory ``q_function(level, obs_dim, n_actions)`` returning an empty
            [`QFunction`][mf_agents.common.protocols.QFunction] (wrapped in
            [`FactoryQFunctions`][mf_agents.model_free.q_functions.FactoryQFunctions]; the
            kernel then unused, the fitting ``"fixed"``).
        fitting: When the kernel is fitted
            ([`KernelFitting`][mf_agents.model_free.fitting.KernelFitting]; default fixed).
        reward_scale: The reward range and the numbers you set on the scale of Q (``q_init``,
            σ_th, σ_th^sum; [`RewardScale`][mf_agents.model_free.scales.RewardScale]; default:
            all derived from the chain's range).
        window: L.
        beta: β_i, one float or one per level (``beta[0]`` unused).
        gamma: Discount γ.
        epsilon: Final ε of ε-greedy exploration (0: greedy).
        exploration_fraction: Fraction of ``total_timesteps`` over which ε falls linearly from
            ``exploration_initial_eps`` to ``epsilon`` (0: ε is ``epsilon`` throughout).
        exploration_initial_eps: Starting ε of that schedule.
        up_when_settled: Go up only from pairs where the level has settled how to act: the
            chosen action's *pessimistic* value is at least every other action's value, so
            no optimism about unexplored pairs can change the choice (an action-elimination
            test; see the class). Each level below the top then keeps a pessimistic twin of
            its ``Q̂`` (`LevelGPs` builds them: the same data and kernel with the prior mean
            ``q_low`` below every return), which doubles the cost of those levels. A kind
            without twins (cross-fidelity, your own) goes up by the paper's rule; refused
            with ``"online"`` fitting. ``False`` (default): the paper's up rule (the last
            ``window`` pairs known); see the class for why it stays.
        **kwargs: SB3 options of
            [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm] (``top_only``,
            ``seed``, ``verbose``, ``tensorboard_log``, ...), and the flat keywords of
            [`mf_agents.model_free.options`][mf_agents.model_free.options], which build the
            parts (``kernel``, ``prior_from_below``, ``known_targets``, ``inducing_fraction``,
            ``hyperparameters``, ``fit_samples``, ``reward_range``, ``q_init``, ``sigma_th``,
            ``cross_fidelity``, ...; the table there).

    Raises:
        ValueError: On a non-Box observation space, a bad ``beta``, ε or option (named), a
            kind of Q function that cannot serve the chain (e.g. cross-fidelity with
            ``top_only`` or a one-level chain), a part given beside the flat keywords that
            build it, or fitting a kernel your own Q function does not have.
        TypeError: When ``q_function`` is neither a kind of Q function nor a callable.

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents.model_free import GPQMFRL, LevelGPs
        >>> model = GPQMFRL(gym.make("mf_gym/ChainWalk-v0"), seed=0).learn(100)
        >>> int(model.samples_per_fidelity.sum())
        100
        >>> paper = GPQMFRL(gym.make("mf_gym/ChainWalk-v0"), LevelGPs(prior_from_below=False))
        >>> flat = GPQMFRL(gym.make("mf_gym/ChainWalk-v0"), prior_from_below=False)
        >>> paper.q_function == flat.q_function
        True
    """

    @with_options
    def __init__(
        self,
        env: gym.Env | str | None,
        q_function: QFunctionKind | QFunctionFactory | None = None,
        fitting: KernelFitting | None = None,
        reward_scale: RewardScale | None = None,
        window: int = 5,
        beta: float | Sequence[float] = 0.0,
        gamma: float = 0.9,
        epsilon: float = 0.0,
        exploration_fraction: float = 0.0,
        exploration_initial_eps: float = 1.0,
        up_when_settled: bool = False,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        options = {k: kwargs.pop(k) for k in list(kwargs) if k in OPTIONS}
        self.q_function, self.fitting, self.reward_scale = resolve_parts(
            q_function, fitting, reward_scale, options
        )
        if up_when_settled and self.fitting.mode == "online":
            raise ValueError(
                "up_when_settled keeps twins on the level's kernel: it takes fixed or batch "
                "hyperparameters, not 'online'"
            )
        self.up_when_settled = bool(up_when_settled)
        self.kernel = self.q_function.kernel  # the current kernel (derived, stretched, fitted)
        self.reach_stretch: float | None = None  # set once the default kernel's reach is derived
        scale_args = self.reward_scale
        self.q_init = PAPER_SCALE.q_init if scale_args.q_init is None else scale_args.q_init
        self.probe_samples_taken = 0
        self.fit_samples_taken = 0
        self.scale: QScale | None = None
        self._scale_pending = False
        self._batch_fitted = self.fitting.mode != "batch"
        self.epsilon = check_finite("epsilon", epsilon, minimum=0.0, maximum=1.0)
        self.exploration_fraction = check_finite(
            "exploration_fraction", exploration_fraction, minimum=0.0, maximum=1.0
        )
        self.exploration_initial_eps = check_finite(
            "exploration_initial_eps", exploration_initial_eps, minimum=0.0, maximum=1.0
        )
        kwargs.setdefault("gamma", gamma)
        sigma_th, sigma_sum_th = scale_args.sigma_th, scale_args.sigma_sum_th
        super().__init__(
            env,
            sigma_th=PAPER_SCALE.sigma_th if sigma_th is None else sigma_th,
            sigma_sum_th=PAPER_SCALE.sigma_sum_th if sigma_sum_th is None else sigma_sum_th,
            window=window,
            _init_setup_model=False,
            **kwargs,
        )
        if self.env is not None:
            self._resolve_scale(self.chain.reward_range)
            if not isinstance(self.observation_space, spaces.Box):
                raise ValueError(f"GPQ-MFRL needs Box observations, got {self.observation_space}")
            self.beta = self._beta_array(beta)
            if self.fitting.fidelity >= self.n_fidelities:
                raise ValueError(
                    f"fit_fidelity must be a level of the chain (0 … {self.n_fidelities - 1}), "
                    f"got {self.fitting.fidelity}"
                )
            self.q_function.check(len(self.levels), self.fitting.fit_every)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if "scale_args" in self.__dict__:  # an archive of the learner before it took parts
            self._adopt_flat_archive()
        super()._setup_model()

    def _adopt_flat_archive(self) -> None:
        """Turn the flat options an old archive restored into the parts they stand for."""
        factory, options = options_from_archive(self.__dict__)
        self.q_function, self.fitting, self.reward_scale = resolve_parts(
            factory, None, None, options
        )

    # ------------------------------------------------------------------ defaults
    def _resolve_scale(self, chain_range: tuple[float, float] | None) -> None:
        """Set every default the user left unset from the reward range (``reward_scale``'s,
        else ``chain_range``) and γ.

        No range (a chain that declares none) keeps the paper's values for now and marks the
        range for estimation on the first ``learn`` (`probe_reward_range`).
        """
        args = self.reward_scale
        derives = args.derives or self.q_function.kernel is None
        self.scale = args.q_scale(self.gamma, chain_range)
        self._scale_pending = self.scale is None and derives
        scale = self.scale or PAPER_SCALE
        self.sigma_th = scale.sigma_th if args.sigma_th is None else args.sigma_th
        self.sigma_sum_th = scale.sigma_sum_th if args.sigma_sum_th is None else args.sigma_sum_th
        self.q_init = scale.q_init if args.q_init is None else args.q_init
        self.kernel = self.q_function.kernel  # None: default_kernel at this scale, in _build_models

    def _random_rollout(self, level: int, n: int) -> list[tuple[Any, int, float, Any, bool, bool]]:
        """``n`` random-policy transitions at ``level``: ``(s, a, r, s', terminated, ended)``."""
        env, chain = self.gym_env, self.chain
        obs, _ = env.reset(seed=self.seed, options={"fidelity": level})
        out = []
        for _ in range(n):
            a = int(self._rng.integers(self.n_actions))
            next_obs, r, terminated, truncated, _ = env.step(a)
            out.append(
                (obs, a, float(r), next_obs, bool(terminated), bool(terminated or truncated))
            )
            obs = next_obs
            if terminated or truncated:
                obs, _ = env.reset(options={"fidelity": chain.fidelity})
        self._obs = None  # the next learn starts a new episode
        self.num_timesteps = chain.total_samples
        return out

    def probe_reward_range(self) -> tuple[float, float]:
        """Estimate the reward range from ``reward_probe`` random-policy samples and derive the
        defaults from it (done by the first ``learn`` when neither the learner nor the chain
        declares a range).

        The samples are taken at the lowest level (the top for GPQ), counted by the chain and
        added to that level's data; ``train/probe_samples`` reports them. A random policy may
        never meet the best reward (a goal it does not reach), so the prior is optimistic only
        about what it saw: declare the reward range on the chain where you know it.

        Returns:
            The estimated ``(r_min, r_max)``.
        """
        level = self.top if self.top_only else 0
        batch = self._random_rollout(level, self.reward_scale.reward_probe)
        self.probe_samples_taken += len(batch)
        rewards = [t[2] for t in batch]
        estimate = (min(rewards), max(rewards))
        self._resolve_scale(estimate)
        self._switching = self._make_switching()
        self._build_models()
        for obs, a, r, next_obs, terminated, _ in batch:
            self._absorb(level, obs, a, r, next_obs, terminated)
        return estimate

    # ------------------------------------------------------------------ models
    @property
    def levels(self) -> list[int]:
        """Levels holding a Q function (only the top for GPQ)."""
        return [self.top] if self.top_only else list(range(self.n_fidelities))

    @property
    def n_actions(self) -> int:
        """Number of discrete actions."""
        assert isinstance(self.action_space, spaces.Discrete)
        return int(self.action_space.n)

    def _live(self) -> list[str]:
        return ["models", "twins", "_cache", "_joint", "_reach_samples"]

    def _build_models(self) -> None:
        assert self.observation_space is not None
        if self.kernel is None:
            self.kernel = default_kernel(self.observation_space, self.n_actions, self.scale)
        self._cache: dict[int, tuple[bytes, Any, NDArray[np.float64], NDArray[np.float64]]] = {}
        setting = QSetting(
            levels=self.levels,
            n_levels=self.n_fidelities,
            obs_dim=int(np.prod(self.observation_space.shape)),  # type: ignore[arg-type]
            n_actions=self.n_actions,
            gamma=self.gamma,
            beta=self.beta,
            q_init=self.q_init,
            q_low=(self.scale or PAPER_SCALE).q_low,
            sigma_th=self.sigma_th,
            kernel=self.kernel,
            fit_every=self.fitting.fit_every,
            twins=self.up_when_settled and not self.top_only,
        )
        built = self.q_function.build(setting)
        self.models: dict[int, Any] = built.models
        self.twins: dict[int, Any] = built.twins
        self._joint = built.joint
        self._reach_samples = built.reach_samples

    def _set_kernel(self, kernel: SEKernel) -> None:
        """Give every level (and its twin) ``kernel``, lowest first: each level's prior is
        the level below."""
        for k in self.levels:
            self.models[k].set_kernel(kernel.copy())
            if k in self.twins:
                self.twins[k].set_kernel(kernel.copy())
        self._cache.clear()

    def model_for(self, level: int) -> Any:
        """The Q function used at ``level`` (GPQ has one, used wherever it acts)."""
        return self.models[self.top] if self.top_only else self.models[level]

    def _predict(self, obs: Any, level: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``Q̂_level(s, ·)`` and its std, cached until that level absorbs a sample."""
        key = np.asarray(obs, dtype=np.float64).tobytes()
        model = self.model_for(level)
        revision = getattr(model, "revision", model.n)
        hit = self._cache.get(level)
        if hit is not None and hit[0] == key and hit[1] == revision:
            return hit[2], hit[3]
        mean, std = model.predict_all(obs)
        self._cache[level] = (key, revision, mean, std)
        return mean, std

    # ------------------------------------------------------------------ chooseAction
    def q_estimate(self, obs: Any, level: int) -> NDArray[np.float64]:
        """``chooseAction``'s values of every action at ``level``, shape ``(A,)``.

        The highest level ``k >= level`` that knows ``(s, a)`` gives ``Q̂_k(s, a)``; otherwise the
        highest known level ``j < level`` gives ``Q̂_j(s, a) + β_{j+1} + … + β_level``; pairs no
        level knows take ``Q̂_0(s, a)`` (its optimistic prior) plus all those bonuses. With
        ``known_targets`` (above the lowest level) a pair no level ``k >= level`` knows takes
        the level's prior ``Q̂_{level-1}(s, a) + β_level``, the value its targets give it.
        """
        return self._q_and_known(obs, level)[0]

    def _q_and_known(self, obs: Any, level: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """`q_estimate` and which actions some level knows (std ≤ σ_th)."""
        if self.top_only:
            mean, std = self._predict(obs, level)
            return mean.copy(), std <= self.sigma_th
        A = self.n_actions
        q = np.empty(A)
        done = np.zeros(A, dtype=bool)
        for k in range(self.top, level - 1, -1):
            mean, std = self._predict(obs, k)
            known = (std <= self.sigma_th) & ~done
            q[known] = mean[known]
            done |= known
        # A level whose targets value a pair it does not know by its prior, Q̂_{level-1} +
        # β_level: chooseAction takes the same value, so that the values the targets rest on
        # are those of the actions the learner takes.
        consistent = level > 0 and values_unknown_by_prior(self.models[level])
        if consistent:
            q[~done] = self._predict(obs, level - 1)[0][~done] + float(self.beta[level])
        bonus = 0.0
        for j in range(level - 1, -1, -1):
            bonus += float(self.beta[j + 1])
            mean, std = self._predict(obs, j)
            known = (std <= self.sigma_th) & ~done
            if not consistent:
                q[known] = mean[known] + bonus
            done |= known
        if not consistent:
            q[~done] = self._predict(obs, 0)[0][~done] + float(self.beta[1 : level + 1].sum())
        return q, done

    def _argmax(self, q: NDArray[np.float64], deterministic: bool) -> int:
        """Best action; values within the Q span / `TIE_DIVISOR` tie (an absolute tolerance
        would tie values on a chain with rewards ten times smaller that it parts here)."""
        span = (getattr(self, "scale", None) or PAPER_SCALE).span
        best = np.flatnonzero(q >= q.max() - span / TIE_DIVISOR)
        if deterministic or len(best) == 1:
            return int(best[0])
        return int(self._rng.choice(best))

    @property
    def exploration_rate(self) -> float:
        """The current ε (its schedule runs over the current ``learn`` call)."""
        if self.exploration_fraction <= 0.0:
            return self.epsilon
        start = self._num_timesteps_at_start
        progress = (self.num_timesteps - start) / max(self._total_timesteps - start, 1)
        frac = min(progress / self.exploration_fraction, 1.0)
        return self.exploration_initial_eps + frac * (self.epsilon - self.exploration_initial_eps)

    def _select_action(self, obs: Any, level: int) -> int:
        eps = self.exploration_rate
        if eps > 0.0 and self._rng.random() < eps:
            return int(self._rng.integers(self.n_actions))
        return self._argmax(self.q_estimate(obs, level), deterministic=False)

    def _uncertainty(self, obs: Any, action: int, level: int) -> float:
        return float(self._predict(obs, level)[1][int(action)])

    def _window_std(self, obs: Any, action: int, level: int, std_here: float) -> float:
        """``up_when_settled``: a pair the level has not settled counts as unknown."""
        return std_here if self.settled(obs, action, level) else float("inf")

    def settled(self, obs: Any, action: int, level: int) -> bool:
        """Whether ``level`` has settled ``action`` at ``obs``: its pessimistic twin values the
        action at least as highly as the level's ``Q̂`` values every other action (values
        within the tie-break tolerance tie). ``True`` at the top and without twins."""
        twin = self.twins.get(level)
        if twin is None:
            return True
        q = self._predict(obs, level)[0]
        others = np.delete(q, int(action))
        if not len(others):
            return True
        low = float(twin.mean_all(np.asarray(obs, dtype=np.float64)[None])[0, int(action)])
        span = (self.scale or PAPER_SCALE).span
        return low >= float(others.max()) - span / TIE_DIVISOR

    def _absorb(
        self, level: int, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool
    ) -> None:
        self.model_for(level).add(obs, action, reward, next_obs, terminated)
        twin = self.twins.get(level)
        if twin is not None:
            twin.add(obs, action, reward, next_obs, terminated)
        if self._derives_reach():
            assert self._reach_samples is not None
            if self.models[self.levels[0]].n >= self._reach_samples:
                self.derive_reach()

    # ------------------------------------------------------------------ the kernel's reach
    def _derives_reach(self) -> bool:
        """Whether the default kernel's length scales still wait for `derive_reach`."""
        return (
            self.reach_stretch is None
            and self._reach_samples is not None  # a kind whose kernel is the derived default
            and self.fitting.mode == "fixed"
            and not uses_paper_kernel(self.observation_space, self.n_actions)
        )

    def derive_reach(self) -> float:
        """Stretch the default kernel's observation length scales so that the lowest level's
        observations lie, at the median, ``PAPER_NN_SPACING`` length scales from their nearest
        neighbours, as the paper's kernel puts its chain's
        ([`reach_factor`][mf_agents.model_free.scales.reach_factor]; never shorter). Done once,
        when that level (the top for GPQ) holds ``reach_samples`` samples; every level takes the
        new kernel. The lowest level's Q function tells its ``observations``, shape ``(n, d)``
        ([`QFunctionGP.observations`][mf_agents.model_free.qmodel.QFunctionGP.observations]).

        Returns:
            The factor applied (1: the kernel already reached that far).
        """
        assert self.kernel is not None
        observations = np.asarray(self.models[self.levels[0]].observations)
        d = int(np.prod(self.observation_space.shape))  # type: ignore[arg-type]
        ls = self.kernel.lengthscales(d + 1)
        try:
            factor = reach_factor(observations.reshape(-1, d), ls[:d])
        except ValueError:  # fewer than two distinct observations: nothing to measure
            factor = 1.0
        self.reach_stretch = factor
        if factor > 1.0:
            self.kernel = SEKernel(
                np.append(ls[:d] * factor, ls[d]), self.kernel.outputscale, self.kernel.noise
            )
            self._set_kernel(self.kernel)
        return factor

    def _greedy_action(self, obs: Any, deterministic: bool = True) -> int:
        """The policy ``predict`` follows: the best action among those some level knows (an
        unknown pair's value is its optimistic prior, a reason to explore, not to exploit);
        ``chooseAction``'s value when no action is known yet."""
        q, known = self._q_and_known(obs, self.top)
        if known.any():
            q = np.where(known, q, -np.inf)
        return self._argmax(q, deterministic=deterministic)

    def q_values(self, obs: Any, level: int | None = None) -> NDArray[np.float64]:
        """``Q̂_level(s, ·)``, the posterior mean of one level's GP (default the top)."""
        return self._predict(obs, self.top if level is None else level)[0].copy()

    def value(self, obs: Any, level: int | None = None) -> float:
        """``max_a`` of `q_estimate` at a level (default the top), e.g. ``V(s0)``."""
        return float(self.q_estimate(obs, self.top if level is None else level).max())

    def level_stats(self, probe_obs: Any = None) -> dict[str, list[float]]:
        """Σ over the probe observations of ``max_a Q̂_k`` and the mean std of ``Q̂_k``, per
        level in ``levels``.

        Args:
            probe_obs: The observations to average over, shape ``(k, obs_dim)``.

        Raises:
            ValueError: Without probe observations (a model-free learner has no state set).
        """
        if probe_obs is None or len(probe_obs) == 0:
            raise ValueError("GPQ-MFRL's level_stats needs probe observations, shape (k, obs_dim)")
        probes = np.asarray(probe_obs, dtype=np.float64).reshape(len(probe_obs), -1)
        sum_v, mean_std = [], []
        for k in self.levels:
            model = self.models[k]
            if hasattr(model, "predict_many"):  # one GP call for every probe
                mean, std = model.predict_many(probes)
            else:  # a user's QFunction: one probe at a time
                stats = [model.predict_all(o) for o in probes]
                mean = np.stack([m for m, _ in stats])
                std = np.stack([sd for _, sd in stats])
            sum_v.append(float(mean.max(axis=1).sum()))
            mean_std.append(float(std.mean()))
        return {"sum_v": sum_v, "mean_std": mean_std}

    def _train_stats(self) -> dict[str, float]:
        stats = {f"data_{k}": float(self.models[k].n) for k in self.levels}
        if self.fit_samples_taken:
            stats["fit_samples"] = float(self.fit_samples_taken)
        if self.probe_samples_taken:
            stats["probe_samples"] = float(self.probe_samples_taken)
        return stats

    # ------------------------------------------------------------------ hyperparameters
    def learn(
        self: SelfGPQ,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfGPQ:
        """Learn for ``total_timesteps`` samples over all levels (see the base class).

        With ``"batch"`` fitting the first call fits the kernel first (`fit_batch`):
        its samples are real samples, counted by the chain at the level they were taken (and in
        ``num_timesteps``), then ``total_timesteps`` learning samples follow; the logger reports
        them as ``train/fit_samples``.
        """
        if self._scale_pending:
            self.probe_reward_range()
        if not self._batch_fitted:
            self.fit_batch()
        return super().learn(
            total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar
        )

    def fit_batch(self) -> SEKernel:
        """Fit the kernel on ``fitting.samples`` random-policy transitions (paper: 2000) at
        level ``fitting.fidelity`` (`fit_on_returns`); every level then uses the fitted kernel.

        Returns:
            The fitted kernel.
        """
        level = self.top if self.top_only else self.fitting.fidelity
        model = self.model_for(level)
        batch = self._random_rollout(level, self.fitting.samples)
        self.fit_samples_taken += len(batch)
        X = np.asarray([model.inputs(t[0])[t[1]] for t in batch])
        assert self.kernel is not None
        kernel = fit_on_returns(
            X, [t[2] for t in batch], [t[5] for t in batch], self.gamma, self.kernel
        )
        self.kernel = kernel
        self._set_kernel(kernel)
        self._batch_fitted = True
        return kernel

    # ------------------------------------------------------------------ save / load
    def _learned_state(self) -> dict[str, Any]:
        return {
            "models": {k: m.state_dict() for k, m in self.models.items()},
            "twins": {k: m.state_dict() for k, m in self.twins.items()},
            "batch_fitted": self._batch_fitted,
            "reach_stretch": self.reach_stretch,
        }

    def _restore_learned(self, state: dict[str, Any]) -> None:
        for k, s in state["models"].items():
            self.models[int(k)].load_state_dict(s)
        for k, s in state.get("twins", {}).items():
            self.twins[int(k)].load_state_dict(s)
        self._batch_fitted = bool(state["batch_fitted"])
        self.reach_stretch = state.get("reach_stretch", self.reach_stretch)
        self._cache.clear()


class GPQ(GPQMFRL):
    """GPQ: GPQ-MFRL's Q learner at the top level only (the paper's single-fidelity baseline).

    Inside [`Frozen`][mf_agents.baselines.Frozen] / [`Transferred`][mf_agents.baselines.Transferred]
    it learns wherever the pinned chain lets it act, with one GP.
    """

    def __init__(self, env: gym.Env | str | None, **kwargs: Any) -> None:
        kwargs.setdefault("top_only", True)
        super().__init__(env, **kwargs)
