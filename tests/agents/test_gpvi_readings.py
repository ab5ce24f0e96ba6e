"""GP-VI-MFRL on laser readings: the reading grid, large-grid planning, thresholds in cells."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.model_based import GPVIMFRL
from mf_agents.model_based.base import (
    LARGE_GRID_SPARSITY,
    LARGE_GRID_SWEEPS,
    MAX_PLANNER_ENTRIES,
)
from mf_agents.model_based.models import GPTransitionModel
from mf_agents.model_based.planner import gaussian_cell_probabilities
from mf_gym import Grid
from mf_gym.envs.lasernav import reading_grid
from mf_gym.envs.testing import make_chainwalk
from mf_gym.envs.testing.chainwalk import GOAL_REWARD, SMALL_GOAL_REWARD


@pytest.mark.parametrize(
    "n_beams", [6, pytest.param(7, marks=pytest.mark.slow)], ids=["6 beams", "7 beams"]
)
def test_gpvi_mfrl_runs_on_lasernav_with_its_defaults(n_beams: int) -> None:
    env_id = "mf_gym/LaserNav-v0"
    model = GPVIMFRL(gym.make(env_id, n_beams=n_beams), seed=0)
    n = 3**n_beams
    assert model.grid is not None and model.grid.shape == (3,) * n_beams
    # 3^6 or 3^7 cells x 19 actions: the large-grid planner, the reward per next cell
    assert model.planner.max_iter == LARGE_GRID_SWEEPS
    assert model.planner.sparsity == LARGE_GRID_SPARSITY
    assert model._reward_table.shape == (n,)
    best = n_beams * model.grid.center(n - 1)[0]  # every beam in the farthest bin
    assert model.v_max == pytest.approx(best / (1 - model.gamma))
    model.learn(30)
    assert model.num_timesteps == 30
    level0 = model.models[0]
    assert level0.n == model.samples_per_fidelity[0] > 0
    # the pairs it tried become known at its level within a few hundred samples (the kernel is
    # fitted at 20 samples, and its fitted noise keeps a pair unknown for its first few visits:
    # on 7 beams, seed 0, the first pair is known after 60), and the planner backs them up
    # with the model
    while not np.any(level0.std() <= model.sigma_th) and model.num_timesteps < 300:
        model.learn(10, reset_num_timesteps=False)
    assert np.any(level0.std() <= model.sigma_th)
    assert model.planner._T[0][int(np.argmax([T.nnz for T in model.planner._T[0]]))].nnz > 0
    obs, _ = gym.make(env_id, n_beams=n_beams).reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert 0 <= int(action) < 19


def test_gpvi_refuses_lasernav180_naming_the_grid_size() -> None:
    with pytest.raises(ValueError, match=r"3\^180 = 7.62e\+85 cells.*MAX_PLANNER_ENTRIES"):
        GPVIMFRL(gym.make("mf_gym/LaserNav180-v0"))


def test_a_grid_just_above_the_planner_limit_is_refused() -> None:
    # ChainWalk has 2 actions: n^2 * 2 entries per level
    over = int(np.sqrt(MAX_PLANNER_ENTRIES / 2)) + 1
    with pytest.raises(ValueError, match=rf"{over} cells \(shape \({over},\)\)"):
        GPVIMFRL(make_chainwalk(), grid=Grid([-0.5], [9.5], (over,)))


def _next_only(s: object, a: object, s_next: np.ndarray) -> np.ndarray | float:
    pos = np.rint(np.asarray(s_next, dtype=np.float64)[..., 0])
    r = np.where(pos >= 9, GOAL_REWARD, np.where(pos <= 0, SMALL_GOAL_REWARD, 0.0))
    return float(r) if r.ndim == 0 else r


class _NextOnly:
    """The same reward, saying that it reads ``s_next`` only."""

    next_state_only = True

    def __call__(self, s: object, a: object, s_next: np.ndarray) -> np.ndarray | float:
        return _next_only(s, a, s_next)


def test_reward_per_next_cell_plans_as_the_full_table() -> None:
    full = GPVIMFRL(make_chainwalk(), reward_fn=_next_only, seed=3)
    per_cell = GPVIMFRL(make_chainwalk(), reward_fn=_NextOnly(), seed=3)
    assert full._reward_table.shape == (10, 2, 10) and per_cell._reward_table.shape == (10,)
    assert per_cell.v_max == full.v_max
    full.learn(150)
    per_cell.learn(150)
    np.testing.assert_array_equal(full.samples_per_fidelity, per_cell.samples_per_fidelity)
    for k in (0, 1):
        np.testing.assert_allclose(per_cell.q_values(k), full.q_values(k), rtol=1e-12, atol=1e-9)


def test_small_grids_plan_to_convergence() -> None:
    model = GPVIMFRL(gym.make("mf_gym/GridNav-v0"))
    assert model.planner.max_iter == 1000 and model.planner.sparsity == 1e-6
    assert GPVIMFRL(make_chainwalk(), max_sweeps=7).planner.max_iter == 7
    with pytest.raises(ValueError, match="max_sweeps"):
        GPVIMFRL(make_chainwalk(), max_sweeps=0)


@pytest.mark.parametrize("scale", [(1.0, 1.0), (3.0, 0.5)])
def test_transition_model_is_in_cells_whatever_the_units(scale: tuple[float, float]) -> None:
    """The same transitions measured in other units (each dimension its own factor) on the
    grid scaled alike: the same std and the same next-cell distribution, so σ_th, σ_th^sum
    and the kernel, all in cells, mean the same on both."""
    c = np.asarray(scale)
    unit = Grid([0.0, 0.0], [5.0, 4.0], (5, 4))
    scaled = Grid(unit.low * c, unit.high * c, unit.shape)
    a, b = GPTransitionModel(unit, 2), GPTransitionModel(scaled, 2)
    rng = np.random.default_rng(0)
    for _ in range(6):
        s = rng.uniform([0, 0], [5, 4])
        s2 = np.clip(s + rng.normal(0, 0.7, 2), 0, [5, 4])
        a.add(s, 1, s2)
        b.add(s * c, 1, s2 * c)
    np.testing.assert_allclose(b.std(), a.std(), atol=1e-10)
    np.testing.assert_allclose(b.probabilities(), a.probabilities(), atol=1e-10)


def test_next_cell_std_is_per_dimension() -> None:
    grid = Grid([0.0, 0.0], [4.0, 40.0], (4, 4))
    mean = np.array([[1.5, 15.0]])
    # 0.5 m in the 1 m dimension, 5 m in the 10 m one: the same half cell in both
    p = gaussian_cell_probabilities(grid, mean, np.array([[0.5, 5.0]])).reshape(4, 4)
    np.testing.assert_allclose(p, p.T, atol=1e-12)
    shared = gaussian_cell_probabilities(grid, mean, np.array([0.5])).reshape(4, 4)
    assert shared.sum(axis=0)[1] > 0.99  # 0.5 m in the 10 m dimension stays in one cell


def test_reading_grid_size_grows_as_bins_to_the_beams() -> None:
    assert reading_grid(7).n_cells == 2187
    assert reading_grid(7, bins=4).n_cells == 4**7
    # 4 bins over 7 beams and 19 actions is over the planner's limit
    assert (4**7) ** 2 * 19 > MAX_PLANNER_ENTRIES >= (3**7) ** 2 * 19


def test_large_tables_are_kept_in_half_precision(monkeypatch: pytest.MonkeyPatch) -> None:
    from mf_agents.model_based import models

    grid = Grid([0.0], [4.0], (4,))
    small = models.TabularTransitionModel(grid, 2, m=1)
    monkeypatch.setattr(models, "FLOAT64_ENTRIES", 10)  # 4 * 2 * 4 = 32 entries: "large"
    gp, table = models.GPTransitionModel(grid, 2), models.TabularTransitionModel(grid, 2, m=1)
    assert gp.probabilities().dtype == np.float32 and table.probabilities().dtype == np.float32
    assert table.counts.dtype == np.int32 and small.counts.dtype == np.int64
    for t in (small, table):
        t.add(np.array([0.5]), 1, np.array([1.5]))
    restored = models.TabularTransitionModel(grid, 2, m=1)
    restored.load_state_dict(table.state_dict())
    assert restored.counts.dtype == np.int32 and restored.probabilities().dtype == np.float32
    np.testing.assert_array_equal(restored.probabilities(), small.probabilities())
    np.testing.assert_array_equal(restored.std(), small.std())


def test_save_load_on_the_reading_grid_predicts_the_same(tmp_path: Path) -> None:
    env = gym.make("mf_gym/LaserNav-v0", n_beams=6)
    model = GPVIMFRL(env, seed=1).learn(25)
    model.save(tmp_path / "gpvi_readings")
    loaded = GPVIMFRL.load(tmp_path / "gpvi_readings", env=env)
    for k in model.levels:
        np.testing.assert_allclose(loaded.models[k].std(), model.models[k].std(), atol=1e-12)
        np.testing.assert_array_equal(loaded.q_values(k), model.q_values(k))
    obs, _ = gym.make("mf_gym/LaserNav-v0", n_beams=6).reset(seed=2)
    assert loaded.predict(obs)[0] == model.predict(obs)[0]
