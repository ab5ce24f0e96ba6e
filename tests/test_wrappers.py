"""mf_gym.wrappers: AgentSwitchingWrapper and CostPenalty on Discrete and Box chains, with
Gymnasium's own wrappers around and inside them."""

from __future__ import annotations

import math
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.wrappers import RecordEpisodeStatistics, RescaleAction, TimeLimit
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mf_gym import MultiFidelityEnv
from mf_gym.envs.testing import make_chainwalk, make_chainwalk3
from mf_gym.wrappers import AgentSwitchingWrapper, CostPenalty, find_wrapper, wrap_chain


class BoxLevel(gym.Env):
    """A 1-D point with Box actions and a placeable state: x' = clip(x + a), reward -|x|."""

    def __init__(self) -> None:
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-10.0, 10.0, shape=(1,), dtype=np.float32)
        self.state_space = spaces.Box(-10.0, 10.0, shape=(1,), dtype=np.float64)
        self.x = 0.0

    def get_state(self) -> np.ndarray:
        return np.array([self.x])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        state = (options or {}).get("state")
        self.x = 0.0 if state is None else float(np.asarray(state).ravel()[0])
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action: Any):
        self.x = float(np.clip(self.x + float(np.asarray(action).ravel()[0]), -9.0, 9.0))
        return np.array([self.x], dtype=np.float32), -abs(self.x), False, False, {}


class TabularLevel(gym.Env):
    """Five cells in a ring, Discrete observations and actions (left, right), reward 1 at 4."""

    def __init__(self) -> None:
        self.action_space = spaces.Discrete(2)
        self.observation_space = spaces.Discrete(5)
        self.state_space = spaces.Box(0.0, 4.0, shape=(1,), dtype=np.float64)
        self.cell = 0

    def get_state(self) -> np.ndarray:
        return np.array([float(self.cell)])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        state = (options or {}).get("state")
        self.cell = 0 if state is None else round(float(np.asarray(state).ravel()[0]))
        return self.cell, {}

    def step(self, action: Any):
        self.cell = (self.cell + (1 if int(action) == 1 else -1)) % 5
        return self.cell, float(self.cell == 4), False, False, {}


def box_chain() -> MultiFidelityEnv:
    return MultiFidelityEnv([BoxLevel(), BoxLevel()], costs=(1.0, 10.0))


def tabular_chain() -> MultiFidelityEnv:
    return MultiFidelityEnv([TabularLevel(), TabularLevel(), TabularLevel()])


def check(env: gym.Env) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=False)


# ---------------------------------------------------------------------------- the checkers


@pytest.mark.parametrize(
    "make",
    [
        pytest.param(lambda: AgentSwitchingWrapper(make_chainwalk()), id="discrete-actions"),
        pytest.param(lambda: AgentSwitchingWrapper(box_chain()), id="box-actions"),
        pytest.param(lambda: AgentSwitchingWrapper(tabular_chain()), id="discrete-observations"),
        pytest.param(
            lambda: AgentSwitchingWrapper(CostPenalty(box_chain(), 0.1), 0.5), id="box-shaped"
        ),
        pytest.param(lambda: CostPenalty(make_chainwalk3(), 0.01), id="cost-penalty-only"),
        pytest.param(
            lambda: RecordEpisodeStatistics(
                TimeLimit(AgentSwitchingWrapper(CostPenalty(make_chainwalk(), 0.1)), 10)
            ),
            id="inside-gymnasium-wrappers",
        ),
        pytest.param(
            lambda: AgentSwitchingWrapper(TimeLimit(CostPenalty(box_chain(), 0.1), 10)),
            id="around-a-time-limit",
        ),
    ],
)
def test_gymnasium_and_sb3_checkers_pass(make: Any) -> None:
    check(make())


def test_spaces_grow_as_documented() -> None:
    box = AgentSwitchingWrapper(box_chain())
    assert box.action_space == spaces.Box(
        np.array([-1.0, -1.0], np.float32), np.array([1.0, 1.0], np.float32), dtype=np.float32
    )
    assert box.observation_space.shape == (3,)
    tab = AgentSwitchingWrapper(tabular_chain())
    assert tab.action_space == spaces.Discrete(4)
    assert tab.observation_space == spaces.Discrete(15)


