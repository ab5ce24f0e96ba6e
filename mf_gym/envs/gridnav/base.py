"""What every GridNav level shares: spaces, placing the robot, the reward of a move, rendering."""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_gym.envs.gridnav.layout import (
    ARENA_SIZE,
    GOAL_REWARD,
    HIT_REWARD,
    STEP_REWARD,
    GridNavLayout,
    render_arena,
)

__all__ = ["GridNavLevel"]


class GridNavLevel(gym.Env):
    """Base of the GridNav levels: the robot's ``(x, y)`` is the state and the observation.

    A level implements `get_state`, `_place` (put the robot at rest at a free
    position) and `_move` (carry out one commanded displacement). The reward of every
    transition is ``layout.reward(s, a, s_next)`` on the level's own states, so it equals the
    chain's ``reward_fn`` by construction; reaching the goal cell terminates the episode.

    Args:
        layout: The world (walls, start, goal, actions).
        render_mode: ``None`` or ``"rgb_array"``.

    Raises:
        ValueError: For an unknown render mode.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    #: Clearance a placed robot keeps from walls and the border (its radius at physics levels).
    placement_margin: float = 0.0

    def __init__(self, layout: GridNavLayout, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.layout = layout
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(layout.n_actions)
        self.observation_space = spaces.Box(0.0, ARENA_SIZE, shape=(2,), dtype=np.float32)
        #: Bounds of one step's reward: a hit, a plain step or the goal.
        self.reward_range = (min(HIT_REWARD, STEP_REWARD), max(GOAL_REWARD, STEP_REWARD))
        self.state_space = spaces.Box(0.0, ARENA_SIZE, shape=(2,), dtype=np.float64)

    @abstractmethod
    def get_state(self) -> NDArray[np.float64]:
        """The robot's true position ``(x, y)`` in metres, shape ``(2,)``."""

    @abstractmethod
    def _place(self, position: NDArray[np.float64]) -> None:
        """Put the robot at rest at ``position`` (already clear of every wall)."""

    @abstractmethod
    def _move(self, displacement: NDArray[np.float64]) -> dict[str, Any]:
        """Carry out one commanded displacement; return extra info for ``step``."""

    def _observation(self) -> NDArray[np.float32]:
        return self.get_state().astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start at the start cell, or at ``options["state"]``.

        A state inside a wall (or too close to one for the robot to fit) is moved to the nearest
        free position; a state outside the arena is refused.

        Raises:
            ValueError: When the state has the wrong shape, is not finite or is outside the arena.
        """
        super().reset(seed=seed)
        state = (options or {}).get("state")
        if state is None:
            position = self.layout.start_position
        else:
            position = np.asarray(state, dtype=np.float64)
            if position.shape != (2,) or not np.all(np.isfinite(position)):
                raise ValueError(f"GridNav state must be a finite (x, y), got {state!r}")
            if np.any(position < 0.0) or np.any(position > ARENA_SIZE):
                raise ValueError(f"GridNav state {position} is outside [0, {ARENA_SIZE}]²")
        self._place(self.layout.nearest_free(position, self.placement_margin))
        return self._observation(), {}

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Command one displacement: reward ``layout.reward(s, a, s_next)``, goal terminates.

        Raises:
            ValueError: For an action outside the action space.
        """
        a = int(action)
        if not self.action_space.contains(a):
            n = self.layout.n_actions
            raise ValueError(f"GridNav action must be in [0, {n}), got {action!r}")
        s = self.get_state()
        info = self._move(self.layout.directions[a])
        s_next = self.get_state()
        reward = self.layout.reward(s, a, s_next)
        info["hit"] = reward == HIT_REWARD
        return self._observation(), reward, self.layout.terminal(s_next), False, info

    def render(self) -> NDArray[np.uint8] | None:
        """A top-down image (``rgb_array``), or ``None`` without a render mode."""
        if self.render_mode != "rgb_array":
            return None
        return render_arena(self.layout, self.get_state())
