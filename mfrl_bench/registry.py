"""What the ``mfrl`` command knows by name: learners, chains and experiments.

Learners are named as on the command line (``gpvi-mfrl``, ``gpq``, ``transferred``, ...), as
`mf_agents.registry` lists them (a learner registered there is known here). Each has a class, a
kind (a multi-fidelity learner whose budget counts every level, or a single-fidelity baseline
whose budget counts top-level samples) and default parameters per chain. Experiments are
defined in their modules and collected by :func:`experiments`. Nothing heavy is imported here:
learner classes load when a trial builds one, experiment modules when the experiments are first
asked for.
"""

from __future__ import annotations

import ast
import functools
import importlib
import inspect
from dataclasses import dataclass, field
from typing import Any

from mf_agents.registry import LEARNERS as _LIBRARY
from mf_gym.suite import SUITE as _SUITE
from mfrl_bench.settings import hyperparams
from mfrl_bench.spec import Experiment, UnknownNameError, UsageError

__all__ = [
    "CHAINS",
    "DEFAULT_CHAIN",
    "DQN_DEFAULTS",
    "EXPERIMENT_MODULES",
    "INNER_DEFAULTS",
    "LEARNERS",
    "PPO_DEFAULTS",
    "VALUE_TOP",
    "VALUE_TOTAL",
    "LearnerSpec",
    "UnknownNameError",
    "UsageError",
    "check_chain",
    "experiment",
    "experiments",
    "inner_learner",
    "learner_spec",
    "parse_params",
]

#: The chain ``mfrl compare`` and ``mfrl run`` use when none is named.
DEFAULT_CHAIN = "mf_gym/GridNav-v0"

#: Every registered multi-fidelity chain (``mf_gym.CHAIN_IDS``, listed here so ``--help`` is fast).
CHAINS: tuple[str, ...] = (
    "mf_gym/ChainWalk-v0",
    "mf_gym/ChainWalk3-v0",
    "mf_gym/GridNav-v0",
    "mf_gym/GridNav3-v0",
    "mf_gym/LaserNav-v0",
    "mf_gym/LaserNav180-v0",
    "mf_gym/LaserNavOpen-v0",
    "mf_gym/Highway-v0",
    "mf_gym/RandomNav-v0",
    "mf_gym/RandomControl-v0",
    *(f"mf_gym/{name}-v0" for name in _SUITE),
    # levels that see the world differently (issue 28)
    "mf_gym/ChainWalkTabular-v0",
    "mf_gym/GridNavTabular-v0",
    "mf_gym/GridNav3Tabular-v0",
    "mf_gym/LaserNav7Under180-v0",
    "mf_gym/MountainCarMFCoarse-v0",
    # the solve-budget benchmark's chains (issue 27): gym.make(id, task=..., chain=...)
    "mf_gym/Solve-v0",
)

#: Top-level samples and total budget of ``value`` and ``mfrl compare``: on GridNav RMax needs
#: about 2100 real samples to reach the goal, RMax-MFRL with m = 2 about 4600 samples in all.
VALUE_TOP, VALUE_TOTAL = 4000, 6000


#: Constructor arguments the command sets itself, or that take objects a command line cannot
#: write (a kernel, a function, a class, a collaborator such as a planner).
_NOT_PARAMS = frozenset(
    {"self", "env", "learner_class", "policy", "_init_setup_model", "device", "seed"}
    | {"tensorboard_log", "kernel", "delta_kernel", "reward_fn", "terminal_fn", "grid"}
    | {"replay_buffer_class", "planner", "switching_rule", "transition_model", "q_function"}
)


