"""MultiFidelityEnv: accounting, state transfer, validation; agent switching through the wrapper
(the wrappers' own tests are in test_wrappers.py)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mf_gym import (
    CellCenterMap,
    ChainError,
    Grid,
    IdentityMap,
    InvalidObservationError,
    MultiFidelityEnv,
)
from mf_gym.envs.testing import ChainWalkLevel, make_chainwalk, make_chainwalk3
from mf_gym.wrappers import AgentSwitchingWrapper, wrap_chain


class PointLevel(gym.Env):
    """A 1-D point with Box actions: x' = clip(x + a), for Box-action and validation tests."""

    def __init__(
        self,
        offset: float = 0.0,
        nan_after: int | None = None,
        state_dim: int = 1,
        bad_reward_after: int | None = None,
    ):
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-10.0, 10.0, shape=(1,), dtype=np.float32)
        self.state_space = spaces.Box(-10.0, 10.0, shape=(state_dim,), dtype=np.float64)
        self.offset, self.nan_after, self.bad_reward_after = offset, nan_after, bad_reward_after
        self.x = 0.0
        self.t = 0

    def get_state(self) -> np.ndarray:
        return np.full(self.state_space.shape, self.x)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        state = (options or {}).get("state")
        self.x = 0.0 if state is None else float(np.asarray(state).ravel()[0])
        self.t = 0
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action: Any):
        self.t += 1
        self.x = float(np.clip(self.x + float(np.asarray(action).ravel()[0]) + self.offset, -9, 9))
        obs = np.array([self.x], dtype=np.float32)
        if self.nan_after is not None and self.t >= self.nan_after:
            obs[:] = np.nan
        if self.bad_reward_after is not None and self.t >= self.bad_reward_after:
            return obs, float("inf"), False, False, {}
        return obs, -abs(self.x), False, False, {}


class Offset:
    """A state map that shifts by one going up."""

    def down(self, s: np.ndarray) -> np.ndarray:
        return np.asarray(s) - 1.0

    def up(self, s: np.ndarray) -> np.ndarray:
        return np.asarray(s) + 1.0


class WrongShape:
    def down(self, s: np.ndarray) -> np.ndarray:
        return np.zeros(3)

    def up(self, s: np.ndarray) -> np.ndarray:
        return np.zeros(3)


# ---------------------------------------------------------------------------- accounting


def test_accounting_counts_samples_and_costs_per_level() -> None:
    env = make_chainwalk(costs=(1.0, 10.0))
    env.reset(seed=0)
    env.step(1)
    env.step(1)
    _obs, info = env.set_fidelity(1)
    assert info == {"fidelity": 1, "cost": 0.0}
    _, _, _, _, info = env.step(0)
    assert info["fidelity"] == 1 and info["cost"] == 10.0
    assert env.samples_per_fidelity.tolist() == [2, 1]
    assert env.cost_per_fidelity.tolist() == [2.0, 10.0]
    assert env.total_cost == 12.0 and env.total_samples == 3
    env.reset()
    assert env.total_samples == 3, "counters span episodes"
    env.reset_accounting()
    assert env.total_samples == 0 and env.total_cost == 0.0


def test_default_costs_rise_with_fidelity() -> None:
    env = MultiFidelityEnv([PointLevel(), PointLevel(), PointLevel()])
    assert env.costs.tolist() == [1.0, 10.0, 100.0]


def test_reset_options_fidelity_and_state() -> None:
    env = make_chainwalk3()
    obs, info = env.reset(seed=1, options={"fidelity": 2, "state": np.array([6.0])})
    assert info["fidelity"] == 2 and env.fidelity == 2
    assert obs.tolist() == [6.0]
    with pytest.raises(ChainError, match=r'options\["fidelity"\] must be a level index.* 3'):
        env.reset(options={"fidelity": 3})


# ---------------------------------------------------------------------------- state transfer


def test_state_transfer_up_and_down_round_trip() -> None:
    env = MultiFidelityEnv([PointLevel(), PointLevel(), PointLevel()], state_maps=[Offset()] * 2)
    env.reset(seed=0, options={"state": np.array([2.0])})
    env.step(np.array([0.5], dtype=np.float32))
    obs, _ = env.set_fidelity(2)  # two hops up: +1 each
    assert obs[0] == pytest.approx(4.5)
    obs, _ = env.set_fidelity(0)  # and back down
    assert obs[0] == pytest.approx(2.5)
    assert env.total_samples == 1, "a switch takes no sample"