def test_discrete_observation_is_obs_plus_n_times_level() -> None:
    env = AgentSwitchingWrapper(tabular_chain())
    obs, _ = env.reset(seed=0)
    assert obs == 0
    obs, *_ = env.step(1)  # right: cell 1 at level 0
    assert obs == 1
    obs, *_ = env.step(3)  # up: cell 1 at level 1
    assert obs == 1 + 5 * 1
    env.step(3)
    obs, *_ = env.step(1)  # right: cell 2 at level 2
    assert obs == 2 + 5 * 2 and env.observation_space.contains(obs)


# ---------------------------------------------------------------------------- switching


def test_a_switch_steps_no_simulator_and_keeps_the_accounting() -> None:
    env = AgentSwitchingWrapper(make_chainwalk3(), switch_penalty=0.25)
    chain = env.unwrapped
    env.reset(seed=0)
    env.step(1)
    before = chain.accounting()
    for a in (3, 3, 2, 3):  # up, up, down, up
        obs, reward, terminated, truncated, info = env.step(a)
        assert reward == -0.25 and info["switched"] and info["cost"] == 0.0
        assert not terminated and not truncated
    assert chain.fidelity == 2 and obs.tolist() == [4.0, 0.0, 0.0, 1.0]
    assert chain.accounting() == before
    _, _, _, _, info = env.step(1)
    assert "switched" not in info and chain.samples_per_fidelity.tolist() == [1, 0, 1]


def test_box_switch_thresholds() -> None:
    env = AgentSwitchingWrapper(box_chain())
    chain = env.unwrapped
    env.reset(seed=0)
    for switch, level in ((0.34, 1), (0.33, 1), (-0.33, 1), (-0.34, 0), (1.0, 1), (-1.0, 0)):
        env.step(np.array([0.5, switch], dtype=np.float32))
        assert chain.fidelity == level, switch
    assert chain.total_samples == 2


def test_switch_action_helper() -> None:
    disc = AgentSwitchingWrapper(make_chainwalk())
    assert (disc.switch_action("down"), disc.switch_action("up")) == (2, 3)
    box = AgentSwitchingWrapper(box_chain())
    assert box.switch_action("up").tolist() == [0.0, 1.0]
    assert box.action_space.contains(box.switch_action("down"))
    with pytest.raises(ValueError, match="direction"):
        box.switch_action("sideways")  # type: ignore[arg-type]


def test_a_switch_before_reset_is_refused() -> None:
    env = AgentSwitchingWrapper(make_chainwalk())
    with pytest.raises(gym.error.ResetNeeded, match="before reset"):
        env.step(3)


# ---------------------------------------------------------------------------- the switch bound


@pytest.mark.parametrize(("make", "bound"), [(make_chainwalk, 2), (make_chainwalk3, 4)])
def test_default_bound_is_two_hops_per_level(make: Any, bound: int) -> None:
    assert AgentSwitchingWrapper(make()).max_consecutive_switches == bound


def test_the_switch_after_k_in_a_row_truncates() -> None:
    env = AgentSwitchingWrapper(make_chainwalk(), max_consecutive_switches=3)
    env.reset(seed=0)
    for _ in range(3):
        *_, truncated, info = env.step(3)
        assert not truncated and "switch_limit" not in info
    env.step(1)  # a sample: the run starts again
    for _ in range(3):
        *_, truncated, _ = env.step(2)
        assert not truncated
    _, reward, terminated, truncated, info = env.step(2)
    assert truncated and not terminated and info["switch_limit"] and info["switched"]
    assert reward == 0.0
    env.reset()
    *_, truncated, _ = env.step(3)
    assert not truncated, "reset starts the run again"


def test_a_time_limit_inside_counts_samples_outside_counts_switches() -> None:
    inside = AgentSwitchingWrapper(TimeLimit(make_chainwalk(), 2))
    inside.reset(seed=0)
    outcomes = [inside.step(a)[3] for a in (3, 2, 0, 3, 1)]
    assert outcomes == [False, False, False, False, True]
    outside = TimeLimit(AgentSwitchingWrapper(make_chainwalk()), 2)
    outside.reset(seed=0)
    assert [outside.step(a)[3] for a in (3, 2)] == [False, True]


def test_record_episode_statistics_sees_agent_steps_and_shaped_return() -> None:
    env = RecordEpisodeStatistics(
        TimeLimit(AgentSwitchingWrapper(CostPenalty(make_chainwalk(), 0.1), 0.5), 4)
    )
    env.reset(seed=0)
    info: dict[str, Any] = {}
    for a in (1, 3, 0, 2):  # a level-0 sample, up, a level-1 sample, down
        *_, info = env.step(a)
    assert info["episode"]["l"] == 4
    assert info["episode"]["r"] == pytest.approx(-0.1 - 0.5 - 1.0 - 0.5)
    assert env.unwrapped.samples_per_fidelity.tolist() == [1, 1]


