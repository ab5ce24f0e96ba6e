"""PondWalk: a chain of our own that no experiment, default or tuning uses.

A point robot in the unit square walks from the south-west corner to a goal square in the
north-east corner around a pond. Rewards are on a scale of their own (no shipped chain has it):
``-1`` a step, ``-10`` a step that ends in the pond, ``0`` on reaching the goal (terminal), so
every return is negative. Four actions move 0.1 north, east, south or west. The levels differ in
their dynamics, as a cheap simulator differs from the real robot:

* level 0: exact moves;
* level 1: moves 10 % short, with Gaussian noise of 0.01;
* level 2 (three-level version only): moves 15 % short, a drift of 0.02 to the south and noise
  of 0.02.

The state is the position (placeable: ``get_state`` / ``reset(options={"state": s})``), the same
coordinates at every level. Used by ``tests/agents/test_own_chain.py`` and
``python tests/agents/own_chain.py`` (the measurement behind the note on issue #15).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_gym import Grid, MultiFidelityEnv

STEP = 0.1
START = (0.1, 0.1)
#: The pond: a disc in the middle of the square.
POND_CENTRE, POND_RADIUS = (0.5, 0.5), 0.2
#: The goal: x and y both at least this.
GOAL = 0.8
MOVES = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, -1.0], [-1.0, 0.0]])
#: (step scale, southward drift, noise std) per level.
LEVELS = ((1.0, 0.0, 0.0), (0.9, 0.0, 0.01), (0.85, 0.02, 0.02))


class PondLevel(gym.Env[NDArray[np.float32], np.int64]):
    """One level of PondWalk (see the module)."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, level: int, max_steps: int = 50) -> None:
        self.scale, self.drift, self.noise = LEVELS[level]
        self.max_steps = max_steps
        self.action_space = spaces.Discrete(4)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        self.reward_range = (-10.0, 0.0)
        self._pos = np.array(START)
        self._t = 0

    def get_state(self) -> NDArray[np.float64]:
        return self._pos.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if options and "state" in options:
            self._pos = np.clip(np.asarray(options["state"], dtype=np.float64), 0.0, 1.0)
        else:
            self._pos = np.array(START) + self.np_random.uniform(-0.02, 0.02, size=2)
        self._t = 0
        return self._pos.astype(np.float32), {}

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        move = MOVES[int(action)] * STEP * self.scale + np.array([0.0, -self.drift])
        if self.noise:
            move = move + self.np_random.normal(0.0, self.noise, size=2)
        self._pos = np.clip(self._pos + move, 0.0, 1.0)
        self._t += 1
        at_goal = bool(self._pos[0] >= GOAL and self._pos[1] >= GOAL)
        in_pond = float(np.hypot(*(self._pos - POND_CENTRE))) < POND_RADIUS
        reward = 0.0 if at_goal else (-10.0 if in_pond else -1.0)
        return self._pos.astype(np.float32), reward, at_goal, self._t >= self.max_steps, {}


def pond_reward(s: Any, a: Any, s_next: Any) -> float:
    """PondWalk's reward of a step that ends at ``s_next`` (for planners)."""
    x, y = float(s_next[0]), float(s_next[1])
    if x >= GOAL and y >= GOAL:
        return 0.0
    return -10.0 if float(np.hypot(x - POND_CENTRE[0], y - POND_CENTRE[1])) < POND_RADIUS else -1.0


def pond_terminal(s: Any) -> bool:
    """Whether ``s`` is in the goal square (for planners)."""
    return bool(float(s[0]) >= GOAL and float(s[1]) >= GOAL)


#: The planner's grid for the model-based learners: 10 × 10 cells of one step each.
POND_GRID = Grid(low=[0.0, 0.0], high=[1.0, 1.0], shape=(10, 10))


def make_pond_chain(n_levels: int = 2) -> MultiFidelityEnv:
    """PondWalk with 2 or 3 levels (costs 1, 10[, 100]), with the reward, terminal and grid the
    model-based learners plan with."""
    return MultiFidelityEnv(
        [PondLevel(k) for k in range(n_levels)],
        reward_fn=pond_reward,
        terminal_fn=pond_terminal,
        grid=POND_GRID,
    )


