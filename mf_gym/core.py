"""The multi-fidelity environment: a chain of simulators as one Gymnasium environment.

Levels are numbered ``0 … d-1``, lowest fidelity (cheapest) first; level ``d-1`` stands for the
real world. A level that can be *placed* exposes ``get_state() -> np.ndarray`` and accepts
``reset(options={"state": s})``; switching carries that state across the chain hop by hop through
the state maps.

Levels may see the world differently: each has its own observation space (and action space),
joined to its neighbour's by an observation map (an action map). The chain's own spaces are the
top level's; at a lower level the chain returns the level's observation mapped up into the top's
space, and the level's own observation in ``info["level_obs"]`` (docs/concepts.md, State maps
ρ and ρ⁻¹).
"""

from __future__ import annotations

import copy
import numbers
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_gym.spaces import Grid, IdentityMap, ObservationMap, StateMap

__all__ = ["LEVEL_OBS_KEY", "ChainError", "InvalidObservationError", "MultiFidelityEnv"]

LEVEL_OBS_KEY = "level_obs"
"""The ``info`` key under which a chain built with ``observation_maps`` reports the current
level's own observation (the observation itself is that one mapped into the top's space)."""
#: Samples a map is probed with at construction, per direction (plus the space's own corners).
_MAP_PROBES = 8

RewardFn = Callable[[NDArray[np.float64], Any, NDArray[np.float64]], float]
TerminalFn = Callable[[NDArray[np.float64]], bool]


class ChainError(ValueError):
    """A chain that cannot work: levels disagree, bad maps or costs, a state a level refuses."""


class InvalidObservationError(RuntimeError):
    """A level broke its contract while running: an observation that is NaN or outside the
    observation space (after the dtype cast `MultiFidelityEnv` allows), a reward that is not a
    finite number (``None``, NaN, infinite), or the old Gym API (a 4-tuple ``step``, a ``reset``
    without its info dict). The message names the level and the step."""


def _level_name(env: gym.Env, k: int) -> str:
    spec = getattr(env, "spec", None)
    name = spec.id if spec is not None else type(env).__name__
    return f"level {k} ({name})"


def _pair(value: Any) -> tuple[float, float]:
    """``(low, high)`` as floats (raises ``TypeError``/``ValueError`` otherwise)."""
    lo, hi = value
    return float(lo), float(hi)


def _placeable(env: gym.Env) -> bool:
    return callable(getattr(env, "get_state", None))


def _time_limit(env: gym.Env) -> int | None:
    """The step limit of a level: its outermost ``TimeLimit`` wrapper's, else the
    ``max_episode_steps`` the level itself counts (`ShiftedLevel`), else ``None``."""
    layer: Any = env
    while True:
        if isinstance(layer, gym.wrappers.TimeLimit):
            return int(layer._max_episode_steps)
        if not isinstance(layer, gym.Wrapper):
            break
        layer = layer.env
    limit = layer.__dict__.get("max_episode_steps")
    return int(limit) if isinstance(limit, int | np.integer) else None


