"""One level's Q function as a GP over (state, action), with batch retraining.

GPQ-MFRL (Algorithm 2 of Suryan, Gondhalekar & Tokekar, arXiv 1712.06489) learns
``Q̂_i(s, a)`` at every level ``i`` with a GP whose inputs are the observation followed by the
action. A discrete action is one scalar input, ``a · action_scale``, with its own length scale in
the kernel (the paper's last length scale). After every sample, *all* targets of the level are
recomputed, ``y_j = r_j + γ max_a Q̂_i(s'_j, a)`` (``y_j = r_j`` when ``s'_j`` is terminal), and
the posterior mean is refitted through the engine's ``set_targets``.

Reading ``Q̂(s'_j, a)`` for every sample ``j`` and action ``a`` is the expensive part. With the
exact GP it uses the product structure of the SE kernel: ``k((s, a), (s_i, a_i)) =
k_s(s, s_i) · k_a(a, a_i)``, so with the representer weights ``w`` of the engine
(``mean = c + K w``) all ``n × A`` values are ``c + M (w ⊙ K_a)`` where ``M = K_s(S', S)`` is an
``n × n`` matrix grown by one row and one column per sample: O(n²·A) per step and O(n²) memory.
(A registered query set over the ``n·A`` points would need O(n²·A) memory.) The sparse GP keeps
the ``(s'_j, a)`` points as a registered query set of the engine instead.
"""

from __future__ import annotations

import warnings
from collections.abc import Hashable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from mf_agents.gp import ExactGP, SEKernel
from mf_agents.gp.posterior import RowBuffer

__all__ = [
    "LowerLevelPrior",
    "ObservationKernels",
    "PriorMean",
    "QFunctionGP",
    "bootstrap_targets",
    "local_exact_std",
]

FloatArray = NDArray[np.float64]


def bootstrap_targets(
    rewards: Any, terminal: Any, next_values: FloatArray, gamma: float
) -> FloatArray:
    """Batch-retraining targets ``y_j = r_j + γ max_a Q̂(s'_j, a)`` (``y_j = r_j`` at terminals).

    The bootstrapped value is clipped to the range every return can take given the rewards seen,
    ``[min(r_min, 0) / (1 - γ), max(r_max, 0) / (1 - γ)]``. Without it the fixed-point iteration
    can diverge: a GP that nearly interpolates its targets extrapolates to ``s'`` with weights
    whose sum exceeds ``1/γ``, and every sweep multiplies the error (seen on LaserNav with the
    paper's kernel: ``V(s0)`` reached 1e24 within 1500 samples). Clipping to values no policy can
    exceed keeps the iteration bounded and changes nothing when the GP behaves.

    Args:
        rewards: ``r_j``, shape ``(n,)``.
        terminal: Whether ``s'_j`` ended the episode, shape ``(n,)``.
        next_values: ``Q̂(s'_j, a)``, shape ``(n, A)``.
        gamma: Discount γ.
    """
    r = np.asarray(rewards, dtype=np.float64)
    if not r.size:
        return r
    lo = min(float(r.min()), 0.0) / (1.0 - gamma)
    hi = max(float(r.max()), 0.0) / (1.0 - gamma)
    best = np.clip(np.asarray(next_values).max(axis=1), lo, hi)
    return r + gamma * best * ~np.asarray(terminal, dtype=bool)


def local_exact_std(
    kernel: SEKernel,
    X: FloatArray,
    queries: FloatArray,
    m: int,
    chunk: int = 256,
    scaled: tuple[FloatArray, FloatArray] | None = None,
    shared_obs: bool = False,
    groups: list[NDArray[np.intp]] | None = None,
) -> FloatArray:
    """The exact GP's posterior std at each query given only its ``m`` nearest samples (nearest
    in the kernel's metric), shape ``(q,)``.

    Conditioning on more data never raises a GP's posterior variance, so this is an upper bound
    on the std of the exact GP over all of ``X``, and close to it when the samples beyond the
    ``m`` nearest barely correlate with the query. O(n·d) to find the neighbours and O(m³) per
    query, whatever ``n``.

    Args:
        kernel: The SE kernel (its output scale and noise included).
        X: The samples' inputs, ``(n, d)``.
        queries: ``(q, d)``.
        m: Neighbours per query (all samples when ``n <= m``).
        chunk: Queries handled at once (bounds the ``(chunk, m, d)`` temporaries).
        scaled: ``(X / lengthscales, row sums of its squares)`` when the caller keeps them
            (`QFunctionGP` does, one row per sample), so a query costs no O(n·d) rescaling.
        shared_obs: The queries differ only in their last input (the action at one
            observation, as in `QFunctionGP.predict_all`): the squared distances are then one
            O(n·d) product for the observation plus O(q·n) for the action, not O(q·n·d)
            (the same up to rounding).
        groups: With ``shared_obs``: the sample indices of each distinct last input (each
            action). Within a group the action term is one constant, so the ``m`` nearest of
            every query lie among the ``m`` nearest of each group by the observation alone:
            one O(n) selection instead of one per query.
    """
    Q = np.asarray(queries, dtype=np.float64)
    n = len(X)
    if n == 0:
        return np.full(len(Q), np.sqrt(kernel.outputscale))
    ls = kernel.lengthscales(X.shape[1])
    if scaled is None:
        Z = X / ls
        z2 = (Z * Z).sum(1)
    else:
        Z, z2 = scaled
    m = min(int(m), n)
    out = np.empty(len(Q))
    d2_obs = None
    if shared_obs and len(Q):
        zo = np.append(Q[0, :-1] / ls[:-1], 0.0)  # the whole rows of Z: a contiguous product
        d2_obs = zo @ zo + (z2 - Z[:, -1] ** 2) - 2.0 * (Z @ zo)  # (n,)
    cand: NDArray[np.intp] | None = None
    if d2_obs is not None and groups is not None and m < n:
        picks = [
            g if len(g) <= m else g[np.argpartition(d2_obs[g], m - 1)[:m]] for g in groups if len(g)
        ]
        cand = np.concatenate(picks)
    for start in range(0, len(Q), chunk):
        Zq = Q[start : start + chunk] / ls
        if cand is not None:
            assert d2_obs is not None
            d2c = d2_obs[cand][None, :] + (Zq[:, -1:] - Z[cand, -1][None, :]) ** 2
            part = np.argpartition(d2c, m - 1, axis=1)[:, :m]
            idx = cand[part]
            near = np.take_along_axis(d2c, part, 1)
        else:
            if d2_obs is not None:
                d2 = d2_obs[None, :] + (Zq[:, -1:] - Z[None, :, -1]) ** 2
            else:
                d2 = (Zq * Zq).sum(1)[:, None] + z2[None, :] - 2.0 * Zq @ Z.T
            if m < n:
                idx = np.argpartition(d2, m - 1, axis=1)[:, :m]
            else:
                idx = np.tile(np.arange(n), (len(Zq), 1))
            near = np.take_along_axis(d2, idx, 1)
        Zn = Z[idx]  # (c, m, d)
        sq = z2[idx]
        D2 = sq[:, :, None] + sq[:, None, :] - 2.0 * (Zn @ Zn.transpose(0, 2, 1))
        K = kernel.outputscale * np.exp(-0.5 * np.maximum(D2, 0.0))
        K += kernel.noise * np.eye(m)[None]
        kx = kernel.outputscale * np.exp(-0.5 * np.maximum(near, 0.0))
        v = np.linalg.solve(np.linalg.cholesky(K), kx[:, :, None])[:, :, 0]  # L⁻¹ k_x
        out[start : start + chunk] = kernel.outputscale - (v * v).sum(1)
    return np.sqrt(np.maximum(out, 0.0))


