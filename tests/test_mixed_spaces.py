"""Chains whose levels see the world differently (issue 28): per-level observation and action
spaces joined by maps, the chain's public spaces the top's, the level's own observation in
``info["level_obs"]``; maps that do not fit refused at construction; the shipped mixed chains
equal their same-space versions where they should."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from test_wrappers import BoxLevel

import mf_gym
from mf_gym import CellIndexMap, ChainError, Grid, InvalidObservationError, MultiFidelityEnv
from mf_gym.core import LEVEL_OBS_KEY
from mf_gym.envs.lasernav import BeamMap
from mf_gym.envs.testing import ChainWalkLevel, ChainWalkTabular
from mf_gym.envs.testing.chainwalk import chainwalk_grid
from mf_gym.spaces import SubsetMap
from mf_gym.wrappers import AgentSwitchingWrapper


class MovingPoint(BoxLevel):
    """A point on [-9, 9] with Box velocity commands; observes its position (Box [-10, 10])."""


class GridPoint(MovingPoint):
    """The cheap version: moves left, stays or moves right (Discrete(3)) and observes its cell
    of 20 (Discrete(20))."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.Discrete(3)
        self.observation_space = spaces.Discrete(20)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        _, info = super().reset(seed=seed, options=options)
        return np.int64(POINT_CELLS.cell_of(self.get_state())), info

    def step(self, action: Any):
        _, reward, terminated, truncated, info = super().step(np.array([int(action) - 1.0]))
        return np.int64(POINT_CELLS.cell_of(self.get_state())), reward, terminated, truncated, info


POINT_CELLS = Grid([-10.0], [10.0], (20,))


class VelocityToMove:
    """Action map: a velocity command down to the nearest of left / stay / right."""

    def down(self, a: Any) -> int:
        return int(np.clip(np.rint(float(np.asarray(a).ravel()[0])), -1, 1)) + 1

    def up(self, a: Any) -> np.ndarray:
        return np.array([float(int(a) - 1)], dtype=np.float32)

    def __repr__(self) -> str:
        return "VelocityToMove()"


def _point_chain(**kwargs: Any) -> MultiFidelityEnv:
    kwargs.setdefault("observation_maps", [CellIndexMap(POINT_CELLS)])
    kwargs.setdefault("action_maps", [VelocityToMove()])
    return MultiFidelityEnv([GridPoint(), MovingPoint()], **kwargs)


# ---------------------------------------------------------------------- the rule
def test_public_spaces_are_the_tops_and_lower_observations_are_mapped_up() -> None:
    chain = _point_chain()
    assert chain.observation_space == MovingPoint().observation_space
    assert chain.action_space == MovingPoint().action_space
    assert chain.level_observation_spaces[0] == spaces.Discrete(20)
    assert chain.level_action_spaces[0] == spaces.Discrete(3)
    obs, info = chain.reset(seed=0)
    assert obs.tolist() == [0.5] and info[LEVEL_OBS_KEY] == 10  # cell 10 is [0, 1)
    obs, _, _, _, info = chain.step(np.array([0.9], dtype=np.float32))  # down: right
    assert obs.tolist() == [1.5] and info[LEVEL_OBS_KEY] == 11
    assert chain.envs[0].x == 1.0
    obs, info = chain.set_fidelity(1)  # the state (x = 1.0) crosses unchanged
    assert obs.tolist() == [1.0] and info[LEVEL_OBS_KEY].tolist() == [1.0]
    obs, *_, info = chain.step(np.array([0.25], dtype=np.float32))  # the top's own action
    assert obs.tolist() == [1.25] and info[LEVEL_OBS_KEY].tolist() == [1.25]
    assert chain.samples_per_fidelity.tolist() == [1, 1]
    assert chain.map_observation(np.array([1.25], dtype=np.float32), 1, 0) == 11
    assert chain.map_observation(11, 0, 1).tolist() == [1.5]


def test_a_chain_without_maps_reports_no_level_obs() -> None:
    chain = mf_gym.envs.testing.make_chainwalk()
    _, info = chain.reset(seed=0)
    assert LEVEL_OBS_KEY not in info and chain.observation_maps is None


@pytest.mark.parametrize("switching", ["algorithm", "agent"])
def test_checkers_pass_in_both_switching_modes(switching: str) -> None:
    chain: gym.Env = _point_chain()
    if switching == "agent":
        chain = AgentSwitchingWrapper(chain)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check_env(chain, skip_render_check=True)
        sb3_check_env(chain, warn=False)