def _is_number(value: Any) -> bool:
    """A real number, not a bool or a string (``"1"`` is more often a bug than a cost)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


class MultiFidelityEnv(gym.Env):
    """A chain of simulators Σ1 … Σd of rising fidelity and cost, as one ``gymnasium.Env``.

    The action and observation spaces are the top level's (those of the policy that is deployed).
    Levels that share them need nothing more; a level with other spaces is joined to its
    neighbour by an observation map (an action map): the chain then returns, at a lower level,
    the level's observation mapped up hop by hop into the top's space, reports the level's own
    observation in ``info["level_obs"]`` (`LEVEL_OBS_KEY`, at every level, in every ``reset``,
    ``step`` and ``set_fidelity``), and maps each action down from the top's space to the
    level's. A learner moves between levels with
    `set_fidelity` (reach it through ``env.unwrapped``); to let an ordinary agent (SB3's DQN or
    PPO) choose the level itself, wrap the chain in
    [`AgentSwitchingWrapper`][mf_gym.wrappers.AgentSwitchingWrapper], and shape rewards by cost
    with [`CostPenalty`][mf_gym.wrappers.CostPenalty] (``gym.make(chain_id, switching="agent",
    cost_penalty=...)`` does both).

    Every step reports ``info["fidelity"]`` and ``info["cost"]`` and is counted in
    `samples_per_fidelity`, `cost_per_fidelity` and `total_cost`; these count
    across episodes until `reset_accounting`.

    Args:
        envs: The levels, lowest fidelity first (at least two).
        state_maps: ``state_maps[i-1]`` maps states between level ``i-1`` and ``i``
            (``StateMap.down`` is the paper's ρ_i). Identity by default.
        observation_maps: ``observation_maps[i-1]`` maps observations between level ``i-1`` and
            ``i`` (an [`ObservationMap`][mf_gym.spaces.ObservationMap]: ``down`` from level
            ``i``'s observation space into level ``i-1``'s, ``up`` back); ``None`` (or a
            ``None`` entry) where neighbours share their observation space.
        action_maps: ``action_maps[i-1]`` maps actions between level ``i-1`` and ``i`` (the
            same protocol: ``down`` from level ``i``'s action space into level ``i-1``'s);
            ``None`` (or a ``None`` entry) where neighbours share their action space.
        costs: Cost of one sample at each level, non-decreasing. Default ``10**k`` at level ``k``.
        initial_fidelity: Level that `reset` starts in unless told otherwise.
        reward_fn: ``reward_fn(s, a, s_next)`` on simulator states, for model-based planners.
        terminal_fn: ``terminal_fn(s)`` on simulator states, for model-based planners.
        grid: A [`Grid`][mf_gym.spaces.Grid] over the states, for planners.
        reward_range: ``(r_min, r_max)``, the bounds of one step's reward at every level, from
            which learners derive their defaults (GPQ-MFRL's optimistic prior ``r_max / (1 -
            γ)``, its thresholds and kernel scale). Default: the hull of the levels' own
            ``reward_range`` attributes when every level declares a finite one, else ``None``
            (learners then estimate it from data). A step whose reward falls outside it warns
            once, naming the level.
        check_observations: Raise `InvalidObservationError` when a level returns a NaN or
            out-of-space observation or a non-finite reward. An observation whose values are
            inside the space but whose dtype is not the space's (float64 in a float32 ``Box``)
            is cast to the space's dtype, warned once per level; one that a cast would change
            (1.5 for a ``Discrete``) is refused.

    Raises:
        ChainError: At construction, naming the level or the argument, when there are fewer
            than two levels, a level is not a ``gymnasium.Env``, neighbours' action or
            observation spaces differ and no map joins them, a map does not fit the spaces it
            joins (probed with samples of each space: the message names the map, the levels and
            the value), the levels' time limits differ, a state map's output has the wrong shape,
            a cost is not a number (a string, a bool), is negative or costs decrease, or an
            argument is invalid (``initial_fidelity`` not a level index, ``reward_range`` not
            two finite numbers ``low <= high``, ``reward_fn`` not callable, for some).
        InvalidObservationError: While running (see `step`), naming the level and the step.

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
        *,
        observation_maps: Sequence[ObservationMap | None] | None = None,
        action_maps: Sequence[ObservationMap | None] | None = None,
        initial_fidelity: int = 0,
        reward_fn: RewardFn | None = None,
        terminal_fn: TerminalFn | None = None,
        grid: Grid | None = None,
        reward_range: tuple[float, float] | None = None,
        check_observations: bool = True,
    ) -> None:
        if isinstance(envs, str | bytes | gym.Env) or not isinstance(envs, Sequence):
            raise ChainError(
                f"envs must be a list of levels (gymnasium.Env), got {type(envs).__name__}"
            )
        self.envs: list[gym.Env] = list(envs)
        d = len(self.envs)
        if d < 2:
            raise ChainError(f"a chain needs at least two levels, got {d}")
        for k, env in enumerate(self.envs):
            if not isinstance(env, gym.Env):
                hint = " (make it with gym.make, or use mf_gym.shifted_chain)" * isinstance(
                    env, str
                )
                raise ChainError(
                    f"envs[{k}] must be a gymnasium.Env (a level), got "
                    f"{type(env).__name__} {env!r}{hint}"
                )
        self.n_fidelities = d

        base = self.envs[0]
        #: ``observation_maps`` as given (``None``: every level shares the top's observations).
        self.observation_maps: list[ObservationMap | None] | None = self._maps(
            observation_maps, "observation_maps"
        )
        #: ``action_maps`` as given (``None``: every level shares the top's actions).
        self.action_maps: list[ObservationMap | None] | None = self._maps(
            action_maps, "action_maps"
        )
        #: Each level's own observation space (the chain's is the top's, the last).
        self.level_observation_spaces: list[spaces.Space[Any]] = [
            env.observation_space for env in self.envs
        ]
        #: Each level's own action space (the chain's is the top's, the last).
        self.level_action_spaces: list[spaces.Space[Any]] = [env.action_space for env in self.envs]
        self._check_spaces("action", self.level_action_spaces, self.action_maps)
        self._check_spaces("observation", self.level_observation_spaces, self.observation_maps)
        self.action_space = self.envs[-1].action_space
        self.observation_space = self.envs[-1].observation_space
        self._check_time_limits()

        if costs is None:
            costs = [10.0**k for k in range(d)]
        if isinstance(costs, str | bytes | Mapping) or not isinstance(costs, Sequence | np.ndarray):
            raise ChainError(
                f"costs must be one number per level ({d} numbers), got {type(costs).__name__} "
                f"{costs!r}"
            )
        if len(costs) != d:
            raise ChainError(f"costs must have one entry per level ({d}), got {len(costs)}")
        for k, c in enumerate(costs):
            if not _is_number(c):
                raise ChainError(
                    f"costs[{k}] (the cost of level {k}) must be a number, got "
                    f"{type(c).__name__} {c!r}"
                )
        self.costs = np.asarray(costs, dtype=np.float64)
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
        if isinstance(state_maps, str | bytes) or not isinstance(state_maps, Sequence):
            raise ChainError(
                f"state_maps must be a list of {d - 1} StateMap objects, got "
                f"{type(state_maps).__name__}"
            )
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

        self.initial_fidelity = self._level_index(initial_fidelity, "initial_fidelity")
        self.fidelity = self.initial_fidelity
        for name, fn in (("reward_fn", reward_fn), ("terminal_fn", terminal_fn)):
            if fn is not None and not callable(fn):
                raise ChainError(f"{name} must be callable or None, got {type(fn).__name__}")
        if grid is not None and not isinstance(grid, Grid):
            raise ChainError(f"grid must be a mf_gym.Grid or None, got {type(grid).__name__}")
        if not isinstance(check_observations, bool | np.bool_):
            raise ChainError(
                f"check_observations must be True or False, got {check_observations!r}"
            )
        self.check_observations = bool(check_observations)
        self.reward_fn = reward_fn
        self.terminal_fn = terminal_fn
        self.grid = grid
        self.reward_range = self._resolve_reward_range(reward_range)
        self._warned_reward_range = False

        self.render_mode = base.render_mode
        self.metadata = {
            "render_modes": list(base.metadata.get("render_modes", ["rgb_array"])),
            "render_fps": base.metadata.get("render_fps", 30),
        }
        self.samples_per_fidelity = np.zeros(d, dtype=np.int64)
        self.cost_per_fidelity = np.zeros(d, dtype=np.float64)
        self._step_in_episode = 0
        self._warned_unplaceable = False
        self._warned_cast: set[int] = set()
        self._last_obs: Any = None
        self._last_level_obs: Any = None
        self._has_reset = False

    # ------------------------------------------------------------------ construction helpers
    def _maps(
        self, given: Sequence[ObservationMap | None] | None, name: str
    ) -> list[ObservationMap | None] | None:
        """``observation_maps`` / ``action_maps`` checked: ``None`` or one entry per hop, each
        ``None`` or an object with ``down()`` and ``up()``."""
        if given is None:
            return None
        d = self.n_fidelities
        if isinstance(given, str | bytes | Mapping) or not isinstance(given, Sequence):
            raise ChainError(
                f"{name} must be a list of {d - 1} maps (or None entries), got "
                f"{type(given).__name__}"
            )
        maps = list(given)
        if len(maps) != d - 1:
            raise ChainError(f"a chain of {d} levels needs {d - 1} {name}, got {len(maps)}")
        for i, m in enumerate(maps):
            if m is not None and not (
                callable(getattr(m, "down", None)) and callable(getattr(m, "up", None))
            ):
                raise ChainError(
                    f"{name}[{i}] (levels {i}↔{i + 1}) lacks down() and up(): got "
                    f"{type(m).__name__}"
                )
        return maps

    def _check_spaces(
        self,
        kind: str,
        level_spaces: list[spaces.Space[Any]],
        maps: list[ObservationMap | None] | None,
    ) -> None:
        """Neighbours share their ``kind`` space, or a map joins them that fits both: probed
        with samples of each space (and a ``Box``'s finite corners), ``up`` must land in the
        upper level's space and ``down`` in the lower's."""
        name = f"{kind}_maps"
        for i in range(self.n_fidelities - 1):
            lo, hi = level_spaces[i], level_spaces[i + 1]
            m = None if maps is None else maps[i]
            if m is None:
                if hi != lo:
                    raise ChainError(
                        f"{_level_name(self.envs[i + 1], i + 1)} has {kind} space {hi}, "
                        f"{_level_name(self.envs[i], i)} has {lo}: pass {name}= with a map "
                        f"between them ({name}[{i}], down() from level {i + 1}'s space into "
                        f"level {i}'s, up() back)"
                    )
                continue
            where = f"{name}[{i}] ({m!r}, levels {i}↔{i + 1})"
            hops = (("up", i, i + 1), ("down", i + 1, i))
            for direction, j, k in hops:
                source, target = level_spaces[j], level_spaces[k]
                for probe in _probes(source):
                    sample = f"{_short(probe)}, a sample of level {j}'s {kind} space {source}"
                    try:
                        out = getattr(m, direction)(probe)
                    except Exception as exc:
                        raise ChainError(
                            f"{where}: {direction}() raised {type(exc).__name__} on {sample}: {exc}"
                        ) from exc
                    if _fit(out, target) is None:
                        raise ChainError(
                            f"{where}: {direction}() sends {sample} to {_short(out)}, outside "
                            f"{_level_name(self.envs[k], k)}'s {kind} space {target}"
                        )

    def _resolve_reward_range(
        self, given: tuple[float, float] | None
    ) -> tuple[float, float] | None:
        """``given`` checked, or the hull of the levels' declared ranges (``None`` if any
        level declares none)."""
        if given is None:
            declared = [getattr(env.unwrapped, "reward_range", None) for env in self.envs]
            if any(r is None for r in declared):
                return None
            try:
                lows, highs = zip(*(_pair(r) for r in declared), strict=True)
            except (TypeError, ValueError):
                return None
            if not (np.all(np.isfinite(lows)) and np.all(np.isfinite(highs))):
                return None  # gymnasium 0.x's default (-inf, inf) declares nothing
            for k, (lo, hi) in enumerate(zip(lows, highs, strict=True)):
                if lo > hi:
                    raise ChainError(
                        f"{_level_name(self.envs[k], k)} declares reward_range ({lo}, {hi}) "
                        "with low > high"
                    )
            return (min(lows), max(highs))
        try:
            lo, hi = _pair(given)
        except (TypeError, ValueError) as exc:
            raise ChainError(f"reward_range must be (low, high), got {given!r}") from exc
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
            raise ChainError(
                f"reward_range must be two finite numbers with low <= high, got ({lo}, {hi})"
            )
        return (lo, hi)

    def _check_time_limits(self) -> None:
        """Every level must end episodes after the same number of steps (or none): a switch
        keeps the episode going, so levels with other limits would end it at whichever level
        it happens to be in."""
        limits = [_time_limit(env) for env in self.envs]
        for k, limit in enumerate(limits[1:], start=1):
            if limit != limits[0]:

                def say(n: int | None) -> str:
                    return "has no time limit" if n is None else f"ends episodes after {n} steps"

                raise ChainError(
                    f"{_level_name(self.envs[k], k)} {say(limit)}, "
                    f"{_level_name(self.envs[0], 0)} {say(limits[0])}: an episode crosses "
                    "levels when the learner switches, so every level needs the same time limit "
                    "(gym.make(..., max_episode_steps=N) on each, or Shift(make_kwargs=...))"
                )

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

    def _level_index(self, value: Any, name: str) -> int:
        """``value`` as a level index, or a `ChainError` naming ``name`` and the value.

        Python and numpy integers are accepted; booleans, floats (even ``1.0``) and anything
        out of ``[0, d-1]`` are not: a float level is more often a bug than a level.
        """
        d = self.n_fidelities
        ok = isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
        if not ok or not 0 <= int(value) < d:
            raise ChainError(f"{name} must be a level index, an int in [0, {d - 1}], got {value!r}")
        return int(value)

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

    def restore_accounting(self, accounting: Mapping[str, Sequence[float]]) -> None:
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
            ChainError: When the fidelity is not a level index or the level cannot take the
                state.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        k = self._level_index(options.pop("fidelity", self.initial_fidelity), 'options["fidelity"]')
        state = options.pop("state", None)
        if seed is not None:
            for j, env in enumerate(self.envs):
                if j != k:
                    env.reset(seed=seed + j)
        self.fidelity = k
        self._step_in_episode = 0
        obs, info = self._reset_level(k, state, seed=None if seed is None else seed + k)
        self._has_reset = True
        return obs, self._info(info, cost=0.0)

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
            out = env.reset(seed=seed, options=opts)
        except (ValueError, TypeError, KeyError) as exc:
            raise ChainError(f"{_level_name(env, k)} refused state {state}: {exc}") from exc
        if not (isinstance(out, tuple) and len(out) == 2 and isinstance(out[1], Mapping)):
            raise InvalidObservationError(
                f"{_level_name(env, k)}'s reset() returned {type(out).__name__} "
                f"{_short(out)}, not (observation, info): the old Gym API; a Gymnasium level "
                "returns obs, info (wrap an old Gym env with shimmy's GymV21CompatibilityV0)"
            )
        obs, info = out
        level_obs = self._check_obs(obs, k)
        obs = self._to_top(level_obs, k)
        self._last_obs, self._last_level_obs = obs, level_obs
        return obs, dict(info)

    def set_fidelity(self, k: int) -> tuple[Any, dict[str, Any]]:
        """Move to level ``k``, carrying the simulator state across hop by hop.

        The state of the current level is mapped with ``StateMap.down`` / ``StateMap.up`` and the
        target level is reset into it; a level that cannot be placed is simply reset (warned
        once). No sample is taken. The episode goes on.

        Returns:
            The observation and info of the target level, as ``reset`` returns them.

        Raises:
            ChainError: When ``k`` is not a level index (an int in ``[0, d-1]``) or the target
                refuses the mapped state.
            gymnasium.error.ResetNeeded: Before the first `reset` (there is no state to carry).
        """
        k = self._level_index(k, "set_fidelity(k): k")
        if not self._has_reset:
            raise gym.error.ResetNeeded(
                "set_fidelity() was called before reset(): there is no state to carry across; "
                "call reset(options={'fidelity': k}) to start an episode at level k"
            )
        if k == self.fidelity:
            return self._last_obs, self._info({}, cost=0.0)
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
        return obs, self._info(info, cost=0.0)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Act in the current level: one sample, counted with its cost.

        Raises:
            InvalidObservationError: Naming the level and the step, when the level's ``step``
                returns the old Gym 4-tuple, a reward that is not a number (``None``) or an
                info that is not a dict; with ``check_observations``, also a non-finite or
                out-of-space observation (after the dtype cast, see the class) or a non-finite
                reward.
        """
        self._step_in_episode += 1
        k = self.fidelity
        out = self.current_env.step(self._level_action(action, k))
        if not (isinstance(out, tuple) and len(out) == 5):
            n = len(out) if isinstance(out, tuple) else None
            old = " (obs, reward, done, info): the old Gym API" if n == 4 else ""
            raise InvalidObservationError(
                f"{self._where(k)}: step() returned "
                f"{f'a {n}-tuple' if n is not None else type(out).__name__}{old}; a Gymnasium "
                "level returns (obs, reward, terminated, truncated, info) (wrap an old Gym env "
                "with shimmy's GymV21CompatibilityV0)"
            )
        obs, reward, terminated, truncated, info = out
        level_obs = self._check_obs(obs, k)
        obs = self._to_top(level_obs, k)
        if not isinstance(reward, numbers.Real | np.bool_) and not (
            isinstance(reward, np.ndarray) and reward.size == 1 and reward.dtype.kind in "biuf"
        ):
            raise InvalidObservationError(
                f"{self._where(k)} returned reward {reward!r} ({type(reward).__name__}), not a "
                "number"
            )
        reward = float(np.asarray(reward).reshape(()))
        if self.check_observations and not np.isfinite(reward):
            raise InvalidObservationError(f"{self._where(k)} returned a non-finite reward {reward}")
        if not isinstance(info, Mapping):
            raise InvalidObservationError(
                f"{self._where(k)} returned info {type(info).__name__} {_short(info)}, not a dict"
            )
        if self.reward_range is not None and not self._warned_reward_range:
            lo, hi = self.reward_range
            if not lo - 1e-9 * max(1.0, abs(lo)) <= reward <= hi + 1e-9 * max(1.0, abs(hi)):
                warnings.warn(
                    f"{self._where(k)} paid reward {reward}, outside the chain's reward_range "
                    f"({lo}, {hi}): defaults derived from that range (GPQ-MFRL's prior, "
                    "thresholds) are off; pass the right reward_range to the chain",
                    stacklevel=2,
                )
                self._warned_reward_range = True
        self._last_obs, self._last_level_obs = obs, level_obs
        cost = float(self.costs[k])
        self.samples_per_fidelity[k] += 1
        self.cost_per_fidelity[k] += cost
        return obs, reward, bool(terminated), bool(truncated), self._info(info, cost)

    def _info(self, info: dict[str, Any], cost: float) -> dict[str, Any]:
        info = dict(info)
        info["fidelity"] = self.fidelity
        info["cost"] = cost
        if self.observation_maps is not None:
            # a copy: an info shares no object with the observation or another info
            level_obs = self._last_level_obs
            info[LEVEL_OBS_KEY] = (
                level_obs.copy() if isinstance(level_obs, np.ndarray) else copy.deepcopy(level_obs)
            )
        return info

    # ------------------------------------------------------------------ observation and action maps
    def _to_top(self, obs: Any, k: int) -> Any:
        """Level ``k``'s observation mapped up hop by hop into the top's observation space.

        Raises:
            InvalidObservationError: With ``check_observations``, when a map sends it outside
                the next level's space (naming the map and the level).
        """
        if self.observation_maps is None:
            return obs
        for i in range(k, self.n_fidelities - 1):
            m = self.observation_maps[i]
            if m is None:
                continue
            out = m.up(obs)
            fitted = _fit(out, self.level_observation_spaces[i + 1])
            if fitted is None and self.check_observations:
                raise InvalidObservationError(
                    f"{self._where(k)}: observation_maps[{i}] ({m!r}) sent its observation "
                    f"{_short(obs)} to {_short(out)}, outside level {i + 1}'s observation space "
                    f"{self.level_observation_spaces[i + 1]}"
                )
            obs = out if fitted is None else fitted
        return obs

    def _level_action(self, action: Any, k: int) -> Any:
        """An action of the chain's (the top's) action space mapped down hop by hop to level
        ``k``'s."""
        if self.action_maps is None:
            return action
        for i in range(self.n_fidelities - 2, k - 1, -1):
            m = self.action_maps[i]
            if m is not None:
                action = m.down(action)
        return action

    def map_observation(self, obs: Any, source: int, target: int) -> Any:
        """Carry an observation of level ``source`` to level ``target`` hop by hop through the
        observation maps (``down`` towards lower levels, ``up`` towards higher ones; a hop
        without a map leaves it as it is).

        Raises:
            ChainError: When ``source`` or ``target`` is not a level index.
        """
        source = self._level_index(source, "source")
        target = self._level_index(target, "target")
        maps = self.observation_maps or [None] * (self.n_fidelities - 1)
        for i in range(source, target, -1):
            m = maps[i - 1]
            obs = (
                obs if m is None else _fit_or_raw(m.down(obs), self.level_observation_spaces[i - 1])
            )
        for i in range(source, target):
            m = maps[i]
            obs = obs if m is None else _fit_or_raw(m.up(obs), self.level_observation_spaces[i + 1])
        return obs

    def _check_obs(self, obs: Any, k: int) -> Any:
        """``obs``, cast to the observation space's dtype when that is all it lacks.

        A level whose observation has another dtype than its space but whose values are inside
        it (a float64 array in a float32 ``Box``, a whole float in a ``Discrete``) has it cast,
        as Gymnasium's environment checker suggests, with one warning per level; a cast that
        would change a value (1.5 to an integer space) or leave the space is refused.
        """
        if not self.check_observations:
            return obs
        where = self._where(k)
        try:
            arr = np.asarray(obs)
        except (TypeError, ValueError):
            arr = np.asarray(None)
        if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
            raise InvalidObservationError(f"{where} returned a non-finite observation {arr}")
        top = self.observation_maps is None or k == self.n_fidelities - 1
        space = self.observation_space if top else self.level_observation_spaces[k]
        if space.contains(obs):
            return obs
        cast = _cast_into(arr, space)
        if cast is None:
            detail = ""
            if isinstance(space, spaces.Box) and arr.dtype.kind in "iufb":
                detail = f" (shape {arr.shape}, dtype {arr.dtype})"
            raise InvalidObservationError(
                f"{where} returned an observation outside {space}{detail}: {_short(obs)}"
            )
        if k not in self._warned_cast:
            warnings.warn(
                f"{where} returned an observation of dtype {arr.dtype}; the chain casts it to "
                f"its observation space's {space.dtype} (values inside the space)",
                stacklevel=3,
            )
            self._warned_cast.add(k)
        return cast

    def _where(self, k: int) -> str:
        return f"{_level_name(self.envs[k], k)} at step {self._step_in_episode} of the episode"

    def render(self) -> Any:
        """Render the current level."""
        return self.current_env.render()

    def close(self) -> None:
        for env in self.envs:
            env.close()
        super().close()

    def __repr__(self) -> str:
        names = ", ".join(_level_name(e, k) for k, e in enumerate(self.envs))
        return f"MultiFidelityEnv([{names}])"


