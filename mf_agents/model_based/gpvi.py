"""GP-VI-MFRL (Algorithm 1 of Suryan, Gondhalekar & Tokekar, arXiv 1712.06489) and GP-VI."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from mf_agents.gp import SEKernel
from mf_agents.gp.ar1 import check_cross_fidelity_options
from mf_agents.model_based import _sweeping
from mf_agents.model_based.base import ModelBasedAlgorithm
from mf_agents.model_based.cross_fidelity import (
    CrossFidelityTransitionModel,
    CrossFidelityTransitionModels,
)
from mf_agents.model_based.models import FLOAT64_ENTRIES, PLAN_NOISE, GPTransitionModel
from mf_agents.model_based.planner import gaussian_cell_probabilities

__all__ = ["FITTED_SELF_CORRECTING", "GPVI", "GPVIMFRL", "PAPER_ALGORITHM"]

#: The options that make `GPVIMFRL` the paper's Algorithm 1 as first shipped: no self-correction
#: and the fixed kernel of `default_transition_kernel` (GridNav's sweep winner). These are the
#: defaults (see `GPVIMFRL`: they were chosen on generated chains).
PAPER_ALGORITHM: dict[str, Any] = {"self_correcting": False, "fit_kernel": False}
#: The defaults until 2026-12-22, beyond the paper: kernels fitted from data and knowledge that
#: corrects itself. Better on GridNav, worse on generated chains (see `GPVIMFRL`).
FITTED_SELF_CORRECTING: dict[str, Any] = {"self_correcting": True, "fit_kernel": True}

Changed = dict[int, list[int] | None] | None


def _merge_changed(todo: Changed, extra: dict[int, set[int]]) -> Changed:
    """``todo`` (levels → actions to recompile, ``None``: all) with ``extra``'s actions added."""
    if todo is None:
        return None
    out: dict[int, list[int] | None] = dict(todo)
    for k, acts in extra.items():
        if not acts:
            continue
        if k in out and out[k] is None:
            continue
        out[k] = sorted(set(out.get(k) or []) | acts)
    return out


def _mask_changes(
    new: list[NDArray[np.bool_]], old: list[NDArray[np.bool_]] | None
) -> dict[int, set[int]]:
    """Per level, the actions whose column of the known mask differs from ``old``."""
    if old is None:
        return {k: set(range(m.shape[1])) for k, m in enumerate(new)}
    return {
        k: set(np.flatnonzero(_sweeping.changed_columns(m, o)).tolist())
        for k, (m, o) in enumerate(zip(new, old, strict=True))
    }