class ObservationKernels:
    """Observations ``S (k, d)`` and, for each sparse Q function that reads its mean at them,
    ``K_s(S, Z_s)``: the observation part of the SE kernel between ``S`` and that GP's inducing
    observations, kept up to date lazily.

    A new observation adds one row per GP (O(u·d)); a new inducing point one column (O(k·d));
    only new hyperparameters or a re-chosen inducing set recompute a block (O(k·u·d)). The mean
    of every action at every row is then ``c + K_s(S, Z_s) (α ⊙ K_a)``: O(k·u·A), with no
    ``(k·A) × u`` query cache and no O(u²) solve per point (see `QFunctionGP`'s ``factored``).

    Args:
        obs_dim: ``d``.
    """

    def __init__(self, obs_dim: int) -> None:
        self.obs_dim = int(obs_dim)
        self._S = np.zeros((0, self.obs_dim))
        self.k = 0
        # id(q) -> [q.gp, kernel key, inducing index done (u0,), rows done, block (kcap, ucap)]
        self._blocks: dict[int, list[Any]] = {}

    @property
    def S(self) -> FloatArray:
        """The observations, ``(k, d)`` (a view)."""
        return self._S[: self.k]

    def append(self, S_new: Any) -> None:
        """Add observations ``(j, d)`` (their rows of every block follow at the next read)."""
        S_new = np.asarray(S_new, dtype=np.float64).reshape(-1, self.obs_dim)
        j = len(S_new)
        if self.k + j > len(self._S):
            grown = np.zeros((max(self.k + j, int(len(self._S) * 1.5) + 64), self.obs_dim))
            grown[: self.k] = self._S[: self.k]
            self._S = grown
        self._S[self.k : self.k + j] = S_new
        self.k += j

    def memory_bytes(self) -> int:
        """Bytes held by the observations and the blocks."""
        return int(self._S.nbytes + sum(e[4].nbytes for e in self._blocks.values()))

    def block(self, q: QFunctionGP) -> FloatArray:
        """``K_s(S, Z)`` for the sparse Q function ``q``'s current inducing points, ``(k, u)``
        (a view, valid until the next call)."""
        gp, k = q.gp, self.k
        u = int(gp.num_inducing)
        zidx = gp._zidx[:u]
        k_s, _ = q._split_kernel()
        key = (k_s.lengthscales(self.obs_dim).tobytes(), k_s.outputscale)
        entry = self._blocks.get(id(q))
        fresh = (
            entry is None
            or entry[0] is not gp
            or entry[1] != key
            or len(entry[2]) > u
            or not np.array_equal(entry[2], zidx[: len(entry[2])])
        )
        if entry is None or fresh:
            entry = [gp, key, np.zeros(0, dtype=np.intp), 0, np.zeros((0, 0))]
            self._blocks[id(q)] = entry
        _, _, done, rows, K = entry
        u0 = len(done)
        if K.shape[0] < k or K.shape[1] < u:
            # each side grows (×1.25) only when it is short: growing both whenever either was
            # short compounded the spare columns (179 for 30 inducing points after 600 samples
            # in tests/agents/test_qmodel_memory.py's chain)
            kcap = K.shape[0] if K.shape[0] >= k else max(k, int(K.shape[0] * 1.25) + 64)
            ucap = K.shape[1] if K.shape[1] >= u else max(u, int(K.shape[1] * 1.25) + 16)
            grown = np.zeros((kcap, ucap))
            grown[:rows, :u0] = K[:rows, :u0]
            K = entry[4] = grown
        Zs = gp._X[zidx, : self.obs_dim]
        for s in range(0, rows, _ROWS):  # new inducing points: new columns of the old rows
            e = min(rows, s + _ROWS)
            if u > u0:
                K[s:e, u0:u] = k_s(self._S[s:e], Zs[u0:])
        for s in range(rows, k, _ROWS):  # new observations: whole rows
            e = min(k, s + _ROWS)
            K[s:e, :u] = k_s(self._S[s:e], Zs)
        entry[2], entry[3] = zidx.copy(), k
        return np.asarray(K[:k, :u])