@pytest.mark.parametrize("bound", [0, -1, 1.5, True, "2"])
def test_bad_bound_is_refused(bound: Any) -> None:
    with pytest.raises(ValueError, match="max_consecutive_switches"):
        AgentSwitchingWrapper(make_chainwalk(), max_consecutive_switches=bound)


# ---------------------------------------------------------------------------- bad actions


@pytest.mark.parametrize("action", [[0.5], [0.5, 0.0, 0.0], [[0.5, 0.0]], 0.5])
def test_box_action_of_the_wrong_shape_is_refused(action: Any) -> None:
    env = AgentSwitchingWrapper(box_chain())
    env.reset(seed=0)
    got = np.shape(action)
    with pytest.raises(ValueError, match=rf"shape \(2,\).*got shape {re_escape(got)}"):
        env.step(np.asarray(action, dtype=np.float32))
    assert env.unwrapped.total_samples == 0


@pytest.mark.parametrize("switch", [math.nan, math.inf, -math.inf])
def test_non_finite_switch_component_is_refused(switch: float) -> None:
    env = AgentSwitchingWrapper(box_chain())
    env.reset(seed=0)
    with pytest.raises(ValueError, match="switch component"):
        env.step(np.array([0.5, switch], dtype=np.float32))
    assert env.unwrapped.total_samples == 0 and env.unwrapped.fidelity == 0


def re_escape(shape: tuple[int, ...]) -> str:
    return str(shape).replace("(", r"\(").replace(")", r"\)")


# ---------------------------------------------------------------------------- cost penalty


def test_cost_penalty_arithmetic_in_both_modes() -> None:
    algo = CostPenalty(box_chain(), 0.3)
    chain = algo.unwrapped
    algo.reset(seed=0)
    _, r0, *_ = algo.step(np.array([0.5], np.float32))  # level reward -0.5, cost 1
    chain.set_fidelity(1)
    _, r1, _, _, info = algo.step(np.array([0.5], np.float32))  # level reward -1.0, cost 10
    assert r0 == pytest.approx(-0.5 - 0.3 * 1.0)
    assert r1 == pytest.approx(-1.0 - 0.3 * 10.0) and info["cost"] == 10.0
    assert chain.cost_per_fidelity.tolist() == [1.0, 10.0], "shaping leaves the accounting"

    agent = AgentSwitchingWrapper(CostPenalty(box_chain(), 0.3), switch_penalty=0.05)
    agent.reset(seed=0)
    _, r_switch, *_ = agent.step(np.array([0.0, 1.0], np.float32))
    _, r_act, *_ = agent.step(np.array([0.5, 0.0], np.float32))
    assert r_switch == pytest.approx(-0.05), "a switch costs nothing, so is not cost-penalised"
    assert r_act == pytest.approx(-0.5 - 3.0)


def test_make_builds_the_same_stack() -> None:
    env = gym.make("mf_gym/ChainWalk-v0", switching="agent", cost_penalty=0.1, switch_penalty=0.2)
    switcher = find_wrapper(env, AgentSwitchingWrapper)
    shaping = find_wrapper(env, CostPenalty)
    assert switcher is not None and shaping is not None
    assert switcher.env is shaping and shaping.env is env.unwrapped
    assert (shaping.cost_penalty, switcher.switch_penalty) == (0.1, 0.2)
    env.reset(seed=0)
    assert env.step(3)[1] == pytest.approx(-0.2)
    assert env.step(1)[1] == pytest.approx(-0.1 * 10.0)


@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf, "cheap"])
@pytest.mark.parametrize("name", ["cost_penalty", "switch_penalty"])
def test_bad_penalties_are_refused_naming_them(name: str, value: Any) -> None:
    with pytest.raises(ValueError, match=name):
        gym.make("mf_gym/ChainWalk-v0", switching="agent", **{name: value})
    wrapper = CostPenalty if name == "cost_penalty" else AgentSwitchingWrapper
    with pytest.raises(ValueError, match=name):
        wrapper(make_chainwalk(), **{name: value})


# ---------------------------------------------------------------------------- construction


class NotAChain(gym.Env):
    action_space = spaces.Discrete(2)
    observation_space = spaces.Discrete(2)


