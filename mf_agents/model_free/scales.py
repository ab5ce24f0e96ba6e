"""GPQ-MFRL's defaults, derived from the chain's reward range and γ.

The paper's laser-chain values (σ_th = 15, σ_th^sum = 60, SE signal std σ = 102.74, noise
variance ω² = 20) are in the units of its Q values. Its rewards lie in ``[-50, 35]`` (a
collision, or 7 beams at their 5 m range) and γ = 0.9, so its Q values span at most
``(35 - (-50)) / (1 - 0.9) = 850``. `QScale` keeps each paper value as that fraction of the span
and applies it to the span of the chain at hand, so a chain whose rewards are twenty times larger
gets thresholds and a kernel twenty times larger, and the paper's chain gets the paper's values.
The prior mean is optimistic: no return exceeds ``max(r_max, r_max / (1 - γ))``.

The kernel's reach is derived from the data as well (`reach_factor`): the paper's kernel on its
chain puts the median nearest other observation of GPQ-MFRL's first 200 samples 0.18 length
scales away (`PAPER_NN_SPACING`). A default kernel under which the first samples of a chain lie
farther apart is stretched until they lie that close: otherwise no pair gets a sample near
enough to become known and the learner never climbs (LaserNav180: 0.57 length scales).

Example:
    >>> scale = QScale(-50.0, 35.0, 0.9)
    >>> round(scale.span, 6), round(scale.q_init, 6)
    (850.0, 350.0)
    >>> round(scale.sigma_th, 6), round(scale.sigma_sum_th, 6), round(scale.signal_std, 6)
    (15.0, 60.0, 102.74)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mf_agents.common.validation import check_finite, check_integer

__all__ = [
    "NOISE_STD_FRACTION",
    "PAPER_NN_SPACING",
    "PAPER_Q_SPAN",
    "SIGMA_SUM_TH_FRACTION",
    "SIGMA_TH_FRACTION",
    "SIGNAL_STD_FRACTION",
    "QScale",
    "RewardScale",
    "nn_spacing",
    "reach_factor",
]

#: Span of Q on the paper's laser chain: rewards in ``[-50, 35]``, γ = 0.9.
PAPER_Q_SPAN = (35.0 - (-50.0)) / (1.0 - 0.9)
#: σ_th = 15 as a fraction of that span.
SIGMA_TH_FRACTION = 15.0 / PAPER_Q_SPAN
#: σ_th^sum = 60 as a fraction of that span.
SIGMA_SUM_TH_FRACTION = 60.0 / PAPER_Q_SPAN
#: The kernel's signal standard deviation σ = 102.74 as a fraction of that span.
SIGNAL_STD_FRACTION = 102.74 / PAPER_Q_SPAN
#: The kernel's noise standard deviation ω = √20 as a fraction of that span.
NOISE_STD_FRACTION = math.sqrt(20.0) / PAPER_Q_SPAN
#: Median distance, in the paper's length scales, from each of GPQ-MFRL's first 200
#: observations on the paper's chain (``mf_gym/LaserNav-v0``, level 0, the paper's kernel) to
#: the nearest other one: 0.194, 0.196, 0.200, 0.140, 0.161 for seeds 0–4, mean 0.18 (a random
#: policy gives 0.18 too). `tests/agents/test_model_free.py` measures it again.
PAPER_NN_SPACING = 0.18


def nn_spacing(observations: Any, lengthscale: Any) -> float:
    """The median distance from each observation to the nearest *distinct* other one, in
    length scales (repeated observations, as on a grid, are one point).

    Args:
        observations: Shape ``(n, d)``, ``n >= 2``.
        lengthscale: One length scale per dimension (or one for all).

    Raises:
        ValueError: With fewer than two distinct observations or a length scale that is not
            positive.
    """
    X = np.asarray(observations, dtype=np.float64)
    ls = np.broadcast_to(np.asarray(lengthscale, dtype=np.float64), X.shape[1:])
    if not np.all(ls > 0):
        raise ValueError(f"length scales must be positive, got {ls}")
    Z = np.unique(X / ls, axis=0)
    if len(Z) < 2:
        raise ValueError("nn_spacing needs at least two distinct observations")
    sq = (Z * Z).sum(axis=1)
    d2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * Z @ Z.T, 0.0)
    np.fill_diagonal(d2, np.inf)
    return float(np.sqrt(np.median(d2.min(axis=1))))


def reach_factor(observations: Any, lengthscale: Any, spacing: float = PAPER_NN_SPACING) -> float:
    """How much to stretch ``lengthscale`` so the observations lie at most ``spacing`` length
    scales from their nearest neighbours (median), as the paper's kernel does on its chain:
    ``max(1, nn_spacing / spacing)``. Never below 1: a kernel that already reaches from one
    sample to the next keeps its length scales (a lattice like PondWalk's has neighbours far
    closer than its steps, which says nothing about how far values generalise).

    Args:
        observations: The first observations of a level, shape ``(n, d)``.
        lengthscale: The observation part of the kernel's length scales.
        spacing: The target spacing (default the paper's).
    """
    return max(1.0, nn_spacing(observations, lengthscale) / float(spacing))


@dataclass(frozen=True)
class QScale:
    """The scale of Q values on a chain whose step rewards lie in ``[r_min, r_max]``.

    Args:
        r_min: Lowest reward of one step.
        r_max: Highest reward of one step.
        gamma: Discount γ in ``[0, 1)``.

    Raises:
        ValueError: When a bound is not finite, ``r_min > r_max`` or γ is outside ``[0, 1)``.
    """

    r_min: float
    r_max: float
    gamma: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.r_min) and math.isfinite(self.r_max)):
            raise ValueError(f"reward range must be finite, got ({self.r_min}, {self.r_max})")
        if self.r_min > self.r_max:
            raise ValueError(f"reward range needs low <= high, got ({self.r_min}, {self.r_max})")
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")

    @property
    def span(self) -> float:
        """``(r_max - r_min) / (1 - γ)``: how far apart two Q values can be (at least as wide
        as any chain's real spread). A constant reward ``r`` (``r_min == r_max``, e.g. a probe
        that met only the step cost) gets the span of rewards in ``[0, |r|]`` instead (``[0, 1]``
        for ``r = 0``), so the thresholds stay positive and scale with the rewards: it was
        ``[0, max(|r|, 1)]``, which gave a step cost of -0.1 the thresholds of -1."""
        width = self.r_max - self.r_min
        if width <= 1e-12 * abs(self.r_max) or width == 0.0:
            width = abs(self.r_max) if self.r_max != 0.0 else 1.0
        return width / (1.0 - self.gamma)

    @property
    def q_init(self) -> float:
        """An optimistic prior mean: ``max(r_max, r_max / (1 - γ))``, above every return (the
        first term for all-negative rewards, where an episode that ends at once is best)."""
        return max(self.r_max, self.r_max / (1.0 - self.gamma))

    @property
    def q_low(self) -> float:
        """A pessimistic prior mean: ``min(r_min, r_min / (1 - γ))``, below every return (the
        mirror of `q_init`)."""
        return min(self.r_min, self.r_min / (1.0 - self.gamma))

    @property
    def sigma_th(self) -> float:
        """σ_th: `SIGMA_TH_FRACTION` of the span."""
        return SIGMA_TH_FRACTION * self.span

    @property
    def sigma_sum_th(self) -> float:
        """σ_th^sum: `SIGMA_SUM_TH_FRACTION` of the span."""
        return SIGMA_SUM_TH_FRACTION * self.span

    @property
    def signal_std(self) -> float:
        """The SE kernel's signal standard deviation: `SIGNAL_STD_FRACTION` of the span."""
        return SIGNAL_STD_FRACTION * self.span

    @property
    def noise_std(self) -> float:
        """The kernel's noise standard deviation: `NOISE_STD_FRACTION` of the span."""
        return NOISE_STD_FRACTION * self.span


@dataclass(frozen=True)
class RewardScale:
    """Where GPQ-MFRL's numbers on the scale of Q come from: the reward range and what you set.

    The optimistic prior ``q_init``, σ_th, σ_th^sum and the default kernel's signal and noise
    scales are derived from the reward range of one step and γ (`QScale`) unless given here.
    The range is ``reward_range``, else the chain's (``MultiFidelityEnv.reward_range``); a chain
    that declares none gets it estimated on the first ``learn`` from ``reward_probe`` random-policy
    samples at the lowest level (the top for GPQ), which are real samples.

    Args:
        reward_range: ``(r_min, r_max)`` of one step's reward (default: the chain's).
        reward_probe: Random-policy samples that estimate the range when neither this nor the
            chain gives one.
        q_init: Constant prior mean of the lowest level's ``Q̂`` (every level's with the
            paper's prior), in reward units (default ``QScale.q_init``).
        sigma_th: σ_th, the std of ``Q̂`` at which a pair is known (default ``QScale.sigma_th``).
        sigma_sum_th: σ_th^sum of the up rule (default ``QScale.sigma_sum_th``).

    Raises:
        ValueError: Naming the field, on a range that is not ``(low, high)`` with finite
            ``low <= high``, ``reward_probe < 1``, a threshold below 0 or a value that is not
            finite.

    Example:
        >>> RewardScale(reward_range=(-1.0, 0.0)).q_scale(0.9, None)
        QScale(r_min=-1.0, r_max=0.0, gamma=0.9)
        >>> RewardScale(sigma_th=-1.0)
        Traceback (most recent call last):
        ...
        ValueError: sigma_th must be >= 0.0, got -1.0
    """

    reward_range: tuple[float, float] | None = None
    reward_probe: int = 200
    q_init: float | None = None
    sigma_th: float | None = None
    sigma_sum_th: float | None = None

    def __post_init__(self) -> None:
        if self.reward_range is not None:
            try:
                lo, hi = (float(v) for v in self.reward_range)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"reward_range must be (low, high), got {self.reward_range!r}"
                ) from exc
            QScale(lo, hi, 0.0)  # validates the bounds
            object.__setattr__(self, "reward_range", (lo, hi))
        object.__setattr__(
            self, "reward_probe", check_integer("reward_probe", self.reward_probe, minimum=1)
        )
        if self.q_init is not None:
            object.__setattr__(self, "q_init", check_finite("q_init", self.q_init))
        for name in ("sigma_th", "sigma_sum_th"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, check_finite(name, value, minimum=0.0))

    @property
    def derives(self) -> bool:
        """Whether any of ``q_init``, σ_th, σ_th^sum is left to the reward range (with the
        kernel's scales, which a `LevelGPs` without a kernel derives too)."""
        return self.q_init is None or self.sigma_th is None or self.sigma_sum_th is None

    def q_scale(self, gamma: float, chain_range: tuple[float, float] | None) -> QScale | None:
        """The scale of Q: from ``reward_range``, else ``chain_range``; ``None`` without either
        (the learner then probes)."""
        reward_range = self.reward_range or chain_range
        return None if reward_range is None else QScale(*reward_range, gamma)
