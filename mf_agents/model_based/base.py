"""What the model-based learners share: per-level transition models on a grid and the planner.

The planner needs the chain's known reward and terminal functions and a grid over the states
(docs/algorithms.md); when not given they come from ``env.unwrapped``. These learners treat the
observation as the state, so the chain's observation space must be a 1-D ``Box`` of the grid's
dimension.

A planner holds, per level, the next-cell distribution of every (cell, action) pair: ``n_cells ×
n_actions × n_cells`` numbers. Grids whose tables exceed `MAX_PLANNER_ENTRIES` are refused
with the grid's size (a grid of 3 bins over 180 laser beams has 3^180 cells), and a reward that
says ``next_state_only = True`` (it reads ``s_next`` only) is tabulated per next cell,
``(n_cells,)``, instead of per transition.
"""

from __future__ import annotations

import functools
import math
from abc import abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_agents.common.base import MultiFidelityAlgorithm
from mf_agents.common.protocols import PlannerFactory, TransitionModel, TransitionModelFactory
from mf_agents.common.validation import check_finite, check_integer
from mf_agents.model_based.planner import DEFAULT_PLANNER, cell_index, planner_class
from mf_gym import Grid

__all__ = [
    "DEFAULT_TIE_DIVISOR",
    "DEFAULT_TOL_DIVISOR",
    "LARGE_GRID_PAIRS",
    "LARGE_GRID_SPARSITY",
    "LARGE_GRID_SWEEPS",
    "MAX_PLANNER_ENTRIES",
    "ModelBasedAlgorithm",
    "TransitionModel",
]

#: Largest ``n_cells × n_actions × n_cells`` a learner plans with: one level's next-cell table is
#: that many numbers (3 bins over 7 laser beams, 19 actions: 9.1e7, 363 MB in float32).
MAX_PLANNER_ENTRIES = 10**8
#: Grids with more (cell, action) pairs than this replan with `LARGE_GRID_SWEEPS` sweeps a step.
LARGE_GRID_PAIRS = 10**4
#: Value-iteration sweeps per level and step on a large grid (``max_sweeps``'s default there).
LARGE_GRID_SWEEPS = 5
#: Next-cell probabilities below this are dropped on a large grid (1e-6 on smaller ones): a
#: known pair of the 7-beam reading grid then keeps about 130 next cells instead of 330.
LARGE_GRID_SPARSITY = 1e-4
#: The default planner's tolerance is the chain's reward scale (`ModelBasedAlgorithm.reward_scale`,
#: the largest ``|R|`` of the tabulated reward) over this: GridNav's 100 gives the absolute 1e-3
#: every earlier run planned with, and a chain whose rewards are ten times larger gets a
#: tolerance ten times larger, so that it plans (and decides) as the original chain does.
DEFAULT_TOL_DIVISOR = 1e5
#: Two actions whose values are closer than the reward scale over this tie (GridNav: 1e-9).
DEFAULT_TIE_DIVISOR = 1e11


