"""Helpers the wrappers share: finding a wrapper or the chain under a stack, checking a penalty."""

from __future__ import annotations

import math
import numbers
from typing import Any, TypeVar

import gymnasium as gym

from mf_gym.core import MultiFidelityEnv

__all__ = ["check_penalty", "find_wrapper"]

W = TypeVar("W", bound=gym.Env[Any, Any])


def find_wrapper(env: gym.Env[Any, Any], cls: type[W]) -> W | None:
    """The outermost layer of ``env``'s wrapper stack that is a ``cls``, or ``None``.

    ``env`` itself counts; the search goes inwards through ``.env`` down to the unwrapped
    environment (no attribute forwarding is relied on).

    Example:
        >>> import gymnasium as gym
        >>> import mf_gym
        >>> from mf_gym.wrappers import AgentSwitchingWrapper, find_wrapper
        >>> env = gym.make("mf_gym/ChainWalk-v0", switching="agent")
        >>> find_wrapper(env, AgentSwitchingWrapper).max_consecutive_switches
        2
        >>> find_wrapper(gym.make("mf_gym/ChainWalk-v0"), AgentSwitchingWrapper) is None
        True
    """
    layer: gym.Env[Any, Any] = env
    while True:
        if isinstance(layer, cls):
            return layer
        if not isinstance(layer, gym.Wrapper):
            return None
        layer = layer.env


def chain_under(env: gym.Env[Any, Any], who: str) -> MultiFidelityEnv:
    """The `MultiFidelityEnv` at the bottom of ``env``'s stack.

    Raises:
        TypeError: Naming ``who`` and the type found, when it is not a chain.
    """
    chain = env.unwrapped
    if not isinstance(chain, MultiFidelityEnv):
        raise TypeError(
            f"{who} wraps a MultiFidelityEnv (a chain), but the unwrapped environment is a "
            f"{type(chain).__name__}"
        )
    return chain


def check_penalty(value: Any, name: str) -> float:
    """``value`` as a float that is finite and ``>= 0``.

    Raises:
        ValueError: Naming ``name`` and the value otherwise (NaN, negative, infinite, not a number:
            a string or a bool is refused, not parsed).
    """
    if isinstance(value, str | bytes | bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    number = float(value)
    if not math.isfinite(number) or number < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return number
