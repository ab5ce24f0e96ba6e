"""The incremental planner (prioritised sweeping) against full multi-fidelity value iteration."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from numpy.typing import NDArray

from mf_agents.model_based import GPVIMFRL, RMaxMFRL
from mf_agents.model_based.planner import (
    MultiFidelityValueIteration,
    PrioritisedSweeping,
    gaussian_cell_expectation,
    gaussian_cell_probabilities,
    planner_class,
)
from mf_gym import Grid

GRID = Grid(low=[0.0, 0.0], high=[9.0, 9.0], shape=(9, 9))
MOVES = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
GAMMA, TOL = 0.95, 1e-3
#: The stopping rule leaves every residual at most γ·tol, so Q is this close to the fixed point.
BOUND = GAMMA * TOL / (1.0 - GAMMA)


def _rows(
    rng: np.random.Generator, a: int, shift: float, std: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Next-cell rows of action ``a`` at every cell: a move, a common drift, per-row std."""
    centers = GRID.centers()
    drift = shift * rng.standard_normal(2)
    return gaussian_cell_probabilities(GRID, centers + MOVES[a] + drift, std)


def _problem(
    levels: int, per_cell_reward: bool, seed: int
) -> tuple[dict[str, object], list[NDArray[np.float64]], list[NDArray[np.bool_]]]:
    rng = np.random.default_rng(seed)
    n, A = GRID.n_cells, len(MOVES)
    terminal = np.zeros(n, dtype=bool)
    terminal[n - 1] = True
    if per_cell_reward:
        reward = np.where(terminal, 100.0, -1.0)
    else:
        reward = rng.uniform(-1.0, 1.0, size=(n, A, n))
        reward[..., n - 1] = 100.0
    # level i sends a cell to its neighbour at level i - 1 (a non-trivial ρ)
    shifted = np.roll(np.arange(n), 1)
    options = {
        "grid": GRID,
        "n_actions": A,
        "reward": reward,
        "terminal": terminal,
        "gamma": GAMMA,
        "beta": np.array([0.0] + [2.0] * (levels - 1)),
        "v_max": 100.0,
        "cell_maps": [shifted] * (levels - 1),
    }
    P = [
        np.stack([_rows(rng, a, 0.3, np.full(n, 0.4)) for a in range(A)], axis=1)
        for _ in range(levels)
    ]
    known = [np.zeros((n, A), dtype=bool) for _ in range(levels)]
    return options, P, known


def _exact(options: dict[str, object], P: list, known: list) -> list[NDArray[np.float64]]:
    full = MultiFidelityValueIteration(**options, tol=1e-11, max_iter=100_000)  # type: ignore[arg-type]
    return full.plan(P, known)


def _residual(planner: MultiFidelityValueIteration, known: list) -> float:
    """Largest Bellman residual of ``planner.Q`` on ``planner``'s compiled model."""
    n, A = planner.grid.n_cells, planner.n_actions
    source = np.full(n * A, -1)
    worst = 0.0
    sources = []
    for i in range(planner.d - 1, -1, -1):
        source = np.where((source < 0) & known[i].reshape(-1), i, source)
        sources.insert(0, source)
    for i, src in enumerate(sources):
        V = planner.values(i)
        if i == 0:
            b = np.full(n * A, planner.v_max)
        else:
            b = (planner.Q[i - 1][planner.cell_maps[i - 1]] + planner.beta[i]).reshape(-1)
        for k in range(i, planner.d):
            back = np.stack([T @ V for T in planner._T[k]], axis=1)
            b = np.where(src == k, (planner._R[k] + planner.gamma * back).reshape(-1), b)
        worst = max(worst, float(np.max(np.abs(b - planner.Q[i].reshape(-1)))))
    return worst


