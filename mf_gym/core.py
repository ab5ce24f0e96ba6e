"""The multi-fidelity environment: a chain of simulators as one Gymnasium environment.

Levels are numbered ``0 … d-1``, lowest fidelity (cheapest) first; level ``d-1`` stands for the
real world. Every level shares one action space and one observation space. A level that can be
*placed* exposes ``get_state() -> np.ndarray`` and accepts ``reset(options={"state": s})``;
switching carries that state across the chain hop by hop through the state maps.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_gym.spaces import Grid, IdentityMap, StateMap

__all__ = ["ChainError", "InvalidObservationError", "MultiFidelityEnv"]

RewardFn = Callable[[NDArray[np.float64], Any, NDArray[np.float64]], float]
TerminalFn = Callable[[NDArray[np.float64]], bool]


class ChainError(ValueError):
    """A chain that cannot work: levels disagree, bad maps or costs, a state a level refuses."""


class InvalidObservationError(RuntimeError):
    """A level returned an observation that is NaN or outside the observation space."""


def _level_name(env: gym.Env, k: int) -> str:
    spec = getattr(env, "spec", None)
    name = spec.id if spec is not None else type(env).__name__
    return f"level {k} ({name})"


def _placeable(env: gym.Env) -> bool:
    return callable(getattr(env, "get_state", None))


class MultiFidelityEnv(gym.Env):
    """A chain of simulators Σ1 … Σd of rising fidelity and cost, as one ``gymnasium.Env``.

    Two ways to choose the level:

    * ``switching="algorithm"`` (default): the action space is the levels' own; a learner moves
      between levels with `set_fidelity` (reach it through ``env.unwrapped``).
    * ``switching="agent"``: the action space grows by two *switch* actions, "down" and "up", so
      an ordinary agent (SB3's DQN or PPO) chooses the level itself. A switch moves the level and
      carries the state across **without stepping any simulator**: it costs no sample and pays a
      reward of 0 (minus ``switch_penalty``). With ``Discrete(n)`` base actions the switches are
      actions ``n`` (down) and ``n + 1`` (up); with ``Box`` base actions one last component is
      added, in ``[-1, 1]``: below ``-1/3`` is down, above ``1/3`` is up, between is "act with the
      other components". The observation gains the current level: a one-hot vector appended to a
      ``Box`` observation, or ``obs + n * level`` for a ``Discrete(n)`` observation. A switch past
      either end of the chain is a no-op.

    Every step reports ``info["fidelity"]`` and ``info["cost"]`` and is counted in
    `samples_per_fidelity`, `cost_per_fidelity` and `total_cost`; these count
    across episodes until `reset_accounting`.

    Args:
        envs: The levels, lowest fidelity first (at least two).
        state_maps: ``state_maps[i-1]`` maps states between level ``i-1`` and ``i``
            (``StateMap.down`` is the paper's ρ_i). Identity by default.
        costs: Cost of one sample at each level, non-decreasing. Default ``10**k`` at level ``k``.
        switching: ``"algorithm"`` or ``"agent"``.
        initial_fidelity: Level that `reset` starts in unless told otherwise.
        cost_penalty: Each step's reward is reduced by ``cost_penalty * cost``; with agent
            switching this is how an agent learns that high levels are expensive.
        switch_penalty: Reward of a switch action in agent mode is ``-switch_penalty``.
        reward_fn: ``reward_fn(s, a, s_next)`` on simulator states, for model-based planners.
        terminal_fn: ``terminal_fn(s)`` on simulator states, for model-based planners.
        grid: A [`Grid`][mf_gym.spaces.Grid] over the states, for planners.
        check_observations: Raise `InvalidObservationError` when a level returns a NaN or
            out-of-space observation.

    Raises:
        ChainError: At construction, naming the level, when there are fewer than two levels,
            action or observation spaces differ, a state map's output has the wrong shape,
            costs are negative or decrease, or an argument is invalid.

    Example:
        >>> import gymnasium as gym
        >>> import mf_gym
        >>> env = gym.make("mf_gym/ChainWalk-v0")
        >>> obs, info = env.reset(seed=0)
        >>> chain = env.unwrapped
        >>> obs, info = chain.set_fidelity(1)
        >>> _ = env.step(1)
        >>> chain.samples_per_fidelity.tolist(), chain.fidelity
        ([0, 1], 1)
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}  # noqa: RUF012

    def __init__(
        self,
        envs: Sequence[gym.Env],
        state_maps: Sequence[StateMap] | None = None,
        costs: Sequence[float] | None = None,
        switching: Literal["algorithm", "agent"] = "algorithm",
        initial_fidelity: int = 0,
        *,
        cost_penalty: float = 0.0,
        switch_penalty: float = 0.0,
        reward_fn: RewardFn | None = None,
        terminal_fn: TerminalFn | None = None,
        grid: Grid | None = None,
        check_observations: bool = True,
    ) -> None:
        self.envs: list[gym.Env] = list(envs)
        d = len(self.envs)
        if d < 2:
            raise ChainError(f"a chain needs at least two levels, got {d}")
        if switching not in ("algorithm", "agent"):
            raise ChainError(f"switching must be 'algorithm' or 'agent', got {switching!r}")
        self.switching = switching
        self.n_fidelities = d

        base = self.envs[0]
        for k, env in enumerate(self.envs[1:], start=1):
            if env.action_space != base.action_space:
                raise ChainError(
                    f"{_level_name(env, k)} has action space {env.action_space}, "
                    f"level 0 has {base.action_space}"
                )
            if env.observation_space != base.observation_space:
                raise ChainError(
                    f"{_level_name(env, k)} has observation space {env.observation_space}, "
                    f"level 0 has {base.observation_space}"
                )
        self.base_action_space = base.action_space
        self.base_observation_space = base.observation_space

        if costs is None:
            costs = [10.0**k for k in range(d)]
        self.costs = np.asarray(costs, dtype=np.float64)
        if self.costs.shape != (d,):
            raise ChainError(f"costs must have one entry per level ({d}), got {self.costs.shape}")
        for k in range(d):
            if not np.isfinite(self.costs[k]) or self.costs[k] < 0:
                raise ChainError(f"cost of level {k} must be finite and >= 0, got {self.costs[k]}")
            if k > 0 and self.costs[k] < self.costs[k - 1]:
                raise ChainError(
                    f"costs must be non-decreasing: level {k} costs {self.costs[k]}, "
                    f"level {k - 1} costs {self.costs[k - 1]}"
                )

        if state_maps is None:
            state_maps = [IdentityMap() for _ in range(d - 1)]
        self.state_maps: list[StateMap] = list(state_maps)
        if len(self.state_maps) != d - 1:
            raise ChainError(
                f"a chain of {d} levels needs {d - 1} state maps, got {len(self.state_maps)}"
            )
        for i, m in enumerate(self.state_maps):
            if not (callable(getattr(m, "down", None)) and callable(getattr(m, "up", None))):
                raise ChainError(f"state map {i} (levels {i}↔{i + 1}) lacks down() and up()")
        self.placeable = [_placeable(env) for env in self.envs]
        self._check_state_maps()

        if not 0 <= initial_fidelity < d:
            raise ChainError(f"initial_fidelity must be in [0, {d - 1}], got {initial_fidelity}")
        self.initial_fidelity = int(initial_fidelity)
        self.fidelity = self.initial_fidelity
        self.cost_penalty = float(cost_penalty)
        self.switch_penalty = float(switch_penalty)
        self.check_observations = check_observations
        self.reward_fn = reward_fn
        self.terminal_fn = terminal_fn
        self.grid = grid

        self.render_mode = base.render_mode
        self.metadata = {
            "render_modes": list(base.metadata.get("render_modes", ["rgb_array"])),
            "render_fps": base.metadata.get("render_fps", 30),
        }
        self.action_space = self._make_action_space()
        self.observation_space = self._make_observation_space()
        self.samples_per_fidelity = np.zeros(d, dtype=np.int64)
        self.cost_per_fidelity = np.zeros(d, dtype=np.float64)
        self._step_in_episode = 0
        self._warned_unplaceable = False
        self._last_obs: Any = None

    # ------------------------------------------------------------------ construction helpers
    def _check_state_maps(self) -> None:
        """Each map must send a state of one level to a state of the other's shape."""
        shapes: list[tuple[int, ...] | None] = []
        for k, env in enumerate(self.envs):
            if not self.placeable[k]:
                shapes.append(None)
                continue
            space = getattr(env, "state_space", None)
            if isinstance(space, spaces.Box):
                shapes.append(space.shape)
            else:
                env.reset(seed=0)
                shapes.append(np.shape(env.get_state()))  # type: ignore[attr-defined]
        for i, m in enumerate(self.state_maps):
            lo, hi = shapes[i], shapes[i + 1]
            if lo is None or hi is None:
                continue
            probe_hi = self._probe_state(i + 1, hi)
            probe_lo = self._probe_state(i, lo)
            down = np.shape(m.down(probe_hi))
            if down != lo:
                raise ChainError(
                    f"state map {i}: down() sends a level-{i + 1} state of shape {hi} to shape "
                    f"{down}, but {_level_name(self.envs[i], i)} takes states of shape {lo}"
                )
            up = np.shape(m.up(probe_lo))
            if up != hi:
                raise ChainError(
                    f"state map {i}: up() sends a level-{i} state of shape {lo} to shape {up}, "
                    f"but {_level_name(self.envs[i + 1], i + 1)} takes states of shape {hi}"
                )

    def _probe_state(self, k: int, shape: tuple[int, ...]) -> NDArray[np.float64]:
        space = getattr(self.envs[k], "state_space", None)
        if isinstance(space, spaces.Box):
            return np.asarray((space.low + space.high) / 2.0, dtype=np.float64)
        return np.asarray(self.envs[k].get_state(), dtype=np.float64)  # type: ignore[attr-defined]

    def _make_action_space(self) -> spaces.Space[Any]:
        base = self.base_action_space
        if self.switching == "algorithm":
            return base
        if isinstance(base, spaces.Discrete):
            return spaces.Discrete(int(base.n) + 2, start=int(base.start))
        if isinstance(base, spaces.Box) and len(base.shape) == 1:
            low = np.append(base.low, -1.0).astype(base.dtype)
            high = np.append(base.high, 1.0).astype(base.dtype)
            return spaces.Box(low, high, dtype=base.dtype)
        raise ChainError(
            f"agent switching supports Discrete or 1-D Box actions, level 0 has {base}"
        )

    def _make_observation_space(self) -> spaces.Space[Any]:
        base = self.base_observation_space
        if self.switching == "algorithm":
            return base
        d = self.n_fidelities
        if isinstance(base, spaces.Box) and len(base.shape) == 1:
            low = np.concatenate([base.low, np.zeros(d)]).astype(base.dtype)
            high = np.concatenate([base.high, np.ones(d)]).astype(base.dtype)
            return spaces.Box(low, high, dtype=base.dtype)
        if isinstance(base, spaces.Discrete):
            return spaces.Discrete(int(base.n) * d, start=int(base.start))
        raise ChainError(
            f"agent switching supports Discrete or 1-D Box observations, level 0 has {base}"
        )

    # ------------------------------------------------------------------ accounting
    @property
    def total_cost(self) -> float:
        """Cost of every sample taken so far, all levels together."""
        return float(self.cost_per_fidelity.sum())

    @property
    def total_samples(self) -> int:
        """Samples taken so far, all levels together."""
        return int(self.samples_per_fidelity.sum())

    def reset_accounting(self) -> None:
        """Set the sample and cost counters back to zero."""
        self.samples_per_fidelity[:] = 0
        self.cost_per_fidelity[:] = 0.0

    def accounting(self) -> dict[str, list[float]]:
        """The counters as plain lists, for saving with a learner (see `restore_accounting`).

        Returns:
            ``{"samples_per_fidelity": [...], "cost_per_fidelity": [...]}``, one entry per level.
        """
        return {
            "samples_per_fidelity": [int(n) for n in self.samples_per_fidelity],
            "cost_per_fidelity": [float(c) for c in self.cost_per_fidelity],
        }

    def restore_accounting(self, accounting: dict[str, Sequence[float]]) -> None:
        """Set the counters to what `accounting` returned (e.g. when a learner is loaded).

        Raises:
            ChainError: When the counts have another number of levels than this chain, or are
                negative or non-finite.
        """
        d = self.n_fidelities
        samples = np.asarray(accounting["samples_per_fidelity"], dtype=np.float64)
        costs = np.asarray(accounting["cost_per_fidelity"], dtype=np.float64)
        for name, arr in (("samples_per_fidelity", samples), ("cost_per_fidelity", costs)):
            if arr.shape != (d,):
                raise ChainError(
                    f"{name} has {arr.size} entries but this chain has {d} levels: the counts "
                    "belong to another chain"
                )
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ChainError(f"{name} must be finite and >= 0, got {arr.tolist()}")
        self.samples_per_fidelity[:] = samples.astype(np.int64)
        self.cost_per_fidelity[:] = costs

    @property
    def current_env(self) -> gym.Env:
        """The level being acted in."""
        return self.envs[self.fidelity]

    def get_state(self) -> NDArray[np.float64]:
        """Simulator state of the current level.

        Raises:
            ChainError: When the current level cannot be placed.
        """
        if not self.placeable[self.fidelity]:
            raise ChainError(f"{_level_name(self.current_env, self.fidelity)} has no get_state()")
        return np.asarray(self.current_env.get_state(), dtype=np.float64)  # type: ignore[attr-defined]

    def map_state(
        self, state: NDArray[np.float64], source: int, target: int
    ) -> NDArray[np.float64]:
        """Carry a state of level ``source`` to level ``target`` hop by hop through the maps."""
        s = np.asarray(state, dtype=np.float64)
        for i in range(source, target, -1):
            s = self.state_maps[i - 1].down(s)
        for i in range(source, target):
            s = self.state_maps[i].up(s)
        return s

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode.

        Args:
            seed: Seeds the chain and every level (level ``k`` with ``seed + k``).
            options: ``{"fidelity": k}`` starts in level ``k`` (default ``initial_fidelity``);
                ``{"state": s}`` places that level in simulator state ``s``.

        Raises:
            ChainError: When the fidelity is out of range or the level cannot take the state.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        k = int(options.pop("fidelity", self.initial_fidelity))
        if not 0 <= k < self.n_fidelities:
            raise ChainError(f"fidelity must be in [0, {self.n_fidelities - 1}], got {k}")
        state = options.pop("state", None)
        if seed is not None:
            for j, env in enumerate(self.envs):
                if j != k:
                    env.reset(seed=seed + j)
        self.fidelity = k
        self._step_in_episode = 0
        obs, info = self._reset_level(k, state, seed=None if seed is None else seed + k)
        return self._observe(obs), self._info(info, cost=0.0)

    def _reset_level(
        self, k: int, state: NDArray[np.float64] | None, seed: int | None = None
    ) -> tuple[Any, dict[str, Any]]:
        env = self.envs[k]
        opts: dict[str, Any] | None = None
        if state is not None:
            if not self.placeable[k]:
                raise ChainError(f"{_level_name(env, k)} cannot be placed in a state")
            s = np.asarray(state, dtype=np.float64)
            space = getattr(env, "state_space", None)
            if isinstance(space, spaces.Box) and s.shape != space.shape:
                raise ChainError(
                    f"{_level_name(env, k)} takes states of shape {space.shape}, got {s.shape}"
                )
            if not np.all(np.isfinite(s)):
                raise ChainError(f"{_level_name(env, k)} was given a non-finite state {s}")
            opts = {"state": s}
        try:
            obs, info = env.reset(seed=seed, options=opts)
        except (ValueError, TypeError, KeyError) as exc:
            raise ChainError(f"{_level_name(env, k)} refused state {state}: {exc}") from exc
        self._check_obs(obs, k)
        self._last_obs = obs
        return obs, dict(info)

    def set_fidelity(self, k: int) -> tuple[Any, dict[str, Any]]:
        """Move to level ``k``, carrying the simulator state across hop by hop.

        The state of the current level is mapped with ``StateMap.down`` / ``StateMap.up`` and the
        target level is reset into it; a level that cannot be placed is simply reset (warned
        once). No sample is taken. The episode goes on.

        Returns:
            The observation and info of the target level, as ``reset`` returns them.

        Raises:
            ChainError: When ``k`` is out of range or the target refuses the mapped state.
        """
        k = int(k)
        if not 0 <= k < self.n_fidelities:
            raise ChainError(f"fidelity must be in [0, {self.n_fidelities - 1}], got {k}")
        if k == self.fidelity:
            return self._observe(self._last_obs), self._info({}, cost=0.0)
        state: NDArray[np.float64] | None = None
        if self.placeable[self.fidelity] and self.placeable[k]:
            state = self.map_state(self.get_state(), self.fidelity, k)
        elif not self._warned_unplaceable:
            warnings.warn(
                "a level of this chain cannot be placed in a state: switching resets the "
                "target level instead of carrying the state across",
                stacklevel=2,
            )
            self._warned_unplaceable = True
        obs, info = self._reset_level(k, state)
        self.fidelity = k
        return self._observe(obs), self._info(info, cost=0.0)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Act in the current level (or, in agent mode, possibly switch level)."""
        self._step_in_episode += 1
        if self.switching == "agent":
            move, action = self._split_agent_action(action)
            if move != 0:
                target = min(max(self.fidelity + move, 0), self.n_fidelities - 1)
                obs, info = self.set_fidelity(target)
                info["switched"] = True
                return obs, -self.switch_penalty, False, False, info
        k = self.fidelity
        obs, reward, terminated, truncated, info = self.current_env.step(action)
        self._check_obs(obs, k)
        self._last_obs = obs
        cost = float(self.costs[k])
        self.samples_per_fidelity[k] += 1
        self.cost_per_fidelity[k] += cost
        reward = float(reward) - self.cost_penalty * cost
        return self._observe(obs), reward, bool(terminated), bool(truncated), self._info(info, cost)

    def _split_agent_action(self, action: Any) -> tuple[int, Any]:
        base = self.base_action_space
        if isinstance(base, spaces.Discrete):
            a = int(action)
            n = int(base.start) + int(base.n)
            if a == n:
                return -1, None
            if a == n + 1:
                return 1, None
            return 0, a
        a_arr = np.asarray(action, dtype=np.float64)
        switch = a_arr[-1]
        if switch < -1.0 / 3.0:
            return -1, None
        if switch > 1.0 / 3.0:
            return 1, None
        return 0, a_arr[:-1].astype(base.dtype)

    def _observe(self, obs: Any) -> Any:
        if self.switching == "algorithm":
            return obs
        base = self.base_observation_space
        if isinstance(base, spaces.Discrete):
            return int(obs) + int(base.n) * self.fidelity
        onehot = np.zeros(self.n_fidelities, dtype=base.dtype)
        onehot[self.fidelity] = 1
        return np.concatenate([np.asarray(obs, dtype=base.dtype), onehot])

    def _info(self, info: dict[str, Any], cost: float) -> dict[str, Any]:
        info = dict(info)
        info["fidelity"] = self.fidelity
        info["cost"] = cost
        return info

    def _check_obs(self, obs: Any, k: int) -> None:
        if not self.check_observations:
            return
        where = f"{_level_name(self.envs[k], k)} at step {self._step_in_episode} of the episode"
        arr = np.asarray(obs)
        if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
            raise InvalidObservationError(f"{where} returned a non-finite observation {arr}")
        if not self.base_observation_space.contains(obs):
            raise InvalidObservationError(
                f"{where} returned an observation outside {self.base_observation_space}: {obs}"
            )

    def render(self) -> Any:
        """Render the current level."""
        return self.current_env.render()

    def close(self) -> None:
        for env in self.envs:
            env.close()
        super().close()

    def __repr__(self) -> str:
        names = ", ".join(_level_name(e, k) for k, e in enumerate(self.envs))
        return f"MultiFidelityEnv([{names}], switching={self.switching!r})"
