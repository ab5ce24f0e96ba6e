"""LaserNav: every level on its engine, the chain, pose transfer, ranges, collisions, seeding."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mf_gym import ChainError, IdentityMap, MultiFidelityEnv
from mf_gym.envs.lasernav import (
    LASERNAV_COSTS,
    LaserNavBase,
    LaserNavBullet,
    LaserNavKinematic,
    LaserNavPhysics,
    LaserNavReward,
    ReadingReward,
    lasernav_grid,
    lasernav_terminal,
    make_lasernav,
    reading_grid,
    reading_terminal,
)
from mf_gym.envs.lasernav.arena import MAX_RANGE, MIN_RANGE, OBSTACLES
from mf_gym.envs.lasernav.base import COLLISION_REWARD, N_ACTIONS, OMEGA_MAX
from mf_gym.envs.lasernav.readings import COLLISION_DISTANCE, STEP_LENGTH

LEVELS = [LaserNavKinematic, LaserNavPhysics, LaserNavBullet]
LEVEL_IDS = ["kinematic", "physics", "bullet"]
STRAIGHT = N_ACTIONS // 2
#: Poses spread over the room, all free.
POSES = [(5.0, 5.0, 0.0), (1.0, 1.0, 0.7), (9.0, 9.0, -2.5), (4.5, 8.5, 1.6), (0.3, 5.0, 3.1)]
#: Same pose, same ranges: the geometry is identical at every level (float32 rounding apart).
RANGE_TOL = 1e-4
#: A pose placed or carried across the chain comes back this close.
POSE_TOL = 1e-6


def _noiseless(cls: type[LaserNavBase], **kwargs: object) -> LaserNavBase:
    if cls is LaserNavBullet:
        kwargs.setdefault("range_noise", 0.0)
    return cls(**kwargs)  # type: ignore[arg-type]


def _rollout(env: gym.Env, seed: int, n: int = 25) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows = [np.append(obs, 0.0)]
    for _ in range(n):
        obs, reward, terminated, _, _ = env.step(int(rng.integers(N_ACTIONS)))
        rows.append(np.append(obs, float(reward)))
        if terminated:
            obs, _ = env.reset()
            rows.append(np.append(obs, 0.0))
    return np.asarray(rows)


@pytest.mark.parametrize("name", ["Kinematic", "Physics", "Bullet"])
def test_check_env(name: str) -> None:
    env = gym.make(f"mf_gym/LaserNav-{name}-v0", render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        gym_check_env(env)
        sb3_check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_spaces_and_render(cls: type[LaserNavBase]) -> None:
    env = cls(render_mode="rgb_array")
    assert env.action_space == gym.spaces.Discrete(19)
    assert env.observation_space == gym.spaces.Box(MIN_RANGE, MAX_RANGE, (7,), np.float32)
    assert env.state_space.shape == (3,)
    np.testing.assert_allclose(np.diff(env.beam_offsets), np.pi / 8)
    np.testing.assert_allclose(env.omegas[[0, STRAIGHT, -1]], [-OMEGA_MAX, 0.0, OMEGA_MAX])
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(info["pose"], env.get_state())
    img = env.render()
    assert img is not None and img.dtype == np.uint8 and img.shape == (240, 240, 3)
    env.close()


@pytest.mark.parametrize("pose", POSES)
def test_same_pose_same_ranges_at_every_level(pose: tuple[float, float, float]) -> None:
    envs = [_noiseless(cls) for cls in LEVELS]
    obs = [env.reset(options={"state": np.array(pose)})[0] for env in envs]
    for o in obs[1:]:
        np.testing.assert_allclose(o, obs[0], atol=RANGE_TOL)
    for env in envs:
        np.testing.assert_allclose(env.get_state(), pose, atol=POSE_TOL)
        env.close()


def test_bullet_range_noise_is_seeded_and_clipped() -> None:
    noisy, clean = LaserNavBullet(range_noise=0.05), LaserNavBullet(range_noise=0.0)
    pose = {"state": np.array([0.3, 0.3, -2.4])}  # facing the corner: readings near the minimum
    a, _ = noisy.reset(seed=1, options=pose)
    b, _ = clean.reset(seed=1, options=pose)
    assert not np.allclose(a, b)
    assert np.abs(a - b).max() < 0.5
    assert noisy.observation_space.contains(a)
    again, _ = noisy.reset(seed=1, options=pose)
    np.testing.assert_array_equal(a, again)


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_collision_pays_minus_50_and_terminates(cls: type[LaserNavBase]) -> None:
    env = _noiseless(cls)
    env.reset(options={"state": np.array([0.55, 5.0, np.pi])})  # 0.35 m from the west wall
    n_steps = 0
    while n_steps < 20:
        obs, reward, terminated, truncated, info = env.step(STRAIGHT)
        n_steps += 1
        if terminated:
            break
        assert reward == pytest.approx(float(obs.sum(dtype=np.float64)))
    assert terminated and not truncated and info["collision"]
    assert reward == COLLISION_REWARD
    assert n_steps <= 4  # 0.1 m per step
    assert env.get_state()[0] < 0.25
    with pytest.raises(RuntimeError, match="reset"):
        env.step(STRAIGHT)
    env.close()


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_reward_is_sum_of_readings(cls: type[LaserNavBase]) -> None:
    env = cls()
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(15):
        obs, reward, terminated, _, _ = env.step(int(rng.integers(N_ACTIONS)))
        if terminated:
            assert reward == COLLISION_REWARD
            break
        assert reward == pytest.approx(float(obs.sum(dtype=np.float64)), abs=1e-9)
    env.close()


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_seeded_determinism(cls: type[LaserNavBase]) -> None:
    a, b = cls(), cls()
    b.reset(seed=99)
    b.step(0)  # history must not leak into a seeded episode
    np.testing.assert_array_equal(_rollout(a, 5), _rollout(b, 5))
    assert not np.array_equal(a.reset(seed=5)[0], a.reset(seed=6)[0])
    a.close()
    b.close()


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_pickle_round_trip_continues_the_episode(cls: type[LaserNavBase]) -> None:
    env = cls()
    env.reset(seed=2)
    for a in (12, 12, 3):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_allclose(clone.get_state(), env.get_state(), atol=POSE_TOL)
    for a in (0, 18, 9, 9, 5):
        x, y = env.step(a), clone.step(a)
        np.testing.assert_allclose(x[0], y[0], atol=1e-6)
        assert x[1:4] == pytest.approx(y[1:4])
    env.close()
    clone.close()


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_blocked_pose_is_rejected_by_name(cls: type[LaserNavBase]) -> None:
    env = cls()
    box = OBSTACLES[0]
    with pytest.raises(ValueError, match=box.name):
        env.reset(options={"state": np.array([*box.center, 0.0])})
    with pytest.raises(ValueError, match="walls"):
        env.reset(options={"state": np.array([0.1, 5.0, 0.0])})
    with pytest.raises(ValueError, match="pose"):
        env.reset(options={"state": np.array([1.0, 1.0])})
    env.close()


def test_chain_carries_the_pose_up_and_down() -> None:
    chain = make_lasernav()
    assert chain.n_fidelities == 3
    assert all(isinstance(m, IdentityMap) for m in chain.state_maps)
    np.testing.assert_array_equal(chain.costs, LASERNAV_COSTS)
    chain.reset(seed=0)
    for a in (3, 15, 9):
        chain.step(a)
    for k in (1, 2, 0, 2):
        pose = chain.get_state()
        _, info = chain.set_fidelity(k)
        assert info["fidelity"] == k
        np.testing.assert_allclose(chain.get_state(), pose, atol=POSE_TOL)
        chain.step(STRAIGHT)
    assert chain.samples_per_fidelity.tolist() == [4, 1, 2]
    with pytest.raises(ChainError, match="blocked"):
        chain.reset(options={"state": np.array([*OBSTACLES[1].center, 0.0])})
    chain.close()


def test_pose_planner_functions_match_the_kinematic_level() -> None:
    env = LaserNavKinematic()
    env.reset(seed=3)
    reward_fn = LaserNavReward()
    for _ in range(10):
        s = env.get_state()
        _, reward, terminated, _, _ = env.step(STRAIGHT)
        s_next = env.get_state()
        assert reward_fn(s, STRAIGHT, s_next) == pytest.approx(float(reward))
        assert lasernav_terminal(s_next) == terminated
        if terminated:
            break
    assert lasernav_grid().ndim == 3


@pytest.mark.parametrize("n_beams", [7, 180])
def test_chain_offers_planning_inputs_on_the_readings(n_beams: int) -> None:
    chain = make_lasernav(n_beams=n_beams)
    assert isinstance(chain.reward_fn, ReadingReward)
    assert chain.terminal_fn is reading_terminal
    grid = chain.grid
    assert grid is not None and grid.shape == (3,) * n_beams
    # the grid covers the observation space, and its lowest bin is the collision region
    assert np.all(grid.low < MIN_RANGE) and np.allclose(grid.high, MAX_RANGE)
    np.testing.assert_allclose(grid.low + grid.width, COLLISION_DISTANCE)
    chain.close()


def test_collision_region_is_one_step_of_the_disc() -> None:
    assert COLLISION_DISTANCE == pytest.approx(0.2 + STEP_LENGTH) and STEP_LENGTH == 0.1
    centers = reading_grid(2).centers()
    terminal = reading_terminal(centers)
    # a cell is terminal exactly when one of its beams lies in the lowest bin
    in_lowest = (reading_grid(2).cell_of(centers) // 3 == 0) | (
        reading_grid(2).cell_of(centers) % 3 == 0
    )
    np.testing.assert_array_equal(terminal, in_lowest)
    assert reading_terminal(np.array([5.0, 0.29])) and not reading_terminal(np.array([5.0, 0.31]))


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_reading_reward_is_what_the_level_pays(cls: type[LaserNavBase]) -> None:
    """Driving straight from the start until the robot hits something: every step outside the
    collision region pays the sum of the readings, and the collision is in the region."""
    env = _noiseless(cls, start_noise=(0.0, 0.0))
    obs, _ = env.reset(seed=0)
    reward_fn = ReadingReward()
    terminated = False
    for _ in range(200):
        s = obs
        obs, reward, terminated, _, _ = env.step(STRAIGHT)
        if terminated:
            break
        if not reading_terminal(obs):
            assert reward_fn(s, STRAIGHT, obs) == pytest.approx(float(reward), rel=1e-6)
    assert terminated, "driving straight never hit anything"
    assert reading_terminal(obs) and reward_fn(s, STRAIGHT, obs) == COLLISION_REWARD == reward
    env.close()


def test_reading_functions_take_batches_and_refuse_bad_readings() -> None:
    batch = np.array([[2.0] * 7, [2.0] * 6 + [0.1]])
    np.testing.assert_array_equal(ReadingReward()(None, None, batch), [14.0, COLLISION_REWARD])
    np.testing.assert_array_equal(reading_terminal(batch), [False, True])
    with pytest.raises(ValueError, match="finite"):
        reading_terminal(np.array([np.nan] * 7))
    with pytest.raises(ValueError, match="shape"):
        ReadingReward()(None, 0, np.zeros((2, 2, 7)))
    with pytest.raises(ValueError, match="bins"):
        reading_grid(7, bins=1)
    with pytest.raises(ValueError, match="n_beams"):
        reading_grid(0)


def test_lasernav180_has_180_beams() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("mf_gym/LaserNav180-v0")
    chain = env.unwrapped
    assert isinstance(chain, MultiFidelityEnv)
    assert chain.observation_space.shape == (180,)
    for level in chain.envs:
        offsets = level.unwrapped.beam_offsets  # type: ignore[attr-defined]
        assert offsets.shape == (180,)
        np.testing.assert_allclose(offsets[[0, -1]], [-3 * np.pi / 8, 3 * np.pi / 8])
    obs, _ = env.reset(seed=0)
    assert obs.shape == (180,) and chain.observation_space.contains(obs)
    env.close()


def test_registered_levels_and_chain() -> None:
    for env_id, cls in zip(["Kinematic", "Physics", "Bullet"], LEVELS, strict=True):
        env = gym.make(f"mf_gym/LaserNav-{env_id}-v0")
        assert isinstance(env.unwrapped, cls)
        assert env.spec is not None and env.spec.max_episode_steps == 500
        env.close()
