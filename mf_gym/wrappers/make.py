"""``gym.make(chain_id, switching=..., cost_penalty=..., switch_penalty=...)``: the wrapping."""

from __future__ import annotations

import importlib
import inspect
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from mf_gym.core import ChainError, MultiFidelityEnv
from mf_gym.wrappers.agent_switching import AgentSwitchingWrapper
from mf_gym.wrappers.cost_penalty import CostPenalty
from mf_gym.wrappers.utils import check_penalty

__all__ = ["check_factory_kwargs", "make_chain", "wrap_chain"]


def make_chain(
    factory: str,
    *,
    switching: Literal["algorithm", "agent"] = "algorithm",
    cost_penalty: float = 0.0,
    switch_penalty: float = 0.0,
    max_consecutive_switches: int | None = None,
    **kwargs: Any,
) -> gym.Env[Any, Any]:
    """The entry point of every registered chain: build it, then wrap it as asked.

    ``gym.make("mf_gym/GridNav-v0", switching="agent", cost_penalty=0.01)`` calls this with the
    chain's factory (``"module:function"``, from the registry); the factory builds the bare
    `MultiFidelityEnv` from the other keyword arguments and `wrap_chain` adds the wrappers, so
    no chain factory repeats the switching options.

    Args:
        factory: ``"module:function"`` returning the bare chain.
        switching: ``"algorithm"`` or ``"agent"`` (see `wrap_chain`).
        cost_penalty: See `wrap_chain`.
        switch_penalty: See `wrap_chain`.
        max_consecutive_switches: See `wrap_chain`.
        **kwargs: Passed to the factory (e.g. ``noise``, ``n_beams``, ``costs``).

    Raises:
        ValueError: See `wrap_chain`.
        ChainError: Naming the keyword, for one the factory does not take, or a value of
            another kind than the factory's default (see `check_factory_kwargs`).
        TypeError: When the factory does not return a `MultiFidelityEnv`.
    """
    module, _, name = factory.partition(":")
    build = getattr(importlib.import_module(module), name)
    check_factory_kwargs(build, kwargs, factory)
    chain = build(**kwargs)
    if not isinstance(chain, MultiFidelityEnv):
        raise TypeError(f"{factory} returned a {type(chain).__name__}, not a MultiFidelityEnv")
    return wrap_chain(chain, switching, cost_penalty, switch_penalty, max_consecutive_switches)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _kind_error(key: str, value: Any, default: Any) -> str | None:
    """What is wrong with ``value`` for a keyword whose default is ``default`` (``None``: ok).

    A number's default takes a number (finite when the default is), a bool's a bool, a tuple
    of numbers' a sequence of numbers; anything else (``None`` defaults, objects) is the
    factory's to check.
    """
    if isinstance(default, bool):
        return None if isinstance(value, bool | np.bool_) else "True or False"
    if _is_number(default):
        if not _is_number(value):
            return "a number"
        if math.isfinite(float(default)) and not math.isfinite(float(value)):
            return "a finite number"
        if isinstance(default, int) and not float(value).is_integer():
            return "a whole number"
        return None
    if isinstance(default, tuple | list) and default and all(_is_number(v) for v in default):
        if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence | np.ndarray):
            return "a sequence of numbers"
        for v in value:
            if not _is_number(v) or not math.isfinite(float(v)):
                return f"a sequence of finite numbers (it holds {v!r})"
    return None


def check_factory_kwargs(build: Callable[..., Any], kwargs: Mapping[str, Any], who: str) -> None:
    """Refuse a keyword that ``build`` does not take, or a value of another kind than its
    default (a string for a number, NaN for a finite number, a float for a whole number,
    a string for a sequence of numbers; not a dict where the annotation asks for a dict),
    naming the keyword.

    Raises:
        ChainError: Naming the keyword, what it should be and what it got.
    """
    params = inspect.signature(build).parameters
    takes_any = any(p.kind is p.VAR_KEYWORD for p in params.values())
    for key, value in kwargs.items():
        p = params.get(key)
        if p is None or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            if takes_any:
                continue
            known = ", ".join(n for n, q in params.items() if q.kind is not q.VAR_POSITIONAL)
            raise ChainError(f"{who} takes no keyword {key!r}; it takes: {known or 'none'}")
        if p.default is inspect.Parameter.empty:
            continue
        wrong = _kind_error(key, value, p.default)
        annotation = str(p.annotation).replace(" ", "")
        if (
            wrong is None
            and p.default is None
            and annotation.startswith(("dict", "Mapping", "collections.abc.Mapping"))
            and not (value is None or isinstance(value, Mapping))
        ):
            wrong = "a dict or None"
        if wrong is not None:
            raise ChainError(
                f"{who}: {key} must be {wrong} (default {p.default!r}), got "
                f"{type(value).__name__} {value!r}"
            )


def wrap_chain(
    chain: MultiFidelityEnv,
    switching: Literal["algorithm", "agent"] = "algorithm",
    cost_penalty: float = 0.0,
    switch_penalty: float = 0.0,
    max_consecutive_switches: int | None = None,
) -> gym.Env[Any, Any]:
    """A chain as the registered factories return it: bare, or wrapped for agent switching.

    Args:
        chain: The chain.
        switching: ``"algorithm"`` (the bare chain; learners call ``set_fidelity``) or
            ``"agent"`` (wrapped in
            [`AgentSwitchingWrapper`][mf_gym.wrappers.AgentSwitchingWrapper]).
        cost_penalty: When not 0, the chain is first wrapped in
            [`CostPenalty`][mf_gym.wrappers.CostPenalty] (in either mode).
        switch_penalty: Passed to `AgentSwitchingWrapper`.
        max_consecutive_switches: Passed to `AgentSwitchingWrapper` (``None``: its default).

    Returns:
        ``chain``, ``CostPenalty(chain)``, ``AgentSwitchingWrapper(chain)`` or
        ``AgentSwitchingWrapper(CostPenalty(chain))``.

    Raises:
        TypeError: When ``chain`` is not a `MultiFidelityEnv`.
        ValueError: Naming the argument, when ``switching`` is neither mode, a penalty is
            negative, infinite or NaN, or a switching option is given with
            ``switching="algorithm"``.
    """
    if not isinstance(chain, MultiFidelityEnv):
        raise TypeError(f"chain must be a MultiFidelityEnv, got {type(chain).__name__}")
    if switching not in ("algorithm", "agent"):
        raise ValueError(f"switching must be 'algorithm' or 'agent', got {switching!r}")
    cost_penalty = check_penalty(cost_penalty, "cost_penalty")
    switch_penalty = check_penalty(switch_penalty, "switch_penalty")
    if switching == "algorithm" and (switch_penalty != 0 or max_consecutive_switches is not None):
        raise ValueError(
            "switch_penalty and max_consecutive_switches apply to switching='agent' only, got "
            f"switch_penalty={switch_penalty}, max_consecutive_switches={max_consecutive_switches}"
        )
    env: gym.Env[Any, Any] = chain
    if cost_penalty != 0:
        env = CostPenalty(env, cost_penalty)
    if switching == "agent":
        env = AgentSwitchingWrapper(env, switch_penalty, max_consecutive_switches)
    return env
