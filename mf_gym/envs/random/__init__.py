"""Chains drawn at random: the check that a default travels beyond the chains it was set on.

``random_chain(seed, family)`` draws a whole chain — layout or track, reward shape and scale,
noise and drift, 2 to 4 levels and the gaps between them — from one integer, so a set of seeds
is a set of chains nobody has looked at. Two families:

* ``"nav"`` ([`RandomNav`][mf_gym.envs.random.nav]): grid-world navigation in a continuous
  arena with walls, puddles and a goal, four moves;
* ``"control"`` ([`RandomControl`][mf_gym.envs.random.control]): a cart on a hilly track that
  must reach the far end, sometimes only by swinging, three actions.

Both observe their placeable state (position, or position and velocity) as a ``Box`` and carry
the real world's reward function, terminal test and a planner grid, so every learner of
`mf_agents` takes them. Every chain has a reference return (`GeneratedChain.reference`), from
value iteration on the top level's true dynamics, which defines near-optimal per chain
(`mf_gym.envs.random.reference`).

Registered as ``mf_gym/RandomNav-v0`` and ``mf_gym/RandomControl-v0``:
``gym.make("mf_gym/RandomNav-v0", seed=7, n_levels=3)``.

Example:
    >>> import mf_gym
    >>> chain = mf_gym.random_chain(3, "nav", n_levels=3)
    >>> chain.n_fidelities, chain.observation_space.shape
    (3, (2,))
"""

from __future__ import annotations

import functools
from typing import Any, Literal

import gymnasium as gym

from mf_gym.core import MultiFidelityEnv
from mf_gym.envs.random.control import GRID_CELLS, ControlLevel, ControlTask, draw_control
from mf_gym.envs.random.control import ControlTerminal as _ControlTerminal
from mf_gym.envs.random.nav import NavLevel, NavTask, NavTerminal, draw_nav
from mf_gym.envs.random.reference import NEAR_OPTIMAL_FRACTION, Reference, reference_returns
from mf_gym.spaces import Grid

__all__ = [
    "FAMILIES",
    "NEAR_OPTIMAL_FRACTION",
    "GeneratedChain",
    "Reference",
    "make_random_control",
    "make_random_nav",
    "random_chain",
]

Family = Literal["nav", "control"]
#: The families `random_chain` draws from.
FAMILIES: tuple[str, ...] = ("nav", "control")


class GeneratedChain(MultiFidelityEnv):
    """A `MultiFidelityEnv` drawn by `random_chain`, which knows how it was drawn.

    Attributes:
        task: What the seed drew (`NavTask` or `ControlTask`).
        family: ``"nav"`` or ``"control"``.
    """

    def __init__(self, task: NavTask | ControlTask, family: str, **kwargs: Any) -> None:
        self.task = task
        self.family = family
        super().__init__(**kwargs)

    def make_top(self) -> gym.Env[Any, Any]:
        """A fresh copy of the top level, whose samples no chain counts."""
        return _level(self.task, len(self.task.levels) - 1)

    def reference(self) -> Reference:
        """The top level's reference and random returns (computed once per drawn chain)."""
        return _reference(self.family, self.task.seed, len(self.task.levels), self.task)

    def describe(self) -> str:
        """What the seed drew, in one line."""
        return f"{self.family} seed {self.task.seed}, {self.n_fidelities} levels: " + (
            self.task.describe()
        )


def _level(task: NavTask | ControlTask, k: int) -> gym.Env[Any, Any]:
    return NavLevel(task, k) if isinstance(task, NavTask) else ControlLevel(task, k)


def _grid(task: NavTask | ControlTask) -> Grid:
    if isinstance(task, NavTask):
        return Grid([0.0, 0.0], list(task.size), task.shape)
    return Grid([0.0, -task.v_max], [task.length, task.v_max], (GRID_CELLS, GRID_CELLS))


@functools.lru_cache(maxsize=256)
def _reference_cached(family: str, seed: int, n_levels: int, declare: bool) -> Reference:
    task = _draw(family, seed, n_levels, declare)
    n_actions = 4 if family == "nav" else 3
    failure = task.max_steps * task.reward.r_step
    return reference_returns(lambda: _level(task, n_levels - 1), _grid(task), n_actions, failure)


def _reference(family: str, seed: int, n_levels: int, task: NavTask | ControlTask) -> Reference:
    return _reference_cached(family, seed, n_levels, task.declare_range)


def _draw(family: str, seed: int, n_levels: int | None, declare: bool | None) -> Any:
    if family == "nav":
        return draw_nav(seed, n_levels, declare)
    if family == "control":
        return draw_control(seed, n_levels, declare)
    raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")


def random_chain(
    seed: int,
    family: Family = "nav",
    n_levels: int | None = None,
    declare_range: bool | None = None,
    costs: list[float] | None = None,
) -> GeneratedChain:
    """Draw a chain of the ``family`` from ``seed`` (the same seed, the same chain).

    Args:
        seed: The chain's seed (a non-negative integer).
        family: ``"nav"`` or ``"control"``.
        n_levels: 2, 3 or 4 levels (default: drawn, 2 or 3).
        declare_range: Whether the levels declare their reward range (default: drawn; a chain
            that does not leaves the learners to estimate it).
        costs: Cost of a sample per level (default ``10**k``).

    Raises:
        ValueError: On an unknown family, a seed that is not a non-negative integer or a bad
            ``n_levels``.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    task = _draw(family, seed, n_levels, declare_range)
    levels = [_level(task, k) for k in range(len(task.levels))]
    if isinstance(task, NavTask):
        terminal: Any = NavTerminal(task.cell, task.reward.goal)
    else:
        terminal = _ControlTerminal(task.reward.x_goal)
    return GeneratedChain(
        task,
        family,
        envs=levels,
        costs=costs,
        reward_fn=task.reward,
        terminal_fn=terminal,
        grid=_grid(task),
    )


def make_random_nav(seed: int = 0, **kwargs: Any) -> GeneratedChain:
    """The ``mf_gym/RandomNav-v0`` factory: `random_chain` with ``family="nav"``."""
    return random_chain(seed, "nav", **kwargs)


def make_random_control(seed: int = 0, **kwargs: Any) -> GeneratedChain:
    """The ``mf_gym/RandomControl-v0`` factory: `random_chain` with ``family="control"``."""
    return random_chain(seed, "control", **kwargs)
