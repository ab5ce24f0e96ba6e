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

**Shared torso, one pass.** By default (``shared_torso=True``) the members share one hidden
network and differ in their output layers, ``f_k(x) = W_k φ(x) + b_k`` (the heads of
Bootstrapped DQN, Osband, Blundell, Pritzel & Van Roy, NeurIPS 2016), and so do the priors, a
fixed random torso ψ with ``K`` random heads: the ensemble costs about two networks (one trained,
one fixed), not ``2K``, and all heads come out of one matrix product. ``shared_torso=False``
keeps ``K`` independent networks, evaluated at once as batched matrix products (weights of
shape ``(K, in, out)``).

**Centred priors, zero heads.** A member is ``f_k(x) + prior_scale · (p_k(x) - p̄(x))``, ``p̄``
the priors' mean, and the trained output layers start at zero: the ensemble's **mean** starts at
exactly 0 and never depends on the priors (`PriorEnsemble.mean` skips them), while the spread
(the members' std) is the priors' spread where there is no data. A level that learns a residual
on the level below therefore starts as the level below, whatever its random priors.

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
from typing import cast

import numpy as np
import torch as th
from torch import nn
from torch.nn import functional as F

__all__ = [
    "SIGMA_SUM_TH_RATIO",
    "SIGMA_TH_RATIO",
    "EnsembleMLP",
    "HeadEnsemble",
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
        zero_last: Start the output layer at zero (the members output 0 everywhere).
    """

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        net_arch: Sequence[int],
        activation: type[nn.Module] = nn.ReLU,
        zero_last: bool = False,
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
        if zero_last:
            with th.no_grad():
                self.weights[-1].zero_()
                self.biases[-1].zero_()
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


class HeadEnsemble(nn.Module):
    """``K`` heads on one shared MLP torso: ``(B, in)`` → ``(K, B, out)`` in one pass.

    The torso is ``torch.nn.Linear`` layers with the activation after each (none when
    ``net_arch`` is empty: the heads read the input); the heads are one ``Linear`` of width
    ``K · out``, initialised as ``torch.nn.Linear`` would be, or at zero.

    Args:
        n_members: ``K``.
        in_dim: Input width.
        out_dim: Output width of each head.
        net_arch: Hidden widths of the torso, e.g. ``(256, 256)``.
        activation: Activation between layers.
        zero_last: Start the heads at zero (every member outputs 0 everywhere).
    """

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        net_arch: Sequence[int],
        activation: type[nn.Module] = nn.ReLU,
        zero_last: bool = False,
    ) -> None:
        super().__init__()
        dims = [int(in_dim), *(int(h) for h in net_arch)]
        self.torso = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(dims))
        self.activation = activation()
        self.heads = nn.Linear(dims[-1], int(n_members) * int(out_dim))
        if zero_last:
            with th.no_grad():
                self.heads.weight.zero_()
                self.heads.bias.zero_()
        self.n_members, self.out_dim = int(n_members), int(out_dim)

    def features(self, x: th.Tensor) -> th.Tensor:
        """The torso's output, shape ``(B, net_arch[-1])`` (the layers' weights read directly:
        a module call per layer costs more than the product on one observation)."""
        h = x
        for layer in self.torso:
            linear = cast(nn.Linear, layer)
            h = self.activation(F.linear(h, linear.weight, linear.bias))
        return h

    def forward(self, x: th.Tensor) -> th.Tensor:
        out = F.linear(self.features(x), self.heads.weight, self.heads.bias)  # (B, K * out)
        return out.reshape(x.shape[0], self.n_members, self.out_dim).transpose(0, 1)

    def mean(self, x: th.Tensor) -> th.Tensor:
        """The heads' mean, shape ``(B, out)``: one head of averaged weights."""
        w = self.heads.weight.reshape(self.n_members, self.out_dim, -1).mean(dim=0)
        b = self.heads.bias.reshape(self.n_members, self.out_dim).mean(dim=0)
        return F.linear(self.features(x), w, b)


class PriorEnsemble(nn.Module):
    """``K`` members ``f_k(x) + prior_scale · p_k(x)``, ``p_k`` fixed (see the module).

    Args:
        n_members: ``K`` (≥ 2: one member has no spread).
        in_dim: Input width.
        out_dim: Output width (the actions of a Q network, 1 for a critic of (s, a)).
        net_arch: Hidden widths of ``f_k`` and ``p_k``.
        prior_scale: Weight of the prior functions.
        shared_torso: Heads on one torso (`HeadEnsemble`) rather than ``K`` networks
            (`EnsembleMLP`); see the module.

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
        shared_torso: bool = True,
    ) -> None:
        super().__init__()
        if int(n_members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {n_members}")
        if not (math.isfinite(prior_scale) and prior_scale >= 0):
            raise ValueError(f"prior_scale must be finite and >= 0, got {prior_scale}")
        cls: type[HeadEnsemble] | type[EnsembleMLP] = HeadEnsemble if shared_torso else EnsembleMLP
        self.trainable = cls(n_members, in_dim, out_dim, net_arch, zero_last=True)
        self.prior = cls(n_members, in_dim, out_dim, net_arch)
        self.prior.requires_grad_(False)
        self.prior_scale = float(prior_scale)
        self.n_members = int(n_members)

    def forward(self, x: th.Tensor) -> th.Tensor:
        """Every member's output, shape ``(K, B, out_dim)``: ``f_k + prior_scale (p_k - p̄)``."""
        own = self.trainable(x)
        if self.prior_scale == 0.0:
            return own
        with th.no_grad():
            prior = self.prior(x)
            prior = prior - prior.mean(dim=0, keepdim=True)
        return own + self.prior_scale * prior

    def mean(self, x: th.Tensor) -> th.Tensor:
        """The members' mean, shape ``(B, out_dim)`` (the centred priors add nothing to it)."""
        t = self.trainable
        return t.mean(x) if isinstance(t, HeadEnsemble) else t(x).mean(dim=0)


def to_numpy_state(module: nn.Module) -> dict[str, np.ndarray]:
    """A module's ``state_dict`` as numpy arrays (plain data for ``save``)."""
    return {k: v.detach().cpu().numpy().copy() for k, v in module.state_dict().items()}


def from_numpy_state(module: nn.Module, state: dict[str, np.ndarray]) -> None:
    """Load what `to_numpy_state` returned."""
    module.load_state_dict({k: th.as_tensor(np.asarray(v)) for k, v in state.items()})