def _own_params(cls: type[Any], follow: bool = True) -> set[str]:
    """Named parameters of ``cls.__init__`` and, while that passes ``**kwargs`` on (``follow``),
    of the parents' in ``mf_agents`` (not SB3's: a learner sets those itself)."""
    names: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        if klass is not cls and not klass.__module__.startswith("mf_agents."):
            break
        params = inspect.signature(init).parameters.values()
        names |= {p.name for p in params if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
        if not follow or not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    return names - _NOT_PARAMS


@dataclass(frozen=True)
class LearnerSpec:
    """A learner as the command knows it.

    Attributes:
        name: The command-line name.
        target: ``"module:Class"`` of the learner.
        baseline: ``True`` for a learner around another (Direct / Frozen / Transferred, whose
            budget counts top-level samples, and AgentSwitching, whose budget counts every
            level): ``learner`` names the learner inside.
        description: One line for ``mfrl list``.
        defaults: Default parameters per chain id (``"*"``: every chain).
    """

    name: str
    target: str
    baseline: bool
    description: str
    defaults: dict[str, dict[str, Any]] = field(default_factory=dict)

    def load(self) -> type[Any]:
        """Import the learner class."""
        module, _, name = self.target.partition(":")
        return getattr(importlib.import_module(module), name)

    def params_for(self, chain: str) -> dict[str, Any]:
        """Default parameters on ``chain``."""
        return {**self.defaults.get("*", {}), **self.defaults.get(chain, {})}

    def valid_params(self, inner: str | None = None) -> list[str]:
        """The learner's own constructor parameters that ``--param`` may set.

        Args:
            inner: For a baseline, the learner inside (``gpq``, ``dqn``, ``ppo``, ...; default:
                this baseline's default): its parameters count too, with ``learner``.

        Raises:
            UnknownNameError: For an unknown inner learner.
        """
        if not self.baseline:
            return sorted(_own_params(self.load()))
        inner = inner or str(self.params_for("*").get("learner", "gpq"))
        names = _own_params(self.load(), follow=False) | {"learner"}
        return sorted(names | _own_params(inner_learner(inner).load()))


_BASELINE_DEFAULTS = {"*": {"learner": "gpq", "sim_samples": 500}}

#: Default parameters of the learners that need some on the command line, per chain id (the
#: inner learner of a baseline); a learner not named here runs with its constructor's defaults.
_DEFAULTS: dict[str, dict[str, dict[str, Any]]] = {
    "direct": {"*": {"learner": "gpq"}},
    "frozen": _BASELINE_DEFAULTS,
    "transferred": _BASELINE_DEFAULTS,
    "agent-switching": {"*": {"learner": "dqn"}},
}

#: Every learner of `mf_agents.registry`, by its command-line name, in its order.
LEARNERS: dict[str, LearnerSpec] = {
    entry.name: LearnerSpec(
        entry.name, entry.target, entry.wraps, entry.summary, _DEFAULTS.get(entry.name, {})
    )
    for entry in _LIBRARY.values()
}

#: The single-fidelity learners a baseline can hold (``--param learner=...``): GPQ, SB3's DQN
#: and PPO, and the scripted floor and ceiling of a table (they learn nothing).
_INNER: dict[str, LearnerSpec] = {
    "gpq": LEARNERS["gpq"],
    "dqn": LearnerSpec("dqn", "stable_baselines3:DQN", False, "SB3 DQN"),
    "ppo": LearnerSpec("ppo", "stable_baselines3:PPO", False, "SB3 PPO"),
    "sb3-sac": LearnerSpec("sb3-sac", "stable_baselines3:SAC", False, "SB3 SAC (Box actions)"),
    "random": LearnerSpec(
        "random", "mf_agents.baselines:RandomPolicy", False, "uniform random actions"
    ),
    "avoider": LearnerSpec(
        "avoider",
        "mf_agents.baselines:ObstacleAvoider",
        False,
        "scripted laser obstacle avoider: turn away from the shorter readings",
    ),
}

#: Defaults of each inner learner, under the user's parameters (``hyperparams/inner.yml``).
INNER_DEFAULTS: dict[str, dict[str, Any]] = hyperparams("inner")
#: DQN settings for short budgets (the SB3 defaults wait 100 samples and explore for 10%).
DQN_DEFAULTS: dict[str, Any] = INNER_DEFAULTS["dqn"]
#: PPO settings for short budgets: 256-step rollouts in minibatches of 64, 4 epochs each, a
#: little entropy bonus (``hyperparams/inner.yml`` says why).
PPO_DEFAULTS: dict[str, Any] = INNER_DEFAULTS["ppo"]


def inner_learner(name: str) -> LearnerSpec:
    """The single-fidelity learner a baseline holds, by name.

    Raises:
        UnknownNameError: For a name that is not an inner learner (the message lists them).
    """
    if name not in _INNER:
        raise UnknownNameError("inner learner", name, sorted(_INNER))
    return _INNER[name]


def learner_spec(name: str) -> LearnerSpec:
    """The learner called ``name`` on the command line.

    Raises:
        UnknownNameError: For an unknown name (the message lists the valid ones).
    """
    if name not in LEARNERS:
        raise UnknownNameError("learner", name, sorted(LEARNERS))
    return LEARNERS[name]


def check_chain(env_id: str) -> str:
    """``env_id`` if it is a registered chain.

    Raises:
        UnknownNameError: Otherwise (the message lists the chains).
    """
    if env_id not in CHAINS:
        raise UnknownNameError("chain", env_id, CHAINS)
    return env_id


def parse_value(text: str) -> Any:
    """A command-line value: a Python literal (``0.3``, ``None``, ``[1, 2]``) or else a string."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_params(items: list[str] | None, spec: LearnerSpec) -> dict[str, Any]:
    """``["k=v", ...]`` → ``{k: v}``, checked against what the learner accepts.

    For a baseline, ``learner=...`` picks the inner learner whose parameters are accepted.

    Raises:
        UsageError: For an item without ``=`` or without a key.
        UnknownNameError: For a parameter the learner does not take (lists the valid ones), or
            an unknown inner learner.

    Example:
        >>> parse_params(["sigma_th=0.3", "window=4"], learner_spec("gpvi-mfrl"))
        {'sigma_th': 0.3, 'window': 4}
    """
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--param takes KEY=VALUE, got {item!r}")
        out[key] = parse_value(value)
    inner = str(out.get("learner", spec.params_for("*").get("learner", "gpq")))
    valid = spec.valid_params(inner if spec.baseline else None)
    for key in out:
        if key not in valid:
            what = f"parameter of {spec.name}" + (f" (learner={inner})" if spec.baseline else "")
            raise UnknownNameError(what, key, valid)
    return out


#: The modules under ``mfrl_bench`` whose ``EXPERIMENTS`` tuple is collected, in
#: ``mfrl list`` order.
EXPERIMENT_MODULES: tuple[str, ...] = (
    "model_based",
    "model_free",
    "sparse",
    "vi_vs_q",
    "cross_fidelity",
    "deep",
    "suite",
    "random_chains",
    "solve",
)


@functools.cache
def experiments() -> dict[str, Experiment]:
    """Every experiment (docs/algorithms.md, and cross-fidelity beyond the paper), by id.

    Collected from the ``EXPERIMENTS`` tuple of each module in :data:`EXPERIMENT_MODULES`; the
    modules load on the first call.

    Raises:
        RuntimeError: When two modules define the same id.
    """
    out: dict[str, Experiment] = {}
    for name in EXPERIMENT_MODULES:
        module = importlib.import_module(f"mfrl_bench.{name}")
        for exp in module.EXPERIMENTS:
            if exp.name in out:
                raise RuntimeError(f"experiment {exp.name!r} is defined twice (in {name})")
            out[exp.name] = exp
    return out


def experiment(name: str) -> Experiment:
    """The experiment called ``name``.

    Raises:
        UnknownNameError: For an unknown id (the message lists them).
    """
    known = experiments()
    if name not in known:
        raise UnknownNameError("experiment", name, list(known))
    return known[name]
