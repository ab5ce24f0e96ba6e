"""GPQ-MFRL (Algorithm 2 of Suryan, Gondhalekar & Tokekar, arXiv 1712.06489) and GPQ."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.type_aliases import MaybeCallback

from mf_agents.common.base import MultiFidelityAlgorithm
from mf_agents.common.protocols import QFunction, QFunctionFactory
from mf_agents.common.validation import check_finite, check_integer
from mf_agents.gp import SEKernel
from mf_agents.gp.ar1 import check_cross_fidelity_options
from mf_agents.model_free.cross_fidelity import CrossFidelityQFunction, CrossFidelityQFunctions
from mf_agents.model_free.known_targets import KnownTargetsQFunctionGP
from mf_agents.model_free.qmodel import LowerLevelPrior, QFunctionGP
from mf_agents.model_free.scales import QScale, reach_factor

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

    Each level ``i`` keeps its transitions ``D_i`` and a GP ``Q̂_i`` over (observation, action)
    ([`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP]). ``chooseAction`` at level ``i``
    values every action with ``Q̂_k(s, a)`` of the highest level ``k >= i`` that knows the pair
    (posterior std ≤ ``sigma_th``); failing that, with the level below, ``Q̂_{i-1}(s, a) + β_i``,
    recursively down to ``Q̂_0`` whose constant prior mean ``q_init`` is optimistic. It acts
    greedily on those values (ties broken at random), with optional ε-greedy exploration. After each
    step the level retrains all its targets ``y_j = r_j + γ max_a Q̂_i(s'_j, a)`` (``y = r`` at a
    terminal) and refits the posterior mean without refactorising. The switching rules (down when a
    pair is unknown below, up when the last ``window`` pairs are known in sum) are the base class's;
    σ is the posterior standard deviation throughout.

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

    Above the lowest level the GP's prior mean is, by default, the level below's estimate plus
    β (``prior_from_below``): a pair without data of its own at level ``i`` is worth ``Q̂_{i-1} +
    β_i`` in the targets as in ``chooseAction`` (with the paper's constant prior the targets
    value every untried action at ``q_init`` while ``chooseAction`` values it from below, so the
    tried actions look better than they are and the others are never tried). With
    ``known_targets`` (default) the targets and ``chooseAction`` also agree on the pairs a level
    has data near but does not know: both value them by the prior, not by the GP's mean, which
    there extrapolates the explored region's values (on PondWalk's three-level chain the top
    level carried "the goal is out of reach" from the walls it had walked into the unexplored
    part, and walked the walls for 2662 samples). ``predict`` exploits:
    it takes the best action among those some level knows (``chooseAction``'s values when none
    is known).

    With ``cross_fidelity=True`` (beyond the paper) ``Q̂_k`` is instead the autoregressive GP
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
    The reward range is the learner's ``reward_range``, else the chain's
    (``MultiFidelityEnv.reward_range``, declared by every shipped chain); a chain that declares
    none gets it estimated on the first ``learn`` from ``reward_probe`` random-policy samples at
    the lowest level (the top for GPQ), which are real samples, counted by the chain and kept as
    learning data (logged as ``train/probe_samples``). L = 5 as in the paper. The default
    kernel's length scales are stretched once the lowest level holds ``reach_samples`` samples,
    so that they lie as densely in length scales as the paper's chain's do under its kernel
    (`derive_reach`; LaserNav180 climbs with it and never did without).

    **Reward units.** With the derived defaults, multiplying every reward and the declared
    range by ``c > 0`` scales the prior, thresholds, kernel signal and noise std and the
    tie-break between actions (the span / `TIE_DIVISOR`) with it, so the decisions are the same
    (declared or probed range, cross-fidelity included; `tests/agents/test_reward_invariance.py`).
    What you pass yourself (``sigma_th``, ``q_init``, ``kernel``, ``beta``) is in reward units,
    and fitted hyperparameters (``"batch"``, ``"online"``) are not checked for it.

    Args:
        env: The chain, e.g. ``gym.make("mf_gym/LaserNav-v0")``.
        sigma_th: σ_th (std of ``Q̂``; default derived from the reward range, see above).
        sigma_sum_th: σ_th^sum (default derived likewise).
        window: L.
        beta: β_i, one float or one per level (``beta[0]`` unused).
        gamma: Discount γ.
        kernel: SE kernel over ``(observation, action · action_scale)``; default
            `default_kernel` at the chain's Q scale.
        q_init: Constant prior mean of every ``Q̂_i`` (optimism for unvisited pairs; default
            derived from the reward range, see above).
        reward_range: ``(r_min, r_max)`` of one step's reward, from which the defaults are
            derived (default: the chain's).
        reward_probe: Random-policy samples that estimate the reward range when neither the
            learner nor the chain has one.
        reach_samples: Samples at the lowest level (the top for GPQ) after which the default
            kernel's observation length scales are stretched so that those samples lie, at
            the median, ``PAPER_NN_SPACING`` length scales from their nearest neighbours, as on
            the paper's chain (`derive_reach`; never shortened). ``None``: keep the width
            default. Unused with a given ``kernel``, the paper's kernel (7 beams, 19 actions),
            fitted hyperparameters, ``cross_fidelity`` or ``q_function``.
        prior_from_below: The prior mean of each level's GP above the lowest is the level
            below's estimate plus β, ``Q̂_{i-1} + β_i`` (see the class); ``False``: the paper's
            constant ``q_init`` at every level (Algorithm 2 as published, with the paper's
            targets whatever ``known_targets`` says).
        known_targets: Above the lowest level (with ``prior_from_below`` and exact GPs), the
            bootstrapped targets value a next pair the level does not know (std > σ_th) by
            the level's prior ``Q̂_{i-1} + β_i`` instead of the GP's extrapolated mean, and
            ``chooseAction`` values a pair no level from ``i`` up knows by that same prior
            (`mf_agents.model_free.known_targets.KnownTargetsQFunctionGP`;
            see the class). ``False``: the posterior mean in every target and the paper's
            recursive ``chooseAction``.
        action_scale: Scale of the action input.
        epsilon: Final ε of ε-greedy exploration (0: greedy).
        exploration_fraction: Fraction of ``total_timesteps`` over which ε falls linearly from
            ``exploration_initial_eps`` to ``epsilon`` (0: ε is ``epsilon`` throughout).
        exploration_initial_eps: Starting ε of that schedule.
        inducing_fraction: ``None`` for exact GPs; e.g. 0.05, 0.15, 0.25 for sparse GPs keeping
            that fraction of a level's data as inducing points.
        refresh_every: Sparse GPs: samples at a level between refits of the hyperparameters
            (paper: 10; with ``hyperparameters="online"``). The inducing set grows with the
            data, bounded by ``inducing_fraction`` (see [`SparseGP`][mf_agents.gp.SparseGP]).
        local_std: Sparse GPs: a pair is known by the exact GP's std given its ``local_std``
            nearest samples of the level (an upper bound on the exact GP's std, O(m³) per
            query), not by the sparse GP's std, which at a sample that is not an inducing point
            stays near the prior in many dimensions (LaserNav180: median 678 at 5 % against
            σ_th 168, so no window became known); the values are the sparse GP's. ``None``:
            the sparse GP's std (no sparse run then left LaserNav180's kinematic level).
        max_inducing: Sparse GPs: a hard cap on each level's inducing points (``None``: the
            fraction alone; in 181 inputs no sample is ever covered, so u stays
            ``inducing_fraction`` of n and long runs need a cap).
        retrain_every: Sweep a level's targets every so many samples or prior changes there
            (1: after every sample, the paper's batch retraining); between sweeps each new
            sample's own target is bootstrapped
            ([`QFunctionGP`][mf_agents.model_free.qmodel.QFunctionGP]).
        factored: Sparse GPs: read means through the SE kernel's product structure (same
            values up to rounding; O(n·u) memory instead of a query set over all n·A pairs).
        hyperparameters: ``"fixed"`` (the kernel as given), ``"batch"`` (fitted once, before
            learning, on ``fit_samples`` random-policy transitions at level ``fit_fidelity``,
            with Monte Carlo returns as targets; these are real samples, counted by the chain
            and in ``num_timesteps``, and reported as ``train/fit_samples``) or ``"online"``
            (refitted on a level's data every ``fit_every``
            samples there).
        fit_samples: Size of the batch for ``"batch"`` (paper: 2000).
        fit_fidelity: Level the batch is collected at (default 0, the cheapest).
        fit_every: Samples between online refits (cross-fidelity: samples over all levels between
            refits of ``ρ`` and every level's kernel by the joint marginal likelihood).
        cross_fidelity: Learn each level's ``Q̂`` with the AR1 GP over its own and all lower
            levels' transitions (exact GPs only).
        delta_kernel: Cross-fidelity: kernel of each discrepancy ``δ_k`` (default ``kernel``'s
            length scales and noise with a tenth of its output scale).
        rho: Cross-fidelity: ``ρ_k``, one float or one per level above the lowest (default 1).
        q_function: ``q_function(level, obs_dim, n_actions)`` returns an empty
            [`QFunction`][mf_agents.common.protocols.QFunction] for a level: your own Q
            function in place of the GP (``kernel``, ``q_init`` and the GP options then unused;
            ``hyperparameters`` must stay ``"fixed"``).
        up_when_settled: Go up only from pairs where the level has settled how to act: the
            chosen action's *pessimistic* value is at least every other action's value, so
            no optimism about unexplored pairs can change the choice (an action-elimination
            test; see the class). Each level below the top then keeps a pessimistic twin of
            its ``Q̂``: the same data and kernel with the prior mean ``q_low`` (below every
            return) in place of ``q_init`` (above the lowest level the twin below plus β),
            which doubles the cost of those levels. Unused with ``cross_fidelity`` or
            ``q_function``; refused with ``hyperparameters="online"``. ``False`` (default): the
            paper's up rule (the last ``window`` pairs known); see the class for why it stays.
        **kwargs: SB3 options of
            [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm] (``top_only``,
            ``seed``, ``verbose``, ``tensorboard_log``, ...).

    Raises:
        ValueError: On a non-Box observation space, a bad ``beta``, ε or option (e.g.
            ``cross_fidelity`` with ``top_only``, a one-level chain or ``inducing_fraction``;
            ``delta_kernel`` or ``rho`` without ``cross_fidelity``).

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents.model_free import GPQMFRL
        >>> model = GPQMFRL(gym.make("mf_gym/ChainWalk-v0"), seed=0).learn(100)
        >>> int(model.samples_per_fidelity.sum())
        100
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        sigma_th: float | None = None,
        sigma_sum_th: float | None = None,
        window: int = 5,
        beta: float | Sequence[float] = 0.0,
        gamma: float = 0.9,
        kernel: SEKernel | None = None,
        q_init: float | None = None,
        reward_range: tuple[float, float] | None = None,
        reward_probe: int = 200,
        reach_samples: int | None = 200,
        prior_from_below: bool = True,
        known_targets: bool = True,
        action_scale: float = 1.0,
        epsilon: float = 0.0,
        exploration_fraction: float = 0.0,
        exploration_initial_eps: float = 1.0,
        inducing_fraction: float | None = None,
        refresh_every: int = 10,
        local_std: int | None = 50,
        max_inducing: int | None = None,
        retrain_every: int = 1,
        factored: bool = False,
        hyperparameters: str = "fixed",
        fit_samples: int = 2000,
        fit_fidelity: int = 0,
        fit_every: int | None = None,
        cross_fidelity: bool = False,
        delta_kernel: SEKernel | None = None,
        rho: float | Sequence[float] = 1.0,
        q_function: QFunctionFactory | None = None,
        up_when_settled: bool = False,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        self.q_function = q_function
        if up_when_settled and hyperparameters == "online":
            raise ValueError(
                "up_when_settled keeps twins on the level's kernel: it takes fixed or batch "
                "hyperparameters, not 'online'"
            )
        self.up_when_settled = bool(up_when_settled)
        if q_function is not None and (cross_fidelity or hyperparameters != "fixed"):
            raise ValueError(
                "q_function replaces the GP: it takes neither cross_fidelity nor fitted "
                "hyperparameters"
            )
        self.cross_fidelity = bool(cross_fidelity)
        if not self.cross_fidelity and (delta_kernel is not None or np.any(np.asarray(rho) != 1)):
            raise ValueError("delta_kernel and rho need cross_fidelity=True")
        if self.cross_fidelity and inducing_fraction is not None:
            raise ValueError("cross_fidelity uses exact GPs: leave inducing_fraction=None")
        self.delta_kernel = delta_kernel
        self.rho = rho
        self.beta_arg = beta
        self.kernel = kernel
        # what the user set (None: derived from the reward range in _resolve_scale)
        self.scale_args: dict[str, Any] = {
            "sigma_th": None
            if sigma_th is None
            else check_finite("sigma_th", sigma_th, minimum=0.0),
            "sigma_sum_th": (
                None
                if sigma_sum_th is None
                else check_finite("sigma_sum_th", sigma_sum_th, minimum=0.0)
            ),
            "q_init": None if q_init is None else check_finite("q_init", q_init),
            "kernel": kernel,
        }
        self.q_init = PAPER_SCALE.q_init if q_init is None else float(q_init)
        self.reward_range = reward_range
        if reward_range is not None:
            try:
                lo, hi = (float(v) for v in reward_range)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"reward_range must be (low, high), got {reward_range!r}") from exc
            QScale(lo, hi, 0.0)  # validates the bounds
            self.reward_range = (lo, hi)
        self.reward_probe = check_integer("reward_probe", reward_probe, minimum=1)
        if reach_samples is not None:
            reach_samples = check_integer("reach_samples", reach_samples, minimum=2)
        self.reach_samples = reach_samples
        self.reach_stretch: float | None = None  # set once the default kernel's reach is derived
        self.prior_from_below = bool(prior_from_below)
        self.known_targets = bool(known_targets)
        self.probe_samples_taken = 0
        self.scale: QScale | None = None
        self._scale_pending = False
        self.action_scale = check_finite("action_scale", action_scale, minimum=0.0, strict=True)
        self.epsilon = check_finite("epsilon", epsilon, minimum=0.0, maximum=1.0)
        self.exploration_fraction = check_finite(
            "exploration_fraction", exploration_fraction, minimum=0.0, maximum=1.0
        )
        self.exploration_initial_eps = check_finite(
            "exploration_initial_eps", exploration_initial_eps, minimum=0.0, maximum=1.0
        )
        if inducing_fraction is not None:
            inducing_fraction = check_finite(
                "inducing_fraction", inducing_fraction, minimum=0.0, maximum=1.0, strict=True
            )
        self.inducing_fraction = inducing_fraction
        self.refresh_every = check_integer("refresh_every", refresh_every, minimum=1)
        if local_std is not None:
            local_std = check_integer("local_std", local_std, minimum=1)
        self.local_std = local_std
        if max_inducing is not None:
            max_inducing = check_integer("max_inducing", max_inducing, minimum=1)
        self.max_inducing = max_inducing
        self.retrain_every = check_integer("retrain_every", retrain_every, minimum=1)
        self.factored = bool(factored)
        if inducing_fraction is None and (max_inducing is not None or self.factored):
            raise ValueError(
                "max_inducing and factored apply to sparse GPs: set inducing_fraction too"
            )
        if hyperparameters not in ("fixed", "batch", "online"):
            raise ValueError(
                f"hyperparameters must be 'fixed', 'batch' or 'online', got {hyperparameters!r}"
            )
        if hyperparameters == "online" and not fit_every:
            fit_every = 100
        self.hyperparameters = hyperparameters
        self.fit_samples = check_integer("fit_samples", fit_samples, minimum=1)
        self.fit_fidelity = check_integer("fit_fidelity", fit_fidelity, minimum=0)
        if fit_every is not None:
            fit_every = check_integer("fit_every", fit_every, minimum=1)
        self.fit_samples_taken = 0
        self.fit_every = fit_every if hyperparameters == "online" else None
        self._batch_fitted = hyperparameters != "batch"
        kwargs.setdefault("gamma", gamma)
        super().__init__(
            env,
            sigma_th=PAPER_SCALE.sigma_th if sigma_th is None else sigma_th,
            sigma_sum_th=PAPER_SCALE.sigma_sum_th if sigma_sum_th is None else sigma_sum_th,
            window=window,
            _init_setup_model=False,
            **kwargs,
        )
        if self.env is not None:
            self._resolve_scale(self.reward_range or self.chain.reward_range)
            if not isinstance(self.observation_space, spaces.Box):
                raise ValueError(f"GPQ-MFRL needs Box observations, got {self.observation_space}")
            self.beta = self._beta_array(beta)
            if self.fit_fidelity >= self.n_fidelities:
                raise ValueError(
                    f"fit_fidelity must be a level of the chain (0 … {self.n_fidelities - 1}), "
                    f"got {self.fit_fidelity}"
                )
            if self.cross_fidelity:
                n = 1 if self.top_only else self.n_fidelities
                check_cross_fidelity_options(n, rho, self.fit_every)
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ defaults
    def _resolve_scale(self, reward_range: tuple[float, float] | None) -> None:
        """Set every default the user left unset from ``reward_range`` and γ.

        ``None`` (a chain that declares no range) keeps the paper's values for now and marks
        the range for estimation on the first ``learn`` (`probe_reward_range`).
        """
        args = self.scale_args
        derives = any(v is None for v in args.values())
        self._scale_pending = reward_range is None and derives
        self.scale = None if reward_range is None else QScale(*reward_range, self.gamma)
        scale = self.scale or PAPER_SCALE
        self.sigma_th = scale.sigma_th if args["sigma_th"] is None else args["sigma_th"]
        self.sigma_sum_th = (
            scale.sigma_sum_th if args["sigma_sum_th"] is None else args["sigma_sum_th"]
        )
        self.q_init = scale.q_init if args["q_init"] is None else args["q_init"]
        self.kernel = args["kernel"]  # None: default_kernel at this scale, in _build_models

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
        about what it saw: declare ``reward_range`` on the chain where you know it.

        Returns:
            The estimated ``(r_min, r_max)``.
        """
        level = self.top if self.top_only else 0
        batch = self._random_rollout(level, self.reward_probe)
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
        return ["models", "twins", "_cache", "_joint"]

    def _build_models(self) -> None:
        assert self.observation_space is not None
        if self.kernel is None:
            self.kernel = default_kernel(self.observation_space, self.n_actions, self.scale)
        obs_dim = int(np.prod(self.observation_space.shape))  # type: ignore[arg-type]
        self._cache: dict[int, tuple[bytes, Any, NDArray[np.float64], NDArray[np.float64]]] = {}
        self._joint: CrossFidelityQFunctions | None = None
        self.models: dict[int, QFunctionGP | CrossFidelityQFunction]
        self.twins: dict[int, QFunctionGP] = {}
        if self.cross_fidelity:
            self._joint = CrossFidelityQFunctions(
                obs_dim,
                self.n_actions,
                self.n_fidelities,
                self.kernel.copy(),
                q_init=self.q_init,
                gamma=self.gamma,
                action_scale=self.action_scale,
                delta_kernel=self.delta_kernel,
                rho=self.rho,
                fit_every=self.fit_every,
            )
            self.models = {k: self._joint.view(k) for k in self.levels}
            return
        if self.q_function is not None:
            self.models = {k: self._make_q_function(k, obs_dim) for k in self.levels}
            return
        self.models = {}
        twins = getattr(self, "up_when_settled", False) and not self.top_only
        q_low = (self.scale or PAPER_SCALE).q_low
        for k in self.levels:
            self.models[k] = self._level_q_function(obs_dim, k, self.models, self.q_init)
            if twins and k < self.top:  # the pessimistic twins of `up_when_settled`
                self.twins[k] = self._level_q_function(obs_dim, k, self.twins, q_low)

    def _level_q_function(self, obs_dim: int, level: int, below: Any, q_init: float) -> QFunctionGP:
        """An empty ``Q̂`` for ``level`` with the constant prior mean ``q_init``, or above the
        lowest level (``prior_from_below``) the prior ``below[level - 1] + β_level`` (a twin's
        prior is the twin below)."""
        lower = below.get(level - 1)
        prior = None
        if self.prior_from_below and isinstance(lower, QFunctionGP):
            prior = LowerLevelPrior(lower, float(self.beta[level]))
        options: dict[str, Any] = {}
        cls: type[QFunctionGP] = QFunctionGP
        # above the lowest level only (the lowest has no estimate below it, just the bound
        # q_init); archives saved before known_targets: the paper's targets
        known_targets = getattr(self, "known_targets", False)
        if known_targets and prior is not None and self.inducing_fraction is None:
            cls, options = KnownTargetsQFunctionGP, {"sigma_th": self.sigma_th}
            if below is self.twins:  # a twin: its variances are its level's
                options["known_from"] = self.models[level]
        assert self.kernel is not None
        return cls(
            obs_dim,
            self.n_actions,
            self.kernel.copy(),
            q_init=q_init,
            gamma=self.gamma,
            action_scale=self.action_scale,
            inducing_fraction=self.inducing_fraction,
            refresh_every=self.refresh_every,
            fit_every=self.fit_every,
            prior=prior,
            local_std=getattr(self, "local_std", None),  # archives saved before it: None
            max_inducing=getattr(self, "max_inducing", None),
            retrain_every=getattr(self, "retrain_every", 1),
            factored=getattr(self, "factored", False),
            **options,
        )

    def _set_kernel(self, kernel: SEKernel) -> None:
        """Give every level (and its twin) ``kernel``, lowest first: each level's prior is
        the level below."""
        for k in self.levels:
            self.models[k].set_kernel(kernel.copy())
            if k in self.twins:
                self.twins[k].set_kernel(kernel.copy())
        self._cache.clear()

    def _make_q_function(self, level: int, obs_dim: int) -> Any:
        assert self.q_function is not None
        model = self.q_function(level, obs_dim, self.n_actions)
        if not isinstance(model, QFunction):
            raise TypeError(
                f"q_function({level}, ...) returned a {type(model).__name__}, which lacks the "
                "methods of QFunction (predict_all, add, state_dict, ...)"
            )
        return model

    def model_for(self, level: int) -> QFunctionGP | CrossFidelityQFunction:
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
        # With known targets the level's targets value a pair it does not know by its prior,
        # Q̂_{level-1} + β_level: chooseAction takes the same value, so that the values the
        # targets rest on are those of the actions the learner takes.
        consistent = isinstance(self.models[level], KnownTargetsQFunctionGP)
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
            base = self.models[self.levels[0]]
            assert self.reach_samples is not None
            if base.n >= self.reach_samples:
                self.derive_reach()

    # ------------------------------------------------------------------ the kernel's reach
    def _derives_reach(self) -> bool:
        """Whether the default kernel's length scales still wait for `derive_reach`."""
        return (
            self.reach_stretch is None
            and self.reach_samples is not None
            and self.scale_args["kernel"] is None
            and self.hyperparameters == "fixed"
            and self.q_function is None
            and not self.cross_fidelity
            and not uses_paper_kernel(self.observation_space, self.n_actions)
        )

    def derive_reach(self) -> float:
        """Stretch the default kernel's observation length scales so that the lowest level's
        observations lie, at the median, ``PAPER_NN_SPACING`` length scales from their nearest
        neighbours, as the paper's kernel puts its chain's
        ([`reach_factor`][mf_agents.model_free.scales.reach_factor]; never shorter). Done once,
        when that level (the top for GPQ) holds ``reach_samples`` samples; every level takes the
        new kernel.

        Returns:
            The factor applied (1: the kernel already reached that far).
        """
        assert self.kernel is not None
        base = self.models[self.levels[0]]
        assert isinstance(base, QFunctionGP)
        d = base.obs_dim
        ls = self.kernel.lengthscales(d + 1)
        try:
            factor = reach_factor(base.gp.X[: base.n, :d], ls[:d])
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

        With ``hyperparameters="batch"`` the first call fits the kernel first (see the class):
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
        """Fit the kernel on ``fit_samples`` random-policy transitions (paper: 2000).

        The targets are the discounted Monte Carlo returns of the random policy (a Q function
        of the same smoothness); every level then uses the fitted kernel.

        Returns:
            The fitted kernel.
        """
        from mf_agents.gp import ExactGP

        level = self.top if self.top_only else self.fit_fidelity
        model = self.model_for(level)
        batch = self._random_rollout(level, self.fit_samples)
        self.fit_samples_taken += len(batch)
        X = [model.inputs(t[0])[t[1]] for t in batch]
        rewards = [t[2] for t in batch]
        ends = [t[5] for t in batch]
        y = np.zeros(len(rewards))
        acc = 0.0
        for j in range(len(rewards) - 1, -1, -1):
            acc = rewards[j] + (0.0 if ends[j] else self.gamma * acc)
            y[j] = acc
        assert self.kernel is not None
        # repeated inputs (a discrete chain) make the likelihood singular: fit on their means
        Xu, inverse = np.unique(np.asarray(X), axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        yu = np.bincount(inverse, weights=y) / np.bincount(inverse)
        gp = ExactGP(model.input_dim, 1, kernel=self.kernel, mean=float(yu.mean()))
        try:
            kernel = gp.fit_hyperparameters(Xu, yu[:, None])
        except Exception as exc:  # botorch's ModelFittingError, a Cholesky failure
            warnings.warn(f"GPQ-MFRL: fitting the kernel failed ({exc}); kept it", stacklevel=2)
            kernel = self.kernel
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
