"""Highway: a two-level chain on highway-env, for the deep-RL baselines.

The levels (`mf_gym.envs.highway.levels`) share the task, the ``Kinematics`` observation and
the ``DiscreteMetaAction`` actions, and differ in simulation frequency, traffic and collision
checking. They cannot be placed, so a switch resets the target level (the chain warns once).

Importing this module imports highway-env (which registers its own environments) and sets
``SDL_VIDEODRIVER=offscreen`` unless already set, for headless rendering.
"""

from __future__ import annotations

from typing import Any

from mf_gym.core import MultiFidelityEnv
from mf_gym.envs.highway.levels import SHARED_CONFIG, HighwayFast, HighwayFull

__all__ = ["HIGHWAY_COSTS", "SHARED_CONFIG", "HighwayFast", "HighwayFull", "make_highway"]

#: Default cost of one sample per level (fast, full).
HIGHWAY_COSTS = (1.0, 10.0)


def make_highway(
    config: dict[str, Any] | None = None,
    render_mode: str | None = None,
    **chain_kwargs: Any,
) -> MultiFidelityEnv:
    """The two-level Highway chain: `HighwayFast` (cost 1) → `HighwayFull` (10).

    Args:
        config: highway-env configuration overrides applied to both levels.
        render_mode: ``None`` or ``"rgb_array"``.
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv].

    Returns:
        The bare `MultiFidelityEnv`; ``gym.make`` of its id takes ``switching``, ``cost_penalty``,
        ``switch_penalty`` and ``max_consecutive_switches`` too (see
        [`make_chain`][mf_gym.wrappers.make_chain]).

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
    return chain
