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

import mf_gym  # noqa: F401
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
    model = GPVIMFRL(env, gamma=0.99, seed=0).learn(40)
    chain: Any = env.unwrapped
    assert chain.samples_per_fidelity.sum() == 40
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