# ---------------------------------------------------------------------- refused at construction
class _OffByTen:
    """Up lands outside the top's space."""

    def down(self, obs: Any) -> np.int64:
        return np.int64(0)

    def up(self, cell: Any) -> np.ndarray:
        return np.array([20.0 + int(cell)], dtype=np.float32)

    def __repr__(self) -> str:
        return "OffByTen()"


class _Raises(_OffByTen):
    def down(self, obs: Any) -> np.int64:
        raise KeyError("no such cell")

    def up(self, cell: Any) -> np.ndarray:
        return np.array([0.0], dtype=np.float32)


def test_a_missing_map_is_refused_naming_the_level_and_the_argument() -> None:
    with pytest.raises(ChainError, match=r"level 1 .* observation space .* pass observation_maps="):
        MultiFidelityEnv([GridPoint(), MovingPoint()], action_maps=[VelocityToMove()])
    with pytest.raises(ChainError, match=r"level 1 .* action space .* pass action_maps="):
        MultiFidelityEnv([GridPoint(), MovingPoint()], observation_maps=[CellIndexMap(POINT_CELLS)])


def test_a_map_that_does_not_fit_is_refused_naming_the_map_and_the_level() -> None:
    match = r"observation_maps\[0\] \(OffByTen\(\), levels 0↔1\): up\(\) sends .* outside level 1"
    with pytest.raises(ChainError, match=match):
        _point_chain(observation_maps=[_OffByTen()])
    with pytest.raises(ChainError, match=r"observation_maps\[0\] .* down\(\) raised KeyError"):
        _point_chain(observation_maps=[_Raises()])
    grid_too_fine = CellIndexMap(Grid([-10.0], [10.0], (40,)))  # up fits; down's cells do not
    with pytest.raises(ChainError, match=r"down\(\) sends .* outside level 0 .*Discrete\(20\)"):
        _point_chain(observation_maps=[grid_too_fine])
    with pytest.raises(ChainError, match=r"action_maps\[0\] .* lacks down\(\) and up\(\)"):
        _point_chain(action_maps=[object()])
    with pytest.raises(ChainError, match="needs 1 observation_maps, got 2"):
        _point_chain(observation_maps=[None, None])


def test_probing_leaves_the_levels_spaces_unseeded() -> None:
    a, b = GridPoint(), MovingPoint()
    a.observation_space.seed(5)
    expected = spaces.Discrete(20, seed=5).sample()
    MultiFidelityEnv(
        [a, b], observation_maps=[CellIndexMap(POINT_CELLS)], action_maps=[VelocityToMove()]
    )
    assert a.observation_space.sample() == expected


class _BreaksLater(CellIndexMap):
    """Fits the probes, then (broken) sends a real observation outside the top's space."""

    broken = False

    def up(self, value: Any) -> np.ndarray:
        return super().up(value) + 100.0 * self.broken


def test_a_map_leaving_the_space_while_running_names_the_map_and_step() -> None:
    m = _BreaksLater(POINT_CELLS)
    chain = _point_chain(observation_maps=[m])
    chain.reset(seed=0)
    m.broken = True
    with pytest.raises(
        InvalidObservationError, match=r"level 0 .* step 1 .* observation_maps\[0\]"
    ):
        chain.step(np.zeros(1, dtype=np.float32))


# ---------------------------------------------------------------------- the shipped chains
def _rollout(env: gym.Env, seed: int, n: int = 60) -> list[Any]:
    """Observations and rewards under seeded random actions, switching up and down."""
    chain = env.unwrapped
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [np.asarray(obs).tolist()]
    for t in range(n):
        if t % 15 == 7:
            obs, _ = chain.set_fidelity(int(rng.integers(chain.n_fidelities)))
            out.append(np.asarray(obs).tolist())
        obs, reward, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        out.append([*np.asarray(obs).tolist(), float(reward)])
        if terminated or truncated:
            obs, _ = env.reset()
    return out


