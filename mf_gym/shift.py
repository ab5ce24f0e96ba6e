"""Any Gymnasium environment as a chain: levels that are shifted versions of one environment.

Most multi-fidelity and sim-to-real setups start from an existing environment and a cheaper or
shifted version of it: other physics parameters, a coarser time step, added noise. `shifted_chain`
builds a [`MultiFidelityEnv`][mf_gym.MultiFidelityEnv] from a registered id and one `Shift` per
level::

    import mf_gym

    chain = mf_gym.shifted_chain(
        "CartPole-v1",
        levels=[{"length": 0.8, "force_mag": 12.0}, {}],  # a shifted cart-pole, then the real one
        costs=[1, 100],
    )

Each level is ``gym.make(env_id)`` with its shift applied (`ShiftedLevel`). So that switching
carries the simulator state across levels, a level must be *placeable*; `ShiftedLevel` supplies
``get_state`` / ``reset(options={"state": s})`` for the families it knows (`state_access_for`):

* classic control (CartPole, MountainCar, Acrobot, Pendulum): the ``state`` vector;
* MuJoCo: ``qpos`` followed by ``qvel``, placed with ``set_state``;
* Box2D's LunarLander: the lander's and the legs' poses and velocities, the legs' ground
  contacts, the wind phase and the terrain (`LunarLanderState`).

For any other environment pass ``state_access=`` (a `StateAccess`), or ``placeable=False`` to accept
that a switch resets the new level instead of carrying the state (and a clear error otherwise).

A level may observe less than the environment does: ``Shift(observe=m)`` gives it the observation
``m.down(obs)`` in the space ``m.down_space(...)`` (a [`SubsetMap`][mf_gym.spaces.SubsetMap]: some
components; a [`CellIndexMap`][mf_gym.spaces.CellIndexMap]: a coarser quantisation, the cell), and
`shifted_chain` joins the levels with observation maps through the environment's own observation
(``m.up``), so the chain observes the top's space at every level.
"""

from __future__ import annotations

import itertools
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, SupportsFloat, runtime_checkable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from mf_gym.core import ChainError, MultiFidelityEnv
from mf_gym.spaces import ObservationMap

__all__ = [
    "ClassicControlState",
    "LunarLanderState",
    "MujocoState",
    "Shift",
    "ShiftedLevel",
    "StateAccess",
    "ThroughEnvObservation",
    "shifted_chain",
    "state_access_for",
]

FloatArray = NDArray[np.float64]

#: MuJoCo shifts by name: what each changes in ``env.unwrapped.model``.
MUJOCO_PARAMS = {
    "gravity": "the gravity vector (a float sets its z component, e.g. -9.81)",
    "friction": "a factor on every geom's sliding friction",
    "mass": "a factor on every body's mass",
    "timestep": "the integrator's time step (model.opt.timestep)",
    "frame_skip": "physics steps per action (env.unwrapped.frame_skip)",
}


@runtime_checkable
class StateAccess(Protocol):
    """How to read and place the simulator state of one family of environments."""

    def get(self, env: gym.Env) -> FloatArray:
        """The simulator state of ``env.unwrapped``, a flat float array."""

    def set(self, env: gym.Env, state: FloatArray) -> Any:
        """Put ``env.unwrapped`` (just reset) in ``state``; return the observation there."""


class ClassicControlState:
    """Gymnasium's classic-control environments: the ``state`` vector (CartPole's
    ``(x, ẋ, θ, θ̇)``, Pendulum's ``(θ, θ̇)``, ...); the observation is rebuilt from it."""

    def get(self, env: gym.Env) -> FloatArray:
        return np.asarray(env.unwrapped.state, dtype=np.float64).copy()  # type: ignore[attr-defined]

    def set(self, env: gym.Env, state: FloatArray) -> Any:
        u: Any = env.unwrapped
        old = np.asarray(u.state)
        state = np.asarray(state, dtype=np.float64).reshape(old.shape)
        u.state = state.astype(old.dtype)
        for name in ("_get_obs", "_get_ob"):  # Pendulum, Acrobot: features of the state
            if callable(getattr(u, name, None)):
                return getattr(u, name)()
        return np.asarray(u.state, dtype=env.observation_space.dtype)


