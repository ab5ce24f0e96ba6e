"""GP-VI-MFRL's compiled bookkeeping against the numpy it replaced: the doubt test, the typical
moves kept sorted, the one-state cell index and the GP model's row description."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.model_based import GPVIMFRL, _sweeping
from mf_agents.model_based.gpvi import FITTED_SELF_CORRECTING, _SortedMoves
from mf_agents.model_based.models import PLAN_NOISE, GPTransitionModel
from mf_agents.model_based.planner import (
    MultiFidelityValueIteration,
    cell_index,
    gaussian_cell_probabilities,
)
from mf_gym import Grid


def numpy_doubts(
    grid: Grid,
    std: np.ndarray,
    own: np.ndarray,
    means: np.ndarray,
    moves: np.ndarray,
    P: np.ndarray,
    reward: np.ndarray,
    future: np.ndarray,
    sigma_th: float,
    margin: float,
) -> np.ndarray:
    """The doubt test as GP-VI-MFRL computed it in numpy before it was compiled."""
    known = std <= sigma_th
    cells, acts = np.nonzero(known & (own == 0))
    apart = np.abs(means[cells, acts] - moves[acts]).max(axis=1) > sigma_th
    cells, acts = cells[apart], acts[apart]
    doubt = np.zeros_like(known)
    if not len(cells):
        return doubt
    target = (reward[None, :] if reward.ndim == 1 else reward[cells, acts, :]) + future[None, :]
    rows = np.asarray(P[cells, acts, :], dtype=np.float64)
    predicted = np.einsum("mc,mc->m", rows, target)
    width = grid.width
    spread = np.sqrt(std[cells, acts] ** 2 + PLAN_NOISE)[:, None] * width
    typical_rows = gaussian_cell_probabilities(
        grid, grid.centers()[cells] + moves[acts] * width, spread
    )
    typical = np.einsum("mc,mc->m", typical_rows, target)
    worse = predicted < typical - margin
    doubt[cells[worse], acts[worse]] = True
    return doubt


def compiled_doubts(
    grid: Grid,
    std: np.ndarray,
    own: np.ndarray,
    means: np.ndarray,
    moves: np.ndarray,
    P: np.ndarray,
    row_std: np.ndarray | None,
    reward: np.ndarray,
    future: np.ndarray,
    sigma_th: float,
    margin: float,
) -> tuple[np.ndarray, int]:
    out = np.ones(std.shape, dtype=bool)  # every entry must be written
    n = grid.n_cells
    count = _sweeping.doubts(
        std,
        own,
        means,
        moves,
        P,
        std if row_std is None else row_std,
        row_std is not None,
        reward.reshape(1 if reward.ndim == 1 else -1, n),
        reward.ndim == 1,
        future,
        grid.centers(),
        grid.low,
        grid.width,
        np.asarray(grid.shape, dtype=np.int64),
        sigma_th,
        PLAN_NOISE,
        margin,
        out,
    )
    return out, count


def random_level(
    grid: Grid, n_actions: int, rng: np.random.Generator, per_cell: bool
) -> dict[str, Any]:
    """A level's tables as a GP model would hold them, with Gaussian next-cell rows."""
    n, d = grid.n_cells, grid.ndim
    std = rng.uniform(0.0, 0.9, size=(n, n_actions))
    own = (rng.uniform(size=(n, n_actions)) < 0.2).astype(np.int64)
    moves = rng.choice([-1.0, 0.0, 1.0], size=(n_actions, d))
    # mostly the typical move, some pairs predicted a hit (no move) or half way
    means = np.repeat(moves[None], n, axis=0) + rng.choice(
        [0.0, 0.0, -0.4, -1.0, 0.7], size=(n, n_actions, d)
    ) * (rng.uniform(size=(n, n_actions, 1)) < 0.6)
    row_std = rng.uniform(0.05, 0.6, size=(n, n_actions))
    P = np.empty((n, n_actions, n))
    for a in range(n_actions):
        mean = grid.centers() + means[:, a, :] * grid.width
        gaussian_cell_probabilities(grid, mean, row_std[:, a, None] * grid.width, out=P[:, a, :])
    shape = (n,) if per_cell else (n, n_actions, n)
    reward = rng.choice([0.0, 0.0, 1.0, -5.0], size=shape) + rng.normal(0.0, 0.1, size=shape)
    future = rng.uniform(0.0, 10.0, size=n)
    return dict(std=std, own=own, means=means, moves=moves, P=P, row_std=row_std,
                reward=reward, future=future)  # fmt: skip