@pytest.mark.parametrize(
    ("mixed", "same"),
    [
        ("mf_gym/GridNavTabular-v0", "mf_gym/GridNav-v0"),
        ("mf_gym/ChainWalkTabular-v0", "mf_gym/ChainWalk-v0"),
    ],
)
def test_a_tabular_level_gives_the_chain_the_same_observations_and_samples(
    mixed: str, same: str
) -> None:
    a, b = gym.make(mixed), gym.make(same)
    assert a.observation_space == b.observation_space
    assert _rollout(a, 3) == _rollout(b, 3)
    assert a.unwrapped.samples_per_fidelity.tolist() == b.unwrapped.samples_per_fidelity.tolist()
    assert repr(a.unwrapped.grid) == repr(b.unwrapped.grid)


def test_gridnav_tabular_observes_cells() -> None:
    chain = gym.make("mf_gym/GridNavTabular-v0").unwrapped
    assert chain.level_observation_spaces[0] == spaces.Discrete(441)
    obs, info = chain.reset(seed=0)
    assert info[LEVEL_OBS_KEY] == 22 and obs.tolist() == [1.5, 1.5]
    obs, *_, info = chain.step(1)  # east
    assert info[LEVEL_OBS_KEY] == 43 and obs.tolist() == [2.5, 1.5]


def test_gridnav3_tabular_has_the_tabular_level_under_pymunk_and_pybullet() -> None:
    chain = gym.make("mf_gym/GridNav3Tabular-v0").unwrapped
    assert [type(e).__name__ for e in chain.envs] == [
        "GridNavTabular",
        "GridNavPhysics",
        "GridNavBullet",
    ]
    assert chain.observation_maps is not None and chain.observation_maps[1] is None
    assert repr(chain.grid) == repr(gym.make("mf_gym/GridNav3-v0").unwrapped.grid)


def test_lasernav_7_under_180_reads_the_matching_beams() -> None:
    chain = gym.make("mf_gym/LaserNav7Under180-v0").unwrapped
    beams = chain.observation_maps[0]
    assert isinstance(beams, BeamMap) and beams.indices.tolist() == [0, 30, 60, 90, 119, 149, 179]
    assert chain.level_observation_spaces[0].shape == (7,)
    assert chain.observation_space.shape == (180,)
    obs, info = chain.reset(seed=0)
    cheap = info[LEVEL_OBS_KEY]
    np.testing.assert_array_equal(obs[beams.indices], cheap)
    obs, reward, *_ = chain.step(9)
    assert reward == pytest.approx(float(obs.sum(dtype=np.float64)))  # the top's reward
    # the pymunk level at the same pose reads the cheap level's beams to float precision
    top_obs, info = chain.set_fidelity(1)
    cheap_obs = chain.envs[0]._observe()
    np.testing.assert_allclose(top_obs[beams.indices], cheap_obs, atol=1e-5)
    assert chain.reward_range == (-50.0, 900.0)
    assert chain.grid.shape.count(3) == 7 and chain.grid.n_cells == 3**7


def test_shifted_chain_takes_a_level_that_observes_a_subset() -> None:
    chain = mf_gym.shifted_chain(
        "CartPole-v1", [{"length": 0.8, "observe": SubsetMap([0, 2], size=4)}, {}], costs=[1, 10]
    )
    assert chain.level_observation_spaces[0].shape == (2,)
    obs, info = chain.reset(seed=0)
    assert obs.shape == (4,) and obs[1] == 0.0 and obs[3] == 0.0
    np.testing.assert_array_equal(obs[[0, 2]], info[LEVEL_OBS_KEY])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check_env(chain, skip_render_check=True)


def test_mountain_car_coarse_observes_its_cell() -> None:
    env = gym.make("mf_gym/MountainCarMFCoarse-v0")
    chain = env.unwrapped
    assert chain.level_observation_spaces[0] == spaces.Discrete(400)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs, chain.grid.center(info[LEVEL_OBS_KEY]), rtol=1e-6)
    obs, info = chain.set_fidelity(1)
    assert chain.grid.cell_of(obs) == chain.map_observation(obs, 1, 0)


def test_a_shift_observe_without_down_space_is_refused() -> None:
    with pytest.raises(ChainError, match="observe must be an observation map"):
        mf_gym.Shift(observe=VelocityToMove())  # type: ignore[arg-type]


def test_chainwalk_tabular_level() -> None:
    chain = MultiFidelityEnv(
        [ChainWalkTabular(), ChainWalkLevel()], observation_maps=[CellIndexMap(chainwalk_grid())]
    )
    obs, info = chain.reset(seed=0)
    assert obs.tolist() == [3.0] and info[LEVEL_OBS_KEY] == 3
