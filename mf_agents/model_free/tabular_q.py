"""Tabular Q-MFRL: Q-learning in a table per level, moved between levels by the paper's rules.

The reference learner: the template to copy for a learner of your own (docs: "Write your own
learner"). It reads top to bottom: the settings, the tables, acting, learning, what the logger
and the experiments read, saving. The base class,
[`MultiFidelityAlgorithm`][mf_agents.common.MultiFidelityAlgorithm], runs the loop (pick an
action, ask the switching rule, step the chain, absorb, log) and SB3's save / load.

The algorithm (the paper's MFRL with a table in place of the GP):

* level ``i`` keeps ``Q_i(cell, a)`` over the chain's grid and the visits ``n_i(cell, a)``;
* a pair level ``i`` has not tried is worth ``Q_{i-1}(cell, a) + beta`` (the values carried
  up from the level below), ``q_init`` at the lowest level;
* a pair is known after ``m`` visits: its std is 0, else 1, so the switching rule goes down
  when the chosen pair is unknown below and up after ``window`` known pairs in a row;
* act ε-greedy on ``Q_i``, learn by Q-learning with step size ``alpha``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_agents.common.base import MultiFidelityAlgorithm
from mf_agents.common.validation import check_finite, check_integer
from mf_gym import Grid

__all__ = ["TabularQMFRL"]

#: The most cells a level's table may have (a grid over many dimensions has far more).
MAX_CELLS = 1_000_000


class TabularQMFRL(MultiFidelityAlgorithm):
    """Tabular Q-learning per level with the paper's switching rules (std 0 known, 1 unknown).

    Args:
        env: The chain; its ``grid`` numbers the table's cells.
        m: Visits after which a pair is known at a level.
        window: Known pairs in a row before going up (L of the switching rules).
        alpha: Step size of the Q-learning update, in ``[0, 1]``.
        epsilon: Probability of a random action, in ``[0, 1]``.
        beta: What an untried pair is worth above the level below's value.
        q_init: What an untried pair is worth at the lowest level.
        gamma: Discount γ.
        grid: The table's cells (default: the chain's grid).
        **kwargs: See [`MultiFidelityAlgorithm`][mf_agents.common.MultiFidelityAlgorithm]
            (``seed``, ``top_only``, ``switching_rule``, ...).

    Raises:
        ValueError: On a setting out of range, or no grid (neither given nor the chain's).
    """

    # --8<-- [start:init]
    def __init__(
        self,
        env: gym.Env | str | None,
        m: int = 1,
        window: int = 5,
        alpha: float = 0.5,
        epsilon: float = 0.1,
        beta: float = 0.0,
        q_init: float = 0.0,
        gamma: float = 0.95,
        grid: Grid | None = None,
        **kwargs: Any,
    ) -> None:
        self.m = check_integer("m", m, minimum=1)
        self.alpha = check_finite("alpha", alpha, minimum=0.0, maximum=1.0)
        self.epsilon = check_finite("epsilon", epsilon, minimum=0.0, maximum=1.0)
        self.beta = check_finite("beta", beta)
        self.q_init = check_finite("q_init", q_init)
        if grid is not None and not isinstance(grid, Grid):
            raise TypeError(f"grid must be a mf_gym.Grid or None, got {type(grid).__name__}")
        self.grid = grid
        # the base checks its own settings, then calls _build_models
        super().__init__(env, sigma_th=0.5, sigma_sum_th=0.5, window=window, gamma=gamma, **kwargs)

    # --8<-- [end:init]
    # --8<-- [start:tables]
    def _build_models(self) -> None:
        if self.env is not None:
            self.grid = self.grid or self.chain.grid
        if self.grid is None:
            raise ValueError(f"{type(self).__name__} needs a grid: pass grid= (the chain has none)")
        if self.grid.n_cells > MAX_CELLS:
            raise ValueError(f"a grid of {self.grid.n_cells} cells is too large for a table")
        assert isinstance(self.action_space, spaces.Discrete)  # the base refused any other
        shape = (self.n_fidelities, self.grid.n_cells, int(self.action_space.n))
        self.q = np.full(shape, self.q_init)
        self.visits = np.zeros(shape, dtype=np.int64)

    @property
    def levels(self) -> list[int]:
        return [self.top] if self.top_only else list(range(self.n_fidelities))

    def _cell(self, obs: Any) -> int:
        assert self.grid is not None  # set by _build_models
        return int(self.grid.cell_of(np.asarray(obs, dtype=np.float64).reshape(-1)))

    def _q(self, level: int, cell: Any) -> NDArray[np.float64]:
        """Level ``level``'s values at ``cell`` (one or an array), the level below's + β
        where this level has not tried the pair."""
        if level == self.levels[0]:
            return self.q[level, cell]
        tried = self.visits[level, cell] > 0
        return np.where(tried, self.q[level, cell], self._q(level - 1, cell) + self.beta)

    # --8<-- [end:tables]
    # --8<-- [start:act]
    def _select_action(self, obs: Any, level: int) -> int:
        if self._rng.random() < self.epsilon:
            return int(self._rng.integers(self.q.shape[2]))
        q = self._q(level, self._cell(obs))
        return int(self._rng.choice(np.flatnonzero(q == q.max())))  # ties: at random

    def _uncertainty(self, obs: Any, action: int, level: int) -> float:
        return 0.0 if self.visits[level, self._cell(obs), action] >= self.m else 1.0

    def _greedy_action(self, obs: Any, deterministic: bool = True) -> int:
        return int(np.argmax(self._q(self.top, self._cell(obs))))

    # --8<-- [end:act]
    # --8<-- [start:learn]
    def _absorb(
        self, level: int, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool
    ) -> None:
        cell = self._cell(obs)
        if self.visits[level, cell, action] == 0:  # start from the value carried up
            self.q[level, cell, action] = self._q(level, cell)[action]
        target = reward
        if not terminated:
            target += self.gamma * float(self._q(level, self._cell(next_obs)).max())
        self.q[level, cell, action] += self.alpha * (target - self.q[level, cell, action])
        self.visits[level, cell, action] += 1

    # --8<-- [end:learn]
    # --8<-- [start:read]
    def value(self, obs: Any, level: int | None = None) -> float:
        return float(self._q(self.top if level is None else level, self._cell(obs)).max())

    def level_stats(self, probe_obs: Any = None) -> dict[str, list[float]]:
        cells = np.arange(self.q.shape[1])
        return {
            "sum_v": [float(self._q(k, cells).max(axis=1).sum()) for k in self.levels],
            "mean_std": [float((self.visits[k] < self.m).mean()) for k in self.levels],
        }

    def _train_stats(self) -> dict[str, float]:
        return {"known_pairs": float((self.visits[self.levels] >= self.m).sum())}

    # --8<-- [end:read]
    # --8<-- [start:save]
    def _live(self) -> list[str]:
        return ["q", "visits"]  # not pickled by SB3: saved through _learned_state

    def _learned_state(self) -> dict[str, Any]:
        return {"q": self.q.copy(), "visits": self.visits.copy()}

    def _restore_learned(self, state: dict[str, Any]) -> None:
        self.q, self.visits = np.array(state["q"]), np.array(state["visits"])

    # --8<-- [end:save]