def test_cell_center_map_snaps_going_down() -> None:
    grid = Grid([0.0], [10.0], (10,))
    env = MultiFidelityEnv([PointLevel(), PointLevel()], state_maps=[CellCenterMap(grid)])
    env.reset(seed=0, options={"fidelity": 1, "state": np.array([3.2])})
    obs, _ = env.set_fidelity(0)
    assert obs[0] == pytest.approx(3.5)


def test_set_fidelity_to_current_level_is_a_no_op() -> None:
    env = make_chainwalk()
    env.reset(seed=0)
    env.step(1)
    obs, info = env.set_fidelity(0)
    assert obs.tolist() == [4.0] and info["fidelity"] == 0


# ---------------------------------------------------------------------------- validation


def test_fewer_than_two_levels() -> None:
    with pytest.raises(ChainError, match="at least two levels"):
        MultiFidelityEnv([PointLevel()])


def test_action_spaces_differ() -> None:
    with pytest.raises(ChainError, match=r"level 1 .* action space"):
        MultiFidelityEnv([PointLevel(), ChainWalkLevel()])


def test_observation_spaces_differ() -> None:
    other = PointLevel()
    other.observation_space = spaces.Box(-5.0, 5.0, shape=(1,), dtype=np.float32)
    with pytest.raises(ChainError, match=r"level 1 .* observation space"):
        MultiFidelityEnv([PointLevel(), other])


def test_state_map_of_wrong_shape() -> None:
    with pytest.raises(ChainError, match=r"state map 0: down\(\)"):
        MultiFidelityEnv([PointLevel(), PointLevel()], state_maps=[WrongShape()])


def test_state_map_without_methods() -> None:
    with pytest.raises(ChainError, match="state map 0"):
        MultiFidelityEnv([PointLevel(), PointLevel()], state_maps=[object()])  # type: ignore[list-item]


def test_wrong_number_of_state_maps() -> None:
    with pytest.raises(ChainError, match="needs 2 state maps"):
        MultiFidelityEnv([PointLevel()] * 3, state_maps=[IdentityMap()])


@pytest.mark.parametrize(
    ("costs", "match"),
    [
        ((10.0, 1.0), "non-decreasing: level 1"),
        ((1.0,), "one entry per level"),
        ((-1.0, 1.0), "cost of level 0"),
    ],
)
def test_bad_costs(costs: tuple[float, ...], match: str) -> None:
    with pytest.raises(ChainError, match=match):
        MultiFidelityEnv([PointLevel(), PointLevel()], costs=costs)


def test_level_refuses_a_state() -> None:
    env = make_chainwalk()
    with pytest.raises(ChainError, match=r"level 0 .* refused state"):
        env.reset(options={"state": np.array([42.0])})
    with pytest.raises(ChainError, match=r"level 1 .* takes states of shape"):
        env.reset(options={"fidelity": 1, "state": np.array([1.0, 2.0])})


def test_unplaceable_level_is_reset_on_switch_with_one_warning() -> None:
    class Unplaceable(PointLevel):
        get_state = None  # type: ignore[assignment]

    env = MultiFidelityEnv([PointLevel(), Unplaceable()])
    env.reset(seed=0, options={"state": np.array([3.0])})
    with pytest.warns(UserWarning, match="cannot be placed"):
        obs, _ = env.set_fidelity(1)
    assert obs[0] == 0.0
    env.set_fidelity(0)
    with pytest.raises(ChainError, match="cannot be placed"):
        env.reset(options={"fidelity": 1, "state": np.array([1.0])})


def test_nan_observation_names_level_and_step() -> None:
    env = MultiFidelityEnv([PointLevel(), PointLevel(nan_after=2)])
    env.reset(seed=0, options={"fidelity": 1})
    env.step(np.zeros(1, dtype=np.float32))
    with pytest.raises(InvalidObservationError, match=r"level 1 .* step 2 .* non-finite"):
        env.step(np.zeros(1, dtype=np.float32))


def test_out_of_space_observation_is_caught() -> None:
    env = MultiFidelityEnv([PointLevel(offset=5.0), PointLevel()])
    env.observation_space = spaces.Box(-6, 6, (1,), np.float32)
    env.reset(seed=0)
    env.step(np.zeros(1, dtype=np.float32))
    with pytest.raises(InvalidObservationError, match=r"level 0 .* outside"):
        env.step(np.zeros(1, dtype=np.float32))


