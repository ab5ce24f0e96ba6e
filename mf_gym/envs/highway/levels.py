"""The two Highway levels: highway-env's ``HighwayEnv`` at two simulation budgets.

Both levels drive the same task (4 lanes, 40 s, policy frequency 1 Hz, ``DiscreteMetaAction``,
``Kinematics`` observation of 5 vehicles × 5 features) so that they share observation and action
spaces. The observation is flattened to a 1-D float32 vector (shape ``(25,)``, in ``[-1, 1]`` with
highway-env's default normalised and clipped features), so that a chain can append the level
in agent-switching mode and SB3's ``MlpPolicy`` takes it as it is. They differ in what they
simulate:

* `HighwayFast`: like ``highway-fast-v0``: simulation frequency 5 Hz, 20 other vehicles,
  only the ego vehicle checks collisions.
* `HighwayFull`: like ``highway-v0``: simulation frequency 15 Hz, 50 other vehicles, every
  vehicle checks collisions.

Neither can be placed in a state (no ``get_state``): a chain resets them on a switch.
"""

from __future__ import annotations

import os
from typing import Any

# Headless rgb_array rendering via pygame: with pygame-ce 2.5 the "dummy" driver draws black
# frames, "offscreen" draws the scene.
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np
from gymnasium import spaces
from highway_env import utils  # after the SDL settings; registers highway-env's envs
from highway_env.envs.highway_env import HighwayEnv
from numpy.typing import NDArray

__all__ = ["SHARED_CONFIG", "HighwayFast", "HighwayFull"]

#: Kinematics features that highway-env normalises (and by default clips) into [-1, 1].
_BOUNDED_FEATURES = frozenset({"presence", "x", "y", "vx", "vy"})

#: Configuration both levels share: the task, the observation and the action.
SHARED_CONFIG: dict[str, Any] = {
    "observation": {"type": "Kinematics"},
    "action": {"type": "DiscreteMetaAction"},
    "lanes_count": 4,
    "duration": 40,
    "policy_frequency": 1,
    "ego_spacing": 2,
    "offscreen_rendering": True,
}


class HighwayFull(HighwayEnv):
    """Highway, high fidelity: highway-env's ``highway-v0`` simulation (15 Hz, 50 vehicles).

    Args:
        config: Overrides of the configuration (see highway-env); changing the observation,
            action, lanes or policy frequency at one level only breaks the chain.
        render_mode: ``None`` or ``"rgb_array"``.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["rgb_array"],
        "render_fps": 1,
    }

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config: dict[str, Any] = super().default_config()
        utils.update_config(
            config, {**SHARED_CONFIG, "simulation_frequency": 15, "vehicles_count": 50}
        )
        return config

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.metadata = dict(self.metadata)  # highway-env writes render_fps into it
        super().__init__(config=config, render_mode=render_mode)

    def define_spaces(self) -> None:
        """highway-env's spaces, with the observation flattened to one float32 vector."""
        super().define_spaces()
        shape = (int(np.prod(self.observation_type.space().shape)),)
        obs_config = self.config["observation"]
        bounded = (
            obs_config.get("type") == "Kinematics"
            and obs_config.get("normalize", True)
            and obs_config.get("clip", True)
            and _BOUNDED_FEATURES.issuperset(obs_config.get("features", _BOUNDED_FEATURES))
        )
        bound = 1.0 if bounded else np.inf
        self.observation_space = spaces.Box(-bound, bound, shape=shape, dtype=np.float32)

    @property
    def reward_range(self) -> tuple[float, float]:
        """Bounds of one step's reward: ``[0, 1]`` when highway-env normalises it (the
        default), else the span of its weighted terms (collision, speed, right lane; off the
        road it is 0)."""
        c = self.config
        if c.get("normalize_reward", True):
            return (0.0, 1.0)
        low = min(0.0, float(c["collision_reward"]))
        high = max(0.0, float(c["high_speed_reward"]) + float(c["right_lane_reward"]))
        return (low, high)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        return self._flat(obs), float(reward), bool(terminated), bool(truncated), info

    @staticmethod
    def _flat(obs: Any) -> NDArray[np.float32]:
        return np.asarray(obs, dtype=np.float32).reshape(-1)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode; ``options["state"]`` is refused (these levels cannot be placed).

        Raises:
            ValueError: When ``options`` holds a ``"state"``.
        """
        if options and "state" in options:
            raise ValueError(f"{type(self).__name__} cannot be placed in a state")
        obs, info = super().reset(seed=seed, options=options)
        # highway-env fills the reset info's "action" from an unseeded sample: no action was taken.
        info["action"] = None
        return self._flat(obs), info

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the pygame viewer, which cannot be pickled (rebuilt on render)."""
        state = self.__dict__.copy()
        state["viewer"] = None
        state["_record_video_wrapper"] = None
        return state


class HighwayFast(HighwayFull):
    """Highway, low fidelity: like ``highway-fast-v0`` (5 Hz, 20 vehicles, ego collisions only).

    Args are those of `HighwayFull`.
    """

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update({"simulation_frequency": 5, "vehicles_count": 20})
        return config

    def _create_vehicles(self) -> None:
        super()._create_vehicles()
        for vehicle in self.road.vehicles:
            if vehicle not in self.controlled_vehicles:
                vehicle.check_collisions = False