GRIDS = {
    "1-D": Grid([0.0], [9.0], (9,)),
    "2-D": Grid([0.0, -1.0], [6.0, 4.0], (6, 5)),
    "3-D": Grid([0.0, 0.0, 0.0], [3.0, 4.0, 6.0], (3, 4, 3)),
}


@pytest.mark.parametrize("per_cell", [False, True], ids=["R(c,a,c')", "R(c')"])
@pytest.mark.parametrize("name", list(GRIDS))
def test_compiled_doubts_equal_the_numpy_test(name: str, per_cell: bool) -> None:
    grid = GRIDS[name]
    rng = np.random.default_rng(7)
    apart_but_trusted = doubted = 0
    for _ in range(20):
        t = random_level(grid, 3, rng, per_cell)
        args = (t["std"], t["own"], t["means"], t["moves"], t["P"])
        tail = (t["reward"], t["future"], 0.5, 1e-6)
        expected = numpy_doubts(grid, *args, *tail)
        got, count = compiled_doubts(grid, *args, None, *tail)  # reading the rows
        np.testing.assert_array_equal(got, expected)
        assert count == expected.sum()
        # the rows summed over their Gaussians' footprints: the same doubts
        got, _ = compiled_doubts(grid, *args, t["row_std"], *tail)
        np.testing.assert_array_equal(got, expected)
        known = (t["std"] <= 0.5) & (t["own"] == 0)
        apart = np.abs(t["means"] - t["moves"][None]).max(axis=2) > 0.5
        apart_but_trusted += int((known & apart & ~expected).sum())
        doubted += int(expected.sum())
    assert doubted > 20 and apart_but_trusted > 20, "both outcomes of the value test occur"


def test_compiled_doubts_read_float32_rows() -> None:
    grid = GRIDS["2-D"]
    t = random_level(grid, 3, np.random.default_rng(3), per_cell=False)
    P32 = t["P"].astype(np.float32)
    args = (t["std"], t["own"], t["means"], t["moves"])
    tail = (t["reward"], t["future"], 0.5, 1e-6)
    expected = numpy_doubts(grid, *args, P32, *tail)
    got, _ = compiled_doubts(grid, *args, P32, None, *tail)
    np.testing.assert_array_equal(got, expected)
    assert expected.any()


def test_sorted_moves_give_numpys_median_as_samples_arrive() -> None:
    rng = np.random.default_rng(0)
    keeper = _SortedMoves(2)
    levels: list[np.ndarray] = [np.empty((0, 2)), np.empty((0, 2))]
    np.testing.assert_array_equal(keeper.update(levels), [0.0, 0.0])  # no samples: no move
    for step in range(300):
        k = int(rng.integers(2))
        batch = np.round(rng.normal(0.0, 1.0, size=(int(rng.integers(1, 3)), 2)), 1)  # ties
        levels[k] = np.concatenate([levels[k], batch])
        got = keeper.update(levels)
        expected = np.median(np.concatenate(levels), axis=0)
        np.testing.assert_array_equal(got, expected)  # to the bit, odd and even counts
        if step == 150:  # a level's data replaced by fewer samples: sorted again
            levels[0] = levels[0][:3].copy()
            np.testing.assert_array_equal(
                keeper.update(levels), np.median(np.concatenate(levels), axis=0)
            )


class _OwnGrid(Grid):
    def cell_of(self, states: Any) -> Any:  # a grid with its own (here: shifted) cells
        return np.asarray(super().cell_of(states)) * 0 + 1


def test_cell_index_is_cell_of_for_one_state() -> None:
    rng = np.random.default_rng(1)
    for grid in (GRIDS["2-D"], GRIDS["3-D"], Grid([0.0], [1.0], (1,))):
        span = grid.high - grid.low
        for _ in range(500):
            s = grid.low - 0.3 * span + 1.6 * span * rng.uniform(size=grid.ndim)  # outside too
            assert cell_index(grid, s) == int(grid.cell_of(s))
        edge = grid.low + grid.width  # on a cell border
        assert cell_index(grid, edge) == int(grid.cell_of(edge))
    own = _OwnGrid([0.0, 0.0], [2.0, 2.0], (2, 2))
    assert cell_index(own, np.array([0.5, 0.5])) == 1, "a grid's own cell_of is used"


