"""`mf_gym.shifted_chain`: any Gymnasium environment as a chain (classic control and MuJoCo), and
the suite's chains in Gymnasium's and SB3's vector environments. (The suite's registered chains
also go through Gymnasium's and SB3's checkers in ``tests/test_registered_envs.py``.)"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import mf_gym
from mf_gym import ChainError, MultiFidelityEnv
from mf_gym.shift import (
    ClassicControlState,
    LunarLanderState,
    Shift,
    ShiftedLevel,
    shifted_chain,
)
from mf_gym.wrappers import AgentSwitchingWrapper

FAMILIES = {
    "CartPole-v1": [{"length": 0.8, "force_mag": 12.0}, {}],
    "MountainCar-v0": [{"force": 0.0015}, {}],
    "Acrobot-v1": [{"LINK_MASS_2": 0.7, "frame_skip": 2}, {}],
    "Pendulum-v1": [{"g": 8.0}, {"m": 1.2, "obs_noise": 0.01}, {}],
    "HalfCheetah-v5": [{"friction": 0.5, "gravity": -4.9}, {"transition_noise": 0.01}, {}],
    "LunarLander-v3": [{"gravity": -6.0}, {}],
}


@pytest.mark.parametrize("env_id", list(FAMILIES))
def test_a_chain_from_each_family_passes_the_checkers_and_carries_its_state(env_id: str) -> None:
    chain = shifted_chain(env_id, FAMILIES[env_id])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for level in chain.envs:
            gym_check_env(level, skip_render_check=True)
        for env in (chain, AgentSwitchingWrapper(shifted_chain(env_id, FAMILIES[env_id]))):
            gym_check_env(env, skip_render_check=True)
            sb3_check_env(env, warn=False)
    chain.reset_accounting()  # the checkers stepped it
    chain.reset(seed=0)
    for _ in range(3):
        chain.step(chain.action_space.sample())
    state = chain.get_state()
    chain.set_fidelity(1)
    np.testing.assert_allclose(chain.get_state(), state)
    assert chain.samples_per_fidelity.tolist()[:2] == [3, 0]


def test_cartpole_parameters_change_the_dynamics_and_its_derived_masses() -> None:
    short, long = ShiftedLevel("CartPole-v1"), ShiftedLevel("CartPole-v1", {"length": 0.8})
    assert long.env.unwrapped.polemass_length == pytest.approx(0.1 * 0.8)  # type: ignore[attr-defined]
    s = np.array([0.0, 0.0, 0.05, 0.0])
    steps = []
    for level in (short, long):
        level.reset(seed=0, options={"state": s})
        steps.append(level.step(1)[0])
    assert not np.allclose(steps[0], steps[1])  # a longer pole falls more slowly


def test_frame_skip_repeats_the_action_and_sums_the_rewards() -> None:
    one, two = ShiftedLevel("CartPole-v1"), ShiftedLevel("CartPole-v1", {"frame_skip": 2})
    s = np.array([0.0, 0.0, 0.01, 0.0])
    one.reset(seed=0, options={"state": s})
    two.reset(seed=0, options={"state": s})
    one.step(1)
    after_two, *_ = one.step(1)
    obs, reward, *_ = two.step(1)
    np.testing.assert_allclose(obs, after_two)
    assert reward == 2.0


def test_observation_noise_stays_in_the_space_and_follows_the_seed() -> None:
    level = ShiftedLevel("Pendulum-v1", {"obs_noise": 0.5})
    a, _ = level.reset(seed=3)
    b, _ = level.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    clean = ShiftedLevel("Pendulum-v1")
    c, _ = clean.reset(seed=3)
    assert not np.allclose(a, c)
    for _ in range(20):
        obs, *_ = level.step(level.action_space.sample())
        assert level.observation_space.contains(obs)


def test_an_unknown_parameter_is_named_with_the_known_ones() -> None:
    with pytest.raises(ChainError, match=r"no parameter 'lenght'.*length"):
        shifted_chain("CartPole-v1", [{"lenght": 0.8}, {}])
    with pytest.raises(ChainError, match=r"unknown MuJoCo parameter 'friktion'.*friction"):
        shifted_chain("HalfCheetah-v5", [{"friktion": 0.5}, {}])


@pytest.mark.parametrize(
    ("field", "value"), [("frame_skip", 0), ("obs_noise", -1.0), ("transition_noise", np.nan)]
)
def test_a_bad_shift_is_refused(field: str, value: Any) -> None:
    with pytest.raises(ValueError, match=field):
        Shift(**{field: value})


def test_a_family_without_state_access_is_refused_unless_the_user_accepts_resets() -> None:
    with pytest.raises(ChainError, match=r"cannot place FrozenLake-v1 .*placeable=False"):
        shifted_chain("FrozenLake-v1", [{}, {}])
    chain = shifted_chain(
        "FrozenLake-v1", [{"make_kwargs": {"is_slippery": False}}, {}], placeable=False
    )
    assert chain.placeable == [False, False]
    chain.reset(seed=0)
    with pytest.warns(UserWarning, match="reset"):
        chain.set_fidelity(1)
    with pytest.raises(ChainError, match="transition_noise needs a placeable level"):
        shifted_chain("FrozenLake-v1", [{"transition_noise": 0.1}, {}], placeable=False)


def test_a_users_state_access_places_any_environment() -> None:
    class FrozenLakeState:
        def get(self, env: gym.Env) -> np.ndarray:
            return np.array([float(env.unwrapped.s)])  # type: ignore[attr-defined]

        def set(self, env: gym.Env, state: np.ndarray) -> Any:
            env.unwrapped.s = int(state[0])  # type: ignore[attr-defined]
            return int(state[0])

    chain = shifted_chain("FrozenLake-v1", [{}, {}], state_access=FrozenLakeState())
    chain.reset(seed=0)
    chain.step(2)  # east (slippery: it may go elsewhere)
    state = chain.get_state()
    obs, _ = chain.set_fidelity(1)
    assert obs == int(state[0]) and chain.get_state()[0] == state[0]


def test_a_classic_control_state_of_the_wrong_size_is_refused() -> None:
    level = ShiftedLevel("CartPole-v1")
    with pytest.raises(ValueError, match=r"4 entries \(and the elapsed steps\), got 2"):
        level.reset(seed=0, options={"state": [0.0, 0.0]})
    assert isinstance(level.access, ClassicControlState)


def _fly(level: ShiftedLevel, steps: int) -> list[np.ndarray]:
    """The states of ``level`` over ``steps`` no-op steps (no engine: nothing random)."""
    out = []
    for _ in range(steps):
        level.step(0)
        out.append(level.get_state())
    return out


def test_a_lunar_lander_is_placed_with_its_bodies_and_its_terrain() -> None:
    source, target = ShiftedLevel("LunarLander-v3"), ShiftedLevel("LunarLander-v3")
    source.reset(seed=0)
    for _ in range(5):
        source.step(2)  # the main engine: the lander climbs, the legs swing
    state = source.get_state()
    target.reset(seed=1)  # another terrain
    assert not np.allclose(target.get_state()[22:], state[22:])
    obs, _ = target.reset(seed=1, options={"state": state})
    np.testing.assert_allclose(target.get_state(), state)
    assert obs.shape == (8,) and target.observation_space.contains(obs)
    # placed, it flies as the source flies from there: the lander to Box2D's float32 precision,
    # the legs to 1 cm (the joints' warm-start impulses are not part of the state)
    placed, original = np.array(_fly(target, 30)), np.array(_fly(source, 30))
    np.testing.assert_allclose(placed[:, :6], original[:, :6], atol=1e-3)
    np.testing.assert_allclose(placed[:, 6:18], original[:, 6:18], atol=1e-2)


def test_a_placed_lunar_lander_is_rewarded_for_its_own_progress_only() -> None:
    level = ShiftedLevel("LunarLander-v3")
    level.reset(seed=0)
    state = level.get_state()
    state[1] -= 3.0  # nearer the pad: the shaping term jumps
    level.reset(seed=0, options={"state": state})
    _, reward, *_ = level.step(0)
    assert abs(float(reward)) < 5.0  # not the jump of the shaping between the two states


def test_a_lunar_lander_state_of_the_wrong_size_is_refused() -> None:
    level = ShiftedLevel("LunarLander-v3")
    assert isinstance(level.access, LunarLanderState)
    with pytest.raises(ValueError, match=r"33 entries \(and the elapsed steps\), got 3"):
        level.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})


def test_suite_chains_are_registered_with_their_costs() -> None:
    env = gym.make("mf_gym/CartPoleMF3-v0")
    chain = env.unwrapped
    assert isinstance(chain, MultiFidelityEnv)
    assert chain.costs.tolist() == [1.0, 10.0, 100.0]
    assert chain.envs[0].shift.params["x_threshold"] == 4.0  # type: ignore[attr-defined]
    assert {"mf_gym/HalfCheetahMF-v0", "mf_gym/LunarLanderMF-v0"} <= set(mf_gym.CHAIN_IDS)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_suite_chains_run_in_gymnasiums_vector_environments(mode: str) -> None:
    envs = gym.make_vec("mf_gym/CartPoleMF-v0", num_envs=2, vectorization_mode=mode)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 4)
    for _ in range(5):
        obs, reward, *_ = envs.step(envs.action_space.sample())
    assert reward.shape == (2,)
    envs.close()


def test_suite_chains_run_in_sb3s_subproc_vec_env_with_agent_switching() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # one spawned worker (each one starts an interpreter and imports SB3, about 2.4 s of CPU)
    envs = make_vec_env(
        "mf_gym:mf_gym/CartPoleMF-v0",  # "module:id": a spawned worker imports mf_gym first
        n_envs=1,
        vec_env_cls=SubprocVecEnv,
        env_kwargs={"switching": "agent"},
        vec_env_kwargs={"start_method": "spawn"},
    )
    obs = envs.reset()
    assert obs.shape == (1, 4 + 2)  # the level, one-hot, appended
    for _ in range(5):
        actions = np.array([envs.action_space.sample()])
        obs, _, _, info = envs.step(actions)
    assert {"fidelity", "cost"} <= set(info[0])
    envs.close()


def test_one_time_limit_for_the_chain_whatever_the_switches() -> None:
    # a switch resets the target level into the carried state: the level's own TimeLimit would
    # restart there, and an agent switching every step would never end an episode
    env = gym.make("mf_gym/PendulumMF-v0")
    chain: Any = env.unwrapped
    assert [level.max_episode_steps for level in chain.envs] == [200, 200]
    env.reset(seed=0)
    env.action_space.seed(0)
    for t in range(1, 201):
        chain.set_fidelity(t % 2)
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert chain.get_state()[-1] == t  # the count crosses with the state
        if terminated or truncated:
            break
    assert (t, truncated) == (200, True)
    env.reset(seed=1)
    assert chain.get_state()[-1] == 0.0


def test_a_placed_state_carries_its_elapsed_steps_or_starts_them_at_zero() -> None:
    level = ShiftedLevel("CartPole-v1", {"make_kwargs": {"max_episode_steps": 3}})
    assert level.max_episode_steps == 3
    level.reset(seed=0, options={"state": [0.0, 0.0, 0.01, 0.0, 2.0]})
    assert level.elapsed_steps == 2
    assert level.step(0)[3]  # the third step of the episode ends it
    level.reset(seed=0, options={"state": [0.0, 0.0, 0.01, 0.0]})  # the simulator's state alone
    assert level.elapsed_steps == 0
    with pytest.raises(ValueError, match=r"elapsed steps, a whole number >= 0; got 1\.5"):
        level.reset(seed=0, options={"state": [0.0, 0.0, 0.01, 0.0, 1.5]})
    with pytest.raises(ValueError, match="max_episode_steps must be a whole number >= 1"):
        ShiftedLevel("CartPole-v1", {"make_kwargs": {"max_episode_steps": 0}})


def test_an_observation_outside_the_declared_bounds_is_clipped_into_them() -> None:
    # LunarLander declares a height within ±2.5 but does not keep it there: the chain would
    # refuse the observation of a lander that climbs that high
    level = ShiftedLevel("LunarLander-v3")
    level.reset(seed=0)
    state = level.get_state()
    state[1] = 30.0  # the lander's height, far above the viewport
    obs, _ = level.reset(seed=0, options={"state": state})
    assert level.observation_space.contains(obs)
    assert obs[1] == pytest.approx(2.5)


# ---------------------------------------------------------------------- issue 30: arguments
@pytest.mark.parametrize(
    ("levels", "kwargs", "match"),
    [
        ([{"length": "0.8"}, {}], {}, r"level 0: parameter 'length' must be a finite number"),
        ([{}, {"gravity": float("nan")}], {}, r"level 1: parameter 'gravity' must be a finite"),
        ([{"obs_noise": "0.1"}, {}], {}, "obs_noise must be a finite number >= 0, got '0.1'"),
        ([{"frame_skip": True}, {}], {}, "frame_skip must be a whole number >= 1"),
        ([{"params": [1, 2]}, {}], {}, "params must be a dict"),
        ([{"make_kwargs": "x"}, {}], {}, "make_kwargs must be a dict"),
        ("ab", {}, "levels must be a list with one Shift or dict per level"),
        ({"length": 0.8}, {}, "levels must be a list"),
        ([{}, "real"], {}, r"levels\[1\] must be a Shift or a dict"),
        ([{}, {}], {"costs": ["1", "100"]}, r"costs\[0\] .* must be a number, got str"),
        ([{}, {}], {"placeable": "no"}, "placeable must be True or False"),
        ([{}, {}], {"state_access": object()}, "state_access must have get"),
    ],
)
def test_a_bad_level_dict_or_chain_argument_is_named(
    levels: Any, kwargs: dict[str, Any], match: str
) -> None:
    with pytest.raises(ChainError, match=match):
        mf_gym.shifted_chain("CartPole-v1", levels, **kwargs)


def test_a_bad_env_id_is_named() -> None:
    with pytest.raises(ChainError, match="env_id must be a registered Gymnasium id"):
        ShiftedLevel(3)  # type: ignore[arg-type]


def test_noise_on_a_discrete_observation_space_is_refused() -> None:
    with pytest.raises(
        ChainError, match=r"obs_noise needs a Box observation space.*Discrete\(16\)"
    ):
        mf_gym.shifted_chain("FrozenLake-v1", [{"obs_noise": 0.5}, {}], placeable=False)


def test_a_mujoco_parameter_of_the_wrong_kind_is_named() -> None:
    pytest.importorskip("mujoco")
    with pytest.raises(ChainError, match="parameter 'mass' must be a finite number > 0"):
        ShiftedLevel("Hopper-v5", {"mass": "heavy"})


def test_levels_with_other_time_limits_are_refused() -> None:
    with pytest.raises(ChainError, match=r"level 1 .* after 100 steps, level 0 .* after 500"):
        mf_gym.shifted_chain("CartPole-v1", [{}, {"make_kwargs": {"max_episode_steps": 100}}])
