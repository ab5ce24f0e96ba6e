"""LaserNav arenas: the cluttered default, the open variant, and one process holding both."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import mf_gym
from mf_gym import ChainError, MultiFidelityEnv
from mf_gym.envs.lasernav import (
    LaserNavBullet,
    LaserNavKinematic,
    LaserNavPhysics,
    make_lasernav,
)
from mf_gym.envs.lasernav.arena import (
    ARENAS,
    CLUTTERED,
    DEFAULT_ARENA,
    OBSTACLES,
    OPEN,
    ROBOT_RADIUS,
    ROOM_SIZE,
    Arena,
    Box,
    get_arena,
)
from mf_gym.envs.lasernav.base import DEFAULT_START, N_ACTIONS

LEVELS = [LaserNavKinematic, LaserNavPhysics, LaserNavBullet]
LEVEL_IDS = ["kinematic", "physics", "bullet"]
STRAIGHT = N_ACTIONS // 2
#: The pillar the cluttered arena puts ahead of the start; free space in the open arena.
PILLAR = next(b for b in CLUTTERED.obstacles if b.name == "pillar east")


def _level(cls: type, arena: str) -> LaserNavKinematic:
    kwargs: dict[str, object] = {"arena": arena}
    if cls is LaserNavBullet:
        kwargs["range_noise"] = 0.0
    return cls(**kwargs)


def _random_collisions(arena: str, steps: int = 2000, seed: int = 0) -> int:
    env = LaserNavKinematic(arena=arena)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(int(rng.integers(N_ACTIONS)))
        if terminated:
            hits += 1
            env.reset()
    return hits


def test_default_is_cluttered_and_open_keeps_the_four_boxes() -> None:
    assert DEFAULT_ARENA is CLUTTERED and OBSTACLES == CLUTTERED.obstacles
    assert set(ARENAS) == {"cluttered", "open"}
    assert [b.name for b in OPEN.obstacles] == [
        "box south-west",
        "box north-west",
        "box north-east",
        "box south-east",
    ]
    assert CLUTTERED.obstacles[:4] == OPEN.obstacles
    assert len(CLUTTERED.obstacles) > len(OPEN.obstacles)


@pytest.mark.parametrize("arena", sorted(ARENAS))
def test_start_pose_is_free_under_the_start_noise(arena: str) -> None:
    a = ARENAS[arena]
    x, y, _ = DEFAULT_START
    dxy = 0.1  # LaserNavBase's default start_noise
    for cx in (x - dxy, x, x + dxy):
        for cy in (y - dxy, y, y + dxy):
            assert a.blocking_obstacle(cx, cy) is None
    # and the robot can leave it: one straight step does not collide
    env = LaserNavKinematic(arena=arena)
    env.reset(seed=0)
    assert not env.step(STRAIGHT)[2]


def test_obstacles_lie_in_the_room_and_leave_passages() -> None:
    # a robot turning at full rate (radius 0.2 m) sweeps a disc 4 robot radii wide
    passage = 4 * ROBOT_RADIUS - 1e-9
    boxes = CLUTTERED.obstacles
    for i, a in enumerate(boxes):
        assert 0.0 <= a.x0 < a.x1 <= ROOM_SIZE and 0.0 <= a.y0 < a.y1 <= ROOM_SIZE
        for wall in (a.x0, a.y0, ROOM_SIZE - a.x1, ROOM_SIZE - a.y1):
            assert wall == 0.0 or wall >= passage, a.name  # on a wall, or clear of it
        for b in boxes[i + 1 :]:
            gap_x = max(b.x0 - a.x1, a.x0 - b.x1, 0.0)
            gap_y = max(b.y0 - a.y1, a.y0 - b.y1, 0.0)
            assert np.hypot(gap_x, gap_y) >= passage, (a.name, b.name)


def test_registered_ids_pick_the_arena() -> None:
    for env_id, arena in (
        ("mf_gym/LaserNav-v0", CLUTTERED),
        ("mf_gym/LaserNav180-v0", CLUTTERED),
        ("mf_gym/LaserNavOpen-v0", OPEN),
    ):
        chain = gym.make(env_id).unwrapped
        assert isinstance(chain, MultiFidelityEnv)
        assert all(level.unwrapped.arena == arena for level in chain.envs), env_id
        chain.close()
    assert "mf_gym/LaserNavOpen-v0" in mf_gym.CHAIN_IDS


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_each_level_simulates_its_own_arena(cls: type) -> None:
    pose = np.array([PILLAR.x0 - 1.0, 0.5 * (PILLAR.y0 + PILLAR.y1), 0.0])
    cluttered, open_ = _level(cls, "cluttered"), _level(cls, "open")
    near = cluttered.reset(options={"state": pose})[0]
    far = open_.reset(options={"state": pose})[0]
    mid = len(near) // 2
    assert near[mid] == pytest.approx(1.0, abs=1e-3)  # the pillar 1 m ahead
    assert far[mid] > 3.0  # the open arena has nothing there
    inside = {"state": np.array([*PILLAR.center, 0.0])}
    with pytest.raises(ValueError, match="pillar east of the cluttered arena"):
        cluttered.reset(options=inside)
    open_.reset(options=inside)  # free in the open arena
    hits = 0
    for _ in range(15):  # straight into the pillar: a collision within 1 m
        hits += cluttered.step(STRAIGHT)[2]
        if hits:
            break
    assert hits == 1
    cluttered.close()
    open_.close()


def test_levels_agree_on_ranges_in_the_open_arena() -> None:
    pose = {"state": np.array([4.0, 4.0, 0.8])}
    obs = [_level(cls, "open").reset(options=pose)[0] for cls in LEVELS]
    for o in obs[1:]:
        np.testing.assert_allclose(o, obs[0], atol=1e-3)  # ray-test rounding in bullet


def test_chain_in_the_open_arena_refuses_only_its_own_obstacles() -> None:
    chain = make_lasernav(arena="open")
    chain.reset(options={"state": np.array([*PILLAR.center, 0.0])})
    with pytest.raises(ChainError, match="box north-west"):
        chain.reset(options={"state": np.array([*OPEN.obstacles[1].center, 0.0])})
    chain.close()


def test_cluttered_arena_makes_random_robots_collide_more() -> None:
    cluttered, open_ = _random_collisions("cluttered"), _random_collisions("open")
    assert cluttered > 2 * open_ > 0


def test_pickled_level_keeps_its_arena() -> None:
    env = LaserNavKinematic(arena="open")
    env.reset(options={"state": np.array([*PILLAR.center, 0.0])})
    clone = pickle.loads(pickle.dumps(env))
    assert clone.arena == OPEN
    np.testing.assert_allclose(clone.step(STRAIGHT)[0], env.step(STRAIGHT)[0])


def test_render_draws_the_arena() -> None:
    img_c = LaserNavKinematic(arena="cluttered", render_mode="rgb_array")
    img_o = LaserNavKinematic(arena="open", render_mode="rgb_array")
    img_c.reset(seed=0)
    img_o.reset(seed=0)
    a, b = img_c.render(), img_o.render()
    assert a is not None and b is not None
    ppm = 24
    r, c = int(a.shape[0] - 1 - PILLAR.center[1] * ppm), int(PILLAR.center[0] * ppm)
    assert tuple(a[r, c]) == (90, 90, 90) and tuple(b[r, c]) == (245, 245, 245)


def test_bad_arenas_name_the_culprit() -> None:
    with pytest.raises(ValueError, match="unknown LaserNav arena 'maze'; choose from: cluttered"):
        get_arena("maze")
    with pytest.raises(TypeError, match="arena must be a name or an Arena"):
        get_arena(3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="obstacle 'out' must be a non-empty box"):
        Arena("bad", (Box("out", 9.0, 9.0, 11.0, 9.5),))
    with pytest.raises(ValueError, match="unknown LaserNav arena"):
        make_lasernav(arena="maze")
    blocked = Arena("start", (Box("on start", 4.8, 4.8, 5.2, 5.2),))
    with pytest.raises(ValueError, match="on start of the start arena"):
        LaserNavKinematic(arena=blocked)


@pytest.mark.parametrize("cls", LEVELS, ids=LEVEL_IDS)
def test_a_pose_touching_an_edge_within_the_contact_slop_is_accepted(cls: type) -> None:
    # the pose a physics level reached without colliding, 0.3 mm inside the radius of a box
    box = next(b for b in CLUTTERED.obstacles if b.name == "box south-east")
    env = _level(cls, "cluttered")
    touching = np.array([box.x0 - ROBOT_RADIUS + 3e-4, 1.897, -0.7])
    env.reset(options={"state": touching})
    np.testing.assert_allclose(env.get_state()[:2], touching[:2], atol=1e-6)
    with pytest.raises(ValueError, match="box south-east"):
        env.reset(options={"state": np.array([box.x0 - ROBOT_RADIUS + 0.02, 1.897, -0.7])})
    env.close()