class MujocoState:
    """MuJoCo environments: ``qpos`` then ``qvel``, placed with ``set_state``."""

    def get(self, env: gym.Env) -> FloatArray:
        u: Any = env.unwrapped
        return np.concatenate([u.data.qpos, u.data.qvel]).astype(np.float64)

    def set(self, env: gym.Env, state: FloatArray) -> Any:
        u: Any = env.unwrapped
        nq = u.model.nq
        state = np.asarray(state, dtype=np.float64).reshape(-1)
        u.set_state(state[:nq], state[nq:])
        return u._get_obs()


class LunarLanderState:
    """Box2D's LunarLander (discrete or ``continuous=True``): everything its future depends on,
    33 numbers.

    ``[0:6]`` the lander body ``(x, y, angle, vx, vy, ω)`` in world units; ``[6:12]`` and
    ``[12:18]`` the left and right leg bodies, the same six each; ``[18:20]`` the legs' ground
    contacts (0 or 1); ``[20:22]`` the wind and torque phases (``wind_idx``, ``torque_idx``; 0
    without wind); ``[22:33]`` the terrain: the heights of its 11 chunk points, left to right.

    *Setting* a state means: the level's terrain is rebuilt from those heights (LunarLander
    draws a new terrain at every reset, so a state that crossed from another level keeps the
    ground it was flying over), and the three bodies are moved there with those velocities.
    The reward's shaping term is recomputed for the placed state, so the first step after
    placing is rewarded for its own progress only. Not part of the state: the exhaust particles
    (drawing only), the random engine dispersion (drawn from the level's ``np_random`` at every
    step) and the leg joints' warm-start impulses inside Box2D (not exposed): a placed lander
    then flies as the original to Box2D's float32 precision, its legs within about 1 cm.
    """

    CHUNKS = 11
    SIZE = 22 + CHUNKS

    @staticmethod
    def _bodies(u: Any) -> list[Any]:
        return [u.lander, *u.legs]

    def get(self, env: gym.Env) -> FloatArray:
        u: Any = env.unwrapped
        if u.lander is None:
            raise ValueError("LunarLander has no state before its first reset")
        parts: list[float] = []
        for body in self._bodies(u):
            parts += [body.position[0], body.position[1], body.angle]
            parts += [body.linearVelocity[0], body.linearVelocity[1], body.angularVelocity]
        parts += [float(leg.ground_contact) for leg in u.legs]
        parts += [float(getattr(u, "wind_idx", 0)), float(getattr(u, "torque_idx", 0))]
        parts += [p[0][1] for p in u.sky_polys] + [u.sky_polys[-1][1][1]]
        return np.asarray(parts, dtype=np.float64)

    def set(self, env: gym.Env, state: FloatArray) -> Any:
        from gymnasium.envs.box2d import lunar_lander as ll

        u: Any = env.unwrapped
        state = np.asarray(state, dtype=np.float64).reshape(-1)
        if state.size != self.SIZE:
            raise ValueError(f"a LunarLander state has {self.SIZE} entries, got {state.size}")
        width, height = ll.VIEWPORT_W / ll.SCALE, ll.VIEWPORT_H / ll.SCALE
        # the terrain, as LunarLander.reset builds it, from the state's chunk heights
        u.world.DestroyBody(u.moon)
        u.moon = u.world.CreateStaticBody(shapes=ll.edgeShape(vertices=[(0, 0), (width, 0)]))
        u.moon.color1 = u.moon.color2 = (0.0, 0.0, 0.0)
        xs = [width / (self.CHUNKS - 1) * i for i in range(self.CHUNKS)]
        ys = [float(y) for y in state[22:]]
        u.sky_polys = []
        for i in range(self.CHUNKS - 1):
            p1, p2 = (xs[i], ys[i]), (xs[i + 1], ys[i + 1])
            u.moon.CreateEdgeFixture(vertices=[p1, p2], density=0, friction=0.1)
            u.sky_polys.append([p1, p2, (p2[0], height), (p1[0], height)])
        for k, body in enumerate(self._bodies(u)):
            x, y, angle, vx, vy, w = (float(v) for v in state[6 * k : 6 * k + 6])
            body.position = (x, y)
            body.angle = angle
            body.linearVelocity = (vx, vy)
            body.angularVelocity = w
            body.awake = True
        for leg, contact in zip(u.legs, state[18:20], strict=True):
            leg.ground_contact = bool(contact > 0.5)
        if u.enable_wind:
            u.wind_idx, u.torque_idx = int(state[20]), int(state[21])
        u.game_over = False
        obs = self._observation(u, ll)
        u.prev_shaping = (
            -100 * np.hypot(obs[0], obs[1])
            - 100 * np.hypot(obs[2], obs[3])
            - 100 * abs(obs[4])
            + 10 * obs[6]
            + 10 * obs[7]
        )
        return obs

    @staticmethod
    def _observation(u: Any, ll: Any) -> NDArray[np.float32]:
        """LunarLander's observation of its bodies (as its ``step`` computes it)."""
        pos, vel = u.lander.position, u.lander.linearVelocity
        half_w, half_h = ll.VIEWPORT_W / ll.SCALE / 2, ll.VIEWPORT_H / ll.SCALE / 2
        return np.array(
            [
                (pos.x - half_w) / half_w,
                (pos.y - (u.helipad_y + ll.LEG_DOWN / ll.SCALE)) / half_h,
                vel.x * half_w / ll.FPS,
                vel.y * half_h / ll.FPS,
                u.lander.angle,
                20.0 * u.lander.angularVelocity / ll.FPS,
                1.0 if u.legs[0].ground_contact else 0.0,
                1.0 if u.legs[1].ground_contact else 0.0,
            ],
            dtype=np.float32,
        )


