"""GridNav: the grid, pymunk and pybullet levels and the two chains built from them."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import mf_gym
from mf_gym.envs.gridnav import (
    ALL_WALLS,
    GRIDNAV_COSTS,
    GridNavBullet,
    GridNavGrid,
    GridNavLayout,
    GridNavPhysics,
    make_gridnav,
    make_gridnav3,
)
from mf_gym.envs.gridnav.base import GridNavLevel
from mf_gym.envs.gridnav.layout import CONTACT_CLEARANCE, ROBOT_RADIUS

LEVELS = {"grid": GridNavGrid, "physics": GridNavPhysics, "bullet": GridNavBullet}
IDS = [
    "mf_gym/GridNav-v0",
    "mf_gym/GridNav3-v0",
    "mf_gym/GridNav-Grid-v0",
    "mf_gym/GridNav-Physics-v0",
    "mf_gym/GridNav-Bullet-v0",
]
N, E, S, W = 0, 1, 2, 3
TOP = GridNavLayout(ALL_WALLS)


@pytest.fixture(params=list(LEVELS))
def level(request: pytest.FixtureRequest) -> Iterator[GridNavLevel]:
    env = LEVELS[request.param]()
    yield env
    env.close()


@pytest.fixture
def chain3() -> Iterator[mf_gym.MultiFidelityEnv]:
    env = make_gridnav3()
    yield env
    env.close()


def _place(env: GridNavLevel, state: list[float], seed: int = 0) -> None:
    env.reset(seed=seed, options={"state": np.array(state)})


# ---------------------------------------------------------------------------- checkers
@pytest.mark.parametrize("env_id", IDS)
def test_checkers_and_rendering(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=False)
    env.reset(seed=0)
    img = env.render()
    assert isinstance(img, np.ndarray)
    assert img.shape == (210, 210, 3) and img.dtype == np.uint8
    assert np.any(np.all(img == (30, 90, 220), axis=-1)), "the robot is drawn"
    env.close()


def test_spaces_match_across_levels(level: GridNavLevel) -> None:
    assert level.action_space == gym.spaces.Discrete(4)
    assert level.observation_space == gym.spaces.Box(0.0, 21.0, (2,), np.float32)
    assert level.state_space.shape == (2,)
    obs, _ = level.reset(seed=0)
    np.testing.assert_allclose(level.get_state(), [1.5, 1.5])
    assert level.observation_space.contains(obs)


def test_chains_expose_what_planners_need() -> None:
    # GridNav3 plans on half cells: pybullet's robot drifts inside its cell
    for factory, d, cells in ((make_gridnav, 2, 21), (make_gridnav3, 3, 42)):
        chain = factory()
        assert chain.n_fidelities == d
        np.testing.assert_array_equal(chain.costs, GRIDNAV_COSTS[:d])
        assert chain.grid is not None and chain.grid.shape == (cells, cells)
        np.testing.assert_array_equal(chain.grid.high - chain.grid.low, [21.0, 21.0])
        assert chain.reward_fn is not None and chain.terminal_fn is not None
        assert chain.terminal_fn(np.array([19.5, 19.5]))
        assert not chain.terminal_fn(np.array([1.5, 1.5]))
        chain.close()


def test_gridnav3_planner_resolution_is_a_whole_number_of_cells() -> None:
    chain = make_gridnav3(planner_resolution=1)
    assert chain.grid is not None and chain.grid.shape == (21, 21)
    chain.close()
    with pytest.raises(ValueError, match="planner_resolution must be at least 1, got 0"):
        make_gridnav3(planner_resolution=0)
    with pytest.raises(TypeError, match=r"planner_resolution must be a whole number, got 1\.5"):
        make_gridnav3(planner_resolution=1.5)  # type: ignore[arg-type]


def test_diagonals_give_eight_actions() -> None:
    chain = make_gridnav(diagonals=True)
    assert chain.action_space == gym.spaces.Discrete(8)
    chain.reset(seed=0)
    obs, reward, *_ = chain.step(4)  # north-east
    np.testing.assert_allclose(obs, [2.5, 2.5])
    assert reward == 0.0
    chain.close()


def test_import_stays_light() -> None:
    code = "import sys, mf_gym; print('pymunk' in sys.modules, 'pybullet' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# ---------------------------------------------------------------------------- state transfer
def test_transfer_down_snaps_to_cell_centre_and_up_keeps_it(
    chain3: mf_gym.MultiFidelityEnv,
) -> None:
    chain3.reset(seed=0, options={"fidelity": 2, "state": np.array([3.3, 2.7])})
    np.testing.assert_allclose(chain3.get_state(), [3.3, 2.7], atol=1e-9)
    chain3.set_fidelity(1)  # identity: the pose is kept exactly
    np.testing.assert_allclose(chain3.get_state(), [3.3, 2.7], atol=1e-9)
    chain3.set_fidelity(0)  # down to the grid: the centre of the cell, within half a cell
    np.testing.assert_allclose(chain3.get_state(), [3.5, 2.5])
    chain3.set_fidelity(2)  # up again: the cell centre itself
    np.testing.assert_allclose(chain3.get_state(), [3.5, 2.5], atol=1e-9)


def test_same_state_maps_consistently_at_every_level(chain3: mf_gym.MultiFidelityEnv) -> None:
    rng = np.random.default_rng(0)
    free = TOP.free_cell_centers()
    for centre in free[rng.choice(len(free), 30, replace=False)]:
        s = centre + rng.uniform(-0.2, 0.2, 2)  # a free pose, clear of every wall
        expected = {2: s, 1: s, 0: TOP.grid.snap(s)}  # the grid level's own cells
        for k, want in expected.items():
            mapped = chain3.map_state(s, 2, k)
            np.testing.assert_allclose(mapped, want, atol=1e-12)
            chain3.reset(seed=0, options={"fidelity": k, "state": mapped})
            np.testing.assert_allclose(chain3.get_state(), want, atol=1e-9)
            assert TOP.grid.cell_of(chain3.get_state()) == TOP.grid.cell_of(s)


def test_state_inside_a_wall_is_moved_to_the_nearest_free_pose(level: GridNavLevel) -> None:
    # Cell (9, 5) is free at the grid level but inside the third wall of the physics levels.
    _place(level, [9.5, 5.5])
    s = level.get_state()
    if isinstance(level, GridNavGrid):
        np.testing.assert_allclose(s, [9.5, 5.5])
    else:
        assert level.layout.clearance(s) >= ROBOT_RADIUS - 1e-9
        assert np.linalg.norm(s - [9.5, 5.5]) <= 0.81
    with pytest.raises(ValueError, match="outside"):
        _place(level, [-1.0, 3.0])


# ---------------------------------------------------------------------------- rewards
def test_free_move_covers_about_one_cell(level: GridNavLevel) -> None:
    _place(level, [3.5, 3.5])
    level.step(E)
    moved = level.get_state()[0] - 3.5
    bounds = {GridNavGrid: (1.0, 1.0), GridNavPhysics: (0.95, 1.05), GridNavBullet: (0.7, 0.98)}
    lo, hi = bounds[type(level)]
    assert lo - 1e-9 <= moved <= hi + 1e-9
    assert abs(level.get_state()[1] - 3.5) < 0.05


def test_bumping_into_a_wall_pays_minus_50(level: GridNavLevel) -> None:
    _place(level, [5.5, 1.5])  # the first wall starts at x = 6
    _, reward, terminated, _, info = level.step(E)
    assert reward == -50.0 and info["hit"] and not terminated
    assert level.get_state()[0] < 6.0 - ROBOT_RADIUS + 0.01
    _, reward, *_ = level.step(E)  # pushing on: still a hit
    assert reward == -50.0
    _place(level, [0.5, 0.5])
    _, reward, _, _, info = level.step(S)  # the border
    assert reward == -50.0 and info["hit"]


@pytest.mark.parametrize("kind", ["physics", "bullet"])
def test_running_into_a_wall_mid_move_is_a_hit_and_sliding_is_not(kind: str) -> None:
    env = LEVELS[kind]()
    _place(env, [4.9, 1.5])  # a full move would end inside the wall
    s = env.get_state()
    _, reward, _, _, info = env.step(E)
    assert info["contact"] and reward == -50.0
    assert (env.get_state() - s)[0] > 0.5, "it made most of the move: the contact test caught it"
    assert env.layout.clearance(env.get_state()) < CONTACT_CLEARANCE
    _, reward, _, _, info = env.step(N)  # along the wall it touches
    assert reward == 0.0 and not info["hit"]
    env.close()


def test_a_wall_only_at_the_physics_levels_blocks_only_there() -> None:
    grid, physics = GridNavGrid(), GridNavPhysics()
    for env in (grid, physics):
        _place(env, [8.5, 5.5])  # the third wall is the column x = 9, y < 10
        env.step(E)
    np.testing.assert_allclose(grid.get_state(), [9.5, 5.5])
    assert physics.get_state()[0] < 9.0 - ROBOT_RADIUS + 0.01
    physics.close()


def test_goal_pays_100_and_ends_the_episode(level: GridNavLevel) -> None:
    _place(level, [19.5, 18.5])
    _, reward, terminated, truncated, _ = level.step(N)
    assert reward == 100.0 and terminated and not truncated
    assert level.layout.terminal(level.get_state())


def test_reward_equals_reward_fn_of_the_transition(chain3: mf_gym.MultiFidelityEnv) -> None:
    rng = np.random.default_rng(1)
    assert chain3.reward_fn is not None and chain3.terminal_fn is not None
    for k in range(3):
        chain3.reset(seed=k, options={"fidelity": k, "state": np.array([5.5, 2.5])})
        seen = set()
        for _ in range(60):
            a = int(rng.integers(4))
            s = chain3.get_state()
            _, reward, terminated, _, _ = chain3.step(a)
            s_next = chain3.get_state()
            assert reward == chain3.reward_fn(s, a, s_next)
            assert terminated == chain3.terminal_fn(s_next)
            seen.add(float(reward))
        assert -50.0 in seen and 0.0 in seen, f"level {k} saw both kinds of step"


def test_reward_fn_from_states_alone() -> None:
    assert TOP.reward([5.5, 1.5], E, [5.5, 1.5]) == -50.0  # no progress
    assert TOP.reward([5.5, 1.5], E, [5.7, 1.5]) == -50.0  # fell short
    assert TOP.reward([4.9, 1.5], E, [5.7, 1.5]) == -50.0  # most of the move, ended touching
    assert TOP.reward([5.7, 1.5], N, [5.7, 2.5]) == 0.0  # slid along a wall it touched
    assert TOP.reward([3.5, 3.5], E, [4.5, 3.5]) == 0.0
    assert TOP.reward([19.5, 18.5], N, [19.5, 19.5]) == 100.0
    # A cell-centre grid bump next to any wall of the top layout is recognised the same way.
    assert TOP.reward([8.5, 5.5], E, [8.5, 5.5]) == -50.0


# ---------------------------------------------------------------------------- determinism
def _rollout(env: gym.Env, seed: int, n: int = 30) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, reward, terminated, *_ = env.step(int(rng.integers(4)))
        out.append(np.append(obs, float(reward)))
        if terminated:
            out.append(env.reset()[0])
    return np.concatenate(out)


@pytest.mark.parametrize("kind", list(LEVELS))
def test_seeded_determinism(kind: str) -> None:
    kwargs = {"noise": 0.4} if kind == "grid" else {}
    a, b = LEVELS[kind](**kwargs), LEVELS[kind](**kwargs)
    np.testing.assert_array_equal(_rollout(a, 5), _rollout(b, 5))
    if kind != "physics":  # the noisy levels draw from np_random: another seed, another run
        assert not np.array_equal(_rollout(a, 5), _rollout(b, 6))
    a.close()
    b.close()


def test_bullet_sensor_noise_only_on_the_observation() -> None:
    env = GridNavBullet(sensor_noise=0.05)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(env.get_state(), [1.5, 1.5])
    assert 0.0 < np.abs(obs - env.get_state()).max() < 0.3
    env.close()


def test_grid_noise_changes_transitions() -> None:
    clean, noisy = GridNavGrid(), GridNavGrid(noise=0.6)
    steps = []
    for env in (clean, noisy):
        _place(env, [10.5, 16.5], seed=3)
        moves = []
        for _ in range(40):
            s = env.get_state()
            env.step(E if s[0] < 12 else W)
            moves.append(env.get_state() - s)
        steps.append(np.array(moves))
    assert set(map(tuple, np.abs(steps[0]))) == {(1.0, 0.0)}
    assert not np.array_equal(np.abs(steps[1]), np.abs(steps[0]))
    assert np.all(np.abs(steps[1]) == np.round(np.abs(steps[1]))), "still cell to cell"
    with pytest.raises(ValueError):
        GridNavGrid(noise=-1.0)


# ---------------------------------------------------------------------------- pickle, close
def test_pickle_round_trip_keeps_the_state(level: GridNavLevel) -> None:
    _place(level, [4.2, 7.7], seed=2)
    level.step(N)
    clone = pickle.loads(pickle.dumps(level))
    np.testing.assert_allclose(clone.get_state(), level.get_state(), atol=1e-9)
    for a in (E, E, N, W):
        assert np.allclose(clone.step(a)[0], level.step(a)[0], atol=1e-6)
    np.testing.assert_allclose(clone.get_state(), level.get_state(), atol=1e-6)
    clone.close()


def test_pickle_round_trip_of_a_chain(chain3: mf_gym.MultiFidelityEnv) -> None:
    chain3.reset(seed=0, options={"fidelity": 2})
    chain3.step(E)
    clone = pickle.loads(pickle.dumps(chain3))
    assert clone.fidelity == 2
    np.testing.assert_allclose(clone.get_state(), chain3.get_state(), atol=1e-9)
    clone.close()


def test_bullet_has_its_own_client_and_close_disconnects() -> None:
    a, b = GridNavBullet(), GridNavBullet()
    assert a.client != b.client
    client = a.client
    a.close()
    assert p.getConnectionInfo(physicsClientId=client)["isConnected"] == 0
    a.close()  # twice is fine
    b.reset(seed=0)
    b.step(E)  # the other env is untouched
    b.close()


def test_reward_fn_and_terminal_fn_take_batches() -> None:
    rng = np.random.default_rng(2)
    s = rng.uniform(0.2, 20.8, (200, 2))
    s_next = np.clip(s + rng.normal(0.0, 0.7, (200, 2)), 0.0, 21.0)
    a = rng.integers(4, size=200)
    rewards = TOP.reward(s, a, s_next)
    assert rewards.shape == (200,)
    np.testing.assert_array_equal(
        rewards, [TOP.reward(s[i], int(a[i]), s_next[i]) for i in range(200)]
    )
    np.testing.assert_array_equal(TOP.terminal(s_next), [TOP.terminal(x) for x in s_next])
    assert set(np.unique(rewards)) <= {-50.0, 0.0, 100.0}