class _SortedMoves:
    """One action's displacements over every level, each dimension kept sorted, so that its
    median after a sample costs an insertion instead of a partition of all of them.

    `update` takes the action's displacements per level, ``(n_k, d)`` each, oldest first (as
    `GPTransitionModel.displacements` gives them): the rows past those it has seen are
    inserted; a level with fewer rows than seen (its data replaced) sorts everything again.
    """

    def __init__(self, d: int) -> None:
        self.seen: list[int] = []
        self.sorted = [np.empty(0) for _ in range(d)]

    def update(self, per_level: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
        """The median displacement per dimension (``np.median``'s, to the bit), zero without
        samples."""
        counts = [len(x) for x in per_level]
        shrunk = len(counts) != len(self.seen) or any(
            n < s for n, s in zip(counts, self.seen, strict=True)
        )
        if shrunk:
            rows = np.concatenate(per_level) if per_level else np.empty((0, len(self.sorted)))
            self.sorted = [np.sort(rows[:, k]) for k in range(len(self.sorted))]
        else:
            new = [x[s:] for x, s in zip(per_level, self.seen, strict=True) if len(x) > s]
            if new:
                rows = np.concatenate(new)
                for k, column in enumerate(self.sorted):
                    add = np.sort(rows[:, k])
                    if len(add) == 1:  # the usual case, without np.insert's overhead
                        i = int(np.searchsorted(column, add[0]))
                        self.sorted[k] = np.concatenate((column[:i], add, column[i:]))
                    else:
                        self.sorted[k] = np.insert(column, np.searchsorted(column, add), add)
        self.seen = counts
        n = len(self.sorted[0]) if self.sorted else 0
        out = np.zeros(len(self.sorted))
        if n:
            h = n // 2
            for k, column in enumerate(self.sorted):
                # np.median: the middle value, or the mean of the two middle ones
                out[k] = column[h] if n % 2 else (column[h - 1] + column[h]) / 2.0
        return out


class GPVIMFRL(ModelBasedAlgorithm):
    """Model-based multi-fidelity RL with GP transition models and value iteration.

    Each level learns its transition ``s' = f(s, a)`` with GPs (one per action, the state
    dimensions sharing a kernel) from its own samples only. After every sample the level's GP
    absorbs it in O(n²) and the planner recomputes ``Q̂_i`` for every level: pairs a level ``k >= i``
    knows (posterior std ≤ ``sigma_th``) are backed up with the highest such level's model, the
    others take ``Q̂_{i-1} + β_i``. The learner moves down the chain when it meets a pair the level
    below does not know, and up when the last ``window`` pairs it tried are known in sum
    (docs/algorithms.md). σ is the posterior standard deviation, in cells.

    **Defaults in the grid's cell units.** The transition model measures every state dimension
    in that dimension's cell width (``grid.width``), its inputs and its outputs alike, so every
    default below is a number of cells and means, in the state's own units, that many widths
    of each dimension: on GridNav (1 m cells) what the numbers say, on LaserNav's reading grid
    (2.35 m bins, `mf_gym.envs.lasernav.readings`) 2.35 times as much. σ_th = 0.5: a pair is
    known once the model places the next state within half a cell (GridNav 0.5 m, readings
    1.18 m). σ_th^sum = 1.5 = 3 σ_th: over the window of L = 5 pairs, the last ones may average
    0.3 cells. Kernel: length scale 2.5 cells, output scale 1 (the prior std: one cell), noise
    1e-2 (0.1 cells std). Pass your own to set them in cells; the planner's grid (the chain's)
    fixes the unit.

    On LaserNav the state is the 7 laser readings: the chain's grid has 3 bins per beam
    (2187 cells × 19 actions), its reward is the sum of the next readings or −50 in the
    collision region (the smallest reading below 0.3 m), and each action's GP predicts the
    next reading of every beam (one output per beam, sharing the inputs and the Cholesky
    factor). A grid too large to plan on (LaserNav180: 3^180 cells) is refused with its size.

    **Defaults chosen on chains nobody tuned on.** The defaults are the paper's Algorithm 1
    (``PAPER_ALGORITHM``: the fixed kernel, no self-correction). The two options below, beyond
    the paper, were the defaults until they were measured on generated chains
    (`mf_gym.random_chain`, ``mfrl reproduce random-chains-tune``, 32 chains): GP-VI-MFRL with
    both reached near-optimal on 28 of them (median 20 real samples, mean 221, a miss counting
    1500), without either on 30 (median 15, mean 122); GP-VI with fitted kernels on 26, with the
    fixed kernel on 30. On GridNav, where they were chosen, they are better (``value``); pass
    ``**FITTED_SELF_CORRECTING`` to have them. The held-out figures are in the docs' results
    page (``mfrl reproduce random-chains``).

    **Knowledge that corrects itself** (``self_correcting=True``; beyond the paper). A GP knows
    a pair from its own samples or from its neighbours'. A pair that a level knows only from
    its neighbours (no sample of its own in that cell) is *doubted* when its
    predicted mean move is more than σ_th cells from the action's typical move (the median
    displacement of the action's samples at every level: the hits are a minority, and a mean
    would drag the typical move toward the hit-like predictions the test is there to catch)
    and worth less than that move would
    be. The planner gives a doubted pair the value of an unknown pair, ``Q̂_{i-1} + β_i`` (at
    the lowest level, whose unknown value ``v_max`` would make every doubt an optimistic prior
    for the levels above, it plans with the typical move instead), and the switching rules
    count it as unknown. A wall hit that a long kernel spreads over the pairs around it, or a
    noisy "no move", therefore cannot make an untried pair look blocked: the learner tries it,
    at that level or, by the down rule, below, and the pair's own sample settles it.
    Generalised predictions close to the typical move, or better, are used as in the paper
    (they are where the GP saves samples). Doubts are decided on the previous plan's values.
    The typical-move rows live in a copy of the lowest level's next-cell table; above
    `FLOAT64_ENTRIES` numbers (LaserNav's reading grid: 363 MB) the lowest level keeps the
    paper's rule instead of copying it.

    **Kernels fitted from data** (``fit_kernel=True``). Each level's action GPs
    fit their length scales and noise by marginal likelihood as their data grow, the lowest
    level's first; a level above starts from the fit below it until it has data for its own
    (`GPTransitionModel`). A fitting model's GPs have each action's mean move as their prior
    mean, and plan a pair with its posterior mean (see `GPTransitionModel`: with the zero
    mean and the std charged in the plan, the noisy-grid runs settled on a policy that never
    reaches the goal). The first kernel, before any fit, is
    [`start_transition_kernel`][mf_agents.model_based.models.start_transition_kernel]
    (length scale one cell). ``fit_kernel=False`` keeps ``kernel`` fixed (default
    [`default_transition_kernel`][mf_agents.model_based.models.default_transition_kernel], the
    2.5-cell winner of the `kernel` sweep on GridNav). ``PAPER_ALGORITHM`` holds the options of
    the paper's Algorithm 1 as first shipped (``self_correcting=False, fit_kernel=False``).

    With ``cross_fidelity=True`` (beyond the paper) level ``k``'s model is instead the
    autoregressive GP ``f_k = ρ_k f_{k-1} + δ_k`` over the samples of levels ``0 … k``
    ([`CrossFidelityTransitionModels`][mf_agents.model_based.cross_fidelity.CrossFidelityTransitionModels]):
    the top level borrows every cheaper sample, and a sample at level ``j`` replans levels ``j`` and
    above. The switching rules are unchanged (one level at a time).

    Args:
        env: The chain, e.g. ``gym.make("mf_gym/GridNav-v0")``.
        sigma_th: σ_th, in cells (default 0.5: half a cell of each dimension).
        sigma_sum_th: σ_th^sum, in cells (default 1.5).
        window: L.
        beta: β_i (one float or one per level).
        gamma: Discount γ.
        kernel: Kernel of the transition GPs in cell units: the fixed kernel, or with
            ``fit_kernel`` the start of the fits (defaults above).
        self_correcting: Do not let a generalised prediction lower a pair's value below what
            the pair is worth without it, at every level above the lowest (see above; default
            off).
        fit_kernel: Fit the kernels by marginal likelihood as the data grow (see above;
            default off: the fixed ``kernel``).
        convergence_tol: Stop when the mean top-level value changes by less than this fraction
            between checks (the paper uses 10%). Default ``None``, the whole budget: while
            unknown pairs keep their optimistic value the mean can stall long before the policy
            is good, so the experiments judge convergence from the learning curves instead.
        cross_fidelity: Model each level with the AR1 GP over its own and all lower levels'
            samples.
        delta_kernel: Cross-fidelity: kernel of each discrepancy ``δ_k`` in cell units (default
            ``kernel``'s length scales and noise with a tenth of its output scale).
        rho: Cross-fidelity: ``ρ_k``, one float or one per level above the lowest (default 1).
        fit_every: Cross-fidelity: refit ``ρ`` and the kernels of an action's GPs by marginal
            likelihood every so many samples of that action (``None``: fixed).
        **kwargs: See [`ModelBasedAlgorithm`][mf_agents.model_based.base.ModelBasedAlgorithm] (e.g.
            ``cost_aware``, ``cost_exponent``, your own ``switching_rule`` object or
            ``transition_model`` factory).

    Raises:
        ValueError: On bad options, e.g. cross-fidelity options without ``cross_fidelity``,
            ``cross_fidelity`` with ``top_only`` or a one-level chain, a bad ``rho``.

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents import GPVIMFRL
        >>> model = GPVIMFRL(gym.make("mf_gym/ChainWalk-v0"), seed=0).learn(300)
        >>> int(model.predict(np.array([2.0], dtype=np.float32))[0])
        0
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        sigma_th: float = 0.5,
        sigma_sum_th: float = 1.5,
        window: int = 5,
        beta: float | Sequence[float] = 0.0,
        gamma: float = 0.95,
        kernel: SEKernel | None = None,
        self_correcting: bool = False,
        fit_kernel: bool = False,
        convergence_tol: float | None = None,
        cross_fidelity: bool = False,
        delta_kernel: SEKernel | None = None,
        rho: float | Sequence[float] = 1.0,
        fit_every: int | None = None,
        **kwargs: Any,
    ) -> None:
        self.kernel = kernel
        self.self_correcting = bool(self_correcting)
        self.fit_kernel = bool(fit_kernel)
        self.cross_fidelity = bool(cross_fidelity)
        if not self.cross_fidelity and (
            delta_kernel is not None or fit_every is not None or np.any(np.asarray(rho) != 1.0)
        ):
            raise ValueError("delta_kernel, rho and fit_every need cross_fidelity=True")
        self.delta_kernel = delta_kernel
        self.rho = rho
        self.fit_every = fit_every
        self._joint: CrossFidelityTransitionModels | None = None
        super().__init__(
            env,
            sigma_th=sigma_th,
            sigma_sum_th=sigma_sum_th,
            window=window,
            beta=beta,
            gamma=gamma,
            convergence_tol=convergence_tol,
            **kwargs,
        )

    def _setup_model(self) -> None:
        if self.cross_fidelity and self.env is not None:
            n = 1 if self.top_only else self.n_fidelities
            check_cross_fidelity_options(n, self.rho, self.fit_every)
        super()._setup_model()

    def _live(self) -> list[str]:
        return [*super()._live(), "_joint", "_P0", "_moves", "_sorted", "_centers", "_doubt_inputs"]

    def _default_model(self, level: int) -> GPTransitionModel | CrossFidelityTransitionModel:
        assert self.grid is not None
        n_actions = int(self.action_space.n)  # type: ignore[attr-defined]
        if not self.cross_fidelity:
            return GPTransitionModel(self.grid, n_actions, kernel=self.kernel, fit=self.fit_kernel)
        if level == 0:
            self._joint = CrossFidelityTransitionModels(
                self.grid,
                n_actions,
                self.n_fidelities,
                kernel=self.kernel,
                delta_kernel=self.delta_kernel,
                rho=self.rho,
                fit_every=self.fit_every,
            )
        assert self._joint is not None
        return self._joint.view(level)

    def _build_models(self) -> None:
        self._mask: list[NDArray[np.bool_]] | None = None
        self._untrusted: list[NDArray[np.bool_]] | None = None
        self._P0: NDArray[np.float64] | None = None
        self._moves: NDArray[np.float64] | None = None
        self._sorted: list[_SortedMoves] = []
        self._doubt_inputs: tuple[Any, ...] | None = None
        assert self.grid is not None
        self._centers = self.grid.centers()
        super()._build_models()
        _chain_models(self)

    def _correcting(self) -> bool:
        """Self-correction applies: asked for, and models that count their own samples."""
        return self.self_correcting and all(
            hasattr(self.models[k], "own_counts") for k in self.levels
        )

    def _replan(
        self, changed: int | Sequence[int] | None = None, action: int | None = None
    ) -> None:
        """Plan with the paper's known pairs, less those known only from neighbours whose
        prediction is worse than the action's typical move (they plan as unknown).

        The doubt test runs compiled over every pair (`_sweeping.doubts`, on the previous
        plan's values); the typical moves are kept between calls and recomputed for
        ``action`` only (the one action whose data the sample changed; all with ``action=None``).
        """
        if not getattr(self, "models", None) or not self._correcting():
            super()._replan(changed, action)
            return
        models = [self.models[k] for k in self.levels]
        P = [m.probabilities() for m in models]
        todo: Changed = None
        if changed is not None:
            rows = None if action is None else [int(action)]
            levels = [changed] if isinstance(changed, int) else list(changed)
            todo = {self._plan_index(k): rows for k in levels if k in self.models}
        moves = self._moves_now(models, action)
        mask, untrusted = [], []
        for i, m in enumerate(models):
            std = np.ascontiguousarray(m.std(), dtype=np.float64)
            known = std <= self.sigma_th
            doubt = np.zeros_like(known)
            # no copy of a table this large for the typical rows: the paper's rule at the lowest
            if not (i == 0 and P[0].size > FLOAT64_ENTRIES):
                self._doubts(m, P[i], std, moves, self.planner.values(i), doubt)
            untrusted.append(doubt)
            # the lowest level plans a doubted pair with the typical move (its "unknown" value,
            # v_max, would make every doubt there an optimistic prior for the levels above)
            mask.append(known if i == 0 else known & ~doubt)
        todo = _merge_changed(todo, _mask_changes(mask, self._mask))
        old = None if self._untrusted is None else self._untrusted[0]
        redo = _mask_changes(untrusted[:1], None if old is None else [old])[0]
        if todo is None or (0 in todo and todo[0] is None):
            redo = set(range(P[0].shape[1]))
        else:
            redo |= set(todo.get(0) or [])
        if redo:
            todo = _merge_changed(todo, {0: redo})
        if redo and (self._P0 is not None or untrusted[0].any()):
            P[0] = self._overlay(P[0], untrusted[0], sorted(redo), moves, models[0].std())
        elif self._P0 is not None:
            P[0] = self._P0
        self.planner.plan(P, mask, todo)
        self._mask, self._untrusted = mask, untrusted

    def _doubts(
        self,
        model: Any,
        P: NDArray[np.float64],
        std: NDArray[np.float64],
        moves: NDArray[np.float64],
        V: NDArray[np.float64],
        out: NDArray[np.bool_],
    ) -> None:
        """The pairs ``model`` knows only from neighbours whose prediction is more than σ_th
        cells from the action's typical move and worth less than that move would be, into
        ``out`` (``(n_cells, n_actions)``): `_sweeping.doubts` with this learner's reward,
        terminal cells and values ``V`` (a doubt compares means, not the risk an uncertain
        prediction carries, so the typical move keeps the pair's own spread). A model whose
        rows are Gaussians it can describe (``row_std``, float64 rows) has its own backups
        summed over their footprints, the others read their rows."""
        if self._doubt_inputs is None:
            assert self.grid is not None
            R = self._reward_table
            self._doubt_inputs = (
                np.ascontiguousarray(R.reshape(1 if R.ndim == 1 else -1, self.grid.n_cells)),
                R.ndim == 1,
                np.asarray(self.grid.low, dtype=np.float64),
                np.asarray(self.grid.width, dtype=np.float64),
                np.asarray(self.grid.shape, dtype=np.int64),
                # in reward units (GridNav: 1e-4, as when it was 1e-6 · max(1, |v_max|))
                1e-6 * max(self.reward_scale, abs(self.v_max)),
            )
        reward, per_cell, low, width, shape, margin = self._doubt_inputs
        gaussian = hasattr(model, "row_std") and P.dtype == np.float64
        row_std = np.ascontiguousarray(model.row_std(), dtype=np.float64) if gaussian else std
        _sweeping.doubts(
            std,
            np.ascontiguousarray(model.own_counts()),
            np.ascontiguousarray(model.means(), dtype=np.float64),
            moves,
            P,
            row_std,
            gaussian,
            reward,
            per_cell,
            self.gamma * V * ~self._terminal,
            self._centers,
            low,
            width,
            shape,
            float(self.sigma_th),
            PLAN_NOISE,
            margin,
            out,
        )

    def _overlay(
        self,
        P: NDArray[np.float64],
        doubt: NDArray[np.bool_],
        actions: list[int],
        moves: NDArray[np.float64],
        std: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """The lowest level's next-cell table with the doubted pairs' rows moved to the typical
        move; only ``actions``' columns are copied again (the copy is made the first time a
        pair there is doubted: a large table without doubts is never copied)."""
        if self._P0 is None or self._P0.shape != P.shape:
            self._P0 = np.array(P)
        for a in actions:
            self._P0[:, a, :] = P[:, a, :]
            cells = np.flatnonzero(doubt[:, a])
            if len(cells):
                acts = np.full(len(cells), a)
                self._P0[cells, a, :] = self._typical_rows(moves, std[cells, a], cells, acts)
        return self._P0

    def _moves_now(self, models: Sequence[Any], action: int | None) -> NDArray[np.float64]:
        """`_typical_moves`, kept between calls: after a sample only its action's median moves,
        and that from its samples kept sorted (`_SortedMoves`)."""
        d = models[0].grid.ndim
        if action is None or self._moves is None:
            self._sorted = [_SortedMoves(d) for _ in range(models[0].n_actions)]
            self._moves = np.zeros((models[0].n_actions, d))
            actions = list(range(models[0].n_actions))
        else:
            actions = [int(action)]
        for a in actions:
            self._moves[a] = self._sorted[a].update([m.displacements(a) for m in models])
        return self._moves

    def _uncertainty(self, obs: Any, action: int, level: int) -> float:
        """The pair's std, or just above σ_th where its generalised prediction is doubted: the
        switching rules then treat it as unknown there, so it is retried at that level (or
        below, by the down rule)."""
        cell = self._cell(obs)
        std = float(self.models[level].std()[cell, int(action)])
        doubts = getattr(self, "_untrusted", None)
        if doubts is not None and doubts[self._plan_index(level)][cell, int(action)]:
            return max(std, float(np.nextafter(self.sigma_th, np.inf)))
        return std

    @staticmethod
    def _typical_moves(
        models: Sequence[Any], actions: Sequence[int] | None = None
    ) -> NDArray[np.float64]:
        """Each action's typical move, in cells, ``(n_actions, d)``: the median displacement
        (per dimension) over the action's samples at every level, zero for an action without
        samples (rows of actions outside ``actions``, when given, are zero too). A median, not
        a mean: the samples that hit a wall (or that a noisy level's noise cancelled) are a
        minority, and a mean would drag the typical move toward the very predictions the doubt
        test is there to catch."""
        n_actions, d = models[0].n_actions, models[0].grid.ndim
        out = np.zeros((n_actions, d))
        for a in range(n_actions) if actions is None else actions:
            moves = np.concatenate([m.displacements(a) for m in models])
            if len(moves):
                out[a] = np.median(moves, axis=0)
        return out

    def _typical_rows(
        self,
        moves: NDArray[np.float64],
        std: NDArray[np.float64],
        cells: NDArray[np.int64],
        acts: NDArray[np.int64],
    ) -> NDArray[np.float64]:
        """Next-cell distributions of the pairs had they the action's typical move (``moves``,
        in cells) as mean, with their own spread (latent ``std`` and `PLAN_NOISE`, in cells),
        shape ``(len(cells), n_cells)``."""
        assert self.grid is not None
        width = self.grid.width
        spread = np.sqrt(std**2 + PLAN_NOISE)[:, None] * width
        return gaussian_cell_probabilities(
            self.grid, self._centers[cells] + moves[acts] * width, spread
        )


class GPVI(GPVIMFRL):
    """GP-VI: GP-VI-MFRL's transition GPs and planner at the top level only (a baseline).

    The same learner as [`GPVIMFRL`][mf_agents.model_based.GPVIMFRL] with ``top_only=True``: it
    never leaves the top level, so it has no switching thresholds of its own to set. It shares
    GP-VI-MFRL's knowledge rule too (``self_correcting``; with one level, a doubted pair plans
    with the action's typical move until it has a sample of its own): with fitted kernels and
    without it, GridNav's top level fitted a length scale of 10.5 cells along the x = 14 wall
    for the east move, believed every east move from x = 13 blocked, south of the wall as
    well, and settled on a greedy return of 0 in 2 of 3 `value` runs.

    Args:
        env: The chain; only its top level is used.
        sigma_th: σ_th, in cells (which pairs the greedy policy counts as known).
        gamma: Discount γ.
        kernel: Kernel of the transition GPs in cell units: fixed, or the start of the fits
            (as GP-VI-MFRL's).
        fit_kernel: Fit the kernels by marginal likelihood as the data grow (as GP-VI-MFRL).
        self_correcting: Doubt generalised predictions worse than the typical move (as
            GP-VI-MFRL).
        **kwargs: See [`ModelBasedAlgorithm`][mf_agents.model_based.base.ModelBasedAlgorithm].

    Raises:
        ValueError: When ``top_only=False`` or ``cross_fidelity=True`` is asked for (use
            ``GPVIMFRL``).
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        sigma_th: float = 0.5,
        gamma: float = 0.95,
        kernel: SEKernel | None = None,
        fit_kernel: bool = False,
        self_correcting: bool = False,
        **kwargs: Any,
    ) -> None:
        if not kwargs.pop("top_only", True):
            raise ValueError("GPVI learns at the top level only; GPVIMFRL uses the whole chain")
        if kwargs.pop("cross_fidelity", False):
            raise ValueError(
                "cross_fidelity needs at least two levels to share data across; GPVI plans the "
                "top level only (use GPVIMFRL(cross_fidelity=True))"
            )
        super().__init__(
            env,
            sigma_th=sigma_th,
            gamma=gamma,
            kernel=kernel,
            fit_kernel=fit_kernel,
            self_correcting=self_correcting,
            top_only=True,
            **kwargs,
        )


def _chain_models(learner: ModelBasedAlgorithm) -> None:
    """Tell each GP model its level and the model above it (which starts from its fits)."""
    below: GPTransitionModel | None = None
    for k in learner.levels:
        model = learner.models[k]
        if not isinstance(model, GPTransitionModel):
            below = None
            continue
        model.level, model.changed_levels = k, [k]
        if below is not None:
            below.above = model
        below = model