@pytest.mark.parametrize("wrapper", [AgentSwitchingWrapper, CostPenalty])
def test_a_non_chain_is_refused_naming_its_type(wrapper: Any) -> None:
    with pytest.raises(TypeError, match="NotAChain"):
        wrapper(TimeLimit(NotAChain(), 5), 0.0)


def test_wrappers_below_must_keep_the_chain_spaces() -> None:
    with pytest.raises(ValueError, match="changed its spaces"):
        low, high = np.full(1, -2.0, np.float32), np.full(1, 2.0, np.float32)
        AgentSwitchingWrapper(RescaleAction(box_chain(), low, high))


def test_unsupported_spaces_are_refused() -> None:
    class Image(BoxLevel):
        def __init__(self) -> None:
            super().__init__()
            self.observation_space = spaces.Box(0.0, 1.0, shape=(2, 2), dtype=np.float32)

    chain = MultiFidelityEnv([Image(), Image()], check_observations=False)
    with pytest.raises(ValueError, match="1-D Box observations"):
        AgentSwitchingWrapper(chain)


def test_wrap_chain() -> None:
    chain = make_chainwalk()
    assert wrap_chain(chain) is chain
    assert isinstance(wrap_chain(chain, cost_penalty=0.5), CostPenalty)
    with pytest.raises(ValueError, match="switching must be"):
        wrap_chain(chain, switching="rule")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="switch_penalty and max_consecutive_switches"):
        wrap_chain(chain, switch_penalty=1.0)
    with pytest.raises(ValueError, match="switch_penalty and max_consecutive_switches"):
        gym.make("mf_gym/ChainWalk-v0", max_consecutive_switches=3)


def test_find_wrapper() -> None:
    env = gym.make("mf_gym/ChainWalk3-v0", switching="agent")
    switcher = find_wrapper(env, AgentSwitchingWrapper)
    assert switcher is not None and switcher.max_consecutive_switches == 4
    assert find_wrapper(env, CostPenalty) is None
    assert find_wrapper(env, TimeLimit) is env
    assert find_wrapper(env, MultiFidelityEnv) is env.unwrapped


# ---------------------------------------------------------------------- issue 30: arguments
@pytest.mark.parametrize("value", ["0.1", True, None, float("nan"), -1.0])
def test_a_penalty_that_is_not_a_number_is_named(value: Any) -> None:
    with pytest.raises(ValueError, match="cost_penalty must be a finite number >= 0"):
        CostPenalty(make_chainwalk(), value)
    with pytest.raises(ValueError, match="switch_penalty must be a finite number >= 0"):
        AgentSwitchingWrapper(make_chainwalk(), switch_penalty=value)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"noise": "x"}, r"make_gridnav: noise must be a number \(default 0.0\), got str 'x'"),
        ({"noise": float("nan")}, "noise must be a finite number"),
        ({"diagonals": 1}, "diagonals must be True or False"),
        ({"costs": "1,10"}, "costs must be one number per level"),
    ],
)
def test_gym_make_names_a_keyword_of_the_wrong_kind(kwargs: dict[str, Any], match: str) -> None:
    from mf_gym import ChainError

    with pytest.raises(ChainError, match=match):
        gym.make("mf_gym/GridNav-v0", **kwargs)


def test_check_factory_kwargs_names_unknown_keywords_and_whole_numbers() -> None:
    from mf_gym import ChainError
    from mf_gym.wrappers.make import check_factory_kwargs

    def factory(n: int = 10, costs: tuple[float, ...] = (1.0, 10.0)) -> None: ...

    with pytest.raises(ChainError, match="f takes no keyword 'm'; it takes: n, costs"):
        check_factory_kwargs(factory, {"m": 1}, "f")
    with pytest.raises(ChainError, match="n must be a whole number"):
        check_factory_kwargs(factory, {"n": 2.5}, "f")
    with pytest.raises(ChainError, match=r"costs must be a sequence of finite numbers \(it holds"):
        check_factory_kwargs(factory, {"costs": (1.0, "a")}, "f")
    check_factory_kwargs(factory, {"n": 3, "costs": [1, 2]}, "f")


def test_wrap_chain_refuses_what_is_not_a_chain() -> None:
    with pytest.raises(TypeError, match="chain must be a MultiFidelityEnv, got"):
        wrap_chain(gym.make("CartPole-v1"))  # type: ignore[arg-type]