@pytest.mark.parametrize(
    ("levels", "per_cell_reward"), [(2, True), (3, False)], ids=["2 levels", "3 levels"]
)
def test_matches_full_value_iteration_after_every_model_update(
    levels: int, per_cell_reward: bool
) -> None:
    options, P, known = _problem(levels, per_cell_reward, seed=levels)
    rng = np.random.default_rng(10 + levels)
    n, A = GRID.n_cells, len(MOVES)
    planner = PrioritisedSweeping(**options, tol=TOL)  # type: ignore[arg-type]
    planner.plan(P, known)
    through_watch = 0
    for step in range(60):
        # one (level, action) moves, as after a sample: every row a little (a GP update),
        # sometimes a lot (the support moves), and some more pairs become known
        k, a = int(rng.integers(levels)), int(rng.integers(A))
        shift = 0.02 if step % 3 else 0.5
        std = np.full(n, rng.uniform(0.25, 0.45))
        P[k][:, a, :] = _rows(rng, a, shift, std)
        newly = (rng.random(n) < 0.15) & ~known[k][:, a]
        known[k][newly, a] = True
        planner.plan(P, known, {k: [a]})
        # a small move is read through the watched cells: only the new pairs in full
        through_watch += shift < 0.1 and planner.rows_read == newly.sum()
        exact = _exact(options, P, known)
        for i in range(levels):
            np.testing.assert_allclose(planner.Q[i], exact[i], rtol=0.0, atol=BOUND)
        assert _residual(planner, known) <= GAMMA * TOL + 1e-9
    assert through_watch >= 30
    # the compiled model is the one value iteration compiles
    reference = MultiFidelityValueIteration(**options)  # type: ignore[arg-type]
    reference.plan(P, known)
    for k in range(levels):
        for a in range(A):
            np.testing.assert_allclose(
                planner._T[k][a].toarray(), reference._T[k][a].toarray(), rtol=0, atol=1e-12
            )
        np.testing.assert_allclose(planner._R[k], reference._R[k], rtol=0, atol=1e-12)


def test_a_change_at_a_lower_level_reaches_the_unknown_pairs_above() -> None:
    options, P, known = _problem(3, per_cell_reward=True, seed=0)
    planner = PrioritisedSweeping(**options, tol=TOL)  # type: ignore[arg-type]
    known[0][:, :] = True
    planner.plan(P, known)
    before = [q.copy() for q in planner.Q]
    # only level 0's model moves; levels 1 and 2 know nothing and take Q_0 + β through ρ
    P[0][:, 0, :] = np.roll(P[0][:, 0, :], 1, axis=1)
    planner.plan(P, known, {0: [0]})
    assert np.max(np.abs(planner.Q[2] - before[2])) > 10 * BOUND
    exact = _exact(options, P, known)
    for i in range(3):
        np.testing.assert_allclose(planner.Q[i], exact[i], rtol=0.0, atol=BOUND)
    shifted = options["cell_maps"][0]  # type: ignore[index]
    np.testing.assert_allclose(planner.Q[1], planner.Q[0][shifted] + 2.0, rtol=0, atol=1e-12)


def test_values_set_from_outside_and_a_capped_budget_still_converge() -> None:
    options, P, known = _problem(2, per_cell_reward=True, seed=1)
    known[1][:, :] = True  # no optimism left: the goal's value must travel across the grid
    planner = PrioritisedSweeping(**options, tol=TOL, max_iter=3)  # type: ignore[arg-type]
    planner.plan(P, known)
    exact = _exact(options, P, known)
    assert np.max(np.abs(planner.Q[1] - exact[1])) > BOUND  # three rounds are not enough
    for _ in range(200):  # the residuals stay queued: further calls finish the job
        planner.plan(P, known, {})
    for i in range(2):
        np.testing.assert_allclose(planner.Q[i], exact[i], rtol=0.0, atol=BOUND)
    # a loaded learner puts its saved values back: the next call starts from them
    planner.Q = [q + 5.0 for q in exact]
    planner.max_iter = 1000
    planner.plan(P, known, {})
    for i in range(2):
        np.testing.assert_allclose(planner.Q[i], exact[i], rtol=0.0, atol=BOUND)


def test_rows_that_do_not_sum_to_one_are_renormalised_as_value_iteration_does() -> None:
    options, P, known = _problem(2, per_cell_reward=False, seed=2)
    for k in range(2):
        known[k][::2, :] = True
    planner = PrioritisedSweeping(**options, tol=TOL)  # type: ignore[arg-type]
    planner.plan(P, known)
    for step in range(5):
        P[1][:, 3, :] *= 0.9  # a model whose rows are not distributions
        P[1][:, 3, step] += 0.05
        planner.plan(P, known, {1: [3]})
        exact = _exact(options, P, known)
        for i in range(2):
            np.testing.assert_allclose(planner.Q[i], exact[i], rtol=0.0, atol=BOUND)


