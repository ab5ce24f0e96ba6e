"""Wrap two simulators of your own into a multi-fidelity chain with a custom state map.

A robot walks along a 10 m corridor towards a charger at the far end. Two simulators describe it:

* ``CoarseCorridor`` (level 0, cheap): the corridor is ten 1 m cells and the robot hops from
  cell centre to cell centre, exactly one cell per step.
* ``FineCorridor`` (level 1, expensive, "the real world"): the position is continuous; a step
  moves the robot 0.8 m on average, with wheel slip (Gaussian noise).

Both share the action space (``Discrete(2)``: back, forward) and the observation space (the
position in metres, ``Box(0, 10, (1,))``), as a chain requires. A :class:`CellMap` moves states
between them: down (the paper's ρ) snaps a fine position to its cell's centre, up (ρ⁻¹) returns
that centre as one representative fine position.

The script shows the three things you need: building the chain, the errors a bad chain raises at
construction (each names the level at fault), and the sample / cost accounting. At the end it
trains a multi-fidelity learner (RMax-MFRL) on the chain, which needs the chain's known reward,
terminal function and grid.

Run::

    python examples/custom_chain.py           # a few seconds
    python examples/custom_chain.py --smoke   # fewer learning steps
"""

from __future__ import annotations

import argparse
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_gym import ChainError, Grid, MultiFidelityEnv

LENGTH = 10.0  # metres
GOAL = 9.0  # the charger: reaching x >= GOAL ends the episode
STEP_REWARD, GOAL_REWARD = -1.0, 10.0


def corridor_reward(s: Any, a: Any, s_next: Any) -> Any:
    """``reward_fn(s, a, s_next)`` on positions: −1 per step, +10 on reaching the charger.

    Works on one state ``(1,)`` or on a batch ``(n, 1)`` (the planner tabulates in one call).
    """
    x = np.asarray(s_next, dtype=np.float64)[..., 0]
    return np.where(x >= GOAL, GOAL_REWARD, STEP_REWARD)


def corridor_terminal(s: Any) -> bool:
    """``terminal_fn(s)``: the episode ends at the charger."""
    return bool(np.asarray(s, dtype=np.float64).reshape(-1)[0] >= GOAL)


class _Corridor(gym.Env):
    """What both levels share: spaces, placement (``get_state`` / ``reset(options=...)``)."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self) -> None:
        self.action_space = spaces.Discrete(2)
        self.observation_space = spaces.Box(0.0, LENGTH, shape=(1,), dtype=np.float32)
        # A Box state space lets the chain check the state maps' shapes at construction.
        self.state_space = spaces.Box(0.0, LENGTH, shape=(1,), dtype=np.float64)
        self.x = 0.5

    def get_state(self) -> NDArray[np.float64]:
        """The position, shape ``(1,)``: what the state maps act on."""
        return np.array([self.x])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        state = (options or {}).get("state")
        self.x = 0.5 if state is None else float(np.asarray(state).reshape(-1)[0])
        if not 0.0 <= self.x <= LENGTH:
            raise ValueError(f"position {self.x} is outside the corridor")
        return self._obs(), {}

    def _obs(self) -> NDArray[np.float32]:
        return np.array([self.x], dtype=np.float32)

    def _move(self, dx: float) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict]:
        x_old = self.x
        self.x = float(np.clip(self.x + dx, 0.0, LENGTH))
        reward = float(corridor_reward([x_old], None, [self.x]))
        return self._obs(), reward, corridor_terminal([self.x]), False, {}


class CoarseCorridor(_Corridor):
    """Level 0: ten cells, one exact hop per step, robot always on a cell centre."""

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict]:
        return self._move(1.0 if int(action) == 1 else -1.0)


class FineCorridor(_Corridor):
    """Level 1: continuous position, 0.8 m per step on average, with wheel slip.

    Args:
        slip: Standard deviation of the displacement noise, in metres.
    """

    def __init__(self, slip: float = 0.1) -> None:
        super().__init__()
        self.slip = slip

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict]:
        dx = (0.8 if int(action) == 1 else -0.8) + self.slip * float(self.np_random.normal())
        return self._move(dx)


class CellMap:
    """State map between the coarse (level 0) and the fine (level 1) corridor.

    Args:
        grid: The coarse level's cells.
    """

    def __init__(self, grid: Grid) -> None:
        self.grid = grid

    def down(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """ρ: a fine position as the centre of the coarse cell holding it (many-to-one)."""
        return self.grid.snap(state)

    def up(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """ρ⁻¹: one fine position that maps down to this cell, the cell's centre itself."""
        return np.array(state, dtype=np.float64, copy=True)


