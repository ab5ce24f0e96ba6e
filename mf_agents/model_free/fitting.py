"""When GPQ-MFRL fits its kernel's hyperparameters: never, once from a batch, or online.

``KernelFitting`` is the schedule GPQ-MFRL takes as ``fitting=``; `fit_on_returns` is the batch
fit the paper describes (2000 random-policy transitions, their Monte Carlo returns as targets).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mf_agents.common.validation import check_integer
from mf_agents.gp import SEKernel

__all__ = ["KernelFitting", "fit_on_returns"]

#: Samples between online refits when ``every`` is not given.
ONLINE_EVERY = 100


@dataclass(frozen=True)
class KernelFitting:
    """The kernel's hyperparameters: fixed, fitted once on a batch, or refitted online.

    Args:
        mode: ``"fixed"`` (the kernel as given or derived), ``"batch"`` (fitted once, before
            learning, on ``samples`` random-policy transitions at level ``fidelity``, with Monte
            Carlo returns as targets; these are real samples, counted by the chain and in
            ``num_timesteps``, reported as ``train/fit_samples``) or ``"online"`` (refitted on
            a level's data every ``every`` samples there; cross-fidelity: samples over all
            levels between refits of ``ρ`` and every level's kernel by the joint marginal
            likelihood).
        samples: Size of the batch for ``"batch"`` (paper: 2000).
        fidelity: Level the batch is collected at (default 0, the cheapest).
        every: Samples between online refits (default `ONLINE_EVERY`; unused otherwise).

    Raises:
        ValueError: On an unknown ``mode`` or a count below its minimum (named).

    Example:
        >>> KernelFitting("online").fit_every
        100
        >>> KernelFitting("batch", samples=500).fit_every is None
        True
    """

    mode: Literal["fixed", "batch", "online"] = "fixed"
    samples: int = 2000
    fidelity: int = 0
    every: int | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("fixed", "batch", "online"):
            raise ValueError(
                f"hyperparameters must be 'fixed', 'batch' or 'online', got {self.mode!r}"
            )
        object.__setattr__(self, "samples", check_integer("fit_samples", self.samples, minimum=1))
        object.__setattr__(
            self, "fidelity", check_integer("fit_fidelity", self.fidelity, minimum=0)
        )
        if self.every is not None:
            object.__setattr__(self, "every", check_integer("fit_every", self.every, minimum=1))

    @property
    def fit_every(self) -> int | None:
        """Samples between online refits (``None`` unless ``mode`` is ``"online"``)."""
        if self.mode != "online":
            return None
        return self.every or ONLINE_EVERY


def fit_on_returns(
    inputs: NDArray[np.float64],
    rewards: Sequence[float],
    ends: Sequence[bool],
    gamma: float,
    kernel: SEKernel,
) -> SEKernel:
    """Fit ``kernel`` on a random policy's transitions with their discounted Monte Carlo
    returns as targets (a Q function of the same smoothness).

    Args:
        inputs: The GP inputs ``(observation, action)`` of the transitions, shape ``(n, d + 1)``,
            in the order they were taken.
        rewards: Their rewards.
        ends: Whether each ended its episode (terminated or truncated).
        gamma: Discount γ.
        kernel: The kernel to start from; kept (with a warning) when the fit fails.

    Returns:
        The fitted kernel.
    """
    from mf_agents.gp import ExactGP

    y = np.zeros(len(rewards))
    acc = 0.0
    for j in range(len(rewards) - 1, -1, -1):
        acc = rewards[j] + (0.0 if ends[j] else gamma * acc)
        y[j] = acc
    # repeated inputs (a discrete chain) make the likelihood singular: fit on their means
    Xu, inverse = np.unique(np.asarray(inputs), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    yu = np.bincount(inverse, weights=y) / np.bincount(inverse)
    gp = ExactGP(Xu.shape[1], 1, kernel=kernel, mean=float(yu.mean()))
    try:
        return gp.fit_hyperparameters(Xu, yu[:, None])
    except Exception as exc:  # botorch's ModelFittingError, a Cholesky failure
        warnings.warn(f"GPQ-MFRL: fitting the kernel failed ({exc}); kept it", stacklevel=3)
        return kernel
