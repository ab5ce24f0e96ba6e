"""Policies that never learn, with SB3's learner surface: the floor and ceiling of a table.

A [`ScriptedPolicy`][mf_agents.baselines.scripted.ScriptedPolicy] is an SB3
``BaseAlgorithm`` whose ``learn(n)`` acts ``n`` steps with a fixed rule and changes nothing, so
it runs wherever a learner runs: inside [`Direct`][mf_agents.baselines.Direct] (``mfrl run
direct --param learner=random``), with the same callbacks, logger and sample counting.
Two ship:

* [`RandomPolicy`][mf_agents.baselines.scripted.RandomPolicy]: uniform random actions, seeded:
  what an untrained robot earns.
* [`ObstacleAvoider`][mf_agents.baselines.scripted.ObstacleAvoider]: for a laser fan (LaserNav),
  drive straight while every reading is long and otherwise turn hard away from the side with
  the shorter readings: what a simple competent controller earns.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import MaybeCallback

from mf_agents.common.checkpoint import at_step_boundary
from mf_agents.common.validation import check_finite

__all__ = ["ObstacleAvoider", "RandomPolicy", "ScriptedPolicy", "act_without_learning"]

SelfScripted = TypeVar("SelfScripted", bound="ScriptedPolicy")


def act_without_learning(
    model: BaseAlgorithm,
    total_timesteps: int,
    callback: MaybeCallback = None,
    reset_num_timesteps: bool = False,
    tb_log_name: str = "run",
    progress_bar: bool = False,
    log_interval: int = 4,
    dump_logs: Callable[[], None] | None = None,
) -> None:
    """Act with ``model.predict(obs, deterministic=True)`` for ``total_timesteps`` steps.

    Nothing is updated: episode rewards go to ``model.ep_info_buffer``, callbacks are called at
    every step (one returning ``False`` stops), and ``dump_logs`` is called every
    ``log_interval`` episodes.

    Args:
        model: An SB3 algorithm with an environment.
        total_timesteps: Steps to take.
        callback: SB3 callback(s).
        reset_num_timesteps: Whether ``model.num_timesteps`` starts again from 0.
        tb_log_name: Tensorboard run name.
        progress_bar: SB3's progress bar.
        log_interval: Episodes between two ``dump_logs`` calls (0: never).
        dump_logs: Writes the logs (``None``: nothing).
    """
    total, cb = model._setup_learn(
        total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
    )
    cb.on_training_start(locals(), globals())
    env = model.get_env()
    assert env is not None
    obs: Any = model._last_obs
    episodes = 0
    while model.num_timesteps < total:
        actions, _ = model.predict(obs, deterministic=True)
        obs, rewards, dones, infos = env.step(actions)
        model.num_timesteps += env.num_envs
        model._update_info_buffer(infos, dones)
        cb.update_locals(locals())
        if not cb.on_step():
            break
        episodes += int(np.sum(dones))
        if dump_logs is not None and log_interval and np.any(dones):
            if episodes % log_interval == 0:
                dump_logs()
        model._last_obs = obs
        at_step_boundary(cb)  # between two steps: where a checkpoint may be taken
    model._last_obs = obs
    cb.on_training_end()


class ScriptedPolicy(BaseAlgorithm):
    """A fixed rule with SB3's surface: ``learn(n)`` acts ``n`` steps and learns nothing.

    Subclasses write `act` (one observation to one action). ``predict`` applies it to one
    observation or a batch; ``deterministic`` changes nothing (a rule has no greedy version).
    ``save``/``load`` keep the rule's settings and its random generator.

    Args:
        policy: Ignored (SB3's positional argument; the rule is the policy).
        env: The environment (Discrete actions), as for any SB3 algorithm.
        seed: Seeds the rule's random generator and the environment.
        tensorboard_log: As for any SB3 algorithm.
        verbose: As for any SB3 algorithm.
        device: As for any SB3 algorithm (nothing runs on it).
        _init_setup_model: SB3's flag (``load`` passes ``False``).
    """

    #: No network is built; the alias only lets SB3 resolve its ``policy`` argument.
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": BasePolicy}  # type: ignore[type-abstract]

    def __init__(
        self,
        policy: Any = "MlpPolicy",
        env: Any = None,
        seed: int | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        device: str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate=0.0,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            supported_action_spaces=(spaces.Discrete,),
        )
        self.rng = np.random.default_rng(seed)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        self.set_random_seed(self.seed)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return [], []

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        assert isinstance(self.action_space, spaces.Discrete)
        return int(self.action_space.n)

    @abstractmethod
    def act(self, obs: NDArray[np.float64]) -> int:
        """The rule's action for one observation, shape ``(d,)``."""

    def predict(
        self,
        observation: Any,
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[Any], tuple[NDArray[Any], ...] | None]:
        """The rule's action(s), SB3's signature: one observation or a batch ``(n, d)``.

        Raises:
            ValueError: When the observation's shape is neither the space's nor a batch of it.
        """
        obs = np.asarray(observation, dtype=np.float64)
        shape = self.observation_space.shape or ()
        if obs.shape == shape:
            return np.asarray(self.act(obs)), state
        if obs.shape[1:] != shape:
            raise ValueError(
                f"{type(self).__name__}.predict expects an observation of shape {shape} or a "
                f"batch (n, *{shape}), got {obs.shape}"
            )
        return np.asarray([self.act(o) for o in obs]), state

    def learn(
        self: SelfScripted,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfScripted:
        """Act ``total_timesteps`` steps with the rule (callbacks called, nothing learned)."""
        act_without_learning(
            self, total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        return self


class RandomPolicy(ScriptedPolicy):
    """Uniform random actions from a seeded generator: the floor of a table.

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> from mf_agents.baselines import Direct
        >>> model = Direct(RandomPolicy, gym.make("mf_gym/ChainWalk-v0"), seed=0).learn(20)
        >>> model.samples_per_fidelity.tolist()
        [0, 20]
    """

    def act(self, obs: NDArray[np.float64]) -> int:
        return int(self.rng.integers(self.n_actions))


class ObstacleAvoider(ScriptedPolicy):
    """Steer away from the side with the shorter readings: the ceiling of a laser table.

    The observation is a fan of ranges ordered right to left (LaserNav); action 0 turns right
    hardest, the last action left hardest, the middle one drives straight. While every reading
    is at least ``clearance`` the robot drives straight; otherwise it turns hard towards the
    side whose shortest reading is longer (the right half against the left half of the fan).

    Args:
        clearance: Readings at least this long [m] count as free; finite and ``> 0``.
        **kwargs: Those of `ScriptedPolicy`.

    Raises:
        ValueError: When ``clearance`` is not a finite number above 0.

    Example:
        >>> import gymnasium as gym, mf_gym
        >>> model = ObstacleAvoider(env=gym.make("mf_gym/LaserNav-Kinematic-v0"))
        >>> clear, left_close = [5.0] * 7, [5.0, 5.0, 5.0, 5.0, 1.0, 1.0, 1.0]
        >>> int(model.predict(clear)[0]), int(model.predict(left_close)[0])
        (9, 0)
    """

    def __init__(
        self, policy: Any = "MlpPolicy", env: Any = None, clearance: float = 1.5, **kwargs: Any
    ) -> None:
        self.clearance = check_finite("clearance", clearance, minimum=0.0)
        if self.clearance <= 0:
            raise ValueError(f"clearance must be above 0, got {clearance}")
        super().__init__(policy, env, **kwargs)

    def act(self, obs: NDArray[np.float64]) -> int:
        n = obs.shape[0]
        straight = self.n_actions // 2
        if float(obs.min()) >= self.clearance:
            return straight
        half = n // 2
        right, left = float(obs[:half].min()), float(obs[n - half :].min())
        return 0 if left < right else self.n_actions - 1