def _is_lunar_lander(env: gym.Env) -> bool:
    u = env.unwrapped
    return type(u).__name__ == "LunarLander" and type(u).__module__.startswith(
        "gymnasium.envs.box2d"
    )


def _is_mujoco(env: gym.Env) -> bool:
    try:
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
    except Exception:  # mujoco not installed: no env can be one
        return False
    return isinstance(env.unwrapped, MujocoEnv)


def _is_classic_control(env: gym.Env) -> bool:
    return type(env.unwrapped).__module__.startswith("gymnasium.envs.classic_control")


def state_access_for(env: gym.Env) -> StateAccess | None:
    """The `StateAccess` of ``env``'s family, or ``None`` for a family this module does not know."""
    if _is_mujoco(env):
        return MujocoState()
    if _is_classic_control(env):
        return ClassicControlState()
    if _is_lunar_lander(env):
        return LunarLanderState()
    return None


@dataclass(frozen=True)
class Shift:
    """How one level differs from the environment it is made from.

    Attributes:
        params: Physics parameters. Classic control: attributes of ``env.unwrapped`` (CartPole's
            ``length``, ``masspole``, ``force_mag``, ``gravity``, ``tau``; Pendulum's ``g``,
            ``m``, ``l``, ``dt``; MountainCar's ``force``, ``gravity``; Acrobot's
            ``LINK_LENGTH_1``, ``LINK_MASS_2``, ...; CartPole's derived masses follow).
            MuJoCo: ``gravity``, ``friction`` (factor), ``mass`` (factor), ``timestep``,
            ``frame_skip`` (see `MUJOCO_PARAMS`).
        frame_skip: Repeat each action this many times, summing the rewards (a coarser control
            step), stopping early at the end of an episode.
        obs_noise: Standard deviation of Gaussian noise added to each observation (clipped to
            the observation space).
        transition_noise: Standard deviation of Gaussian noise added to the simulator state
            after each step (needs a placeable level).
        make_kwargs: Keyword arguments of ``gym.make`` for this level.
        modify: ``modify(env.unwrapped)``, called once after the parameters, for anything else.
        observe: What the level observes of the environment's observation, an
            [`ObservationMap`][mf_gym.spaces.ObservationMap] with ``down_space``: the level's
            observation is ``observe.down(obs)`` (after ``obs_noise``), in
            ``observe.down_space(env.observation_space)``, and ``observe.up`` maps it back
            (`shifted_chain` builds the chain's observation maps from it). ``None``: the
            environment's observation.
    """

    params: Mapping[str, Any] = field(default_factory=dict)
    frame_skip: int = 1
    obs_noise: float = 0.0
    transition_noise: float = 0.0
    make_kwargs: Mapping[str, Any] = field(default_factory=dict)
    modify: Callable[[Any], None] | None = None
    observe: ObservationMap | None = None

    def __post_init__(self) -> None:
        if (
            not isinstance(self.frame_skip, int | np.integer)
            or isinstance(self.frame_skip, bool | np.bool_)
            or self.frame_skip < 1
        ):
            raise ChainError(f"frame_skip must be a whole number >= 1, got {self.frame_skip!r}")
        for name in ("obs_noise", "transition_noise"):
            value = getattr(self, name)
            if not _is_number(value) or not np.isfinite(value) or value < 0:
                raise ChainError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("params", "make_kwargs"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise ChainError(f"{name} must be a dict, got {type(value).__name__} {value!r}")
            bad = [k for k in value if not isinstance(k, str)]
            if bad:
                raise ChainError(f"{name} must have string keys (names), got {bad[0]!r}")
        if self.modify is not None and not callable(self.modify):
            raise TypeError(f"modify must be callable, got {type(self.modify).__name__}")
        if self.observe is not None and not all(
            callable(getattr(self.observe, name, None)) for name in ("down", "up", "down_space")
        ):
            raise ChainError(
                "observe must be an observation map with down(), up() and down_space() (a "
                f"SubsetMap, a CellIndexMap), got {type(self.observe).__name__}"
            )

    @classmethod
    def of(cls, spec: Shift | Mapping[str, Any]) -> Shift:
        """A `Shift` from itself or from a dict: ``Shift``'s field names are its fields, any
        other key is a physics parameter (``{"length": 0.8, "frame_skip": 2}``).

        Raises:
            TypeError: For anything else.
            ChainError: For a field of the wrong type or value (see the class), named.
        """
        if isinstance(spec, Shift):
            return spec
        if not isinstance(spec, Mapping):
            raise TypeError(f"a level is a Shift or a dict, got {type(spec).__name__}")
        fields = {
            "params",
            "frame_skip",
            "obs_noise",
            "transition_noise",
            "make_kwargs",
            "modify",
            "observe",
        }
        own = {k: v for k, v in spec.items() if k in fields}
        if not isinstance(own.get("params", {}), Mapping):
            raise ChainError(f"params must be a dict, got {type(own['params']).__name__}")
        params = {
            **dict(own.pop("params", {})),
            **{k: v for k, v in spec.items() if k not in fields},
        }
        return cls(params=params, **own)


def _is_number(value: Any) -> bool:
    """A real number (Python or numpy), not a bool or a string."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _number_param(name: str, key: str, value: Any, *, positive: bool = False) -> float:
    """A physics parameter as a finite float (``> 0`` with ``positive``), or a `ChainError`
    naming the level and the parameter."""
    if not _is_number(value) or not np.isfinite(float(value)) or (positive and value <= 0):
        what = "a finite number > 0" if positive else "a finite number"
        raise ChainError(
            f"{name}: parameter {key!r} must be {what}, got {type(value).__name__} {value!r}"
        )
    return float(value)


def _numeric_attributes(obj: Any) -> list[str]:
    names = set(vars(obj)) | {n for n in vars(type(obj)) if n.isupper()}
    return sorted(
        n
        for n in names
        if not n.startswith("_")
        and isinstance(getattr(obj, n, None), int | float | np.floating)
        and not isinstance(getattr(obj, n), bool)
        and not n.startswith("screen")
    )


def _apply_params(env: gym.Env, params: Mapping[str, Any], name: str) -> None:
    u: Any = env.unwrapped
    if _is_mujoco(env):
        for key, value in params.items():
            if key == "gravity":
                parts = list(value) if isinstance(value, Sequence | np.ndarray) else [value]
                if isinstance(value, str) or len(parts) not in (1, 3):
                    raise ChainError(
                        f"{name}: parameter 'gravity' must be a number (its z component) or "
                        f"three numbers, got {value!r}"
                    )
                g = np.asarray([_number_param(name, "gravity", v) for v in parts])
                if g.size == 1:
                    u.model.opt.gravity[2] = float(g[0])
                else:
                    u.model.opt.gravity[:] = g
            elif key == "friction":
                u.model.geom_friction[:, 0] *= _number_param(name, key, value)
            elif key == "mass":
                u.model.body_mass[:] *= _number_param(name, key, value, positive=True)
            elif key == "timestep":
                u.model.opt.timestep = _number_param(name, key, value, positive=True)
            elif key == "frame_skip":
                if not (_is_number(value) and float(value) >= 1 and float(value).is_integer()):
                    raise ChainError(
                        f"{name}: parameter 'frame_skip' must be a whole number >= 1, got {value!r}"
                    )
                u.frame_skip = int(value)
            else:
                known = ", ".join(f"{k} ({v})" for k, v in MUJOCO_PARAMS.items())
                raise ChainError(f"{name}: unknown MuJoCo parameter {key!r}; known: {known}")
        return
    for key, value in params.items():
        if not hasattr(u, key):
            known = ", ".join(_numeric_attributes(u)) or "none"
            raise ChainError(
                f"{name}: {type(u).__name__} has no parameter {key!r}; its numeric attributes: "
                f"{known} (use modify= for anything else)"
            )
        current = getattr(u, key)
        if _is_number(current):  # a number stays a number: "0.8" would fail deep in the physics
            number = _number_param(name, key, value)
            value = int(number) if isinstance(current, int) and number.is_integer() else number
        setattr(u, key, value)
    if type(u).__name__ == "CartPoleEnv":  # quantities CartPole derives once in __init__
        u.total_mass = u.masspole + u.masscart
        u.polemass_length = u.masspole * u.length


class ShiftedLevel(gym.Env[Any, Any]):
    """One level: ``gym.make(env_id)`` (kept as ``self.env``) with a `Shift` applied.

    Placeable (``get_state``, ``reset(options={"state": s})``) when ``state_access`` is given
    or known for the family; [`MultiFidelityEnv`][mf_gym.MultiFidelityEnv] recognises that.
    An environment of its own, not a ``gym.Wrapper``: Gymnasium recreates wrappers from the
    spec of what they wrap, and a level is defined by its shift, not by that spec.

    **One time limit for the whole chain.** The environment's own ``TimeLimit`` (its spec's
    ``max_episode_steps``, or ``make_kwargs["max_episode_steps"]``) would restart at every
    switch, because a switch resets the target level into the carried state: a learner that
    switches often would never finish an episode. The level therefore makes the environment
    without that wrapper and counts the episode's steps itself (``elapsed_steps``, the chain's
    decisions, whatever the level's ``frame_skip``), truncating at ``max_episode_steps``; the
    count is the last entry of ``get_state()`` and crosses to the next level with the rest of
    the state, so an episode lasts ``max_episode_steps`` steps over all the levels it visits.
    A state placed without that entry (the simulator's state alone) starts the count at 0.

    Args:
        env_id: A registered Gymnasium id.
        shift: The level's `Shift` (or a dict, see `Shift.of`).
        state_access: How to read and place the state (default: `state_access_for` the env).
        name: Used in error messages (default ``env_id``).

    Raises:
        ChainError: For an ``env_id`` that is not a string, an unknown physics parameter (the
            message lists the known ones), a parameter that is a number in the environment
            given something else (``{"length": "0.8"}``) or NaN, ``obs_noise`` on an observation
            space that is not a ``Box`` (noise on a discrete observation is not an observation
            of it), ``transition_noise`` on a level that cannot be placed, or a
            ``state_access`` without ``get`` and ``set``.
    """

    def __init__(
        self,
        env_id: str,
        shift: Shift | Mapping[str, Any] | None = None,
        state_access: StateAccess | None = None,
        name: str | None = None,
    ) -> None:
        if not isinstance(env_id, str):
            raise ChainError(
                f"env_id must be a registered Gymnasium id (a string), got "
                f"{type(env_id).__name__} {env_id!r}"
            )
        if state_access is not None and not isinstance(state_access, StateAccess):
            raise ChainError(
                "state_access must have get(env) -> array and set(env, state) -> obs, got "
                f"{type(state_access).__name__}"
            )
        self.shift = Shift.of(shift if shift is not None else {})
        make_kwargs = dict(self.shift.make_kwargs)
        limit = make_kwargs.pop("max_episode_steps", None)
        if limit is None:
            limit = gym.spec(env_id).max_episode_steps
        if limit is not None and (not isinstance(limit, int | np.integer) or limit < 1):
            raise ValueError(f"max_episode_steps must be a whole number >= 1, got {limit!r}")
        #: The episode's step limit over every level of the chain (``None``: none).
        self.max_episode_steps: int | None = None if limit is None else int(limit)
        #: Steps of the current episode, carried across switches in the state.
        self.elapsed_steps = 0
        # the level counts the limit itself (see above): no TimeLimit that a switch would reset
        env = gym.make(env_id, max_episode_steps=-1, **make_kwargs)
        self.env = env
        self.action_space = env.action_space
        self.observation_space = env.observation_space
        if self.shift.observe is not None:
            self.observation_space = self.shift.observe.down_space(env.observation_space)  # type: ignore[attr-defined]
        self.metadata = dict(env.metadata)
        self.render_mode = env.render_mode
        self.name = name or env_id
        if self.shift.obs_noise and not isinstance(env.observation_space, spaces.Box):
            env.close()
            raise ChainError(
                f"{self.name}: obs_noise needs a Box observation space, this level's is "
                f"{env.observation_space} (Gaussian noise on a discrete observation is not an "
                "observation of it); use transition_noise, or modify= for a noise of its own"
            )
        _apply_params(env, self.shift.params, self.name)
        if self.shift.modify is not None:
            self.shift.modify(env.unwrapped)
        self.access = state_access if state_access is not None else state_access_for(env)
        if self.shift.transition_noise and self.access is None:
            raise ChainError(
                f"{self.name}: transition_noise needs a placeable level, and this family has no "
                "known state access (pass state_access=)"
            )
        self._rng = np.random.default_rng()

    @property
    def placeable(self) -> bool:
        """Whether the level can be placed in a state."""
        return self.access is not None

    def __getattr__(self, name: str) -> Any:
        # MultiFidelityEnv looks for get_state: offer it only when the level can be placed
        if name == "get_state" and self.access is not None:
            return self._get_state
        raise AttributeError(name)

    def _get_state(self) -> FloatArray:
        """The simulator state, then (with a time limit) the episode's elapsed steps."""
        assert self.access is not None
        state = self.access.get(self.env)
        if self.max_episode_steps is None:
            return state
        return np.append(state, float(self.elapsed_steps))

    def _observed(self, obs: Any) -> Any:
        """What the level observes: the environment's observation with the noise, through
        ``observe``."""
        obs = self._noisy_obs(obs)
        return obs if self.shift.observe is None else self.shift.observe.down(obs)

    def _noisy_obs(self, obs: Any) -> Any:
        """The observation with the level's noise, inside a ``Box`` observation space: some
        environments leave the bounds they declare (LunarLander's height passes 2.5 when the
        lander climbs high), and the chain refuses an observation outside its space."""
        space = self.env.observation_space
        if not self.shift.obs_noise:
            if isinstance(space, spaces.Box) and not space.contains(obs):
                return np.clip(obs, space.low, space.high).astype(space.dtype)
            return obs
        arr = np.asarray(obs, dtype=np.float64)
        arr = arr + self._rng.normal(0.0, self.shift.obs_noise, size=arr.shape)
        if isinstance(space, spaces.Box):
            arr = np.clip(arr, space.low, space.high)
        return arr.astype(space.dtype)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset; ``options["state"]`` places the level there (a placeable level only).

        Raises:
            ValueError: For a ``"state"`` of a level that cannot be placed, or of the wrong size.
        """
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = dict(options or {})
        state = options.pop("state", None)
        obs, info = self.env.reset(seed=seed, options=options or None)
        self.elapsed_steps = 0
        if state is not None:
            if self.access is None:
                raise ValueError(f"{self.name} cannot be placed in a state")
            size = self.access.get(self.env).size
            state = np.asarray(state, dtype=np.float64).reshape(-1)
            if self.max_episode_steps is not None and state.size == size + 1:
                elapsed = float(state[-1])
                if not (np.isfinite(elapsed) and elapsed >= 0 and elapsed == int(elapsed)):
                    raise ValueError(
                        f"{self.name}'s state ends with the episode's elapsed steps, a whole "
                        f"number >= 0; got {elapsed}"
                    )
                self.elapsed_steps, state = int(elapsed), state[:-1]
            if state.size != size:
                clock = " (and the elapsed steps)" if self.max_episode_steps is not None else ""
                raise ValueError(f"{self.name}'s state has {size} entries{clock}, got {state.size}")
            obs = self.access.set(self.env, state)
        return self._observed(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        total = 0.0
        for _ in range(self.shift.frame_skip):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        self.elapsed_steps += 1
        if self.max_episode_steps is not None and self.elapsed_steps >= self.max_episode_steps:
            truncated = True
        if self.shift.transition_noise and not (terminated or truncated):
            assert self.access is not None
            s = self.access.get(self.env)
            obs = self.access.set(
                self.env, s + self._rng.normal(0.0, self.shift.transition_noise, size=s.shape)
            )
        return self._observed(obs), total, terminated, truncated, info

    def render(self) -> Any:
        """The environment's own rendering."""
        return self.env.render()

    def close(self) -> None:
        self.env.close()
        super().close()

    def __repr__(self) -> str:
        return f"ShiftedLevel({self.name!r}, {self.shift})"


def shifted_chain(
    env_id: str,
    levels: Sequence[Shift | Mapping[str, Any]],
    costs: Sequence[float] | None = None,
    *,
    state_access: StateAccess | None = None,
    placeable: bool = True,
    **chain_kwargs: Any,
) -> MultiFidelityEnv:
    """A chain whose levels are ``env_id`` with one `Shift` each, lowest fidelity first.

    Args:
        env_id: A registered Gymnasium id, e.g. ``"CartPole-v1"`` or ``"HalfCheetah-v5"``.
        levels: One `Shift` (or dict, see `Shift.of`) per level; ``{}`` is the unchanged env.
        costs: Cost of a sample per level (default ``10**k``).
        state_access: How to read and place the state, for a family `state_access_for` does
            not know.
        placeable: ``False`` accepts levels that cannot be placed: a switch then resets the
            new level instead of carrying the state (the chain warns once).
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.MultiFidelityEnv]
            (``reward_range``, ``initial_fidelity``, ...).

    Returns:
        The chain, identity state maps between levels.

    Raises:
        ChainError: For fewer than two levels, ``levels`` that are not a list, a level that is
            neither a `Shift` nor a dict (named ``levels[k]``), a level that cannot be placed
            while ``placeable=True`` (naming the family and what is missing), a bad parameter
            or field (see `ShiftedLevel`), or levels whose spaces or time limits disagree.

    Example:
        >>> chain = shifted_chain("CartPole-v1", [{"length": 0.8}, {}], costs=[1, 100])
        >>> obs, _ = chain.reset(seed=0)
        >>> obs, _ = chain.set_fidelity(1)  # the state crosses to the real cart-pole
        >>> bool(np.allclose(chain.envs[0].get_state(), chain.envs[1].get_state()))
        True
    """
    if isinstance(levels, str | bytes | Mapping | Shift) or not isinstance(levels, Sequence):
        raise ChainError(
            "levels must be a list with one Shift or dict per level, got "
            f"{type(levels).__name__} {levels!r}"
        )
    if len(levels) < 2:
        raise ChainError(f"a chain needs at least two levels, got {len(levels)}")
    for k, spec in enumerate(levels):
        if not isinstance(spec, Shift | Mapping):
            raise ChainError(
                f"levels[{k}] must be a Shift or a dict of its shift, got "
                f"{type(spec).__name__} {spec!r}"
            )
    if not isinstance(placeable, bool | np.bool_):
        raise ChainError(f"placeable must be True or False, got {placeable!r}")
    envs: list[ShiftedLevel] = []
    try:
        for k, spec in enumerate(levels):
            envs.append(ShiftedLevel(env_id, spec, state_access, name=f"{env_id} level {k}"))
    except BaseException:
        for env in envs:
            env.close()
        raise
    if placeable and not envs[0].placeable:
        u = envs[0].env.unwrapped
        for env in envs:
            env.close()
        raise ChainError(
            f"cannot place {env_id} ({type(u).__module__}.{type(u).__name__}) in a state: "
            "state get/set is known for classic control (the state vector), MuJoCo (qpos, "
            "qvel) and Box2D's LunarLander (bodies and terrain); pass state_access= "
            "(get(env) -> array, set(env, state) -> obs), or "
            "placeable=False to let a switch reset the new level instead"
        )
    views = [env.shift.observe for env in envs]
    if any(v is not None for v in views):
        chain_kwargs.setdefault(
            "observation_maps",
            [
                None if lo is None and hi is None else ThroughEnvObservation(lo, hi)
                for lo, hi in itertools.pairwise(views)
            ],
        )
    return MultiFidelityEnv(envs, costs=costs, **chain_kwargs)


class ThroughEnvObservation:
    """The observation map between two shifted levels that observe the same environment
    through their ``observe`` maps (``None``: the environment's observation itself): up, the
    lower level's observation back to the environment's (``low.up``), then down into the upper
    level's (``high.down``); down the other way.

    Args:
        low: The lower level's ``Shift.observe``.
        high: The upper level's ``Shift.observe``.
    """

    def __init__(self, low: ObservationMap | None, high: ObservationMap | None) -> None:
        self.low, self.high = low, high

    def up(self, value: Any) -> Any:
        full = value if self.low is None else self.low.up(value)
        return full if self.high is None else self.high.down(full)

    def down(self, value: Any) -> Any:
        full = value if self.high is None else self.high.up(value)
        return full if self.low is None else self.low.down(full)

    def __repr__(self) -> str:
        return f"ThroughEnvObservation({self.low!r}, {self.high!r})"