@pytest.mark.parametrize("level", [0.999, 1.0, True, np.bool_(True), "1", None, -1, 2])
def test_set_fidelity_refuses_what_is_not_a_level_index(level: Any) -> None:
    env = make_chainwalk()
    env.reset(seed=0)
    with pytest.raises(ChainError, match=rf"set_fidelity\(k\): k must be a level index.*{level!r}"):
        env.set_fidelity(level)
    assert env.fidelity == 0


@pytest.mark.parametrize("level", [1.5, 1.0, True, np.bool_(False), 7])
def test_reset_refuses_a_fidelity_that_is_not_a_level_index(level: Any) -> None:
    env = make_chainwalk()
    with pytest.raises(ChainError, match=r'options\["fidelity"\] must be a level index'):
        env.reset(options={"fidelity": level})


@pytest.mark.parametrize("level", [0.7, 1.0, True, np.bool_(True), 2])
def test_initial_fidelity_must_be_a_level_index(level: Any) -> None:
    with pytest.raises(ChainError, match=rf"initial_fidelity must be a level index.*{level!r}"):
        MultiFidelityEnv([PointLevel(), PointLevel()], initial_fidelity=level)


def test_numpy_integers_are_level_indices() -> None:
    env = MultiFidelityEnv([PointLevel()] * 3, initial_fidelity=np.int64(1))
    assert env.initial_fidelity == 1 and type(env.initial_fidelity) is int
    env.reset(seed=0, options={"fidelity": np.int32(2)})
    _obs, info = env.set_fidelity(np.uint8(0))
    assert env.fidelity == 0 and info["fidelity"] == 0 and type(env.fidelity) is int


def test_set_fidelity_before_reset_is_refused() -> None:
    env = make_chainwalk()
    with pytest.raises(gym.error.ResetNeeded, match=r"set_fidelity\(\) was called before reset"):
        env.set_fidelity(1)
    env.reset(seed=0)
    obs, _ = env.set_fidelity(1)
    assert obs is not None


def test_non_finite_reward_names_level_and_step() -> None:
    env = MultiFidelityEnv([PointLevel(), PointLevel(bad_reward_after=2)])
    env.reset(seed=0, options={"fidelity": 1})
    env.step(np.zeros(1, dtype=np.float32))
    with pytest.raises(InvalidObservationError, match=r"level 1 .* step 2 .* non-finite reward"):
        env.step(np.zeros(1, dtype=np.float32))
    assert env.total_samples == 1, "the refused step is not counted"


def test_non_finite_reward_passes_without_check_observations() -> None:
    env = MultiFidelityEnv([PointLevel(bad_reward_after=1), PointLevel()], check_observations=False)
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert reward == float("inf")


# ---------------------------------------------------------------------------- agent switching


def test_the_chain_has_no_agent_mode() -> None:
    chain = make_chainwalk()
    assert isinstance(chain, MultiFidelityEnv)
    assert chain.action_space == spaces.Discrete(2)
    for removed in ("switching", "cost_penalty", "switch_penalty"):
        assert not hasattr(chain, removed)
        with pytest.raises(TypeError, match=removed):
            MultiFidelityEnv([PointLevel(), PointLevel()], **{removed: 0.0})  # type: ignore[arg-type]


def test_agent_mode_discrete_actions_and_observation() -> None:
    env = AgentSwitchingWrapper(make_chainwalk())
    chain = env.unwrapped
    assert env.action_space == spaces.Discrete(4)
    assert env.observation_space.shape == (3,)
    obs, _ = env.reset(seed=0)
    assert obs.tolist() == [3.0, 1.0, 0.0]
    obs, reward, _term, _trunc, info = env.step(3)  # up
    assert obs.tolist() == [3.0, 0.0, 1.0] and reward == 0.0 and info["switched"]
    assert chain.total_samples == 0
    obs, *_ = env.step(3)  # past the top: no-op
    assert chain.fidelity == 1
    env.step(1)
    assert chain.samples_per_fidelity.tolist() == [0, 1]
    env.step(2)  # down
    assert chain.fidelity == 0