#: Rows per block when `ObservationKernels` fills a block (bounds the temporaries).
_ROWS = 4096


class PriorMean(Protocol):
    """A prior mean of ``Q̂`` that changes over time (e.g. the level below's estimate)."""

    def values(self, obs: FloatArray) -> FloatArray:
        """The prior mean of every action at each observation: ``(k, d)`` → ``(k, A)``."""

    def version(self) -> Hashable:
        """Changes whenever `values` may have changed."""


class LowerLevelPrior:
    """``Q̂_{i-1}(s, a) + β_i``: the level below's posterior mean plus the bonus, as the prior
    mean of level ``i``'s Q function.

    Args:
        below: The level below's Q function.
        beta: β_i.
    """

    def __init__(self, below: QFunctionGP, beta: float) -> None:
        self.below = below
        self.beta = float(beta)

    def values(self, obs: FloatArray) -> FloatArray:
        return self.below.mean_all(obs) + self.beta

    def values_at(self, rows: ObservationKernels) -> FloatArray:
        """`values` at the rows of ``rows``, ``(k, A)``, through their cached kernel blocks
        when the level below is a factored sparse Q function (else as `values`)."""
        return self.below.mean_all(rows.S, rows=rows) + self.beta

    def version(self) -> Hashable:
        return self.below.revision


