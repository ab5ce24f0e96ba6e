"""Agent-controlled switching: two extra actions move down or up the chain."""

from __future__ import annotations

from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mf_gym.wrappers.utils import chain_under, check_penalty

__all__ = ["AgentSwitchingWrapper"]

#: A Box action's switch component below ``-SWITCH_THRESHOLD`` moves down, above it moves up.
SWITCH_THRESHOLD = 1.0 / 3.0


class AgentSwitchingWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Lets an ordinary agent (SB3's DQN or PPO) choose the level of a chain itself.

    The action space grows by two *switch* actions, "down" and "up". With ``Discrete(n)`` base
    actions (starting at ``start``) they are actions ``start + n`` (down) and ``start + n + 1``
    (up); with a 1-D ``Box`` one last component is added, in ``[-1, 1]``: below ``-1/3`` is down,
    above ``1/3`` is up, between is "act with the other components". The observation gains the
    current level: a one-hot vector appended to a 1-D ``Box`` observation, or ``obs + n * level``
    for a ``Discrete(n)`` observation.

    A switch calls ``env.unwrapped.set_fidelity`` and carries the state across **without stepping
    any simulator**: it takes no sample (the chain's accounting does not move), pays
    ``-switch_penalty`` and reports ``info["switched"] = True``. A switch past either end of the
    chain is a no-op (but still a switch).

    **The switch bound.** Switching is free of samples, so an agent that finds switching pays
    more than acting (free switches and a ``cost_penalty`` make every sample negative) can switch
    forever and never take a sample. At most ``max_consecutive_switches`` (K) switches may follow
    each other without a sample: the (K+1)-th in a row is carried out, and it truncates the
    episode (``truncated=True``, ``info["switch_limit"] = True``). The default,
    ``K = 2 * (d - 1)`` for a chain of ``d`` levels, lets an agent reach any level from any other
    (``d - 1`` switches) and still undo its way back (another ``d - 1``) before the next sample;
    a longer run of switches reaches no level that a shorter one could not, so it only wastes
    agent steps. Hence an agent takes at most ``K + 1`` steps per sample while its episode
    lasts.

    A ``TimeLimit`` outside this wrapper counts agent steps (switches included); one inside it
    (as in ``AgentSwitchingWrapper(gym.make(chain_id))``) counts samples only. Wrappers between
    the chain and this one must keep the chain's action and observation spaces, as a switch's
    observation comes straight from the chain.

    Args:
        env: A chain, possibly already wrapped (e.g. by
            [`CostPenalty`][mf_gym.wrappers.CostPenalty]).
        switch_penalty: The reward of a switch is ``-switch_penalty``; finite and ``>= 0``.
        max_consecutive_switches: K above, an int ``>= 1``; ``None`` for ``2 * (d - 1)``.

    Raises:
        TypeError: When ``env.unwrapped`` is not a `MultiFidelityEnv`.
        ValueError: When ``switch_penalty`` is negative, infinite or NaN,
            ``max_consecutive_switches`` is not an int ``>= 1``, the spaces are neither
            ``Discrete`` nor 1-D ``Box``, or a wrapper below changed the chain's spaces.

    Example:
        >>> import mf_gym
        >>> from mf_gym.envs.testing import make_chainwalk
        >>> env = AgentSwitchingWrapper(make_chainwalk())
        >>> env.action_space, env.observation_space.shape
        (Discrete(4), (3,))
        >>> obs, _ = env.reset(seed=0)
        >>> obs.tolist()  # position 3, at level 0 of 2
        [3.0, 1.0, 0.0]
        >>> obs, reward, _, _, info = env.step(3)  # up: no sample
        >>> obs.tolist(), reward, info["switched"], env.unwrapped.total_samples
        ([3.0, 0.0, 1.0], 0.0, True, 0)
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        switch_penalty: float = 0.0,
        max_consecutive_switches: int | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, switch_penalty=switch_penalty, max_consecutive_switches=max_consecutive_switches
        )
        gym.Wrapper.__init__(self, env)
        self.chain = chain_under(env, "AgentSwitchingWrapper")
        self.switch_penalty = check_penalty(switch_penalty, "switch_penalty")
        d = self.chain.n_fidelities
        self.n_fidelities = d
        if max_consecutive_switches is None:
            max_consecutive_switches = 2 * (d - 1)
        if (
            not isinstance(max_consecutive_switches, int | np.integer)
            or isinstance(max_consecutive_switches, bool)
            or max_consecutive_switches < 1
        ):
            raise ValueError(
                f"max_consecutive_switches must be an int >= 1 (or None for 2 * (d - 1)), "
                f"got {max_consecutive_switches!r}"
            )
        self.max_consecutive_switches = int(max_consecutive_switches)
        if (
            env.action_space != self.chain.action_space
            or env.observation_space != self.chain.observation_space
        ):
            raise ValueError(
                "the wrappers between the chain and AgentSwitchingWrapper changed its spaces "
                f"(actions {self.chain.action_space} -> {env.action_space}, observations "
                f"{self.chain.observation_space} -> {env.observation_space}): a switch's "
                "observation comes straight from the chain, so put those wrappers outside"
            )
        self.base_action_space = env.action_space
        self.base_observation_space = env.observation_space
        self.action_space = self._switching_action_space(env.action_space)
        self.observation_space = self._switching_observation_space(env.observation_space)
        self.switches_in_a_row = 0

    # ------------------------------------------------------------------ spaces
    @staticmethod
    def _switching_action_space(base: spaces.Space[Any]) -> spaces.Space[Any]:
        if isinstance(base, spaces.Discrete):
            return spaces.Discrete(int(base.n) + 2, start=int(base.start))
        if isinstance(base, spaces.Box) and len(base.shape) == 1:
            low = np.append(base.low, -1.0).astype(base.dtype)
            high = np.append(base.high, 1.0).astype(base.dtype)
            return spaces.Box(low, high, dtype=base.dtype)
        raise ValueError(f"agent switching supports Discrete or 1-D Box actions, got {base}")

    def _switching_observation_space(self, base: spaces.Space[Any]) -> spaces.Space[Any]:
        d = self.n_fidelities
        if isinstance(base, spaces.Box) and len(base.shape) == 1:
            low = np.concatenate([base.low, np.zeros(d)]).astype(base.dtype)
            high = np.concatenate([base.high, np.ones(d)]).astype(base.dtype)
            return spaces.Box(low, high, dtype=base.dtype)
        if isinstance(base, spaces.Discrete):
            return spaces.Discrete(int(base.n) * d, start=int(base.start))
        raise ValueError(f"agent switching supports Discrete or 1-D Box observations, got {base}")

    def switch_action(self, direction: Literal["down", "up"]) -> Any:
        """An action of this wrapper's space that switches one level ``direction``.

        For ``Box`` actions the other components are the middle of the level's action box.
        """
        if direction not in ("down", "up"):
            raise ValueError(f"direction must be 'down' or 'up', got {direction!r}")
        base = self.base_action_space
        if isinstance(base, spaces.Discrete):
            return int(base.start) + int(base.n) + (0 if direction == "down" else 1)
        assert isinstance(base, spaces.Box)
        middle = (base.low.astype(np.float64) + base.high.astype(np.float64)) / 2.0
        return np.append(middle, -1.0 if direction == "down" else 1.0).astype(base.dtype)

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the chain (``options`` as `MultiFidelityEnv.reset` takes them)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.switches_in_a_row = 0
        return self._observe(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Switch level, or act in the current one.

        Raises:
            ValueError: When a ``Box`` action has the wrong shape or a non-finite switch
                component.
        """
        move, inner = self._split(action)
        if move == 0:
            obs, reward, terminated, truncated, info = self.env.step(inner)
            self.switches_in_a_row = 0
            return self._observe(obs), reward, terminated, truncated, info
        chain = self.chain
        target = min(max(chain.fidelity + move, 0), self.n_fidelities - 1)
        obs, info = chain.set_fidelity(target)
        self.switches_in_a_row += 1
        info["switched"] = True
        truncated = self.switches_in_a_row > self.max_consecutive_switches
        if truncated:
            info["switch_limit"] = True
        return self._observe(obs), 0.0 - self.switch_penalty, False, truncated, info

    def _split(self, action: Any) -> tuple[int, Any]:
        """``(move, level action)``: move is -1 (down), +1 (up) or 0 (act)."""
        base = self.base_action_space
        if isinstance(base, spaces.Discrete):
            a = int(action)
            down = int(base.start) + int(base.n)
            if a == down:
                return -1, None
            if a == down + 1:
                return 1, None
            return 0, a
        a_arr = np.asarray(action, dtype=np.float64)
        if a_arr.shape != self.action_space.shape:
            raise ValueError(
                f"AgentSwitchingWrapper expects Box actions of shape {self.action_space.shape} "
                f"(the level's {base.shape} and one switch component), got shape {a_arr.shape}"
            )
        switch = float(a_arr[-1])
        if not np.isfinite(switch):
            raise ValueError(
                f"the switch component (the last) of the action is {switch}: it must be a "
                "finite number in [-1, 1] (below -1/3 down, above 1/3 up, else act)"
            )
        if switch < -SWITCH_THRESHOLD:
            return -1, None
        if switch > SWITCH_THRESHOLD:
            return 1, None
        return 0, a_arr[:-1].astype(base.dtype)

    def _observe(self, obs: Any) -> Any:
        base = self.base_observation_space
        level = self.chain.fidelity
        if isinstance(base, spaces.Discrete):
            return int(obs) + int(base.n) * level
        onehot = np.zeros(self.n_fidelities, dtype=base.dtype)
        onehot[level] = 1
        return np.concatenate([np.asarray(obs, dtype=base.dtype), onehot])
