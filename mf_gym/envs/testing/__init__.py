"""Small analytic chains for tests and examples: fast, with known optimal policies."""

from __future__ import annotations

from functools import partial
from typing import Any, Literal

import gymnasium as gym

from mf_gym.core import MultiFidelityEnv
from mf_gym.envs.testing.chainwalk import (
    ChainWalkLevel,
    chainwalk_grid,
    chainwalk_reward,
    chainwalk_terminal,
)
from mf_gym.wrappers import wrap_chain

__all__ = ["ChainWalkLevel", "make_chainwalk", "make_chainwalk3"]

#: Default cost of one sample per ChainWalk level (lowest first).
CHAINWALK_COSTS = (1.0, 10.0, 100.0)


def make_chainwalk(
    n: int = 10,
    start: int = 3,
    obstacle: int = 5,
    render_mode: str | None = None,
    *,
    switching: Literal["algorithm", "agent"] = "algorithm",
    cost_penalty: float = 0.0,
    switch_penalty: float = 0.0,
    max_consecutive_switches: int | None = None,
    **chain_kwargs: Any,
) -> gym.Env[Any, Any]:
    """ChainWalk with two levels: no obstacle (cost 1), then an obstacle (cost 10).

    Optimal policy (γ = 0.95): right everywhere at level 0; at level 1 left below the obstacle
    and right above it.

    Args:
        n: Number of cells.
        start: Start cell.
        obstacle: Cell of the obstacle at level 1.
        render_mode: ``None`` or ``"rgb_array"``, for every level.
        switching: ``"algorithm"`` (the bare chain) or ``"agent"`` (wrapped in
            [`AgentSwitchingWrapper`][mf_gym.wrappers.AgentSwitchingWrapper]; see
            [`wrap_chain`][mf_gym.wrappers.wrap_chain]).
        cost_penalty: Reward reduction per unit of sample cost
            ([`CostPenalty`][mf_gym.wrappers.CostPenalty]), in either mode.
        switch_penalty: Reward of a switch is ``-switch_penalty`` (agent mode).
        max_consecutive_switches: Switches allowed in a row before the episode is truncated
            (agent mode; default ``2 * (d - 1)``).
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv] (``costs``
            defaults to ``(1, 10)``).

    Returns:
        The `MultiFidelityEnv`, wrapped as ``switching`` and ``cost_penalty`` ask.
    """
    envs = [
        ChainWalkLevel(n, start, None, render_mode=render_mode),
        ChainWalkLevel(n, start, obstacle, render_mode=render_mode),
    ]
    chain_kwargs.setdefault("costs", CHAINWALK_COSTS[:2])
    chain = MultiFidelityEnv(
        envs,
        reward_fn=partial(chainwalk_reward, n=n),
        terminal_fn=partial(chainwalk_terminal, n=n),
        grid=chainwalk_grid(n),
        **chain_kwargs,
    )
    return wrap_chain(chain, switching, cost_penalty, switch_penalty, max_consecutive_switches)


def make_chainwalk3(
    n: int = 10,
    start: int = 3,
    obstacle: int = 5,
    slip: float = 0.1,
    render_mode: str | None = None,
    *,
    switching: Literal["algorithm", "agent"] = "algorithm",
    cost_penalty: float = 0.0,
    switch_penalty: float = 0.0,
    max_consecutive_switches: int | None = None,
    **chain_kwargs: Any,
) -> gym.Env[Any, Any]:
    """ChainWalk with three levels: no obstacle, an obstacle, an obstacle and slipping moves.

    Args:
        n: Number of cells.
        start: Start cell.
        obstacle: Cell of the obstacle at levels 1 and 2.
        slip: Probability that a move at level 2 goes the other way.
        render_mode: ``None`` or ``"rgb_array"``, for every level.
        switching: ``"algorithm"`` (the bare chain) or ``"agent"`` (wrapped in
            [`AgentSwitchingWrapper`][mf_gym.wrappers.AgentSwitchingWrapper]; see
            [`wrap_chain`][mf_gym.wrappers.wrap_chain]).
        cost_penalty: Reward reduction per unit of sample cost
            ([`CostPenalty`][mf_gym.wrappers.CostPenalty]), in either mode.
        switch_penalty: Reward of a switch is ``-switch_penalty`` (agent mode).
        max_consecutive_switches: Switches allowed in a row before the episode is truncated
            (agent mode; default ``2 * (d - 1)``).
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv] (``costs``
            defaults to ``(1, 10, 100)``).

    Returns:
        The `MultiFidelityEnv`, wrapped as ``switching`` and ``cost_penalty`` ask.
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
    return wrap_chain(chain, switching, cost_penalty, switch_penalty, max_consecutive_switches)