def test_bad_options_are_refused() -> None:
    options, _, _ = _problem(2, per_cell_reward=True, seed=0)
    with pytest.raises(ValueError, match="watch"):
        PrioritisedSweeping(**options, watch=0.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="refresh_every"):
        PrioritisedSweeping(**options, refresh_every=0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"unknown planner 'dijkstra'.*prioritised"):
        planner_class("dijkstra")
    with pytest.raises(ValueError, match="unknown planner"):
        GPVIMFRL(gym.make("mf_gym/ChainWalk-v0"), planner="dijkstra")


@pytest.mark.parametrize("cls", [GPVIMFRL, RMaxMFRL], ids=lambda c: c.__name__)
def test_learners_plan_incrementally_by_default_and_keep_value_iteration(cls: type) -> None:
    model = cls(gym.make("mf_gym/GridNav-v0"), seed=0)
    assert type(model.planner) is PrioritisedSweeping
    assert model.planner.max_iter == 1000 and model.planner.sparsity == 1e-6
    seen: list[tuple[list, list]] = []  # the models and known pairs the learner planned with
    plan = model.planner.plan

    def recording(P: list, known: list, changed: dict | None = None) -> object:
        seen[:] = [(P, known)]  # the tables move only on the next sample
        return plan(P, known, changed)

    model.planner.plan = recording  # type: ignore[method-assign]
    model.learn(150)
    P, known = seen[-1]
    full = MultiFidelityValueIteration(
        model.grid,
        4,
        model._reward_table,
        model._terminal,
        model.gamma,
        model.beta[model.levels],
        model.v_max,
        tol=1e-11,
        max_iter=100_000,
    )
    exact = full.plan(P, known)
    bound = model.gamma * model.planner.tol / (1 - model.gamma)
    for i in range(len(model.levels)):
        np.testing.assert_allclose(model.planner.Q[i], exact[i], rtol=0.0, atol=bound)
    old = cls(gym.make("mf_gym/GridNav-v0"), seed=0, planner="value-iteration")
    assert type(old.planner) is MultiFidelityValueIteration
    assert old.planner.max_iter == 1000 and old.planner.sparsity == 1e-6


