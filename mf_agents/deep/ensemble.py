"""Ensembles of small networks with randomised prior functions: the deep learners' σ.

Each of the ``K`` members is ``f_k(x) + prior_scale · p_k(x)``: ``f_k`` a trainable MLP and
``p_k`` a fixed MLP of the same shape drawn at random and never trained (Osband, Aslanides &
Cassirer, *Randomized Prior Functions for Deep Reinforcement Learning*, NeurIPS 2018). Where the
data pin the members down they agree; away from the data each member keeps its own prior, so the
spread across members (their standard deviation) stays at its initial size. That is what the
switching rule needs from σ: *large where the level has not been*, which a plain bootstrapped
ensemble without priors does not keep (its members start from nearly the same small outputs and
agree everywhere once trained on shared targets). Bootstrap masks (each transition seen by each
member with probability ``bootstrap``) add the spread of the data on top.

All members are evaluated at once, as batched matrix products: weights of shape ``(K, in, out)``.

**The thresholds from the spread.** The paper's laser chain has σ_th = 15 and σ_th^sum = 60
against a GP signal std of 102.74, the std of a pair the GP has no data about. The deep learners
keep those ratios against the ensemble's own initial spread ``σ_0`` (its std over the level's
first observations, before any training), `thresholds_from_spread`: a pair is known when the
members disagree by at most ``15 / 102.74 ≈ 0.146`` of what they disagree about a pair never
seen.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import torch as th
from torch import nn

__all__ = [
    "SIGMA_SUM_TH_RATIO",
    "SIGMA_TH_RATIO",
    "EnsembleMLP",
    "PriorEnsemble",
    "thresholds_from_spread",
]

#: σ_th over the prior std of a pair without data, on the paper's laser chain (15 / 102.74).
SIGMA_TH_RATIO = 15.0 / 102.74
#: σ_th^sum over the same prior std (60 / 102.74).
SIGMA_SUM_TH_RATIO = 60.0 / 102.74


def thresholds_from_spread(initial_spread: float) -> tuple[float, float]:
    """``(σ_th, σ_th^sum)`` from the ensemble's initial spread, with the paper's ratios.

    Args:
        initial_spread: ``σ_0``, the ensemble's std (in the units the switching rule reads)
            over observations it was not trained on; ``> 0``.

    Raises:
        ValueError: When ``initial_spread`` is not a positive finite number.

    Example:
        >>> tuple(round(x, 3) for x in thresholds_from_spread(102.74))
        (15.0, 60.0)
    """
    if not (math.isfinite(initial_spread) and initial_spread > 0):
        raise ValueError(f"initial_spread must be finite and > 0, got {initial_spread}")
    return SIGMA_TH_RATIO * initial_spread, SIGMA_SUM_TH_RATIO * initial_spread


class EnsembleMLP(nn.Module):
    """``K`` independent MLPs evaluated together: ``(B, in)`` or ``(K, B, in)`` → ``(K, B, out)``.

    Each layer is initialised as ``torch.nn.Linear`` would be (uniform in ``±1/sqrt(in)``).

    Args:
        n_members: ``K``.
        in_dim: Input width.
        out_dim: Output width.
        net_arch: Hidden widths, e.g. ``(64, 64)``.
        activation: Activation between layers.
    """

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        net_arch: Sequence[int],
        activation: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        dims = [int(in_dim), *(int(h) for h in net_arch), int(out_dim)]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for d_in, d_out in itertools.pairwise(dims):
            bound = 1.0 / math.sqrt(d_in)
            w = th.empty(n_members, d_in, d_out).uniform_(-bound, bound)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(th.empty(n_members, 1, d_out).uniform_(-bound, bound)))
        self.activation = activation()
        self.n_members = int(n_members)

    def forward(self, x: th.Tensor) -> th.Tensor:
        h = x if x.dim() == 3 else x.unsqueeze(0).expand(self.n_members, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = th.baddbmm(b, h, w)
            if i < last:
                h = self.activation(h)
        return h


class PriorEnsemble(nn.Module):
    """``K`` members ``f_k(x) + prior_scale · p_k(x)``, ``p_k`` fixed (see the module).

    Args:
        n_members: ``K`` (≥ 2: one member has no spread).
        in_dim: Input width.
        out_dim: Output width (the actions of a Q network, 1 for a critic of (s, a)).
        net_arch: Hidden widths of ``f_k`` and ``p_k``.
        prior_scale: Weight of the prior functions.

    Raises:
        ValueError: On fewer than two members or a negative ``prior_scale``.
    """

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        net_arch: Sequence[int],
        prior_scale: float,
    ) -> None:
        super().__init__()
        if int(n_members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {n_members}")
        if not (math.isfinite(prior_scale) and prior_scale >= 0):
            raise ValueError(f"prior_scale must be finite and >= 0, got {prior_scale}")
        self.trainable = EnsembleMLP(n_members, in_dim, out_dim, net_arch)
        self.prior = EnsembleMLP(n_members, in_dim, out_dim, net_arch)
        self.prior.requires_grad_(False)
        self.prior_scale = float(prior_scale)
        self.n_members = int(n_members)

    def forward(self, x: th.Tensor) -> th.Tensor:
        """Every member's output, shape ``(K, B, out_dim)``."""
        with th.no_grad():
            prior = self.prior(x)
        return self.trainable(x) + self.prior_scale * prior


def to_numpy_state(module: nn.Module) -> dict[str, np.ndarray]:
    """A module's ``state_dict`` as numpy arrays (plain data for ``save``)."""
    return {k: v.detach().cpu().numpy().copy() for k, v in module.state_dict().items()}


def from_numpy_state(module: nn.Module, state: dict[str, np.ndarray]) -> None:
    """Load what `to_numpy_state` returned."""
    module.load_state_dict({k: th.as_tensor(np.asarray(v)) for k, v in state.items()})