def _cast_into(arr: NDArray[Any], space: spaces.Space[Any]) -> Any:
    """``arr`` in ``space``'s dtype, or ``None`` when that changes a value or leaves the space
    (or the space is neither ``Box``, ``Discrete`` nor ``MultiDiscrete``)."""
    if arr.dtype.kind not in "iufb" or not isinstance(
        space, spaces.Box | spaces.Discrete | spaces.MultiDiscrete
    ):
        return None
    dtype = np.dtype(space.dtype) if space.dtype is not None else None
    if dtype is None or arr.shape != space.shape:
        return None
    with np.errstate(all="ignore"):
        cast = arr.astype(dtype)
    if dtype.kind in "iub" and not np.array_equal(cast, arr):
        return None
    if isinstance(space, spaces.Discrete):
        cast = dtype.type(cast)
    return cast if space.contains(cast) else None


def _fit(value: Any, space: spaces.Space[Any]) -> Any:
    """``value`` if ``space`` holds it, else the value cast to the space's dtype when that is
    all it lacks, else ``None`` (what a map's output must be: in the target space, to its
    dtype)."""
    try:
        if space.contains(value):
            return value
        arr = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
        return None
    return _cast_into(arr, space)


def _fit_or_raw(value: Any, space: spaces.Space[Any]) -> Any:
    fitted = _fit(value, space)
    return value if fitted is None else fitted


def _probes(space: spaces.Space[Any]) -> list[Any]:
    """What a map is probed with at construction: seeded samples of ``space`` (a copy: the
    space's own random stream does not move) and, for a ``Box``, its finite corners."""
    rng_space = copy.deepcopy(space)
    rng_space.seed(0)
    out = [rng_space.sample() for _ in range(_MAP_PROBES)]
    if isinstance(space, spaces.Box):
        for corner in (space.low, space.high):
            if np.all(np.isfinite(corner)):
                out.append(np.asarray(corner, dtype=space.dtype).copy())
    return out


def _short(value: Any, limit: int = 120) -> str:
    """``repr(value)``, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
