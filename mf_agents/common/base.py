"""The Stable-Baselines3 base shared by learners that choose the fidelity level themselves.

A subclass supplies four pieces: how it picks an action at a level, how uncertain a level is
about a pair (the posterior std the switching rules read), how it absorbs one transition, and the
greedy action it would take in the real world. This base runs the loop of docs/architecture.md
(One step of learn) — pick (level, action), step that level, absorb, switch — with SB3's logger,
callbacks, progress bar and save/load.
"""

from __future__ import annotations

import copy
import io
import json
import numbers
import sys
import time
import zipfile
from abc import abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import safe_mean
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from mf_agents.common.checkpoint import at_step_boundary
from mf_agents.common.protocols import SwitchingRuleLike
from mf_agents.common.switching import SwitchEvent, SwitchingRule
from mf_agents.common.validation import check_finite, check_integer, check_observation
from mf_gym import MultiFidelityEnv

__all__ = ["ArchiveError", "GreedyPolicy", "MultiFidelityAlgorithm", "OtherLearnerArchiveError"]

SelfMFA = TypeVar("SelfMFA", bound="MultiFidelityAlgorithm")


class ArchiveError(ValueError):
    """A file given to ``load`` is not an archive of this learner: missing, not a zip,
    truncated, a zip that is not an SB3 archive, or an SB3 archive of another algorithm. The
    message names the file and what is wrong."""


class OtherLearnerArchiveError(ArchiveError, TypeError):
    """An archive that another of these learners saved (the message says which: load it with
    that class's ``load``)."""


def _archive_file(path: str | Path) -> Path:
    """The file ``load(path)`` reads: ``path``, else ``path.zip`` as SB3 tries.

    Raises:
        ArchiveError: When neither exists.
    """
    p = Path(path)
    if p.is_file():
        return p
    with_zip = Path(f"{p}.zip")
    if p.suffix == "" and with_zip.is_file():
        return with_zip
    tried = f"{p} (nor {with_zip})" if p.suffix == "" else str(p)
    raise ArchiveError(f"cannot load {tried}: no such file")


def _check_archive(path: Path, cls: type[Any]) -> None:
    """Refuse a file that is not an archive ``cls.save`` wrote, naming it and what it is.

    Raises:
        ArchiveError: See the class.
    """
    name = cls.__qualname__
    if not zipfile.is_zipfile(path):
        raise ArchiveError(
            f"cannot load {path}: not a zip archive (truncated, or not written by {name}.save)"
        )
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.namelist()
            bad = archive.testzip()
            raw = archive.read("data") if "data" in members else None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ArchiveError(f"cannot load {path}: a damaged zip archive ({exc})") from exc
    if bad is not None:
        raise ArchiveError(f"cannot load {path}: its member {bad!r} is damaged (truncated?)")
    if raw is None:
        shown = ", ".join(members[:5]) + (", ..." if len(members) > 5 else "")
        raise ArchiveError(
            f"cannot load {path}: a zip archive but not a saved model (it holds "
            f"{shown or 'nothing'}, no 'data'); {name}.save writes one"
        )
    try:
        data = json.loads(raw)
    except ValueError as exc:
        raise ArchiveError(f"cannot load {path}: its 'data' is not SB3's JSON ({exc})") from exc
    saved_by = data.get("_saved_by") if isinstance(data, dict) else None
    if saved_by is None or "_learned" not in data:
        policy = data.get("policy_class", {}) if isinstance(data, dict) else {}
        module = policy.get("__module__", "") if isinstance(policy, dict) else ""
        algo = module.split(".")[1].upper() if module.startswith("stable_baselines3.") else ""
        hint = f"load it with stable_baselines3.{algo}.load" if algo else "load it with its class"
        raise ArchiveError(
            f"cannot load {path}: an SB3 archive{f' of {algo}' if algo else ''} without the "
            f"multi-fidelity learner's models, not one {name}.save wrote; {hint}"
        )
    if saved_by != name:
        raise OtherLearnerArchiveError(
            f"cannot load {path}: it was saved by {saved_by}, not {name}: load it with "
            f"{saved_by}.load"
        )


