"""A single-level view of a chain: what a single-fidelity learner acts in."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from mf_agents.common.validation import check_integer
from mf_gym import MultiFidelityEnv

__all__ = ["PinnedFidelity", "chain_of"]


def chain_of(env: gym.Env) -> MultiFidelityEnv:
    """The [`MultiFidelityEnv`][mf_gym.MultiFidelityEnv] under ``env``'s wrappers.

    Raises:
        TypeError: When ``env`` is not a chain.
    """
    chain = env.unwrapped
    if not isinstance(chain, MultiFidelityEnv):
        raise TypeError(f"{type(chain).__name__} is not a MultiFidelityEnv (a chain)")
    return chain


class PinnedFidelity(gym.Wrapper[Any, Any, Any, Any]):
    """Pins a chain to one level: every reset starts there and nothing switches.

    The baselines of the paper (Direct, Frozen, Transferred) hand their learner this view, so
    that any single-fidelity learner — an SB3 algorithm or [`GPQ`][mf_agents.model_free.GPQ] —
    acts in one simulator of the chain. `pin` moves the view to another level from the
    next reset on (Frozen and Transferred move from the simulator to the top this way).

    Args:
        env: The chain without agent switching, possibly wrapped (as
            ``gymnasium.make`` returns it).
        level: The level to act in.

    The view counts nothing itself: `samples_per_fidelity` is the chain's.

    Raises:
        TypeError: When ``env`` is not a chain.
        ValueError: When the chain is in agent-switching mode or ``level`` is not a level.
    """

    def __init__(self, env: gym.Env, level: int) -> None:
        super().__init__(env)
        chain = chain_of(env)
        if env.action_space != chain.action_space:
            raise ValueError(
                "PinnedFidelity needs the chain without agent switching (no AgentSwitchingWrapper)"
            )
        self.chain = chain
        self.n_fidelities = chain.n_fidelities
        self.level = self._checked(level)

    @property
    def samples_per_fidelity(self) -> NDArray[np.int64]:
        """Samples taken per level: the chain's counts."""
        return self.chain.samples_per_fidelity.copy()

    def _checked(self, level: int) -> int:
        k = check_integer("level", level, minimum=0)
        if k >= self.n_fidelities:
            raise ValueError(f"level must be in [0, {self.n_fidelities - 1}], got {level}")
        return k

    def pin(self, level: int) -> None:
        """Act at ``level`` from the next `reset` on."""
        self.level = self._checked(level)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the chain into the pinned level (any ``fidelity`` option is overridden)."""
        opts = dict(options or {})
        opts["fidelity"] = self.level
        return self.env.reset(seed=seed, options=opts)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the pinned level.

        Raises:
            RuntimeError: When the chain was moved to another level behind the view's back.
        """
        chain = chain_of(self.env)
        if chain.fidelity != self.level:
            raise RuntimeError(
                f"the chain is at level {chain.fidelity} but this view is pinned to "
                f"{self.level}: reset() after pin(), and do not call set_fidelity"
            )
        return self.env.step(action)
