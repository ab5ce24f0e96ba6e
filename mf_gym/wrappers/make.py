"""``gym.make(chain_id, switching=..., cost_penalty=..., switch_penalty=...)``: the wrapping."""

from __future__ import annotations

import importlib
from typing import Any, Literal

import gymnasium as gym

from mf_gym.core import MultiFidelityEnv
from mf_gym.wrappers.agent_switching import AgentSwitchingWrapper
from mf_gym.wrappers.cost_penalty import CostPenalty
from mf_gym.wrappers.utils import check_penalty

__all__ = ["make_chain", "wrap_chain"]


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
        TypeError: When the factory does not return a `MultiFidelityEnv`.
    """
    module, _, name = factory.partition(":")
    chain = getattr(importlib.import_module(module), name)(**kwargs)
    if not isinstance(chain, MultiFidelityEnv):
        raise TypeError(f"{factory} returned a {type(chain).__name__}, not a MultiFidelityEnv")
    return wrap_chain(chain, switching, cost_penalty, switch_penalty, max_consecutive_switches)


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
        ValueError: Naming the argument, when ``switching`` is neither mode, a penalty is
            negative, infinite or NaN, or a switching option is given with
            ``switching="algorithm"``.
    """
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
