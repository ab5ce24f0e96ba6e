"""ChainWalk: a tiny 1-D chain whose levels have known and different optimal policies.

Positions ``0 … n-1`` on a line; the agent starts at ``start`` and moves left (action 0) or right
(action 1). Both ends are terminal: the right end pays ``+100``, the left end ``+20``. The higher
levels add an obstacle at position ``obstacle``: a move into it leaves the agent where it was and
pays ``-50``. So at the low level the optimal policy goes right everywhere, while at the high level
it goes left from every position below the obstacle. The slippery level also fails each move with
probability ``slip``: the agent stays where it is, which pays ``-50`` like a bump (the reward is a
function of the states alone, so that planners can know it).

The simulator state is the position, shape ``(1,)``; the observation is the same position.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from mf_gym.spaces import Grid

__all__ = [
    "BUMP_REWARD",
    "GOAL_REWARD",
    "SMALL_GOAL_REWARD",
    "ChainWalkLevel",
    "ChainWalkTabular",
    "chainwalk_grid",
    "chainwalk_reward",
    "chainwalk_terminal",
]

GOAL_REWARD = 100.0
SMALL_GOAL_REWARD = 20.0
BUMP_REWARD = -50.0


class ChainWalkLevel(gym.Env):
    """One level of ChainWalk.

    Args:
        n: Number of positions.
        start: Start position.
        obstacle: Position of the obstacle, or ``None`` for none.
        slip: Probability that a move fails.
        render_mode: ``None`` or ``"rgb_array"``.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        n: int = 10,
        start: int = 3,
        obstacle: int | None = None,
        slip: float = 0.0,
        render_mode: str | None = None,
    ) -> None:
        if n < 3:
            raise ValueError(f"ChainWalk needs at least 3 positions, got n={n}")
        if not 0 < start < n - 1:
            raise ValueError(f"start must be an inner position in (0, {n - 1}), got {start}")
        if obstacle is not None and not (0 < obstacle < n - 1 and obstacle != start):
            raise ValueError(f"obstacle must be an inner position other than start, got {obstacle}")
        if not 0.0 <= slip < 1.0:
            raise ValueError(f"slip must be in [0, 1), got {slip}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.n, self.start, self.obstacle, self.slip = n, start, obstacle, slip
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(2)
        self.observation_space = spaces.Box(0.0, float(n - 1), shape=(1,), dtype=np.float32)
        #: Bounds of one step's reward: a bump (or slip), a plain move, or the right end.
        self.reward_range = (BUMP_REWARD, GOAL_REWARD)
        self.state_space = spaces.Box(0.0, float(n - 1), shape=(1,), dtype=np.float64)
        self._pos = start

    def get_state(self) -> NDArray[np.float64]:
        """The position, shape ``(1,)``."""
        return np.array([float(self._pos)])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        state = (options or {}).get("state")
        if state is None:
            self._pos = self.start
        else:
            pos = float(np.asarray(state, dtype=np.float64).reshape(-1)[0])
            if not 0.0 <= pos <= self.n - 1:
                raise ValueError(f"ChainWalk state {pos} is outside [0, {self.n - 1}]")
            self._pos = round(pos)
        return self._obs(), {}

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        a = int(action)
        if not self.action_space.contains(a):
            raise ValueError(f"ChainWalk action must be 0 or 1, got {action!r}")
        if self._pos in (0, self.n - 1):
            raise RuntimeError("ChainWalk: step() called on a finished episode; call reset()")
        s = self.get_state()
        target = self._pos + (1 if a == 1 else -1)
        if self.slip > 0.0 and self.np_random.random() < self.slip:
            target = self._pos
        elif target == self.obstacle:
            target = self._pos
        self._pos = target
        s_next = self.get_state()
        reward = chainwalk_reward(s, a, s_next, self.n)
        terminated = chainwalk_terminal(s_next, self.n)
        return self._obs(), reward, terminated, False, {}

    def _obs(self) -> NDArray[np.float32]:
        return np.array([self._pos], dtype=np.float32)

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        cell = 16
        img = np.full((cell, cell * self.n, 3), 255, dtype=np.uint8)
        img[:, 0:cell] = (200, 230, 200)
        img[:, (self.n - 1) * cell :] = (120, 220, 120)
        if self.obstacle is not None:
            img[:, self.obstacle * cell : (self.obstacle + 1) * cell] = (60, 60, 60)
        img[4:-4, self._pos * cell + 4 : (self._pos + 1) * cell - 4] = (30, 90, 220)
        return img


class ChainWalkTabular(ChainWalkLevel):
    """A ChainWalk level that observes its position as a table index: ``Discrete(n)``.

    It moves exactly as `ChainWalkLevel` (its state is still the position, shape ``(1,)``); a
    chain joins it to a ``Box``-observing level with ``CellIndexMap(chainwalk_grid(n))``
    (``make_chainwalk(tabular=True)``, ``mf_gym/ChainWalkTabular-v0``).

    Example:
        >>> env = ChainWalkTabular()
        >>> obs, _ = env.reset(seed=0)
        >>> int(obs), env.observation_space
        (3, Discrete(10))
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.observation_space = spaces.Discrete(self.n)

    def _obs(self) -> Any:
        return np.int64(self._pos)


def chainwalk_reward(s: ArrayLike, a: Any, s_next: ArrayLike, n: int = 10) -> Any:
    """Reward of a ChainWalk transition from the states alone: ends pay, staying put is a bump.

    Takes one transition (states of shape ``(1,)``) and returns a float, or a batch (states
    ``(N, 1)``, actions ``(N,)``) and returns shape ``(N,)``.
    """
    pos = np.rint(np.asarray(s, dtype=np.float64)[..., 0])
    pos_next = np.rint(np.asarray(s_next, dtype=np.float64)[..., 0])
    reward = np.where(
        pos_next >= n - 1,
        GOAL_REWARD,
        np.where(pos_next <= 0, SMALL_GOAL_REWARD, np.where(pos_next == pos, BUMP_REWARD, 0.0)),
    )
    return float(reward) if reward.ndim == 0 else reward


def chainwalk_terminal(s: ArrayLike, n: int = 10) -> bool:
    """Both ends of the chain end the episode."""
    pos = round(float(np.asarray(s, dtype=np.float64).reshape(-1)[0]))
    return bool(pos <= 0 or pos >= n - 1)


def chainwalk_grid(n: int = 10) -> Grid:
    """One cell per position, centred on the integers."""
    return Grid(low=[-0.5], high=[n - 0.5], shape=(n,))