def greedy_reaches_goal(model: Any, n_levels: int, seed: int, max_steps: int = 40) -> bool:
    """Whether the learner's greedy policy walks from the start to the goal at the top level (on
    a separate copy of the top level, whose samples nobody counts)."""
    env = PondLevel(n_levels - 1, max_steps=max_steps)
    obs, _ = env.reset(seed=seed)
    for _ in range(max_steps):
        obs, _, terminated, truncated, _ = env.step(int(model.predict(obs, deterministic=True)[0]))
        if terminated:
            return True
        if truncated:
            break
    return False


def top_samples_to_goal(
    learner_cls: type[Any],
    n_levels: int,
    seed: int,
    budget: int,
    every: int = 25,
    make_chain: Any = None,
    reaches_goal: Any = None,
) -> tuple[bool, int]:
    """Whether a learner with default settings gets its greedy policy to the goal at the top
    level within ``budget`` samples over all levels (checked every ``every`` samples), and the
    top-level samples it took until then (all it took when it does not: a lower bound).
    ``make_chain(n_levels)`` and ``reaches_goal(model, n_levels, seed)`` default to this
    module's (the continuous version passes its own)."""
    from stable_baselines3.common.callbacks import BaseCallback

    make_chain = make_chain or make_pond_chain
    reaches_goal = reaches_goal or greedy_reaches_goal
    chain = make_chain(n_levels)
    model = learner_cls(chain, seed=seed)

    class Check(BaseCallback):
        """Checks the learner's greedy policy whenever it has taken new top samples (the chain
        counts them; inside a baseline ``self.model`` is the wrapped SB3 learner)."""

        def __init__(self) -> None:
            super().__init__()
            self.reached: int | None = None
            self.last_top = -1

        def _on_step(self) -> bool:
            top = int(chain.samples_per_fidelity[-1])
            if chain.total_samples % every or top == self.last_top:
                return True
            self.last_top = top
            if reaches_goal(model, n_levels, seed):
                self.reached = top
                return False
            return True

    check = Check()
    model.learn(budget, callback=check)
    if check.reached is not None:
        return True, check.reached
    return False, int(chain.samples_per_fidelity[-1])


def _families() -> dict[str, tuple[Any, Any]]:
    """Each family's multi-fidelity learner and its single-level counterpart, default settings."""
    import functools

    from stable_baselines3 import DQN

    from mf_agents.baselines import Direct
    from mf_agents.deep import MFDQN
    from mf_agents.model_based import GPVI, GPVIMFRL
    from mf_agents.model_free import GPQ, GPQMFRL

    return {
        "gpq": (GPQMFRL, GPQ),
        "gpvi": (GPVIMFRL, GPVI),
        "deep": (MFDQN, functools.partial(Direct, DQN)),
    }


def _name(cls: Any) -> str:
    if hasattr(cls, "func"):  # a partial: Direct around an SB3 learner
        return f"{cls.func.__name__}({cls.args[0].__name__})"
    return str(cls.__name__)


if __name__ == "__main__":
    # the measurement: python tests/agents/own_chain.py [seeds] [budget] [family ...]
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    budget = int(sys.argv[2]) if len(sys.argv) > 2 else 3000
    families = _families()
    chosen = sys.argv[3:] or ["gpq"]
    for levels in (2, 3):
        for family in chosen:
            for cls in families[family]:
                start = time.perf_counter()
                runs = [top_samples_to_goal(cls, levels, s, budget) for s in range(seeds)]
                tops = [t if ok else f">={t}" for ok, t in runs]
                reached = sum(ok for ok, _ in runs)
                print(
                    f"{levels} levels {_name(cls):12s} top samples to the goal: {tops} "
                    f"({reached}/{seeds} reached; mean {np.mean([t for _, t in runs]):.0f}, a "
                    f"miss counting the top samples it took) {time.perf_counter() - start:.0f} s",
                    flush=True,
                )