class GreedyPolicy:
    """The policy of a GP or tabular learner: greedy on its top-level Q estimate.

    Holds no parameters of its own; it asks the learner, so it is always current. It has SB3's
    ``BasePolicy.predict`` signature.
    """

    def __init__(self, model: MultiFidelityAlgorithm) -> None:
        self.model = model

    def predict(
        self,
        observation: Any,
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[Any], tuple[NDArray[Any], ...] | None]:
        obs_space = self.model.observation_space
        obs = np.asarray(observation)
        shape = () if obs_space is None or obs_space.shape is None else tuple(obs_space.shape)
        single = obs.shape == shape
        if not single and obs.shape[1:] != shape:
            raise ValueError(
                f"predict takes one observation of shape {shape} or a batch of shape "
                f"(k, {', '.join(map(str, shape))}), got shape {obs.shape}"
            )
        check_observation("the observation given to predict", obs)
        batch = obs[None] if single else obs
        actions = np.asarray(
            [self.model._greedy_action(o, deterministic=deterministic) for o in batch]
        )
        return (actions[0] if single else actions), state


class MultiFidelityAlgorithm(BaseAlgorithm):
    """Base for learners that act in a [`MultiFidelityEnv`][mf_gym.MultiFidelityEnv] and pick the
    level.

    Args:
        env: The chain: a ``MultiFidelityEnv``, possibly inside Gymnasium wrappers (as
            ``gymnasium.make`` returns it), or its registered id.
        sigma_th: σ_th of the switching rules.
        sigma_sum_th: σ_th^sum of the switching rules.
        window: L of the switching rules.
        gamma: Discount γ.
        top_only: Learn in the top level only (the single-fidelity baselines).
        cost_aware: Make the up rule weigh the chain's costs per sample (``env.unwrapped.costs``):
            going up from ``i`` needs the window's std sum at most ``sigma_sum_th · (c_i /
            c_{i+1})^cost_exponent`` (see [`SwitchingRule`][mf_agents.common.SwitchingRule]).
        cost_exponent: κ of the cost-aware rule (0: the paper's rule).
        switching_rule: A switching rule object (anything with the methods of
            [`SwitchingRuleLike`][mf_agents.common.protocols.SwitchingRuleLike]) used instead of
            the one built from ``sigma_th``, ``sigma_sum_th`` and ``window``; the learner works
            on a copy, so one object can serve several learners.
        stats_window_size: Episodes averaged in ``rollout/ep_rew_mean``.
        tensorboard_log: Folder for tensorboard logs (SB3's).
        verbose: 0 silent, 1 info.
        seed: Seeds the learner and the chain.
        device: Accepted for SB3 compatibility (the GP engine works in float64 on the CPU).
        _init_setup_model: Build the models now (``load`` passes ``False``).

    **Counting samples.** The chain is the only counter: ``samples_per_fidelity`` and
    ``num_timesteps`` are read from it (``num_timesteps == chain.total_samples``). A new learner
    starts the chain's counts from zero; ``save`` stores them and ``load(path, env=chain)`` puts
    them back into the chain, ``set_env`` carries them to the new chain. ``learn(n)`` always
    takes ``n`` more samples: unlike SB3, ``reset_num_timesteps=True`` does not forget the samples
    already taken (a real sample is a real sample); it starts a new episode, a new tensorboard
    run and a new exploration schedule.

    Raises:
        TypeError: When ``env`` is not one chain (a vector env, another object) or
            ``tensorboard_log`` is not a folder name.
        ValueError: On a non-finite or negative threshold, a window that is not a whole number
            ≥ 1, ``gamma`` outside ``[0, 1)``, ``top_only`` / ``cost_aware`` not a bool,
            ``stats_window_size`` / ``verbose`` / ``seed`` not a whole number in range, or a
            chain in agent-switching mode.
    """

    policy_aliases: ClassVar[dict[str, type[Any]]] = {"GreedyPolicy": GreedyPolicy}
    #: The action spaces the learner acts in (SB3 refuses a chain with any other); a subclass
    #: that acts in a ``Box`` as well names it here.
    action_spaces: ClassVar[tuple[type[spaces.Space[Any]], ...]] = (spaces.Discrete,)

    def __init__(
        self,
        env: gym.Env | str | None,
        *,
        sigma_th: float,
        sigma_sum_th: float,
        window: int,
        gamma: float = 0.95,
        top_only: bool = False,
        cost_aware: bool = False,
        cost_exponent: float = 0.5,
        switching_rule: SwitchingRuleLike | None = None,
        policy: str | type[Any] = "GreedyPolicy",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        self._check_env_argument(env)
        if isinstance(env, gym.Env):
            self._check_chain(env)
        stats_window_size = check_integer("stats_window_size", stats_window_size, minimum=1)
        verbose = check_integer("verbose", verbose, minimum=0)
        for flag, value in (("top_only", top_only), ("cost_aware", cost_aware)):
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"{flag} must be True or False, got {value!r}")
        if tensorboard_log is not None and not isinstance(tensorboard_log, str | Path):
            raise TypeError(
                f"tensorboard_log must be a folder (a str or Path) or None, got {tensorboard_log!r}"
            )
        if seed is not None:
            seed = check_integer("seed", seed, minimum=0)
        if switching_rule is not None and not isinstance(switching_rule, SwitchingRuleLike):
            raise TypeError(
                f"switching_rule must have before_action, after_action, record, arrive and "
                f"history (see SwitchingRuleLike), got {type(switching_rule).__name__}"
            )
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=0.0,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=False,
            monitor_wrapper=True,
            seed=seed,
            supported_action_spaces=self.action_spaces,
        )
        if self.env is not None:
            self._check_chain(self.gym_env)
        self.gamma = check_finite("gamma", gamma, minimum=0.0)
        if self.gamma >= 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {gamma}")
        self.sigma_th = check_finite("sigma_th", sigma_th, minimum=0.0)
        self.sigma_sum_th = check_finite("sigma_sum_th", sigma_sum_th, minimum=0.0)
        self.window = check_integer("window", window, minimum=1)
        self.top_only = bool(top_only)
        self.n_fidelities = self.chain.n_fidelities if self.env is not None else 0
        self.cost_aware = bool(cost_aware)
        self.cost_exponent = check_finite("cost_exponent", cost_exponent, minimum=0.0)
        self.level_costs = (
            np.asarray(self.chain.costs, dtype=np.float64).copy() if self.env is not None else None
        )
        self.switching_rule = switching_rule
        self._make_switching()  # validates
        self.switch_history: list[SwitchEvent] = []
        self._obs: Any = None
        self._learned: dict[str, Any] | None = None
        # the chain's counts as saved with the learner (None: a new learner)
        self._saved_accounting: dict[str, list[float]] | None = None
        if _init_setup_model:
            self._setup_model()

    def _beta_array(self, beta: float | Sequence[float]) -> NDArray[np.float64]:
        """β_i per level from one float or one entry per level (``beta[0]`` is unused).

        Raises:
            ValueError: On the wrong length, a negative or a non-finite entry.
        """
        d = self.n_fidelities
        entries = beta if isinstance(beta, Sequence | np.ndarray) else [beta]
        if isinstance(beta, str | bytes) or not all(
            isinstance(b, numbers.Real) and not isinstance(b, bool) for b in entries
        ):
            raise ValueError(f"beta must be a number or one number per level ({d}), got {beta!r}")
        arr = np.atleast_1d(np.asarray(beta, dtype=np.float64))
        if arr.size == 1 and np.ndim(beta) == 0:
            arr = np.full(d, float(arr[0]))
        if arr.shape != (d,):
            raise ValueError(f"beta needs one entry per level ({d}), got {len(arr)}")
        if np.any(arr < 0) or not np.all(np.isfinite(arr)):
            raise ValueError(f"beta must be finite and >= 0, got {arr.tolist()}")
        return arr

    # ------------------------------------------------------------------ the chain
    @staticmethod
    def _check_env_argument(env: Any) -> None:
        """Refuse what is not one chain (a vector env, anything but an env or an id) with our
        message, before SB3's (which asks for OpenAI Gym)."""
        one = "multi-fidelity learners act in exactly one chain"
        if isinstance(env, gym.vector.VectorEnv):
            raise TypeError(
                f"env is a Gymnasium vector env of {env.num_envs} copies: {one}; pass "
                "gym.make(chain_id), not gym.make_vec"
            )
        if isinstance(env, VecEnv):
            if not isinstance(env, DummyVecEnv) or env.num_envs != 1:
                raise TypeError(
                    f"env is an SB3 {type(env).__name__} of {env.num_envs} envs: {one}; pass "
                    "gym.make(chain_id)"
                )
            MultiFidelityAlgorithm._check_chain(env.envs[0])
            return
        if env is not None and not isinstance(env, gym.Env | str):
            raise TypeError(
                "env must be a chain (gym.make(chain_id), a MultiFidelityEnv) or its registered "
                f"id, got {type(env).__name__}"
            )

    @staticmethod
    def _check_chain(env: gym.Env) -> None:
        chain = env.unwrapped
        if not isinstance(chain, MultiFidelityEnv):
            raise TypeError(
                f"{type(chain).__name__} is not a MultiFidelityEnv: multi-fidelity "
                "learners need a chain (for one simulator, wrap it with Direct)"
            )
        if env.action_space != chain.action_space or (
            env.observation_space != chain.observation_space
        ):
            raise ValueError(
                "these learners switch levels themselves: give them the chain without agent "
                f"switching (no AgentSwitchingWrapper); the env's actions are {env.action_space}, "
                f"the chain's {chain.action_space}"
            )

    @staticmethod
    def _chain_of(env: Any) -> MultiFidelityEnv:
        """The chain under a gymnasium env or a one-env ``DummyVecEnv``."""
        if isinstance(env, VecEnv):
            if not isinstance(env, DummyVecEnv) or env.num_envs != 1:
                raise TypeError("multi-fidelity learners act in exactly one chain, not a VecEnv")
            env = env.envs[0]
        MultiFidelityAlgorithm._check_chain(env)
        chain = env.unwrapped
        assert isinstance(chain, MultiFidelityEnv)
        return chain

    def _check_levels(self, chain: MultiFidelityEnv) -> None:
        if self.n_fidelities and chain.n_fidelities != self.n_fidelities:
            raise ValueError(
                f"{type(self).__name__} was built for a chain of {self.n_fidelities} levels, "
                f"this chain ({chain!r}) has {chain.n_fidelities}: build a new learner for it"
            )

    @property
    def gym_env(self) -> gym.Env:
        """The chain as one ``gymnasium.Env`` (with its wrappers: time limit, monitor)."""
        if not isinstance(self.env, DummyVecEnv) or self.env.num_envs != 1:
            raise TypeError("multi-fidelity learners act in exactly one chain, not a VecEnv")
        return self.env.envs[0]

    @property
    def chain(self) -> MultiFidelityEnv:
        """The [`MultiFidelityEnv`][mf_gym.MultiFidelityEnv] under the wrappers (checked when
        the env was given: constructor, ``set_env``)."""
        chain = self.gym_env.unwrapped
        assert isinstance(chain, MultiFidelityEnv)
        return chain

    def set_env(self, env: Any, force_reset: bool = True) -> None:
        """Act in another chain from now on; it takes over the learner's sample counts.

        Raises:
            ValueError: When the new chain has another number of levels (or agent switching).
            TypeError: When ``env`` is not a chain.
        """
        self._check_levels(self._chain_of(env))
        counts = self.accounting()
        super().set_env(env, force_reset=force_reset)
        self.chain.restore_accounting(counts)
        self._obs = None

    # ------------------------------------------------------------------ counting
    @property
    def samples_per_fidelity(self) -> NDArray[np.int64]:
        """Samples taken per level, read from the chain (the archive's when loaded without)."""
        if self.env is not None:
            return self.chain.samples_per_fidelity.copy()
        saved = self._saved_accounting
        counts = [] if saved is None else saved["samples_per_fidelity"]
        return np.asarray(counts, dtype=np.int64)

    def accounting(self) -> dict[str, list[float]]:
        """The chain's sample and cost counts (what ``save`` stores), per level."""
        if self.env is not None:
            return self.chain.accounting()
        if self._saved_accounting is not None:
            return self._saved_accounting
        d = self.n_fidelities
        return {"samples_per_fidelity": [0] * d, "cost_per_fidelity": [0.0] * d}

    @property
    def top(self) -> int:
        """Index of the top level (the real world)."""
        return self.n_fidelities - 1

    # ------------------------------------------------------------------ what subclasses supply
    @abstractmethod
    def _build_models(self) -> None:
        """Create empty per-level models (called by ``_setup_model``)."""

    @abstractmethod
    def _select_action(self, obs: Any, level: int) -> int:
        """The action to take at ``level`` (exploration included)."""

    @abstractmethod
    def _uncertainty(self, obs: Any, action: int, level: int) -> float:
        """Posterior std of ``level``'s model at (obs, action), as the switching rules read it."""

    def _window_std(self, obs: Any, action: int, level: int, std_here: float) -> float:
        """What the up rule's window records for the chosen pair, before its sample is
        absorbed: its std (the paper's rule); a learner may count a pair it is still unsure
        how to act at as unknown (``inf``), e.g. GPQ-MFRL's ``up_when_settled``."""
        return std_here

    @abstractmethod
    def _absorb(
        self, level: int, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool
    ) -> None:
        """Add one transition to ``level``'s data and update its model (and planner)."""

    @abstractmethod
    def _greedy_action(self, obs: Any, deterministic: bool = True) -> int:
        """The action the learner would take in the top level."""

    @abstractmethod
    def value(self, obs: Any, level: int | None = None) -> float:
        """The learner's ``V(s)`` at a level (default the top)."""

    @abstractmethod
    def level_stats(self, probe_obs: Any = None) -> dict[str, list[float]]:
        """What the value-change experiment plots, one entry per level in ``levels``.

        Returns:
            ``{"sum_v": [...], "mean_std": [...]}``: the sum of ``V`` and the mean posterior std
            over the learner's states (model-based: every planner cell; model-free: the
            ``probe_obs``, shape ``(k, obs_dim)``, which they require).
        """

    @property
    @abstractmethod
    def levels(self) -> list[int]:
        """The levels holding a model (only the top for the single-level baselines)."""

    def _train_stats(self) -> dict[str, float]:
        """Numbers for the logger's ``train/`` section (what the models hold)."""
        return {}

    @abstractmethod
    def _learned_state(self) -> dict[str, Any]:
        """Everything learned, as plain arrays (data, hyperparameters), for ``save``."""

    @abstractmethod
    def _restore_learned(self, state: dict[str, Any]) -> None:
        """Rebuild the models from `_learned_state` (caches recomputed)."""

    # ------------------------------------------------------------------ SB3 plumbing
    def _setup_model(self) -> None:
        saved_by = self.__dict__.pop("_saved_by", None)
        if saved_by is not None and saved_by != type(self).__qualname__:
            raise TypeError(
                f"this archive was saved by {saved_by}, not {type(self).__qualname__}: load it "
                f"with {saved_by}.load"
            )
        if self.env is not None:
            self._check_levels(self.chain)
            if self._saved_accounting is None:
                self.chain.reset_accounting()  # a new learner counts its own samples
            else:
                self.chain.restore_accounting(self._saved_accounting)
                self._saved_accounting = None
            self.num_timesteps = self.chain.total_samples
        self._rng = np.random.default_rng(self.seed)
        self.set_random_seed(self.seed)
        self.policy = GreedyPolicy(self)  # type: ignore[assignment]
        self._switching = self._make_switching()
        self._build_models()
        if self._learned is not None:
            self._restore_learned(self._learned)
            self._switching.history = list(self.switch_history)
            self._learned = None

    def _make_switching(self) -> SwitchingRuleLike:
        if self.switching_rule is not None:
            return copy.deepcopy(self.switching_rule)
        costs = self.level_costs if self.cost_aware and self.n_fidelities else None
        return SwitchingRule(
            max(self.n_fidelities, 1),
            self.sigma_th,
            self.sigma_sum_th,
            self.window,
            costs=costs,
            cost_exponent=self.cost_exponent,
        )

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "_rng",
            "_switching",
            "_obs",
            "_resume_schedule",
            *self._live(),
        ]

    def _live(self) -> list[str]:
        """Attributes holding live models (caches); saved through `_learned_state`."""
        return []

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return [], []

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """Save the learner; the models go in as data and hyperparameters, not caches."""
        self._learned = self._learned_state()
        self._saved_accounting = self.accounting()
        self._saved_by = type(self).__qualname__
        try:
            super().save(path, exclude=exclude, include=include)
        finally:
            self._learned = None
            del self._saved_by
            if self.env is not None:
                self._saved_accounting = None

    @classmethod
    def load(
        cls: type[SelfMFA],
        path: Any,
        env: Any = None,
        device: Any = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfMFA:
        """Load a learner that ``save`` wrote (SB3's ``load``, the file checked first).

        **Load archives from a trusted source only**: an SB3 archive holds cloudpickled
        objects (the spaces, the policy class), and reading it runs what they say, as with any
        pickle. The checks below tell a wrong file from a right one; they are no protection
        against a file crafted to do harm.

        Args:
            path: The archive (``path.zip`` is tried when ``path`` has no suffix), or a file
                object.
            env: The chain to act in (its counts are set to the archive's).
            **kwargs: As SB3's ``BaseAlgorithm.load``.

        Raises:
            ArchiveError: Naming the file, when it is missing, not a zip, truncated or damaged,
                a zip that is not a saved model or an archive of a plain SB3 algorithm (DQN,
                SAC, ...).
            OtherLearnerArchiveError: An ``ArchiveError`` and a ``TypeError``: the archive of
                another of these learners (named).
        """
        if isinstance(path, str | Path):
            path = _archive_file(path)
            _check_archive(path, cls)
        elif isinstance(path, io.BufferedIOBase | io.RawIOBase):
            pass  # a file object: SB3 reads it as it is
        try:
            return super().load(
                path,
                env=env,
                device=device,
                custom_objects=custom_objects,
                print_system_info=print_system_info,
                force_reset=force_reset,
                **kwargs,
            )
        except (zipfile.BadZipFile, EOFError, KeyError, AssertionError) as exc:
            raise ArchiveError(f"cannot load {path}: {type(exc).__name__}: {exc}") from exc

    def predict(
        self,
        observation: Any,
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[Any], tuple[NDArray[Any], ...] | None]:
        """The greedy top-level action for one observation or a batch (SB3's signature)."""
        return self.policy.predict(observation, state, episode_start, deterministic)

    # ------------------------------------------------------------------ learning
    def learn(
        self: SelfMFA,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMFA:
        """Learn for ``total_timesteps`` more samples, counted over all levels.

        Args:
            total_timesteps: Samples to take (every level counts; see ``samples_per_fidelity``).
            callback: SB3 callback(s); one whose ``on_step()`` returns ``False`` stops learning.
            log_interval: Dump the logger every this many episodes.
            tb_log_name: Name of the tensorboard run.
            reset_num_timesteps: Start a new episode, tensorboard run and exploration schedule
                (the sample count goes on either way: it is the chain's).
            progress_bar: Show SB3's progress bar (tqdm and rich).

        Returns:
            The learner itself.

        Raises:
            ValueError: When ``total_timesteps`` is not a whole number ≥ 0.
        """
        n = check_integer("total_timesteps", total_timesteps, minimum=0)
        if self.env is None:
            raise ValueError(f"{type(self).__name__} has no chain to learn in: call set_env first")
        # SB3 resets the VecEnv when it holds no observation; ours is `_obs`, kept mid-episode
        self._last_obs = self._obs
        _, cb = self._setup_learn(n, callback, reset_num_timesteps, tb_log_name, progress_bar)
        self._last_obs = None
        env, chain = self.gym_env, self.chain
        self.num_timesteps = chain.total_samples
        self._num_timesteps_at_start = self.num_timesteps
        total_timesteps = self._total_timesteps = self.num_timesteps + n
        schedule = self.__dict__.pop("_resume_schedule", None)
        if schedule is not None and not reset_num_timesteps:
            # resumed from a checkpoint: the schedules run over the interrupted call
            self._num_timesteps_at_start, self._total_timesteps = schedule
        cb.on_training_start(locals(), globals())
        if self._obs is None or reset_num_timesteps:
            start = self.top if self.top_only else 0
            self._obs, _ = env.reset(seed=self.seed, options={"fidelity": start})
            self._switching.arrive()
            self._ep_reward, self._ep_len = 0.0, 0
        cb.on_rollout_start()
        continue_training = True
        while self.num_timesteps < total_timesteps and continue_training:
            continue_training = self._one_step(env, chain, cb, log_interval)
            at_step_boundary(cb)  # between two samples: where a checkpoint may be taken
        cb.on_rollout_end()
        cb.on_training_end()
        return self

    def _one_step(
        self, env: gym.Env, chain: MultiFidelityEnv, cb: BaseCallback, log_interval: int
    ) -> bool:
        level = chain.fidelity
        obs = self._obs
        action = self._select_action(obs, level)
        rule = self._switching
        if not self.top_only:
            std_here = self._uncertainty(obs, action, level)
            std_below = self._uncertainty(obs, action, level - 1) if level > 0 else None
            target = rule.before_action(level, std_here, std_below)
            if target is not None:
                self._switch(chain, level, target, "down: pair unknown below")
                return True
            window_std = self._window_std(obs, action, level, std_here)
        next_obs, reward, terminated, truncated, info = env.step(action)
        self.num_timesteps = chain.total_samples
        self._absorb(level, obs, action, float(reward), next_obs, bool(terminated))
        self._ep_reward += float(reward)
        self._ep_len += 1
        target = None
        if not self.top_only:
            # The window sums the std of each executed pair as it was when chosen: a learner
            # still trying unknown pairs is still exploring this level.
            target = rule.after_action(level, window_std)
        self._obs = next_obs
        cb.update_locals(locals())
        keep_going = cb.on_step()
        if terminated or truncated:
            self._end_episode(info, log_interval)
            self._obs, _ = env.reset(options={"fidelity": chain.fidelity})
        if target is not None:
            self._switch(chain, level, target, "up: window known")
        return bool(keep_going) and self._keep_learning()

    def _keep_learning(self) -> bool:
        """``False`` once the learner has converged by its own criterion."""
        return True

    def _switch(self, chain: MultiFidelityEnv, level: int, target: int, reason: str) -> None:
        self._obs, _ = chain.set_fidelity(target)
        self._switching.record(self.num_timesteps, level, target, reason)
        self.switch_history = list(self._switching.history)

    def _end_episode(self, info: dict[str, Any], log_interval: int) -> None:
        self._episode_num += 1
        self._update_info_buffer([info])
        if "episode" not in info:
            self.ep_info_buffer.extend(  # type: ignore[union-attr]
                [{"r": self._ep_reward, "l": self._ep_len, "t": 0.0}]
            )
        self._ep_reward, self._ep_len = 0.0, 0
        if log_interval and self._episode_num % log_interval == 0:
            self._dump_logs()

    def _dump_logs(self) -> None:
        elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / elapsed)
        if self.ep_info_buffer:
            self.logger.record(
                "rollout/ep_rew_mean", safe_mean([e["r"] for e in self.ep_info_buffer])
            )
            self.logger.record(
                "rollout/ep_len_mean", safe_mean([e["l"] for e in self.ep_info_buffer])
            )
        self.logger.record("time/episodes", self._episode_num, exclude="tensorboard")
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        chain = self.chain
        self.logger.record("fidelity/level", chain.fidelity)
        for k in range(self.n_fidelities):
            self.logger.record(f"fidelity/samples_{k}", int(chain.samples_per_fidelity[k]))
        self.logger.record("fidelity/cost", chain.total_cost)
        self.logger.record("fidelity/switches", len(self.switch_history))
        for key, number in self._train_stats().items():
            self.logger.record(f"train/{key}", number)
        self.logger.dump(step=self.num_timesteps)
