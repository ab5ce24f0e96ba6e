"""The suite's chains beyond what every registered chain is checked for: the planner grid of
MountainCar for the model-based learners, and the pictures of the levels."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import mf_gym.suite
from mf_gym.suite import MOUNTAIN_CAR_CELLS, SUITE


def test_mountain_car_gives_the_planner_its_reward_goal_and_a_grid_over_its_observations() -> None:
    env = gym.make("mf_gym/MountainCarMF-v0")
    chain: Any = env.unwrapped
    space = env.observation_space
    assert isinstance(space, gym.spaces.Box)
    np.testing.assert_allclose(chain.grid.low, space.low)
    np.testing.assert_allclose(chain.grid.high, space.high)
    assert chain.grid.shape == MOUNTAIN_CAR_CELLS
    assert chain.terminal_fn(np.array([0.55, 0.01])) and not chain.terminal_fn([0.55, -0.01])
    assert not chain.terminal_fn([0.4, 0.05])
    # the planner's reward is the environment's: -1 a step, the one into the goal included
    env.reset(seed=0)
    _, reward, *_ = env.step(2)
    assert chain.reward_fn(np.zeros(2), 2, np.array([0.6, 0.0])) == reward == -1.0
    # and only MountainCar has one (the others: Box actions or too many dimensions)
    assert [n for n, c in SUITE.items() if c.planner is not None] == [
        "MountainCarMF",
        "MountainCarMF3",
    ]


def test_gp_vi_mfrl_learns_on_mountain_car_with_the_chain_s_grid() -> None:
    from mf_agents import GPVIMFRL

    env = gym.make("mf_gym/MountainCarMF-v0")
    model = GPVIMFRL(env, gamma=0.99, seed=0).learn(15)
    chain: Any = env.unwrapped
    assert chain.samples_per_fidelity.sum() == 15
    assert int(model.predict(np.array([-0.5, 0.0], dtype=np.float32))[0]) in (0, 1, 2)


def _render_levels() -> Any:
    path = Path(__file__).resolve().parents[1] / "docs" / "scripts" / "render_levels.py"
    spec = importlib.util.spec_from_file_location("render_levels", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["render_levels"] = module
    spec.loader.exec_module(module)
    return module


def test_every_suite_chain_has_a_figure_of_its_levels_in_the_docs() -> None:
    render = _render_levels()
    docs = Path(__file__).resolve().parents[1] / "docs"
    # every registered suite chain is pictured, by itself or by its 3-level variant
    assert {n.removesuffix("3") for n in SUITE} == {
        n.removesuffix("3") for n in render.SUITE_CHAINS
    }
    assert set(render.PROBE_ACTIONS) == set(render.SUITE_CHAINS)
    page = (docs / "chains-from-gymnasium.md").read_text()
    for name in render.SUITE_CHAINS:
        assert (docs / "img" / "levels" / f"{name}.png").stat().st_size < 150_000
        assert f"img/levels/{name}.png" in page, name


def test_a_suite_chain_s_levels_are_rendered_from_the_same_start(tmp_path: Path) -> None:
    render = _render_levels()
    (path,) = render.render_suite_chain("CartPoleMF3", tmp_path)
    assert path == tmp_path / "CartPoleMF3.png" and path.stat().st_size > 5_000
    with pytest.raises(SystemExit):
        render.main(["--only", "NoSuchChain", "--out", str(tmp_path)])


def _mountain_car_step(x: Any, v: Any, a: int, force: float) -> tuple[Any, Any]:
    """Gymnasium's MountainCar step, on arrays of states."""
    v = np.clip(v + (a - 1) * force - np.cos(3 * x) * 0.0025, -0.07, 0.07)
    x = np.clip(x + v, -1.2, 0.6)
    return x, np.where((x == -1.2) & (v < 0), 0.0, v)


@pytest.mark.parametrize("force", [0.002, 0.001])  # the cheap level's engine, the real one
def test_the_mountain_car_grid_resolves_a_way_to_the_flag(force: float) -> None:
    # with the exact dynamics as every pair's model, the planner on the chain's grid drives the
    # real car to the flag: what GP-VI-MFRL can reach is limited by its models, not the grid
    from mf_agents.model_based.planner import (
        MultiFidelityValueIteration,
        gaussian_cell_probabilities,
    )

    planner = mf_gym.suite.mountain_car_planner()
    grid = planner["grid"]
    centers = grid.centers()
    n = grid.n_cells
    P = np.zeros((n, 3, n))
    for a in range(3):
        x, v = _mountain_car_step(centers[:, 0], centers[:, 1], a, force)
        spread = np.tile(0.1 * grid.width, (n, 1))  # the planner's noise floor, 0.1 cells
        P[:, a, :] = gaussian_cell_probabilities(grid, np.stack([x, v], axis=1), spread)
    terminal = np.array([planner["terminal_fn"](c) for c in centers])
    vi = MultiFidelityValueIteration(
        grid, 3, np.full((n, 3, n), -1.0), terminal, 0.99, np.zeros(1), 0.0, max_iter=3000
    )
    Q = vi.plan([P], [np.ones((n, 3), dtype=bool)])[0]
    env: Any = gym.make("MountainCar-v0").unwrapped
    env.force = force
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(200):
            obs, _, terminated, _, _ = env.step(int(Q[grid.cell_of(obs)].argmax()))
            if terminated:
                break
        assert terminated, (force, seed)