@pytest.mark.parametrize("fit", [True, False], ids=["fitted", "paper"])
def test_gp_models_rows_are_the_gaussians_row_std_describes(fit: bool) -> None:
    grid = gym.make("mf_gym/GridNav-v0").unwrapped.grid  # type: ignore[attr-defined]
    model = GPTransitionModel(grid, 4, fit=fit)
    rng = np.random.default_rng(2)
    for _ in range(30):
        s = np.floor(rng.uniform(0, 21, size=2)) + 0.5
        model.add(s, int(rng.integers(4)), s + rng.choice([0.0, 1.0], size=2))
    for a in range(4):
        mean = grid.centers() + model.means()[:, a, :] * grid.width
        rows = gaussian_cell_probabilities(grid, mean, model.row_std()[:, a, None] * grid.width)
        np.testing.assert_array_equal(model.probabilities()[:, a, :], rows)
    if fit:
        np.testing.assert_array_equal(model.row_std(), np.sqrt(PLAN_NOISE))


def test_a_run_keeps_the_numpy_doubts_and_typical_moves_at_every_step() -> None:
    """During a GridNav run with the defaults (fitted kernels), every replanning's doubts and
    typical moves equal the numpy test's and a fresh median's."""
    model = GPVIMFRL(gym.make("mf_gym/GridNav-v0"), seed=1, **FITTED_SELF_CORRECTING)
    assert model.grid is not None
    grid = model.grid
    compiled = model._doubts
    checked = {"calls": 0, "doubts": 0}

    def checking(m: Any, P: Any, std: Any, moves: Any, V: Any, out: Any) -> None:
        compiled(m, P, std, moves, V, out)
        levels = [model.models[k] for k in model.levels]
        np.testing.assert_array_equal(moves, model._typical_moves(levels))
        future = model.gamma * V * ~model._terminal
        margin = 1e-6 * max(1.0, abs(model.v_max))
        expected = numpy_doubts(
            grid, std, m.own_counts(), m.means(), moves, P, model._reward_table, future,
            model.sigma_th, margin,
        )  # fmt: skip
        np.testing.assert_array_equal(out, expected)
        checked["calls"] += 1
        checked["doubts"] += int(expected.sum())

    model._doubts = checking  # type: ignore[method-assign]
    model.learn(400)
    assert checked["calls"] >= 2 * 400 and checked["doubts"] > 0


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("name", list(GRIDS))
def test_writing_over_the_spans_gives_the_full_rows(name: str, dtype: type) -> None:
    """A table column rewritten again and again over its rows' spans equals the full write,
    for narrow rows and wide ones, means inside and far outside the box."""
    grid = GRIDS[name]
    n, d = grid.n_cells, grid.ndim
    arrays = (grid.low, grid.width, np.asarray(grid.shape, dtype=np.int64))
    rng = np.random.default_rng(5)
    full = np.zeros((n, 3, n), dtype=dtype)
    over = np.zeros((n, 3, n), dtype=dtype)
    span = np.zeros((n, 3, 2), dtype=np.int64)
    for sd in (0.1, 0.1, 0.6, 0.05, 2.0, 0.1, 1e-9):
        mean = grid.centers() + rng.normal(0.0, 1.5, size=(n, d)) * grid.width
        mean[0] += 100.0  # far outside: the border cell
        std = np.full((n, d), sd) * rng.uniform(0.5, 1.5, size=(n, 1)) * grid.width
        _sweeping.cell_probabilities(*arrays, mean, std, full[:, 1, :])
        _sweeping.cell_probabilities_over(*arrays, mean, std, over[:, 1, :], span[:, 1, :])
        np.testing.assert_array_equal(over, full)
        np.testing.assert_allclose(over[:, 1, :].sum(axis=1), 1.0, rtol=1e-5)
        inside = np.zeros((n, n), dtype=bool)
        for r, (start, stop) in enumerate(span[:, 1]):
            inside[r, start:stop] = True
        assert not np.any(over[:, 1, :][~inside]), "zero outside the recorded spans"


def test_changed_columns_is_numpys_any_over_cells() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        new = rng.uniform(size=(30, 5)) < 0.5
        old = new.copy()
        flip = rng.integers(0, 30, size=int(rng.integers(0, 4))), rng.integers(0, 5, size=1)
        old[flip] = ~old[flip]
        np.testing.assert_array_equal(
            _sweeping.changed_columns(new, old), np.any(new != old, axis=0)
        )


def test_values_are_the_max_over_actions_zero_at_terminal_cells() -> None:
    grid = GRIDS["2-D"]
    rng = np.random.default_rng(6)
    terminal = rng.uniform(size=grid.n_cells) < 0.2
    planner = MultiFidelityValueIteration(
        grid, 3, np.zeros(grid.n_cells), terminal, 0.9, np.zeros(1), 1.0
    )
    planner.Q[0] = rng.normal(size=(grid.n_cells, 3))
    np.testing.assert_array_equal(planner.values(0), planner.Q[0].max(axis=1) * ~terminal)
