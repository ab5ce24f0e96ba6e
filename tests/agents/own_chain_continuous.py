"""PondWalk with continuous actions: the chain of our own on which MF-SAC is checked.

The same pond, goal, rewards and levels as `own_chain.PondLevel` (no experiment, default or
tuning uses them), but the action is a ``Box(-1, 1, (2,))`` move: the robot moves by
``0.1 · a`` (each component clipped to ``[-1, 1]``), scaled, drifted and perturbed by the level
as the discrete version's moves are. Used by ``tests/agents/test_own_chain_continuous.py`` and
``python tests/agents/own_chain_continuous.py`` (the measurement behind the note on issue #15).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))

import own_chain
from own_chain import GOAL, POND_CENTRE, POND_RADIUS, STEP, PondLevel

from mf_gym import MultiFidelityEnv


class PondLevelContinuous(PondLevel):
    """One level of PondWalk with a continuous move (see the module)."""

    def __init__(self, level: int, max_steps: int = 50) -> None:
        super().__init__(level, max_steps)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        move = a * STEP * self.scale + np.array([0.0, -self.drift])
        if self.noise:
            move = move + self.np_random.normal(0.0, self.noise, size=2)
        self._pos = np.clip(self._pos + move, 0.0, 1.0)
        self._t += 1
        at_goal = bool(self._pos[0] >= GOAL and self._pos[1] >= GOAL)
        in_pond = float(np.hypot(*(self._pos - POND_CENTRE))) < POND_RADIUS
        reward = 0.0 if at_goal else (-10.0 if in_pond else -1.0)
        return self._pos.astype(np.float32), reward, at_goal, self._t >= self.max_steps, {}


def make_pond_chain_continuous(n_levels: int = 2) -> MultiFidelityEnv:
    """Continuous PondWalk with 2 or 3 levels (costs 1, 10[, 100])."""
    return MultiFidelityEnv([PondLevelContinuous(k) for k in range(n_levels)])


def greedy_reaches_goal(model: Any, n_levels: int, seed: int, max_steps: int = 40) -> bool:
    """Whether the learner's deterministic policy walks from the start to the goal at the top
    level (on a separate copy of the top level, whose samples nobody counts)."""
    env = PondLevelContinuous(n_levels - 1, max_steps=max_steps)
    obs, _ = env.reset(seed=seed)
    for _ in range(max_steps):
        action = np.asarray(model.predict(obs, deterministic=True)[0]).reshape(-1)[:2]
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated:
            return True
        if truncated:
            break
    return False


def top_samples_to_goal(
    learner_cls: type[Any], n_levels: int, seed: int, budget: int, every: int = 100
) -> tuple[bool, int]:
    """`own_chain.top_samples_to_goal` on the continuous chain: whether a learner with default
    settings gets its deterministic policy to the goal at the top level within ``budget``
    samples, and the top samples it took until then (all it took when it does not)."""
    return own_chain.top_samples_to_goal(
        learner_cls,
        n_levels,
        seed,
        budget,
        every=every,
        make_chain=make_pond_chain_continuous,
        reaches_goal=greedy_reaches_goal,
    )


def _learners() -> dict[str, Any]:
    import functools

    from stable_baselines3 import SAC

    from mf_agents.baselines import Direct
    from mf_agents.deep import MFSAC

    return {"MFSAC": MFSAC, "Direct(SAC)": functools.partial(Direct, SAC)}


if __name__ == "__main__":
    # the measurement: python tests/agents/own_chain_continuous.py [seeds] [budget] [levels ...]
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    budget = int(sys.argv[2]) if len(sys.argv) > 2 else 10000
    levels_list = [int(v) for v in sys.argv[3:]] or [2, 3]
    for levels in levels_list:
        for name, cls in _learners().items():
            start = time.process_time()
            runs = [top_samples_to_goal(cls, levels, s, budget) for s in range(seeds)]
            tops = [t if ok else f">={t}" for ok, t in runs]
            reached = sum(ok for ok, _ in runs)
            print(
                f"{levels} levels {name:12s} top samples to the goal: {tops} "
                f"({reached}/{seeds} reached; mean {np.mean([t for _, t in runs]):.0f}, a miss "
                f"counting the top samples it took) {time.process_time() - start:.0f} CPU s",
                flush=True,
            )
