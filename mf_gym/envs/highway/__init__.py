"""Highway: a two-level chain on highway-env, for the deep-RL baselines.

The levels (`mf_gym.envs.highway.levels`) share the task, the ``Kinematics`` observation and
the ``DiscreteMetaAction`` actions, and differ in simulation frequency, traffic and collision
checking. They cannot be placed, so a switch resets the target level (the chain warns once).

Importing this module imports highway-env (which registers its own environments) and sets
``SDL_VIDEODRIVER=offscreen`` unless already set, for headless rendering.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym

from mf_gym.core import MultiFidelityEnv
from mf_gym.envs.highway.levels import SHARED_CONFIG, HighwayFast, HighwayFull
from mf_gym.wrappers import wrap_chain

__all__ = ["HIGHWAY_COSTS", "SHARED_CONFIG", "HighwayFast", "HighwayFull", "make_highway"]

#: Default cost of one sample per level (fast, full).
HIGHWAY_COSTS = (1.0, 10.0)


def make_highway(
    config: dict[str, Any] | None = None,
    render_mode: str | None = None,
    *,
    switching: Literal["algorithm", "agent"] = "algorithm",
    cost_penalty: float = 0.0,
    switch_penalty: float = 0.0,
    max_consecutive_switches: int | None = None,
    **chain_kwargs: Any,
) -> gym.Env[Any, Any]:
    """The two-level Highway chain: `HighwayFast` (cost 1) → `HighwayFull` (10).

    Args:
        config: highway-env configuration overrides applied to both levels.
        render_mode: ``None`` or ``"rgb_array"``.
        switching: ``"algorithm"`` (the bare chain) or ``"agent"`` (wrapped in
            [`AgentSwitchingWrapper`][mf_gym.wrappers.AgentSwitchingWrapper]; see
            [`wrap_chain`][mf_gym.wrappers.wrap_chain]).
        cost_penalty: Reward reduction per unit of sample cost
            ([`CostPenalty`][mf_gym.wrappers.CostPenalty]), in either mode.
        switch_penalty: Reward of a switch is ``-switch_penalty`` (agent mode).
        max_consecutive_switches: Switches allowed in a row before the episode is truncated
            (agent mode; default ``2 * (d - 1)``).
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv].

    Returns:
        The `MultiFidelityEnv`, wrapped as ``switching`` and ``cost_penalty`` ask.

    Example:
        >>> import gymnasium as gym
        >>> import mf_gym
        >>> env = gym.make("mf_gym/Highway-v0")
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, obs.dtype.name
        ((25,), 'float32')
    """
    envs = [
        HighwayFast(config=config, render_mode=render_mode),
        HighwayFull(config=config, render_mode=render_mode),
    ]
    chain_kwargs.setdefault("costs", HIGHWAY_COSTS)
    chain = MultiFidelityEnv(envs, **chain_kwargs)
    return wrap_chain(chain, switching, cost_penalty, switch_penalty, max_consecutive_switches)
