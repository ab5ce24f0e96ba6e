"""Transition models of one level over the planner's grid: a GP one and a tabular one.

Both answer the planner's two questions for every (cell, action) pair — the distribution of the
next cell, ``probabilities()`` of shape ``(n_cells, n_actions, n_cells)``, and how uncertain the
model is, ``std()`` of shape ``(n_cells, n_actions)`` — and keep them cached, recomputing only the
action whose data changed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mf_agents.gp import ExactGP, SEKernel
from mf_agents.model_based import _sweeping
from mf_agents.model_based.planner import cell_index
from mf_gym import Grid

__all__ = [
    "FIT_FROM",
    "FIT_POINTS",
    "FLOAT64_ENTRIES",
    "PLAN_NOISE",
    "GPTransitionModel",
    "TabularTransitionModel",
    "default_transition_kernel",
    "start_transition_kernel",
]

#: Largest next-cell table (``n_cells² × n_actions`` numbers) a GP model keeps in float64.
FLOAT64_ENTRIES = 2**25
#: A fitting model fits an action's kernel once it has this many samples, then each time they
#: double (20, 40, 80, ...): refitted as the data grows, about log2(n / 20) fits in all.
FIT_FROM = 20
#: Most samples one fit uses (evenly spaced through the action's data, oldest to newest).
FIT_POINTS = 200
#: Variance (cells²) a fitting model's next-cell distribution spreads around the posterior mean.
PLAN_NOISE = 1e-2


def default_transition_kernel() -> SEKernel:
    """The transition GPs' default kernel, in cell units: length scale 2.5, output scale 1,
    noise 1e-2.

    With σ_th = 0.5 one sample makes the pairs one cell away known (posterior std 0.40 there),
    which is where a GP saves samples over a table. Measured on GridNav (5 seeds,
    `mfrl reproduce kernel`): top-level samples to the goal fall from 700 with length scale 0.7
    (σ_th = 0.3) to 245 with 2.5; at 5.0 the model smooths over walls and two of five runs never
    reach the goal (docs/results.md, "Choosing the kernel").
    """
    return SEKernel(2.5, 1.0, 1e-2)


def start_transition_kernel() -> SEKernel:
    """Where a fitting model starts, before its first fit: length scale 1 cell (the grid's own
    resolution), output scale 1 (prior std one cell), noise 1e-2 (0.1 cells std).

    Nothing in it comes from a chain's sweep: with σ_th = 0.5 one sample leaves the pairs one
    cell away unknown (posterior std 0.80), so until its first fit a level learns pair by pair.
    """
    return SEKernel(1.0, 1.0, 1e-2)


class GPTransitionModel:
    """One GP per action over the state, learning the displacement ``s' - s``.

    Inputs and outputs are measured in cells (each dimension divided by its own cell width), so
    the kernel, ``std()`` and the thresholds compared with it are in cells whatever the grid's
    units: GridNav's 1 m cells and a laser grid's 2.35 m bins alike. The outputs (one per state
    dimension: one GP per beam on laser readings) share the inputs, the kernel and one Cholesky
    factor; the GP of each action keeps the cell centres as a registered query set, so an added
    sample costs O(n²) and refreshing that action's mean and std at every cell O(n·m).
    ``std()`` is the posterior standard deviation of the latent displacement; the next-cell
    distribution uses the predictive std (latent and noise), in each dimension's own width,
    except with ``fit`` (below).

    The next-cell table holds ``n_cells² × n_actions`` numbers: float64 up to
    `FLOAT64_ENTRIES`, float32 above (3 bins over 7 laser beams, 19 actions: 363 MB).

    **Fitted kernels** (``fit=True``). Each action's GP fits its length scales and noise by
    maximum marginal likelihood (`mf_agents.gp.fitting.fit_se_kernel`, GPyTorch's objective in
    numpy) once it holds `FIT_FROM` samples and again each time they double, on at most
    `FIT_POINTS` of them; the
    output scale stays the kernel's (the prior std, one cell, is what makes a pair *unknown*).
    Length scales are bounded to [0.5, half the grid's longest side] cells and the noise
    variance to [1e-4, 4] cells². A model placed above another (``below.above = model``) starts
    each action from the length scales the level below last fitted for it, until it fits its
    own; it keeps its own noise (a noisy cheap simulator says nothing of the next level's).

    A fitting model also gives each action's GP a constant prior mean, the mean displacement
    of its samples (``ExactGP(mean="constant")``), and fits the kernel on the targets less that
    mean. With a zero mean the prior says "no move", which GridNav's reward reads as a wall
    hit: a GP with few samples then predicts hits wherever its mean decays toward the prior,
    and the fit explains an action's constant one-cell move with the longest length scale it
    may take. Measured on GridNav with noise 0.5 on the grid level (seed 2): with the zero mean
    the top level's north move was predicted 0.63–0.88 cells along the x = 18–20 corridor,
    with no sample there, and the greedy policy never reached the goal; with the constant mean
    it does.

    The next-cell distribution of a fitting model is the posterior mean spread by `PLAN_NOISE`
    only (0.1 cells std, so that a mean near a cell border splits between the two cells): a
    known pair (std ≤ σ_th) is planned as the model predicts it. Neither the latent std nor
    the fitted noise is charged: on GridNav a shortfall of half a cell is a −50 hit, so
    charging a known pair's remaining std (up to σ_th) made every generalised pair a likely
    hit and a noisy level's values a pessimistic prior for the level above (noise 1.0, seed 1:
    every cell west of x = 17 had V = 0 at both levels). Without ``fit`` (the paper's
    Algorithm 1) the distribution spreads the predictive std, latent and noise, as before.

    Args:
        grid: The planner's grid.
        n_actions: Number of discrete actions.
        kernel: Kernel in cell units (default: `default_transition_kernel`, or
            `start_transition_kernel` with ``fit=True``).
        fit: Fit each action's kernel from its data as it grows.
    """

    def __init__(
        self, grid: Grid, n_actions: int, kernel: SEKernel | None = None, fit: bool = False
    ) -> None:
        self.grid, self.n_actions = grid, int(n_actions)
        self.fit = bool(fit)
        if kernel is None:
            kernel = start_transition_kernel() if self.fit else default_transition_kernel()
        self.kernel = kernel
        #: The GPs' prior mean: with ``fit``, each action's mean displacement ("constant");
        #: else zero (the paper's).
        self._prior = "constant" if self.fit else "zero"
        d = grid.ndim
        self._centers = grid.centers()
        self._query = (self._centers - grid.low) / grid.width
        self.gps = [
            ExactGP(d, d, kernel=self.kernel, mean=self._prior) for _ in range(self.n_actions)
        ]
        self._qids = [gp.register_queries(self._query) for gp in self.gps]
        n = grid.n_cells
        self._std = np.full((n, self.n_actions), np.sqrt(self.kernel.outputscale))
        dtype = np.float64 if n * self.n_actions * n <= FLOAT64_ENTRIES else np.float32
        self._P = np.zeros((n, self.n_actions, n), dtype=dtype)
        self._own = np.zeros((n, self.n_actions), dtype=np.int64)
        self._mean = np.zeros((n, self.n_actions, d))
        self._row_std = np.zeros((n, self.n_actions))
        # each row's flat [start, stop) of next cells outside which it is zero
        self._span = np.zeros((n, self.n_actions, 2), dtype=np.int64)
        self._grid_arrays = (
            np.asarray(grid.low, dtype=np.float64),
            np.asarray(grid.width, dtype=np.float64),
            np.asarray(grid.shape, dtype=np.int64),
        )
        plan_std = np.full(n, np.sqrt(PLAN_NOISE))
        self._plan_spread = (plan_std, np.maximum(plan_std[:, None] * grid.width, 1e-9))
        #: Samples each action had at its last fit (0: not fitted on its own data yet).
        self.fitted_at = np.zeros(self.n_actions, dtype=np.int64)
        #: The model of the level above, which starts from this one's fitted kernels.
        self.above: GPTransitionModel | None = None
        #: Levels whose model the last ``add`` changed (this one's, and those above that took
        #: its new kernel); the learner replans them. Set by the learner.
        self.level = 0
        self.changed_levels: list[int] = [0]
        self._refresh_all()

    def _scaled(self, states: NDArray[np.float64]) -> NDArray[np.float64]:
        return (np.asarray(states, dtype=np.float64) - self.grid.low) / self.grid.width

    def add(self, state: NDArray[np.float64], action: int, next_state: NDArray[np.float64]) -> None:
        """Absorb one transition ``(s, a, s')`` (and, with ``fit``, refit on schedule)."""
        a = int(action)
        x = self._scaled(state)
        self.gps[a].add(x, self._scaled(next_state) - x)
        self._own[cell_index(self.grid, state), a] += 1
        self.changed_levels = [self.level]
        n = self.gps[a].n
        if self.fit and n >= FIT_FROM and n >= 2 * self.fitted_at[a]:
            self._fit(a)
        self._refresh(a)

    def _fit(self, a: int) -> None:
        """Fit action ``a``'s length scales and noise on (at most `FIT_POINTS` of) its data and
        hand the kernel to the level above, if it has not fitted that action itself."""
        from mf_agents.gp.fitting import fit_se_kernel

        gp = self.gps[a]
        pick = np.unique(np.linspace(0, gp.n - 1, min(gp.n, FIT_POINTS)).astype(np.int64))
        top = max(0.5, 0.5 * max(self.grid.shape))
        self.fitted_at[a] = gp.n
        try:
            kernel = fit_se_kernel(
                gp.X[pick],
                gp.Y[pick] - gp.Y.mean(axis=0),
                init=gp.kernel,
                max_iter=50,
                min_noise=1e-4,
                lengthscale_bounds=(min(0.5, top), top),
                max_noise=4.0,
                fit_outputscale=False,
            )
            gp.set_kernel(kernel)
        except (RuntimeError, ValueError):
            return  # keep the kernel it had (a failed fit is a FitError, a RuntimeError)
        above = self.above
        while above is not None and above.fitted_at[a] == 0:
            # the length scales (the world's geometry) go up; the noise is each level's own
            above.adopt_kernel(a, kernel.copy(noise=above.gps[a].kernel.noise))
            self.changed_levels.append(above.level)
            above = above.above

    def adopt_kernel(self, action: int, kernel: SEKernel) -> None:
        """Use ``kernel`` for ``action`` (the level below's fit) until this level fits its own."""
        a = int(action)
        try:
            self.gps[a].set_kernel(kernel)
        except RuntimeError:  # not factorisable: set_kernel kept the old kernel
            return
        self._refresh(a)

    def means(self) -> NDArray[np.float64]:
        """Posterior mean displacement per pair, in cells, ``(n_cells, n_actions, d)``."""
        return self._mean

    def row_std(self) -> NDArray[np.float64]:
        """The std, in cells, of the Gaussian behind each pair's next-cell row, ``(n_cells,
        n_actions)``: the row of ``(c, a)`` is `gaussian_cell_probabilities` of mean
        ``centre(c) + means()[c, a] · width`` and std ``row_std()[c, a] · width`` (`PLAN_NOISE`'s
        root with ``fit``, else the predictive std), so a backup can sum the row over its
        Gaussian's footprint instead of reading it."""
        return self._row_std

    def own_counts(self) -> NDArray[np.int64]:
        """Samples taken in each (cell, action) pair itself, shape ``(n_cells, n_actions)``."""
        return self._own

    def displacements(self, action: int) -> NDArray[np.float64]:
        """The displacements of ``action``'s samples, in cells, ``(n, d)`` (oldest first)."""
        return np.asarray(self.gps[int(action)].Y, dtype=np.float64).reshape(-1, self.grid.ndim)

    def kernels(self) -> list[SEKernel]:
        """Each action's current kernel."""
        return [gp.kernel for gp in self.gps]

    def _refresh(self, a: int) -> None:
        mean, std = self.gps[a].predict_registered(self._qids[a])
        self._std[:, a] = std
        self._mean[:, a, :] = mean
        width = self.grid.width
        if self.fit:  # the posterior mean, spread by PLAN_NOISE only (see the class)
            predictive, spread = self._plan_spread
        else:
            predictive = np.sqrt(std**2 + self.gps[a].kernel.noise)
            spread = np.maximum(predictive[:, None] * width, 1e-9)
        self._row_std[:, a] = predictive
        next_cells = self._centers + mean * width
        if not (np.isfinite(next_cells).all() and np.isfinite(spread).all()):
            raise ValueError(f"action {a}'s GP predicts a non-finite mean or std")
        # gaussian_cell_probabilities, with the grid's arrays and the std floor made once
        out = self._P[:, a, :]
        if self.fit:
            # rows of 0.1 cells' spread hold a few cells: write over their nonzero spans only
            # (this model alone writes its table); wide rows are written faster in full
            _sweeping.cell_probabilities_over(
                *self._grid_arrays, next_cells, spread, out, self._span[:, a, :]
            )
        else:
            _sweeping.cell_probabilities(*self._grid_arrays, next_cells, spread, out)

    def probabilities(self) -> NDArray[np.float64]:
        """Next-cell distribution per pair, shape ``(n_cells, n_actions, n_cells)`` (float32
        for tables above `FLOAT64_ENTRIES`)."""
        return self._P

    def std(self) -> NDArray[np.float64]:
        """Posterior std of the displacement per pair (cell units), ``(n_cells, n_actions)``."""
        return self._std

    def state_dict(self) -> dict[str, Any]:
        """The data of every action's GP, the kernels and the fitting schedule."""
        return {
            "kernel": self.kernel.to_dict(),
            "kernels": [gp.kernel.to_dict() for gp in self.gps],
            "fitted_at": self.fitted_at.copy(),
            "own": self._own.copy(),
            "X": [gp.X for gp in self.gps],
            "Y": [gp.Y for gp in self.gps],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Rebuild every GP from saved data (factors and caches recomputed)."""
        self.kernel = SEKernel.from_dict(state["kernel"])
        kernels = [SEKernel.from_dict(k) for k in state.get("kernels", [])] or [
            self.kernel
        ] * self.n_actions
        d = self.grid.ndim
        self.gps = [ExactGP(d, d, kernel=k, mean=self._prior) for k in kernels]
        for a, (X, Y) in enumerate(zip(state["X"], state["Y"], strict=True)):
            if len(X):
                self.gps[a].add(X, Y)
        self._qids = [gp.register_queries(self._query) for gp in self.gps]
        self.fitted_at = np.asarray(
            state.get("fitted_at", np.zeros(self.n_actions)), dtype=np.int64
        ).copy()
        if "own" in state:
            self._own = np.asarray(state["own"], dtype=np.int64).copy()
        else:
            self._own = np.zeros_like(self._own)
            for a, gp in enumerate(self.gps):
                for x in gp.X:
                    self._own[int(self.grid.cell_of(x * self.grid.width + self.grid.low)), a] += 1
        self._refresh_all()

    def _refresh_all(self) -> None:
        """Refresh every action; the actions without data share the prior, computed once (not
        when fitting: their kernels, taken from the level below, may differ)."""
        empty = [a for a in range(self.n_actions) if self.gps[a].n == 0 and not self.fit]
        for a in range(self.n_actions):
            if a not in empty[1:]:
                self._refresh(a)
        for a in empty[1:]:
            self._mean[:, a] = self._mean[:, empty[0]]
            self._std[:, a] = self._std[:, empty[0]]
            self._row_std[:, a] = self._row_std[:, empty[0]]
            self._span[:, a] = self._span[:, empty[0]]
            self._P[:, a, :] = self._P[:, empty[0], :]

    @property
    def n(self) -> int:
        """Samples absorbed, all actions together."""
        return sum(gp.n for gp in self.gps)


class TabularTransitionModel:
    """Counts of observed next cells per (cell, action): RMax's model.

    A pair is known after ``m`` visits; its ``std()`` is 0 then and 1 before, so the switching
    rules of the GP learners apply unchanged. Tables above `FLOAT64_ENTRIES` numbers keep
    int32 counts and float32 probabilities.

    Args:
        grid: The planner's grid.
        n_actions: Number of discrete actions.
        m: Visits after which a pair is known.
    """

    def __init__(self, grid: Grid, n_actions: int, m: int = 5) -> None:
        if m < 1:
            raise ValueError(f"m must be >= 1, got {m}")
        self.grid, self.n_actions, self.m = grid, int(n_actions), int(m)
        n = grid.n_cells
        large = n * self.n_actions * n > FLOAT64_ENTRIES
        # large grids (laser readings): half the memory, counts far below 2^31
        self.counts = np.zeros((n, self.n_actions, n), dtype=np.int32 if large else np.int64)
        self._visits = np.zeros((n, self.n_actions), dtype=np.int64)
        self._P = np.zeros((n, self.n_actions, n), dtype=np.float32 if large else np.float64)

    def add(self, state: NDArray[np.float64], action: int, next_state: NDArray[np.float64]) -> None:
        """Count one transition."""
        c, c2 = int(self.grid.cell_of(state)), int(self.grid.cell_of(next_state))
        self.counts[c, int(action), c2] += 1
        self._visits[c, int(action)] += 1
        row = self.counts[c, int(action)]
        self._P[c, int(action)] = row / row.sum()

    def visits(self) -> NDArray[np.int64]:
        """Visits per pair, shape ``(n_cells, n_actions)`` (kept up to date by `add`)."""
        return self._visits

    def probabilities(self) -> NDArray[np.float64]:
        """Empirical next-cell distribution per pair (zero rows for unvisited pairs)."""
        return self._P

    def std(self) -> NDArray[np.float64]:
        """0 for known pairs, 1 for unknown ones, shape ``(n_cells, n_actions)``."""
        return (self.visits() < self.m).astype(np.float64)

    def state_dict(self) -> dict[str, Any]:
        """The counts."""
        return {"counts": self.counts.copy(), "m": self.m}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the counts."""
        self.counts = np.asarray(state["counts"], dtype=self.counts.dtype).copy()
        self.m = int(state["m"])
        self._visits = self.counts.sum(axis=2, dtype=np.int64)
        totals = self.counts.sum(axis=2, keepdims=True)
        out = np.zeros(self.counts.shape, dtype=self._P.dtype)
        self._P = np.divide(self.counts, totals, out=out, where=totals > 0)

    @property
    def n(self) -> int:
        """Samples counted."""
        return int(self.counts.sum())