def make_corridor_chain(**kwargs: Any) -> MultiFidelityEnv:
    """The two-level corridor chain, costs 1 and 20 per sample.

    Args:
        **kwargs: Passed to :class:`~mf_gym.MultiFidelityEnv` (e.g. ``initial_fidelity=1``);
            wrap the result with :func:`~mf_gym.wrappers.wrap_chain` for agent switching.
    """
    grid = Grid(low=[0.0], high=[LENGTH], shape=(10,))
    return MultiFidelityEnv(
        [CoarseCorridor(), FineCorridor()],
        state_maps=[CellMap(grid)],
        costs=[1.0, 20.0],
        reward_fn=corridor_reward,
        terminal_fn=corridor_terminal,
        grid=grid,
        **kwargs,
    )


class _WrongShapeMap:
    """A broken map: sends a 1-D position to a 2-D one."""

    def down(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.zeros(2)

    def up(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.zeros(2)


class _FourActions(FineCorridor):
    """A broken level: a different action space from level 0."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.Discrete(4)


def show_validation_errors() -> list[str]:
    """Build three bad chains and print the :class:`~mf_gym.ChainError` each one raises.

    Returns:
        The error messages.
    """
    bad_chains = {
        "mismatched action spaces": lambda: MultiFidelityEnv([CoarseCorridor(), _FourActions()]),
        "costs that decrease": lambda: MultiFidelityEnv(
            [CoarseCorridor(), FineCorridor()], costs=[10.0, 1.0]
        ),
        "a state map of the wrong shape": lambda: MultiFidelityEnv(
            [CoarseCorridor(), FineCorridor()], state_maps=[_WrongShapeMap()]
        ),
    }
    messages = []
    for what, build in bad_chains.items():
        try:
            build()
        except ChainError as exc:
            print(f"  {what}: ChainError: {exc}")
            messages.append(str(exc))
        else:  # pragma: no cover - the chain must refuse these
            raise AssertionError(f"{what} was accepted")
    return messages


def show_accounting(chain: MultiFidelityEnv) -> None:
    """Walk by hand: three steps below, switch up, three steps above; print the counters."""
    obs, info = chain.reset(seed=0)
    for _ in range(3):
        obs, _, _, _, info = chain.step(1)
    print(f"  at level {info['fidelity']}: x = {obs[0]:.2f} (a cell centre)")
    obs, info = chain.set_fidelity(1)  # carries the state up through CellMap.up; no sample
    print(f"  switched up: x = {obs[0]:.2f}")
    for _ in range(3):
        obs, _, _, _, info = chain.step(1)
    print(f"  at level {info['fidelity']}: x = {obs[0]:.2f}, last step cost {info['cost']}")
    obs, info = chain.set_fidelity(0)  # down through CellMap.down: snapped to a cell centre
    print(f"  switched down: x = {obs[0]:.2f}")
    print(f"  samples per level {chain.samples_per_fidelity.tolist()}")
    print(f"  cost per level {chain.cost_per_fidelity.tolist()}, total cost {chain.total_cost}")


def train(chain: MultiFidelityEnv, steps: int, seed: int = 0) -> None:
    """Train RMax-MFRL on the chain and print where its samples went."""
    from mf_agents import RMaxMFRL

    env = gym.wrappers.TimeLimit(chain, max_episode_steps=50)
    model = RMaxMFRL(env, m=1, m_known=3, seed=seed).learn(steps)
    print(f"  samples per level {model.samples_per_fidelity.tolist()}")
    print(f"  switches: {len(model.switch_history)}")
    actions = [int(model.predict(np.array([x + 0.5], dtype=np.float32))[0]) for x in range(9)]
    print(f"  greedy action per cell (1 = forward): {actions}")


def main(argv: list[str] | None = None) -> None:
    """Parse the command line and run the tutorial."""
    parser = argparse.ArgumentParser(description="A custom two-level chain.")
    parser.add_argument("--smoke", action="store_true", help="a few learning steps only")
    parser.add_argument("--steps", type=int, default=400, help="learning steps (all levels)")
    args = parser.parse_args(argv)

    chain = make_corridor_chain()
    print(repr(chain))
    print("Bad chains fail at construction:")
    show_validation_errors()
    print("Accounting:")
    show_accounting(chain)
    print("Learning:")
    train(make_corridor_chain(), steps=60 if args.smoke else args.steps)


if __name__ == "__main__":
    main()