class ModelBasedAlgorithm(MultiFidelityAlgorithm):
    """Learns a transition model per level and plans with multi-fidelity value iteration.

    Args:
        env: The chain (see
            [`MultiFidelityAlgorithm`][mf_agents.common.base.MultiFidelityAlgorithm]).
        beta: β_i, the optimism bonus added to ``Q_{i-1}`` for pairs unknown at level ``i``:
            a float for every level, or one entry per level (``beta[0]`` unused).
        v_max: Value of a pair no level knows (default: the largest return possible, ``R_max /
            (1 - γ)`` over non-terminal transitions or the largest terminal reward).
        reward_fn: ``reward_fn(s, a, s_next)``; default the chain's.
        terminal_fn: ``terminal_fn(s)``; default the chain's.
        grid: The planner's [`Grid`][mf_gym.Grid]; default the chain's.
        convergence_tol: Stop learning once the mean top-level value changes by less than this
            fraction between two checks (``None``: run the whole budget).
        check_every: Top-level samples between two such checks.
        transition_model: ``transition_model(level, grid, n_actions)`` returns an empty
            [`TransitionModel`][mf_agents.common.protocols.TransitionModel] for a level: your
            own model in place of the learner's default (GP or table).
        planner: A name in ``mf_agents.model_based.planner.PLANNERS``:
            ``"prioritised"`` (the default,
            [`PrioritisedSweeping`][mf_agents.model_based.planner.PrioritisedSweeping]: after a
            sample only the pairs whose backup moved are backed up) or ``"value-iteration"``
            ([`MultiFidelityValueIteration`][mf_agents.model_based.planner.MultiFidelityValueIteration],
            full sweeps), both with the options below; or your own factory
            ``planner(grid, n_actions, reward, terminal, gamma, beta, v_max)`` returning a
            [`Planner`][mf_agents.common.protocols.Planner].
        max_sweeps: Most value-iteration sweeps per level each time the default planner
            replans (after every sample). Default: 1000 (to convergence) on grids of at most
            `LARGE_GRID_PAIRS` (cell, action) pairs, else `LARGE_GRID_SWEEPS`: the values are
            warm-started from the last plan and one sample moves one action's model, so a few
            sweeps per step keep up, where sweeping 3^7 laser cells × 19 actions to
            convergence after every sample would take seconds. On a large grid the default
            planner also drops next-cell probabilities below `LARGE_GRID_SPARSITY`.
        **kwargs: ``sigma_th``, ``sigma_sum_th``, ``window``, ``gamma``, ``switching_rule`` and
            the SB3 options of the base class.

    **Reward units.** Multiplying every reward (and ``reward_fn``) by ``c > 0`` leaves the
    decisions unchanged (`tests/agents/test_reward_invariance.py`): ``v_max`` scales with the
    rewards, and the named planners' tolerance, the tie-break between actions and GP-VI-MFRL's
    doubt margin are fractions of `reward_scale`, the largest ``|R|`` of the tabulated reward
    (tolerance `reward_scale` / `DEFAULT_TOL_DIVISOR`, GridNav's 1e-3). A given ``v_max``,
    ``beta`` or your own ``planner`` factory's tolerance are in reward units: scale them with
    the rewards.

    Raises:
        ValueError: When ``beta`` has the wrong length or a negative entry, ``v_max`` is not
            finite, the grid does not fit the observation space, or neither the learner nor the
            chain has a reward function, terminal function or grid.
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        *,
        beta: float | Sequence[float] = 0.0,
        v_max: float | None = None,
        reward_fn: Callable[..., float] | None = None,
        terminal_fn: Callable[..., bool] | None = None,
        grid: Grid | None = None,
        convergence_tol: float | None = None,
        check_every: int = 50,
        transition_model: TransitionModelFactory | None = None,
        planner: PlannerFactory | str | None = None,
        max_sweeps: int | None = None,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        self.beta_arg = beta
        self.v_max_arg = None if v_max is None else check_finite("v_max", v_max)
        self.reward_fn = reward_fn
        self.terminal_fn = terminal_fn
        self.grid = grid
        self.convergence_tol = (
            None
            if convergence_tol is None
            else check_finite("convergence_tol", convergence_tol, minimum=0.0)
        )
        self.check_every = check_integer("check_every", check_every, minimum=1)
        self.transition_model = transition_model
        self.planner_name: str | None = None
        self.planner_factory: PlannerFactory | None = None
        if isinstance(planner, str):
            planner_class(planner)  # an unknown name fails here, naming the known ones
            self.planner_name = planner
        else:
            self.planner_factory = planner
        self.max_sweeps = (
            None if max_sweeps is None else check_integer("max_sweeps", max_sweeps, minimum=1)
        )
        super().__init__(env, _init_setup_model=False, **kwargs)
        if self.env is not None:
            self.beta = self._beta_array(beta)
        if _init_setup_model:
            self._setup_model()

    def _resolve_planning_inputs(self) -> None:
        """Take ``reward_fn``, ``terminal_fn`` and ``grid`` from the chain where the learner
        has none (on ``load`` the archive's come first)."""
        chain = self.chain
        self.reward_fn = self.reward_fn or chain.reward_fn
        self.terminal_fn = self.terminal_fn or chain.terminal_fn
        self.grid = self.grid or chain.grid
        for name in ("reward_fn", "terminal_fn", "grid"):
            if getattr(self, name) is None:
                raise ValueError(
                    f"{type(self).__name__} needs {name}: pass it to the learner, the chain "
                    f"({chain!r}) has none"
                )
        self._check_grid()

    def _setup_model(self) -> None:
        if self.env is not None:
            self._resolve_planning_inputs()
        elif self.grid is None:
            raise ValueError(f"{type(self).__name__} needs a chain or a grid to be built")
        super()._setup_model()

    def _check_grid(self) -> None:
        assert self.grid is not None
        self._check_grid_size()
        space = self.observation_space
        if not isinstance(space, spaces.Box) or space.shape != (self.grid.ndim,):
            raise ValueError(
                f"grid of dimension {self.grid.ndim} does not fit the observation space {space}"
            )
        # a grid covering part of the space would clip observations into its border cells
        low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
        slack = 1e-6 * np.maximum(1.0, np.abs(self.grid.high - self.grid.low))
        finite_low, finite_high = np.isfinite(low), np.isfinite(high)
        if np.any(finite_low & (self.grid.low > low + slack)) or np.any(
            finite_high & (self.grid.high < high - slack)
        ):
            raise ValueError(
                f"the grid covers [{self.grid.low.tolist()}, {self.grid.high.tolist()}], less "
                f"than the observation space [{low.tolist()}, {high.tolist()}]: observations "
                "outside it would be clipped into its border cells"
            )
        if not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(f"model-based learners need Discrete actions, got {self.action_space}")

    def _check_grid_size(self) -> None:
        """Refuse a grid too large to plan on, naming its size (counted without overflow)."""
        assert self.grid is not None
        shape = self.grid.shape
        cells = math.prod(shape)
        n_actions = int(getattr(self.action_space, "n", 1))
        entries = cells * n_actions * cells
        if entries <= MAX_PLANNER_ENTRIES:
            return

        def count(x: int) -> str:
            return str(x) if x < 10**12 else f"{float(x):.3g}"

        if len(set(shape)) == 1 and len(shape) > 1:
            size = f"{shape[0]}^{len(shape)} = {count(cells)} cells"
        else:
            size = f"{count(cells)} cells (shape {shape})"
        raise ValueError(
            f"{type(self).__name__} cannot plan on this grid: it has {size}, so one level's "
            f"next-cell table (cells x {n_actions} actions x cells) would hold {count(entries)} "
            f"numbers, above MAX_PLANNER_ENTRIES = {MAX_PLANNER_ENTRIES}; pass a coarser grid "
            "(fewer bins or dimensions) or use a model-free learner"
        )

    # ------------------------------------------------------------------ setup
    @abstractmethod
    def _default_model(self, level: int) -> TransitionModel:
        """The learner's own empty transition model for ``level``."""

    def _make_model(self, level: int) -> TransitionModel:
        assert self.grid is not None
        if self.transition_model is None:
            return self._default_model(level)
        model = self.transition_model(level, self.grid, int(self.action_space.n))  # type: ignore[attr-defined]
        if not isinstance(model, TransitionModel):
            raise TypeError(
                f"transition_model({level}, ...) returned a {type(model).__name__}, which lacks "
                "the methods of TransitionModel (add, probabilities, std, state_dict, ...)"
            )
        return model

    def _live(self) -> list[str]:
        return ["models", "planner"]

    @property
    def levels(self) -> list[int]:
        """The levels this learner plans over (only the top for the single-level baselines)."""
        return [self.top] if self.top_only else list(range(self.n_fidelities))

    def _build_models(self) -> None:
        assert self.grid is not None and isinstance(self.action_space, spaces.Discrete)
        grid, A = self.grid, int(self.action_space.n)
        self.models = {k: self._make_model(k) for k in self.levels}
        centers = grid.centers()
        self._reward_table = self._tabulate_reward(centers, A)
        self._terminal = np.array([bool(self.terminal_fn(c)) for c in centers])  # type: ignore[misc]
        v_max = self.v_max_arg
        if v_max is None:
            # RMax's bound R_max / (1 - γ), but a reward paid only on entering a terminal cell is
            # paid once: the bound is the larger of the two.
            into = self._reward_table[..., self._terminal]
            going_on = self._reward_table[..., ~self._terminal]
            r_terminal = float(into.max(initial=-np.inf))
            r_going_on = float(going_on.max(initial=-np.inf))
            v_max = max(r_terminal, r_going_on / (1.0 - self.gamma), 0.0)
        self.v_max = float(v_max)
        self.reward_scale = self._scale_of(self._reward_table)
        beta = self.beta[self.levels]
        self.planner = self._planner_factory(A)(
            grid, A, self._reward_table, self._terminal, self.gamma, beta, self.v_max
        )
        self._last_check: float | None = None
        self._top_since_check = 0
        self._converged = False
        self._replan()

    @staticmethod
    def _scale_of(reward: NDArray[np.float64]) -> float:
        """The chain's reward scale: the largest ``|R|`` of the tabulated reward (1 when every
        reward is 0, where no value has a scale)."""
        scale = float(np.max(np.abs(reward), initial=0.0))
        return scale if scale > 0.0 else 1.0

    def _planner_factory(self, n_actions: int) -> PlannerFactory:
        """``planner=`` as a factory: a named planner gets this grid's `_planner_options` and a
        tolerance in the chain's reward units (`reward_scale` / `DEFAULT_TOL_DIVISOR`: an
        absolute tolerance would plan a chain with rewards ten times larger ten times more
        precisely, and its decisions would part from the original chain's within a hundred
        samples)."""
        if self.planner_factory is not None:
            return self.planner_factory
        sweeps, sparsity = self._planner_options(n_actions)
        cls = planner_class(getattr(self, "planner_name", None) or DEFAULT_PLANNER)
        tol = self.reward_scale / DEFAULT_TOL_DIVISOR
        return functools.partial(cls, max_iter=sweeps, sparsity=sparsity, tol=tol)

    def _planner_options(self, n_actions: int) -> tuple[int, float]:
        """The default planner's sweeps per replanning and sparsity, for this grid: on a large
        one (more than `LARGE_GRID_PAIRS` pairs) `LARGE_GRID_SWEEPS` sweeps and next-cell
        probabilities below `LARGE_GRID_SPARSITY` dropped, else to convergence and 1e-6."""
        assert self.grid is not None
        large = self.grid.n_cells * n_actions > LARGE_GRID_PAIRS
        sweeps = LARGE_GRID_SWEEPS if large else 1000
        if self.max_sweeps is not None:
            sweeps = self.max_sweeps
        return sweeps, LARGE_GRID_SPARSITY if large else 1e-6

    def _tabulate_reward(self, centers: NDArray[np.float64], n_actions: int) -> NDArray[np.float64]:
        """``R(c, a, c')`` on cell centres, shape ``(n_cells, n_actions, n_cells)``, or
        ``R(c')``, shape ``(n_cells,)``, for a reward with ``next_state_only = True``: one
        batched call when ``reward_fn`` takes arrays (states ``(N, d)``, actions ``(N,)``),
        else one call per entry. A ``reward_fn`` with a ``table(centers, n_actions)`` method
        (GridNav's) gives the whole table itself; it is used when it has the right shape and
        finite entries."""
        n, fn = len(centers), self.reward_fn
        assert fn is not None
        if getattr(fn, "next_state_only", False) is True:
            return self._tabulate(fn, centers, np.zeros(n, dtype=np.int64), centers)
        table = getattr(fn, "table", None)
        if callable(table):
            out = np.asarray(table(centers, n_actions), dtype=np.float64)
            if out.shape == (n, n_actions, n) and np.all(np.isfinite(out)):
                return out
        S = np.repeat(centers, n_actions * n, axis=0)
        A = np.tile(np.repeat(np.arange(n_actions), n), n)
        S2 = np.tile(centers, (n * n_actions, 1))
        return self._tabulate(fn, S, A, S2).reshape(n, n_actions, n)

    @staticmethod
    def _tabulate(
        fn: Callable[..., Any],
        S: NDArray[np.float64],
        A: NDArray[np.int64],
        S2: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """``fn`` on every row of ``(S, A, S2)``, shape ``(N,)``: batched when it can be."""
        try:
            batch = np.asarray(fn(S, A, S2), dtype=np.float64)
        except (TypeError, ValueError, IndexError):
            batch = np.empty(0)
        if batch.shape == (len(S),) and np.all(np.isfinite(batch)):
            return batch
        table = np.empty(len(S))
        for j, (s, a, s2) in enumerate(zip(S, A, S2, strict=True)):
            r = fn(s, a, s2)
            try:
                table[j] = float(r)
            except (TypeError, ValueError):
                raise ValueError(
                    f"reward_fn(s, a, s_next) must return a number, returned {r!r} for "
                    f"s={s.tolist()}, a={a}, s_next={s2.tolist()}"
                ) from None
            if not np.isfinite(table[j]):
                raise ValueError(
                    f"reward_fn(s, a, s_next) returned {table[j]} for s={s.tolist()}, a={a}, "
                    f"s_next={s2.tolist()}: rewards must be finite"
                )
        return table

    def _replan(
        self, changed: int | Sequence[int] | None = None, action: int | None = None
    ) -> None:
        """Plan again after the model of level(s) ``changed`` moved for ``action`` (``None``:
        all levels, all actions)."""
        P = [self.models[k].probabilities() for k in self.levels]
        known = [self.models[k].std() <= self.sigma_th for k in self.levels]
        todo = None
        if changed is not None:
            rows = None if action is None else [int(action)]
            levels = [changed] if isinstance(changed, int) else list(changed)
            todo = {self._plan_index(k): rows for k in levels if k in self.models}
        self.planner.plan(P, known, todo)

    def _plan_index(self, level: int) -> int:
        return self.levels.index(level)

    # ------------------------------------------------------------------ the four hooks
    def _cell(self, obs: Any) -> int:
        assert self.grid is not None
        return cell_index(self.grid, obs)

    def _argmax(
        self,
        q: NDArray[np.float64],
        deterministic: bool,
        prefer: NDArray[np.int64] | None = None,
    ) -> int:
        """Best action; ties (values within `reward_scale` / `DEFAULT_TIE_DIVISOR`) go at random,
        or (deterministic) to the largest ``prefer``, then the first index."""
        scale = getattr(self, "reward_scale", 1.0)
        best = np.flatnonzero(q >= q.max() - scale / DEFAULT_TIE_DIVISOR)
        if len(best) == 1:
            return int(best[0])
        if not deterministic:
            return int(self._rng.choice(best))
        return int(best[0] if prefer is None else best[np.argmax(prefer[best])])

    def _select_action(self, obs: Any, level: int) -> int:
        q = self.planner.Q[self._plan_index(level)][self._cell(obs)]
        return self._argmax(q, deterministic=False)

    def _uncertainty(self, obs: Any, action: int, level: int) -> float:
        return float(self.models[level].std()[self._cell(obs), int(action)])

    def _absorb(
        self, level: int, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool
    ) -> None:
        model = self.models[level]
        model.add(
            np.asarray(obs, dtype=np.float64), int(action), np.asarray(next_obs, dtype=np.float64)
        )
        # a model that shares data across levels says which levels the sample moved
        self._replan(changed=getattr(model, "changed_levels", level), action=action)
        if level == self.top and self.convergence_tol is not None:
            self._top_since_check += 1
            if self._top_since_check >= self.check_every:
                self._top_since_check = 0
                value = float(np.mean(self.planner.values(self._plan_index(self.top))))
                last = self._last_check
                if last is not None and abs(value - last) <= self.convergence_tol * abs(last):
                    self._converged = True
                self._last_check = value

    def _keep_learning(self) -> bool:
        return not self._converged

    def _greedy_action(self, obs: Any, deterministic: bool = True) -> int:
        cell = self._cell(obs)
        q = self.planner.Q[self._plan_index(self.top)][cell]
        # The learned policy exploits: among equally good actions it takes the one a model knows
        # at the highest level, not one whose value is only the optimism for an unknown pair
        # (with v_max equal to the goal's reward, "unknown" ties with "reaches the goal").
        known_at = np.full(len(q), -1)
        for k in self.levels:
            known_at[self.models[k].std()[cell] <= self.sigma_th] = k
        return self._argmax(q, deterministic=deterministic, prefer=known_at)

    def value(self, obs: Any, level: int | None = None) -> float:
        """The planner's ``V(s)`` at a level (default the top), e.g. ``V(s0)`` for the plots."""
        k = self.top if level is None else level
        return float(self.planner.values(self._plan_index(k))[self._cell(obs)])

    def q_values(self, level: int | None = None) -> NDArray[np.float64]:
        """``Q(c, a)`` of a level (default the top), shape ``(n_cells, n_actions)``."""
        return self.planner.Q[self._plan_index(self.top if level is None else level)].copy()

    def std_table(self, level: int | None = None) -> NDArray[np.float64]:
        """The transition model's std of a level (default the top) on every pair, shape
        ``(n_cells, n_actions)`` (the heatmap experiment's map)."""
        return np.asarray(self.models[self.top if level is None else level].std()).copy()

    def level_stats(self, probe_obs: Any = None) -> dict[str, list[float]]:
        """Σ of ``V`` over every planner cell and the mean std over every pair, per level in
        ``levels`` (``probe_obs`` is not needed: the grid is the state set)."""
        return {
            "sum_v": [float(self.planner.values(self._plan_index(k)).sum()) for k in self.levels],
            "mean_std": [float(np.mean(self.models[k].std())) for k in self.levels],
        }

    def _train_stats(self) -> dict[str, float]:
        stats: dict[str, float] = {}
        for k in self.levels:
            stats[f"known_pairs_{k}"] = float(np.mean(self.models[k].std() <= self.sigma_th))
            stats[f"model_samples_{k}"] = float(self.models[k].n)
        return stats

    # ------------------------------------------------------------------ save / load
    def _learned_state(self) -> dict[str, Any]:
        return {
            "models": {k: m.state_dict() for k, m in self.models.items()},
            "Q": [q.copy() for q in self.planner.Q],
            "last_check": self._last_check,
            "converged": self._converged,
        }

    def _restore_learned(self, state: dict[str, Any]) -> None:
        for k, s in state["models"].items():
            self.models[int(k)].load_state_dict(s)
        saved = [np.array(q) for q in state["Q"]]
        self.planner.Q = [q.copy() for q in saved]
        self._last_check = state["last_check"]
        self._converged = bool(state["converged"])
        self._replan()
        # the replan compiles the restored models into the planner; the values stay the saved
        # ones, so the loaded learner acts as the saved one did (on a large grid a replan sweeps
        # only a few times, which would move them)
        self.planner.Q = saved
