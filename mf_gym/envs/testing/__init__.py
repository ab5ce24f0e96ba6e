"""Small analytic chains for tests and examples: fast, with known optimal policies."""

from __future__ import annotations

from functools import partial
from typing import Any

from mf_gym.core import MultiFidelityEnv
from mf_gym.envs.testing.chainwalk import (
    ChainWalkLevel,
    ChainWalkTabular,
    chainwalk_grid,
    chainwalk_reward,
    chainwalk_terminal,
)
from mf_gym.spaces import CellIndexMap

__all__ = ["ChainWalkLevel", "ChainWalkTabular", "make_chainwalk", "make_chainwalk3"]

#: Default cost of one sample per ChainWalk level (lowest first).
CHAINWALK_COSTS = (1.0, 10.0, 100.0)


def make_chainwalk(
    n: int = 10,
    start: int = 3,
    obstacle: int = 5,
    render_mode: str | None = None,
    tabular: bool = False,
    **chain_kwargs: Any,
) -> MultiFidelityEnv:
    """ChainWalk with two levels: no obstacle (cost 1), then an obstacle (cost 10).

    Optimal policy (γ = 0.95): right everywhere at level 0; at level 1 left below the obstacle
    and right above it.

    Args:
        n: Number of cells.
        start: Start cell.
        obstacle: Cell of the obstacle at level 1.
        render_mode: ``None`` or ``"rgb_array"``, for every level.
        tabular: Level 0 observes its position as a table index (`ChainWalkTabular`,
            ``Discrete(n)``), joined to level 1's ``Box`` by a ``CellIndexMap``
            (``mf_gym/ChainWalkTabular-v0``: the smallest chain whose levels see differently).
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv] (``costs``
            defaults to ``(1, 10)``).

    Returns:
        The bare `MultiFidelityEnv`; ``gym.make`` of its id takes ``switching``, ``cost_penalty``,
        ``switch_penalty`` and ``max_consecutive_switches`` too (see
        [`make_chain`][mf_gym.wrappers.make_chain]).
    """
    if not isinstance(tabular, bool):
        raise TypeError(f"tabular must be True or False, got {tabular!r}")
    low = (ChainWalkTabular if tabular else ChainWalkLevel)(n, start, None, render_mode=render_mode)
    envs = [low, ChainWalkLevel(n, start, obstacle, render_mode=render_mode)]
    chain_kwargs.setdefault("costs", CHAINWALK_COSTS[:2])
    if tabular:
        chain_kwargs.setdefault("observation_maps", [CellIndexMap(chainwalk_grid(n))])
    chain = MultiFidelityEnv(
        envs,
        reward_fn=partial(chainwalk_reward, n=n),
        terminal_fn=partial(chainwalk_terminal, n=n),
        grid=chainwalk_grid(n),
        **chain_kwargs,
    )
    return chain


def make_chainwalk3(
    n: int = 10,
    start: int = 3,
    obstacle: int = 5,
    slip: float = 0.1,
    render_mode: str | None = None,
    **chain_kwargs: Any,
) -> MultiFidelityEnv:
    """ChainWalk with three levels: no obstacle, an obstacle, an obstacle and slipping moves.

    Args:
        n: Number of cells.
        start: Start cell.
        obstacle: Cell of the obstacle at levels 1 and 2.
        slip: Probability that a move at level 2 goes the other way.
        render_mode: ``None`` or ``"rgb_array"``, for every level.
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv] (``costs``
            defaults to ``(1, 10, 100)``).

    Returns:
        The bare `MultiFidelityEnv`; ``gym.make`` of its id takes ``switching``, ``cost_penalty``,
        ``switch_penalty`` and ``max_consecutive_switches`` too (see
        [`make_chain`][mf_gym.wrappers.make_chain]).
    """
    envs = [
        ChainWalkLevel(n, start, None, render_mode=render_mode),
        ChainWalkLevel(n, start, obstacle, render_mode=render_mode),
        ChainWalkLevel(n, start, obstacle, slip=slip, render_mode=render_mode),
    ]
    chain_kwargs.setdefault("costs", CHAINWALK_COSTS)
    chain = MultiFidelityEnv(
        envs,
        reward_fn=partial(chainwalk_reward, n=n),
        terminal_fn=partial(chainwalk_terminal, n=n),
        grid=chainwalk_grid(n),
        **chain_kwargs,
    )
    return chain