def test_agent_mode_box_actions() -> None:
    env = AgentSwitchingWrapper(MultiFidelityEnv([PointLevel(), PointLevel()]))
    chain = env.unwrapped
    assert env.action_space.shape == (2,)
    env.reset(seed=0)
    env.step(np.array([0.5, 0.9], dtype=np.float32))
    assert chain.fidelity == 1 and chain.total_samples == 0
    obs, *_ = env.step(np.array([0.5, 0.0], dtype=np.float32))
    assert obs[0] == pytest.approx(0.5) and chain.samples_per_fidelity.tolist() == [0, 1]
    env.step(np.array([0.0, -0.9], dtype=np.float32))
    assert chain.fidelity == 0


def test_cost_penalty_is_subtracted() -> None:
    env = wrap_chain(make_chainwalk(), "agent", cost_penalty=0.1)
    env.reset(seed=0)
    _, r0, *_ = env.step(1)
    env.step(3)
    _, r1, *_ = env.step(0)
    assert r0 == pytest.approx(-0.1) and r1 == pytest.approx(-1.0)


@pytest.mark.parametrize("algo", ["DQN", "PPO"])
def test_sb3_trains_in_agent_mode(algo: str) -> None:
    import stable_baselines3 as sb3

    env = gym.make("mf_gym/ChainWalk-v0", switching="agent", cost_penalty=0.01)
    cls = getattr(sb3, algo)
    kwargs: dict[str, Any] = {"learning_starts": 50} if algo == "DQN" else {"n_steps": 64}
    model = cls("MlpPolicy", env, seed=0, **kwargs).learn(300)
    chain = env.unwrapped
    assert chain.total_samples > 0
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(action))


def test_ppo_trains_with_box_actions_in_agent_mode() -> None:
    from stable_baselines3 import PPO

    gym_env = gym.wrappers.TimeLimit(
        AgentSwitchingWrapper(MultiFidelityEnv([PointLevel(), PointLevel()])), 20
    )
    PPO("MlpPolicy", gym_env, n_steps=64, seed=0).learn(256)
    assert gym_env.unwrapped.total_samples > 0


# ---------------------------------------------------------------------------- property based


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ops=st.lists(
        st.one_of(
            st.tuples(st.just("step"), st.integers(0, 1)),
            st.tuples(st.just("switch"), st.integers(0, 2)),
            st.tuples(st.just("reset"), st.integers(0, 2)),
        ),
        max_size=40,
    ),
    agent=st.booleans(),
)
def test_random_sequences_keep_accounting_and_spaces(
    ops: list[tuple[str, int]], agent: bool
) -> None:
    env = wrap_chain(make_chainwalk3(), "agent" if agent else "algorithm")
    chain = env.unwrapped
    assert isinstance(chain, MultiFidelityEnv)
    bound = 2 * (chain.n_fidelities - 1)
    obs, _ = env.reset(seed=0)
    expected = np.zeros(3, dtype=np.int64)
    done = False
    in_a_row = 0
    for op, arg in ops:
        if op == "reset" or done:
            obs, info = env.reset(options={"fidelity": arg if op == "reset" else 0})
            done, in_a_row = False, 0
        elif op == "switch":
            if agent:
                obs, reward, term, trunc, info = env.step(2 if arg < chain.fidelity else 3)
                in_a_row += 1
                assert reward == 0.0 and not term and info["switched"]
                assert trunc == (in_a_row > bound) == info.get("switch_limit", False)
                done = trunc
            else:
                obs, info = chain.set_fidelity(arg)
        else:
            k = chain.fidelity
            obs, _, term, trunc, info = env.step(arg)
            expected[k] += 1
            in_a_row = 0
            assert info["cost"] == chain.costs[k]
            done = term or trunc
        assert env.observation_space.contains(obs)
        assert info["fidelity"] == chain.fidelity
        assert chain.samples_per_fidelity.tolist() == expected.tolist()
        assert chain.total_cost == pytest.approx(float(expected @ chain.costs))