class QFunctionGP:
    """``Q̂(s, a)`` of one level: a GP over ``(s, a)`` and the level's transitions.

    With a ``prior`` (GPQ-MFRL above the lowest level: the level below's estimate plus β) the
    GP models ``Q̂ - prior`` with mean zero, so a pair without data of its own takes the prior's
    value, in the posterior mean and in the bootstrapped targets alike. When the prior has
    changed (the level below learned), the next query or sample recomputes the stored prior
    values and retrains every target (`sync_prior`), so the level always agrees with the one
    below: O(n·A) predictions of the level below and one retraining sweep, once per change.

    Args:
        obs_dim: Length ``d`` of a (flat) observation.
        n_actions: Number of discrete actions ``A``.
        kernel: SE kernel over the ``d + 1`` inputs (observation, then action).
        q_init: Constant prior mean of ``Q̂`` (optimistic: unvisited pairs look good).
        gamma: Discount γ of the targets.
        action_scale: The action input is ``a · action_scale``.
        inducing_fraction: ``None`` for an exact GP; else a [`SparseGP`][mf_agents.gp.SparseGP]
            keeping this fraction of the data as inducing points.
        refresh_every: Sparse GP only: samples between two refits of the hyperparameters
            when ``fit_every`` is set (the inducing set grows with the data on its own).
        fit_every: Exact GP: refit the hyperparameters on the current data every so many
            samples; sparse GP: refit them at every refresh of the inducing points. ``None``
            keeps them fixed.
        prior: A [`PriorMean`][mf_agents.model_free.qmodel.PriorMean] in place of the constant
            ``q_init`` (which is then unused).
        local_std: Sparse GP: the std `predict_all` reports (what decides whether a pair is
            known) is the exact GP's given the ``local_std`` nearest samples
            (`local_exact_std`), not the sparse GP's, whose std at a sample that is not an
            inducing point keeps what the inducing set cannot represent (in 181 dimensions
            nearly all of the prior). ``None``: the sparse GP's own std. The mean is the
            sparse GP's either way.
        max_inducing: Sparse GP: a hard cap on its inducing points (``None``: the fraction
            alone). In 181 inputs no sample is ever covered, so ``u`` is the fraction of ``n``
            and every step's cost grows with ``n·u``; a cap bounds it for long runs.
        retrain_every: Sweep all targets every so many samples (1: after every sample, the
            paper's batch retraining). Between sweeps a new sample joins with its own target
            bootstrapped from the current posterior and the old targets stay as they are
            (incremental retraining); a prior change or a new kernel still sweeps at once.
        factored: Sparse GP: read the mean at the next observations (and, above the lowest
            level, the prior at the level's own observations) through the SE kernel's product
            structure, ``c + K_s(S', Z_s) (α ⊙ K_a)`` with blocks kept by
            [`ObservationKernels`][mf_agents.model_free.qmodel.ObservationKernels], as the exact
            GP does: O(n·u·A) per sweep and O(n·u) memory instead of a query set over all
            ``n·A`` pairs (O(n·A·u) memory, O(n·A·u) per sample for its variance terms, and an
            O(n·A·u²) rebuild of the prior whenever the level below learns); with
            ``local_std``, `predict_all` finds the neighbours of all ``A`` actions with one
            O(n·d) product (``shared_obs`` of `local_exact_std`). The same values up to
            rounding; ``False`` keeps the query set.

    Raises:
        ValueError: On ``retrain_every < 1``, or ``max_inducing`` / ``factored`` with an exact
            GP (``max_inducing < 1`` is refused by ``SparseGP``).

    Example:
        >>> q = QFunctionGP(1, 2, SEKernel([1.0, 0.5], 100.0, 1.0), q_init=0.0, gamma=0.9)
        >>> q.add(np.array([0.0]), 1, 1.0, np.array([1.0]), terminated=True)
        >>> mean, std = q.predict_all(np.array([0.0]))
        >>> mean.shape, bool(mean[1] > mean[0])
        ((2,), True)
    """

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        kernel: SEKernel,
        q_init: float,
        gamma: float,
        action_scale: float = 1.0,
        inducing_fraction: float | None = None,
        refresh_every: int = 10,
        fit_every: int | None = None,
        prior: PriorMean | None = None,
        local_std: int | None = None,
        max_inducing: int | None = None,
        retrain_every: int = 1,
        factored: bool = False,
    ) -> None:
        if isinstance(retrain_every, bool) or int(retrain_every) != retrain_every:
            raise ValueError(f"retrain_every must be an integer >= 1, got {retrain_every!r}")
        if int(retrain_every) < 1:
            raise ValueError(f"retrain_every must be an integer >= 1, got {retrain_every!r}")
        if inducing_fraction is None and (max_inducing is not None or factored):
            raise ValueError(
                "max_inducing and factored apply to sparse GPs: set inducing_fraction too"
            )
        self.retrain_every = int(retrain_every)
        self.max_inducing = max_inducing
        self.factored = bool(factored)
        self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
        self.local_std = None if local_std is None else int(local_std)
        self.q_init, self.gamma = float(q_init), float(gamma)
        self.prior = prior
        # the GP's constant mean: q_init, or 0 when it models the residual from a prior
        self._base = 0.0 if prior is not None else self.q_init
        self._prior_version: Hashable = None  # the prior the stored values were computed with
        self._seen_version: Hashable = None  # the last prior version counted as a change
        self._pending = 0  # samples and prior changes since the last sweep (retrain_every)
        self._px = RowBuffer()  # prior at the data's (s_j, a_j): `_prior_x`
        self._pn = RowBuffer((int(n_actions),))  # prior at (s'_j, ·): `_prior_next`
        self.action_scale = float(action_scale)
        self.inducing_fraction = inducing_fraction
        self.refresh_every = int(refresh_every)
        self.fit_every = fit_every
        self.gp: Any = self._make_gp(kernel)
        self._qid = -1
        if not self.exact and not self.factored:
            self._qid = self.gp.register_queries(np.zeros((0, self.input_dim)))
        # factored: the level's observations and next observations, with kernel blocks
        self._rows = ObservationKernels(self.obs_dim)
        self._next_rows = ObservationKernels(self.obs_dim)
        # local_std: (X / lengthscales, squared norms, rows done, length scales' bytes)
        self._scaled: tuple[FloatArray, FloatArray, int, bytes] = (
            np.zeros((0, self.input_dim)),
            np.zeros(0),
            0,
            b"",
        )
        # factored local std: sample indices per action (n_actions, cap), counts, rows done
        self._groups: tuple[NDArray[np.intp], list[int], int] = (
            np.zeros((self.n_actions, 0), np.intp),
            [0] * self.n_actions,
            0,
        )
        self._split: tuple[SEKernel, SEKernel, float] | None = None  # (kernel, k_s, l_a)
        # factored: (the sparse GP's coefficients, the GP, `_factored_weights`)
        self._fweights: tuple[Any, Any, tuple[float, FloatArray, FloatArray]] | None = None
        # factored: (`_factored_weights`' tuple, {observations' bytes: mean}): `_obs_mean`
        self._obs_means: tuple[Any, dict[bytes, FloatArray]] = (None, {})
        self._rewards = RowBuffer()
        self._terminal = RowBuffer((), bool)
        self._next_obs = RowBuffer((self.obs_dim,))
        # (the rewards buffer, rows seen, min(r_min, 0), max(r_max, 0)): `_reward_bounds`
        self._rbounds: tuple[Any, int, float, float] = (None, 0, 0.0, 0.0)
        self._M = np.zeros((0, 0))  # exact GP: k_s(s'_j, s_i), grown geometrically
        self._kernels_set = 0  # counts set_kernel calls, so `revision` changes with the kernel

    @property
    def _prior_x(self) -> FloatArray:
        """The prior at the data's ``(s_j, a_j)``, ``(n,)`` (a view)."""
        return self._px.view()

    @_prior_x.setter
    def _prior_x(self, values: FloatArray) -> None:
        self._px.replace(values)

    @property
    def _prior_next(self) -> FloatArray:
        """The prior at every ``(s'_j, a)``, ``(n, A)`` (a view)."""
        return self._pn.view()

    @_prior_next.setter
    def _prior_next(self, values: FloatArray) -> None:
        self._pn.replace(values)

    def _reward_bounds(self) -> tuple[float, float]:
        """``(min(r_min, 0), max(r_max, 0))`` over every reward seen, kept up to date row by
        row (not an O(n) pass per sample)."""
        buf, done, lo, hi = self._rbounds
        if buf is not self._rewards or done > len(self._rewards):
            buf, done, lo, hi = self._rewards, 0, 0.0, 0.0
        if done < len(buf):
            new = buf[done:]
            lo, hi = min(lo, float(new.min())), max(hi, float(new.max()))
        self._rbounds = (buf, len(buf), lo, hi)
        return lo, hi

    @property
    def exact(self) -> bool:
        """Whether the GP is exact (not sparse)."""
        return self.inducing_fraction is None

    @property
    def input_dim(self) -> int:
        """``d + 1``: the observation and the action."""
        return self.obs_dim + 1

    @property
    def n(self) -> int:
        """Transitions absorbed."""
        return len(self._rewards)

    @property
    def kernel(self) -> SEKernel:
        """The GP's current kernel."""
        kernel: SEKernel = self.gp.kernel
        return kernel

    @property
    def observations(self) -> FloatArray:
        """The observations of the level's transitions, ``(n, d)`` (a view)."""
        return np.asarray(self.gp.X[: self.n, : self.obs_dim])

    @property
    def values_unknown_by_prior(self) -> bool:
        """``False``: the targets use the posterior mean at every next pair
        ([`PriorValuedQFunction`][mf_agents.model_free.q_functions.PriorValuedQFunction])."""
        return False

    def memory_report(self) -> dict[str, int]:
        """Bytes of the arrays this level holds, by part (allocated capacity): ``gp`` (the GP's
        data, factors and query caches), ``blocks`` (the factored means' observations and
        kernel blocks), ``scaled`` (the local std's scaled inputs and action groups),
        ``prior`` (the prior's values at the data) and ``transitions`` (rewards, terminal
        flags, next observations)."""
        gp = self.gp.memory_bytes()
        return {
            "gp": int(gp) + int(self._M.nbytes),
            "blocks": self._rows.memory_bytes() + self._next_rows.memory_bytes(),
            "scaled": int(self._scaled[0].nbytes + self._scaled[1].nbytes + self._groups[0].nbytes),
            "prior": self._px.nbytes + self._pn.nbytes,
            "transitions": self._rewards.nbytes + self._terminal.nbytes + self._next_obs.nbytes,
        }

    def _make_gp(self, kernel: SEKernel) -> Any:
        if self.inducing_fraction is None:
            return ExactGP(self.input_dim, 1, kernel=kernel, mean=self._base, fit_every=None)
        from mf_agents.gp import SparseGP

        return SparseGP(
            self.input_dim,
            1,
            kernel=kernel,
            mean=self._base,
            inducing_fraction=self.inducing_fraction,
            refresh_every=self.refresh_every,
            refit_on_refresh=self.fit_every is not None,
            max_inducing=self.max_inducing,
        )

    def inputs(self, obs: Any) -> FloatArray:
        """The ``A`` GP inputs ``(s, a)`` for every action at one observation, ``(A, d + 1)``."""
        s = np.asarray(obs, dtype=np.float64).reshape(-1)
        acts = np.arange(self.n_actions, dtype=np.float64) * self.action_scale
        return np.column_stack([np.repeat(s[None], self.n_actions, axis=0), acts])

    @property
    def revision(self) -> Hashable:
        """Changes whenever the posterior may have: a sample absorbed, a new kernel, or the
        prior changed."""
        version = None if self.prior is None else self.prior.version()
        return (self.n, self._kernels_set, version)

    def _prior_at(self, obs: FloatArray) -> FloatArray:
        """The prior mean at observations ``(k, d)``, shape ``(k, A)`` (zeros without prior:
        the GP's constant mean carries ``q_init`` then)."""
        if self.prior is None:
            return np.zeros((len(obs), self.n_actions))
        return np.asarray(self.prior.values(obs), dtype=np.float64).reshape(len(obs), -1)

    def sync_prior(self, retrain: bool = True) -> None:
        """Recompute the stored prior values and retrain when the prior has changed
        (``retrain=False``: the targets already agree with it, as after a load).

        With ``retrain_every = k > 1`` a change of the prior counts as one pending change, as a
        sample does, and the level resynchronises (prior values and a sweep) once ``k`` are
        pending; until then its targets keep the prior they were computed with, while queries
        add the current prior (`predict_all`, `mean_all`).
        """
        if self.prior is None:
            return
        version = self.prior.version()
        if version == self._prior_version:
            return
        if retrain and self.retrain_every > 1 and self._prior_version is not None:
            if version != self._seen_version:
                self._seen_version = version
                self._pending += 1
            if self._pending < self.retrain_every:
                return
        self._refresh_prior(version, retrain)

    def _refresh_prior(self, version: Hashable, retrain: bool) -> None:
        """Recompute the prior at the level's data and next observations (and sweep)."""
        self._prior_version = self._seen_version = version
        n = self.n
        if n:
            data = self.gp.X if self.exact else self.gp._X  # (SparseGP.X copies all of it)
            acts = np.asarray(data[:n, self.obs_dim] / self.action_scale).round()
            if self.factored and hasattr(self.prior, "values_at"):
                self._prior_x = self._prior_rows(self._rows)[np.arange(n), acts.astype(np.int64)]
                self._prior_next = self._prior_rows(self._next_rows)
            else:
                S = data[:n, : self.obs_dim]
                self._prior_x = self._prior_at(S)[np.arange(n), acts.astype(np.int64)]
                S2 = np.asarray(self._next_obs, dtype=np.float64).reshape(n, self.obs_dim)
                self._prior_next = self._prior_at(S2)
            if retrain:
                self.retarget()

    def _prior_rows(self, rows: ObservationKernels) -> FloatArray:
        """The prior at every row of ``rows``, ``(k, A)``, through its cached blocks."""
        values = self.prior.values_at(rows)  # type: ignore[union-attr]
        return np.asarray(values, dtype=np.float64).reshape(rows.k, self.n_actions)

    def predict_all(self, obs: Any) -> tuple[FloatArray, FloatArray]:
        """Posterior mean ``Q̂(s, ·)`` and std of every action at ``obs``, each ``(A,)``.

        With a prior that changed since the level last looked, the level retrains first
        (`sync_prior`), so its values always agree with the level below.
        """
        self.sync_prior()
        X = self.inputs(obs)
        s = np.asarray(obs, dtype=np.float64).reshape(1, -1)
        if self.factored and self.local_std is not None:  # the sparse GP's std is unused
            return self.mean_all(s)[0], self._std(X, None, shared=True)
        mean, std = self.gp.predict(X)
        return np.asarray(mean)[:, 0] + self._prior_at(s)[0], self._std(X, std, shared=True)

    def _std(self, X: FloatArray, std: Any, shared: bool = False) -> FloatArray:
        """The std that says whether a pair is known: the GP's, or for a sparse GP with
        ``local_std`` the exact GP's on that many nearest samples (`local_exact_std`)."""
        if self.exact or self.local_std is None:
            return np.asarray(std)
        n = self.n
        return local_exact_std(
            self.kernel,
            self.gp._X[:n],
            X,
            self.local_std,
            scaled=self._scaled_data(),
            shared_obs=shared and self.factored,
            groups=self._action_groups() if shared and self.factored else None,
        )

    def _action_groups(self) -> list[NDArray[np.intp]]:
        """The sample indices of each action (views), grown by a row per sample."""
        n = self.n
        idx, counts, done = self._groups
        if done > n:
            idx, counts, done = np.zeros((self.n_actions, 0), np.intp), [0] * self.n_actions, 0
        if done < n:
            acts = np.rint(self.gp._X[done:n, self.obs_dim] / self.action_scale).astype(np.intp)
            need = max(counts[a] + int((acts == a).sum()) for a in range(self.n_actions))
            if need > idx.shape[1]:
                grown = np.zeros((self.n_actions, max(need, int(idx.shape[1] * 1.5) + 64)), np.intp)
                grown[:, : idx.shape[1]] = idx
                idx = grown
            for j, a in enumerate(acts.tolist(), start=done):
                idx[a, counts[a]] = j
                counts[a] += 1
        self._groups = (idx, counts, n)
        return [idx[a, : counts[a]] for a in range(self.n_actions)]

    def _scaled_data(self) -> tuple[FloatArray, FloatArray]:
        """The sparse GP's inputs over its length scales and their squared norms, ``(n, d+1)``
        and ``(n,)``, grown by a row per sample (recomputed when the kernel changes)."""
        n = self.n
        ls = self.kernel.lengthscales(self.input_dim)
        key = ls.tobytes()
        Z, z2, done, cached = self._scaled
        if cached != key or done > n:
            done = 0
        if len(Z) < n:
            grown = np.zeros((max(n, int(len(Z) * 1.5) + 64), self.input_dim))
            grown[:done] = Z[:done]
            z2_grown = np.zeros(len(grown))
            z2_grown[:done] = z2[:done]
            Z, z2 = grown, z2_grown
        if done < n:
            Z[done:n] = self.gp._X[done:n] / ls
            z2[done:n] = (Z[done:n] * Z[done:n]).sum(1)
        self._scaled = (Z, z2, n, key)
        return Z[:n], z2[:n]

    def predict_many(self, obs: Any) -> tuple[FloatArray, FloatArray]:
        """`predict_all` at many observations ``(k, d)`` in one GP call: mean and std, each
        ``(k, A)``."""
        self.sync_prior()
        S = np.asarray(obs, dtype=np.float64).reshape(-1, self.obs_dim)
        X = np.concatenate([self.inputs(s) for s in S])
        mean, std = self.gp.predict(X)
        shape = (len(S), self.n_actions)
        return np.asarray(mean)[:, 0].reshape(shape) + self._prior_at(S), self._std(X, std).reshape(
            shape
        )

    def mean_all(self, obs: Any, rows: ObservationKernels | None = None) -> FloatArray:
        """Posterior mean ``Q̂(s, ·)`` at many observations ``(k, d)``, shape ``(k, A)``,
        without the variances (the exact GP reads it off its weights; with a prior, after
        `sync_prior`, as in `predict_all`).

        Args:
            obs: The observations.
            rows: ``obs`` as an `ObservationKernels` (``rows.S`` is ``obs``): a factored sparse
                GP then reads ``K_s(obs, Z)`` from its cached block, as does its prior.
        """
        self.sync_prior()
        S = np.asarray(obs, dtype=np.float64).reshape(-1, self.obs_dim)
        if rows is not None and self.factored and hasattr(self.prior, "values_at"):
            prior = self._prior_rows(rows)
        else:
            prior = self._prior_at(S)
        n = self.n
        if not n:
            return self._base + prior
        if self.factored:
            if rows is not None:
                return self._factored_mean(rows.block(self)) + prior
            return self._obs_mean(S) + prior
        if not self.exact:
            X = np.concatenate([self.inputs(s) for s in S])
            mean, _ = self.gp.predict(X)
            return np.asarray(mean)[:, 0].reshape(len(S), self.n_actions) + prior
        k_s, _ = self._split_kernel()
        return self._base + prior + k_s(S, self.gp.X[:n, : self.obs_dim]) @ self._action_weights()

    def add(self, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool) -> None:
        """Absorb one transition and retrain every target of the level (batch retraining)."""
        self.sync_prior()
        x = self.inputs(obs)[int(action)]
        s_next = np.asarray(next_obs, dtype=np.float64).reshape(-1)
        self._append_prior(x[None, : self.obs_dim], np.array([int(action)]), s_next[None])
        self.gp.add(x, float(reward))
        self._rewards.append(float(reward))
        self._terminal.append(bool(terminated))
        self._next_obs.append(s_next)
        self._extend_next_states(1)
        exact = self.exact
        refit = exact and self.fit_every is not None and self.n % self.fit_every == 0
        if refit:
            try:
                self.gp.fit_hyperparameters()
            except Exception as exc:  # botorch's ModelFittingError, a Cholesky failure
                warnings.warn(f"refitting the Q kernel failed ({exc}); kept it", stacklevel=2)
            self._rebuild_next_states()
        self._pending += 1
        if refit or self._pending >= self.retrain_every:
            if self.prior is not None and self.prior.version() != self._prior_version:
                self._refresh_prior(self.prior.version(), retrain=False)
            self.retarget()
        else:
            self._retarget_last(1)

    def _retarget_last(self, k: int) -> None:
        """Incremental retraining: the last ``k`` samples' targets bootstrapped from the current
        posterior (clipped as in `bootstrap_targets`, over every reward seen), the others kept;
        O(k·u·A) to read the values, plus the engine's `set_targets`."""
        n = self.n
        S2 = np.asarray(self._next_obs[n - k :], dtype=np.float64).reshape(k, self.obs_dim)
        values = self.mean_all(S2)
        r_lo, r_hi = self._reward_bounds()
        lo, hi = r_lo / (1.0 - self.gamma), r_hi / (1.0 - self.gamma)
        best = np.clip(values.max(axis=1), lo, hi)
        y = self._rewards[n - k :] + self.gamma * best * ~self._terminal[n - k :]
        if self.prior is not None:
            y = y - self._prior_x[n - k : n]
        if self.exact:
            Y = np.asarray(self.gp.Y)[:, 0]
            Y[n - k :] = y
            self.gp.set_targets(Y)
        else:
            self.gp.update_targets(np.arange(n - k, n), y)

    def add_batch(
        self,
        obs: Any,
        actions: Any,
        rewards: Any,
        next_obs: Any,
        terminated: Any,
    ) -> None:
        """Absorb ``k`` transitions at once (shapes ``(k, d)``, ``(k,)``, ``(k,)``, ``(k, d)``,
        ``(k,)``), then retrain once: one block update instead of ``k``."""
        S = np.asarray(obs, dtype=np.float64).reshape(-1, self.obs_dim)
        acts = np.asarray(actions, dtype=np.int64).reshape(-1)
        S2 = np.asarray(next_obs, dtype=np.float64).reshape(-1, self.obs_dim)
        r = np.asarray(rewards, dtype=np.float64).reshape(-1)
        X = np.column_stack([S, acts * self.action_scale])
        self.sync_prior()
        self._append_prior(S, acts, S2)
        self.gp.add(X, r)
        self._rewards.extend(r)
        self._terminal.extend(np.asarray(terminated, dtype=bool).reshape(-1))
        self._next_obs.extend(S2)
        self._extend_next_states(len(S2))
        self.retarget()  # a batch (a load, a warm start) always sweeps

    def _append_prior(self, S: FloatArray, acts: Any, S2: FloatArray) -> None:
        if self.prior is None:
            return
        px = self._prior_at(S)[np.arange(len(S)), np.asarray(acts, dtype=np.int64)]
        self._px.extend(px)
        self._pn.extend(self._prior_at(S2))

    # ------------------------------------------------------------------ next-state values
    def _split_kernel(self) -> tuple[SEKernel, float]:
        """The observation part of the kernel (with the output scale) and the action length."""
        kernel = self.kernel
        cached = self._split
        if cached is not None and cached[0] is kernel:
            return cached[1], cached[2]
        ls = kernel.lengthscales(self.input_dim)
        k_s = SEKernel(ls[: self.obs_dim], kernel.outputscale, kernel.noise)
        self._split = (kernel, k_s, float(ls[-1]))
        return k_s, float(ls[-1])

    def _extend_next_states(self, k: int) -> None:
        """Grow ``M = k_s(S', S)`` by the last ``k`` samples (exact GP) or the query set."""
        n = self.n
        S2_new = np.asarray(self._next_obs[n - k :], dtype=np.float64).reshape(k, self.obs_dim)
        if self.factored:
            self._rows.append(self.gp._X[n - k : n, : self.obs_dim])
            self._next_rows.append(S2_new)
            return
        if not self.exact:
            self.gp.extend_queries(self._qid, np.concatenate([self.inputs(s) for s in S2_new]))
            return
        if self._M.shape[0] < n:
            cap = max(n, int(self._M.shape[0] * 1.5) + 64)
            grown = np.zeros((cap, cap))
            grown[: n - k, : n - k] = self._M[: n - k, : n - k]
            self._M = grown
        k_s, _ = self._split_kernel()
        S = self.gp.X[:n, : self.obs_dim]
        S2 = np.asarray(self._next_obs, dtype=np.float64).reshape(n, self.obs_dim)
        self._M[n - k : n, :n] = k_s(S2_new, S)
        self._M[: n - k, n - k : n] = k_s(S2[: n - k], S[n - k :])

    def _rebuild_next_states(self) -> None:
        """Recompute ``M`` from scratch (after new hyperparameters or a load)."""
        n = self.n
        self._M = np.zeros((n, n))
        if n and self.exact:
            k_s, _ = self._split_kernel()
            S = self.gp.X[:n, : self.obs_dim]
            S2 = np.asarray(self._next_obs, dtype=np.float64).reshape(n, self.obs_dim)
            self._M[:, :] = k_s(S2, S)

    def next_values(self) -> FloatArray:
        """``Q̂(s'_j, a)`` for every sample ``j`` and action ``a``, shape ``(n, A)``."""
        n = self.n
        prior = self._prior_next[:n] if self.prior is not None else 0.0
        if self.factored:
            return self._factored_mean(self._next_rows.block(self)) + prior
        if not self.exact:
            mean, _ = self.gp.predict_registered(self._qid)
            return np.asarray(mean)[:, 0].reshape(n, self.n_actions) + prior
        return self._base + prior + self._M[:n, :n] @ self._action_weights()

    def _obs_mean(self, S: FloatArray) -> FloatArray:
        """The factored mean (no prior) at observations ``S (k, d)``, kept for a few ``S``
        until the sparse GP's coefficients change: in one step chooseAction, the levels
        above (through their prior) and the new sample's own target read it at the same
        observation several times."""
        weights = self._factored_weights()
        cached, means = self._obs_means
        if cached is not weights:
            means = {}
            self._obs_means = (weights, means)
        key = S.tobytes()
        mean = means.get(key)
        if mean is None:
            k_s, _ = self._split_kernel()
            mean = self._factored_mean(k_s(S, weights[2]))
            if len(S) <= 2:
                if len(means) >= 8:
                    means.clear()
                means[key] = mean
        return mean

    def _factored_mean(self, K_s: FloatArray) -> FloatArray:
        """The sparse GP's mean ``c + K_s (α ⊙ K_a)`` (no prior) at the observations whose
        kernel block against the inducing observations is ``K_s (k, u)``, shape ``(k, A)``."""
        c0, W, _ = self._factored_weights()
        if not len(W):
            return np.full((len(K_s), self.n_actions), c0)
        return np.asarray(c0 + K_s @ W)

    def _factored_weights(self) -> tuple[float, FloatArray, FloatArray]:
        """``(c, α ⊙ K_a (u, A), Z_s (u, d))``: the factored mean's constant, weights and the
        inducing observations, kept until the sparse GP's coefficients change."""
        coef = self.gp.mean_coefficients()
        cached = self._fweights
        if cached is not None and cached[0] is coef and cached[1] is self.gp:
            return cached[2]
        c, alpha = coef
        u = len(alpha)
        _, l_a = self._split_kernel()
        acts = np.arange(self.n_actions, dtype=np.float64) * self.action_scale
        z = self.gp._X[self.gp._zidx[:u]]
        K_a = np.exp(-0.5 * ((z[:, self.obs_dim, None] - acts[None, :]) / l_a) ** 2)  # (u, A)
        out = (float(c[0]), alpha[:, :1] * K_a, z[:, : self.obs_dim])
        self._fweights = (coef, self.gp, out)
        return out

    def _action_weights(self) -> FloatArray:
        """``w ⊙ K_a``: the representer weights times the action kernel, shape ``(n, A)``
        (the mean at observations ``S`` is then the base plus ``k_s(S, S_data) @`` this)."""
        n = self.n
        _, l_a = self._split_kernel()
        acts = np.arange(self.n_actions, dtype=np.float64) * self.action_scale
        data_acts = self.gp.X[:n, self.obs_dim]
        K_a = np.exp(-0.5 * ((acts[:, None] - data_acts[None, :]) / l_a) ** 2)  # (A, n)
        w = self.gp.weights()[:, 0]
        return np.asarray(w[:, None] * K_a.T)

    def targets(self) -> FloatArray:
        """``y_j = r_j + γ max_a Q̂(s'_j, a)`` (``r_j`` at terminals) from the current posterior."""
        return bootstrap_targets(self._rewards, self._terminal, self.next_values(), self.gamma)

    def retarget(self) -> None:
        """One sweep of batch retraining: recompute all targets and refit the posterior mean."""
        self._pending = 0
        if self.n:
            y = self.targets()
            self.gp.set_targets(y - self._prior_x[: self.n] if self.prior is not None else y)

    def set_kernel(self, kernel: SEKernel) -> None:
        """Use new hyperparameters (refactorises once)."""
        self.gp.set_kernel(kernel)
        self._kernels_set += 1
        self._rebuild_next_states()
        self.retarget()

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """The GP (data, kernel, query set) and the transitions, as plain values (the prior is
        brought up to date first, as any query would)."""
        self.sync_prior()
        return {
            "gp": self.gp.state_dict(),
            "rewards": np.asarray(self._rewards, dtype=np.float64),
            "terminal": np.asarray(self._terminal, dtype=bool),
            "next_obs": np.asarray(self._next_obs, dtype=np.float64).reshape(-1, self.obs_dim),
            "qid": self._qid,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Rebuild from `state_dict` (factor and caches recomputed)."""
        self.gp = type(self.gp).from_state_dict(state["gp"])
        self._qid = int(state["qid"])
        self._rewards = RowBuffer(rows=state["rewards"])
        self._terminal = RowBuffer((), bool, rows=state["terminal"])
        self._next_obs = RowBuffer((self.obs_dim,), rows=state["next_obs"])
        self._rows = ObservationKernels(self.obs_dim)
        self._next_rows = ObservationKernels(self.obs_dim)
        self._scaled = (np.zeros((0, self.input_dim)), np.zeros(0), 0, b"")
        self._groups = (np.zeros((self.n_actions, 0), np.intp), [0] * self.n_actions, 0)
        if self.factored and self.n:
            self._rows.append(self.gp.X[: self.n, : self.obs_dim])
            self._next_rows.append(np.asarray(self._next_obs).reshape(self.n, self.obs_dim))
        self._rebuild_next_states()
        self._prior_version = None  # saved in sync with the prior: recompute its values only
        self.sync_prior(retrain=False)