def _cell_probabilities_by_formula(
    grid: Grid, mean: NDArray[np.float64], std: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The projection written out: per dimension Φ at the edges (outer ones at ±∞), the
    differences, and their product over dimensions."""
    from scipy.stats import norm

    m = mean.shape[0]
    s = np.broadcast_to(std[:, None] if std.ndim == 1 else std, mean.shape)
    out = np.ones((m, 1))
    for k, n in enumerate(grid.shape):
        edges = grid.low[k] + grid.width[k] * np.arange(n + 1)
        cdf = norm.cdf((edges[None, :] - mean[:, k : k + 1]) / s[:, k : k + 1])
        cdf[:, 0], cdf[:, -1] = 0.0, 1.0
        out = (out[:, :, None] * np.diff(cdf, axis=1)[:, None, :]).reshape(m, -1)
    return out


@pytest.mark.parametrize("shape", [(9, 9), (5,), (3, 4, 5), (1, 6)])
def test_cell_probabilities_match_the_formula_and_fill_a_table_slice(shape: tuple) -> None:
    rng = np.random.default_rng(len(shape))
    grid = Grid(low=np.zeros(len(shape)), high=1.5 * np.array(shape, float), shape=shape)
    mean = rng.uniform(-1.0, 9.0, (13, len(shape)))
    for std in (rng.uniform(0.1, 2.0, 13), rng.uniform(0.1, 2.0, (13, len(shape)))):
        expected = _cell_probabilities_by_formula(grid, mean, std)
        got = gaussian_cell_probabilities(grid, mean, std)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(got.sum(axis=1), 1.0, rtol=1e-12)
        table = np.zeros((13, 3, grid.n_cells), dtype=np.float32)
        assert gaussian_cell_probabilities(grid, mean, std, out=table[:, 1, :]) is not None
        np.testing.assert_allclose(table[:, 1, :], expected, rtol=1e-6, atol=1e-7)
        assert not table[:, 0, :].any() and not table[:, 2, :].any()


@pytest.mark.parametrize("shape", [(9, 9), (5,), (1, 6), (21, 21)])
def test_cell_expectation_is_the_rows_times_the_values(shape: tuple) -> None:
    rng = np.random.default_rng(7)
    grid = Grid(low=np.zeros(len(shape)), high=1.5 * np.array(shape, float), shape=shape)
    m = 17
    mean = rng.uniform(-2.0, 1.5 * max(shape) + 2.0, (m, len(shape)))
    std = np.concatenate([rng.uniform(0.05, 3.0, m - 2), [1e-12, 40.0]])  # point mass, wide
    rows = gaussian_cell_probabilities(grid, mean, std)
    shared = rng.uniform(-5.0, 100.0, grid.n_cells)
    np.testing.assert_allclose(
        gaussian_cell_expectation(grid, mean, std, shared), rows @ shared, rtol=1e-12, atol=1e-12
    )
    own = rng.uniform(-5.0, 100.0, (m, grid.n_cells))
    np.testing.assert_allclose(
        gaussian_cell_expectation(grid, mean, std, own),
        np.einsum("mc,mc->m", rows, own),
        rtol=1e-12,
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="values must have shape"):
        gaussian_cell_expectation(grid, mean, std, shared[:-1])


def test_cell_expectation_refuses_three_dimensions() -> None:
    grid = Grid(low=np.zeros(3), high=np.ones(3) * 3, shape=(3, 3, 3))
    with pytest.raises(ValueError, match="1 or 2 dimensions"):
        gaussian_cell_expectation(grid, np.zeros((1, 3)), np.ones(1), np.zeros(27))


def test_float32_tables_and_pairs_that_stop_being_known() -> None:
    """A large grid's float32 next-cell table, and a mask that loses pairs (GP-VI-MFRL's
    doubted pairs plan as unknown): still value iteration's answer after every update."""
    options, P64, known = _problem(2, per_cell_reward=False, seed=5)
    P = [p.astype(np.float32) for p in P64]
    rng = np.random.default_rng(5)
    n, A = GRID.n_cells, len(MOVES)
    for k in range(2):
        known[k][rng.random((n, A)) < 0.5] = True
    planner = PrioritisedSweeping(**options, tol=TOL)  # type: ignore[arg-type]
    planner.plan(P, known)
    for step in range(20):
        k, a = step % 2, int(rng.integers(A))
        P[k][:, a, :] = _rows(rng, a, 0.05, np.full(n, 0.35)).astype(np.float32)
        flip = rng.random(n) < 0.2
        known[k][flip, a] = ~known[k][flip, a]  # some pairs become known, others unknown
        planner.plan(P, known, {k: [a]})
        exact = _exact(options, P, known)
        for i in range(2):
            np.testing.assert_allclose(planner.Q[i], exact[i], rtol=0.0, atol=BOUND)
        assert _residual(planner, known) <= GAMMA * TOL + 1e-9


def test_cell_probabilities_far_means_and_bad_input() -> None:
    grid = Grid(low=[0.0, 0.0], high=[5.0, 5.0], shape=(5, 5))
    mean = np.array([[1e300, -1e300], [2.5, 2.5]])
    rows = gaussian_cell_probabilities(grid, mean, np.array([1.0, 1e-12]))
    assert rows[0, 4 * 5 + 0] == 1.0 and rows[0].sum() == 1.0  # far away: the border cell
    assert rows[1, 2 * 5 + 2] == 1.0  # a point mass in its own cell
    with pytest.raises(ValueError, match="finite"):
        gaussian_cell_probabilities(grid, np.array([[np.nan, 1.0]]), np.ones(1))
    with pytest.raises(ValueError, match="finite"):
        gaussian_cell_expectation(grid, np.ones((1, 2)), np.array([np.inf]), np.zeros(25))
    with pytest.raises(ValueError, match="shape"):
        gaussian_cell_probabilities(grid, np.ones((2, 3)), np.ones(2))