# ---------------------------------------------------------------------- issue 30: arguments
class _Level(gym.Env):
    """A level that misbehaves as told: ``mode`` is ``"ok"``, ``"4-tuple"``, ``"none-reward"``,
    ``"float64"`` (a float64 observation in a float32 Box), ``"outside"`` or ``"old-reset"``."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self, mode: str = "ok") -> None:
        self.mode = mode

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        if self.mode == "old-reset":
            return np.zeros(2, np.float32)
        return np.zeros(2, np.float32), {}

    def step(self, action: Any) -> Any:
        obs = np.full(2, 0.5, np.float32)
        if self.mode == "4-tuple":
            return obs, 0.0, False, {}
        if self.mode == "none-reward":
            return obs, None, False, False, {}
        if self.mode == "float64":
            return obs.astype(np.float64), 0.0, False, False, {}
        if self.mode == "outside":
            return np.full(2, 5.0, np.float64), 0.0, False, False, {}
        return obs, 0.0, False, False, {}


def _at_top(mode: str) -> MultiFidelityEnv:
    chain = MultiFidelityEnv([_Level(), _Level(mode)])
    chain.reset(seed=0, options={"fidelity": 1})
    return chain


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"envs": "CartPole-v1"}, "envs must be a list of levels"),
        ({"envs": ["CartPole-v1", "CartPole-v1"]}, r"envs\[0\] must be a gymnasium.Env.*gym.make"),
        ({"envs": [_Level(), None]}, r"envs\[1\] must be a gymnasium.Env"),
        ({"costs": ["1", "10"]}, r"costs\[0\] \(the cost of level 0\) must be a number"),
        ({"costs": [1.0, True]}, r"costs\[1\] .* must be a number, got bool"),
        ({"costs": "1,10"}, "costs must be one number per level"),
        ({"costs": [1.0]}, "costs must have one entry per level"),
        ({"state_maps": IdentityMap()}, "state_maps must be a list of 1 StateMap"),
        ({"reward_fn": 3}, "reward_fn must be callable"),
        ({"terminal_fn": "done"}, "terminal_fn must be callable"),
        ({"grid": (1, 2)}, "grid must be a mf_gym.Grid"),
        ({"check_observations": "yes"}, "check_observations must be True or False"),
    ],
)
def test_a_bad_chain_argument_is_named(kwargs: dict[str, Any], match: str) -> None:
    args: dict[str, Any] = {"envs": [_Level(), _Level()], **kwargs}
    with pytest.raises(ChainError, match=match):
        MultiFidelityEnv(**args)


def test_levels_with_other_time_limits_are_refused_naming_both() -> None:
    levels = [_Level(), gym.wrappers.TimeLimit(_Level(), max_episode_steps=100)]
    with pytest.raises(ChainError, match=r"level 1 .* after 100 steps, level 0 .* no time limit"):
        MultiFidelityEnv(levels)
    same = [gym.wrappers.TimeLimit(_Level(), max_episode_steps=50) for _ in range(2)]
    assert MultiFidelityEnv(same).n_fidelities == 2


@pytest.mark.parametrize(
    ("mode", "match"),
    [
        ("4-tuple", r"level 1 \(_Level\) at step 1 .* 4-tuple .* old Gym API"),
        ("none-reward", r"level 1 \(_Level\) at step 1 .* reward None .* not a number"),
        ("outside", r"level 1 .* outside Box.*dtype float64"),
    ],
)
def test_a_level_that_breaks_the_api_is_named(mode: str, match: str) -> None:
    chain = _at_top(mode)
    with pytest.raises(InvalidObservationError, match=match):
        chain.step(0)


def test_a_reset_of_the_old_gym_api_is_named() -> None:
    chain = MultiFidelityEnv([_Level(), _Level("old-reset")])
    with pytest.raises(InvalidObservationError, match=r"level 1 .*reset\(\) returned ndarray"):
        chain.reset(options={"fidelity": 1})


def test_an_observation_of_another_dtype_inside_the_space_is_cast_and_warned_once() -> None:
    chain = _at_top("float64")
    with pytest.warns(UserWarning, match="dtype float64; the chain casts it to .* float32"):
        obs, *_ = chain.step(0)
    assert obs.dtype == np.float32 and chain.observation_space.contains(obs)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chain.step(0)  # once per level


def test_a_cast_that_changes_a_value_is_refused_a_whole_one_is_made() -> None:
    class Cells(gym.Env):
        observation_space = spaces.Discrete(4)
        action_space = spaces.Discrete(2)

        def __init__(self, obs: float) -> None:
            self.obs = obs

        def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
            return 0, {}

        def step(self, action: Any) -> Any:
            return self.obs, 0.0, False, False, {}

    for obs, ok in ((2.0, True), (1.5, False)):
        chain = MultiFidelityEnv([Cells(obs), Cells(obs)])
        chain.reset(seed=0)
        if ok:
            with pytest.warns(UserWarning, match="casts it"):
                assert chain.step(0)[0] == 2
        else:
            with pytest.raises(InvalidObservationError, match=r"outside Discrete\(4\)"):
                chain.step(0)
