"""What the ``mfrl`` command knows by name: learners, chains and experiments.

Learners are named as on the command line (``gpvi-mfrl``, ``gpq``, ``transferred``, ...). Each
has a class, a kind (a multi-fidelity learner whose budget counts every level, or a
single-fidelity baseline whose budget counts top-level samples) and default parameters per
chain. Nothing heavy is imported here: classes load when a trial builds one.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "CHAINS",
    "DEFAULT_CHAIN",
    "EXPERIMENTS",
    "LEARNERS",
    "VALUE_TOP",
    "VALUE_TOTAL",
    "LearnerSpec",
    "UnknownNameError",
    "check_chain",
    "experiment",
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
    "mf_gym/Highway-v0",
)

#: Top-level samples and total budget of ``value`` and ``mfrl compare``: on GridNav RMax needs
#: about 2100 real samples to reach the goal, RMax-MFRL with m = 2 about 4600 samples in all.
VALUE_TOP, VALUE_TOTAL = 4000, 6000

#: Experiment ids (DESIGN.md §4, and cross-fidelity beyond the paper) → one-line description.
EXPERIMENTS: dict[str, str] = {
    "switching": "samples per level over time, one GP-VI-MFRL run on GridNav",
    "heatmap": "posterior std of the top-level transition model, start vs converged (GP-VI-MFRL)",
    "fidelity": "samples to convergence and top-level share vs noise added to GridNav's grid",
    "thresholds": "top-level share vs sigma_th for four sigma_sum_th values (GP-VI-MFRL)",
    "value": "V(s0) vs top-level samples: GP-VI-MFRL, RMax-MFRL, RMax, GP-VI on GridNav",
    "kernel": "top-level samples to the goal vs the GP's length scale (GP-VI-MFRL, GridNav)",
    "reward": "cumulative reward vs real samples: GPQ-MFRL, Direct, Frozen, Transferred, LaserNav",
    "value-change": "% change of sum V and mean std over time, per level (GPQ-MFRL, LaserNav)",
    "sparse": "reward and wall-clock for 5/15/25% inducing points and the full GP (LaserNav180)",
    "vi-vs-q": "GP-VI-MFRL vs GPQ-MFRL cumulative reward (GridNav: GP-VI needs pose observations)",
    "cross-fidelity": "cross-fidelity GPs, cost-aware switching (GridNav, GridNav3, LaserNav)",
}


class UnknownNameError(ValueError):
    """A name the command does not know; the message lists the valid ones."""

    def __init__(self, what: str, name: str, choices: list[str] | tuple[str, ...]) -> None:
        super().__init__(f"unknown {what} {name!r}; choose from: {', '.join(choices)}")


@dataclass(frozen=True)
class LearnerSpec:
    """A learner as the command knows it.

    Attributes:
        name: The command-line name.
        target: ``"module:Class"`` of the learner.
        baseline: ``True`` for Direct / Frozen / Transferred: the budget counts top-level samples
            and ``learner`` names the single-fidelity learner inside.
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

    def valid_params(self) -> list[str]:
        """Keyword arguments the learner (and, for a baseline, the learner inside) accepts."""
        names: set[str] = set()
        classes = [self.load()]
        if self.baseline:
            classes += [_INNER[k].load() for k in _INNER]
            names.add("learner")
        for cls in classes:
            for klass in cls.__mro__:
                init = klass.__dict__.get("__init__")
                if init is None or klass is object:
                    continue
                for p in inspect.signature(init).parameters.values():
                    if p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
                        continue
                    names.add(p.name)
        drop = {"self", "env", "learner_class", "policy", "_init_setup_model", "device", "seed"}
        drop |= {"kernel", "reward_fn", "terminal_fn", "grid", "tensorboard_log"}
        return sorted(names - drop)


_BASELINE_DEFAULTS = {"*": {"learner": "gpq", "sim_samples": 500}}
_TOP_ONLY_NOTE = "the top level only"

LEARNERS: dict[str, LearnerSpec] = {
    s.name: s
    for s in (
        LearnerSpec(
            "gpvi-mfrl",
            "mf_agents.model_based:GPVIMFRL",
            False,
            "GP-VI-MFRL: GP transition models per level + multi-fidelity value iteration",
        ),
        LearnerSpec("gpvi", "mf_agents.model_based:GPVI", False, f"GP-VI: {_TOP_ONLY_NOTE}"),
        LearnerSpec(
            "rmax-mfrl",
            "mf_agents.model_based:RMaxMFRL",
            False,
            "RMax-MFRL (Cutler et al.): tabular RMax per level",
        ),
        LearnerSpec("rmax", "mf_agents.model_based:RMax", False, f"RMax: {_TOP_ONLY_NOTE}"),
        LearnerSpec(
            "gpq-mfrl",
            "mf_agents.model_free:GPQMFRL",
            False,
            "GPQ-MFRL: one GP Q function per level",
        ),
        LearnerSpec("gpq", "mf_agents.model_free:GPQ", False, f"GPQ: {_TOP_ONLY_NOTE}"),
        LearnerSpec(
            "direct",
            "mf_agents.baselines:Direct",
            True,
            "Direct: a single-fidelity learner (--param learner=gpq|dqn) at the top only",
            {"*": {"learner": "gpq"}},
        ),
        LearnerSpec(
            "frozen",
            "mf_agents.baselines:Frozen",
            True,
            "Frozen: sim_samples in the lowest level, then act frozen at the top",
            _BASELINE_DEFAULTS,
        ),
        LearnerSpec(
            "transferred",
            "mf_agents.baselines:Transferred",
            True,
            "Transferred: sim_samples in the lowest level, then keep learning at the top",
            _BASELINE_DEFAULTS,
        ),
    )
}

#: The single-fidelity learners a baseline can hold (``--param learner=...``).
_INNER: dict[str, LearnerSpec] = {
    "gpq": LEARNERS["gpq"],
    "dqn": LearnerSpec("dqn", "stable_baselines3:DQN", False, "SB3 DQN"),
}

#: DQN settings for short budgets (the SB3 defaults wait 100 samples and explore for 10%).
DQN_DEFAULTS: dict[str, Any] = {
    "learning_starts": 50,
    "buffer_size": 20_000,
    "exploration_fraction": 0.3,
}


def inner_learner(name: str) -> LearnerSpec:
    """The single-fidelity learner a baseline holds, by name.

    Raises:
        UnknownNameError: For a name other than ``gpq`` or ``dqn``.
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

    Raises:
        ValueError: For an item without ``=``.
        UnknownNameError: For a parameter the learner does not take (lists the valid ones).
    """
    out: dict[str, Any] = {}
    valid = spec.valid_params()
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--param takes key=value, got {item!r}")
        if key not in valid:
            raise UnknownNameError(f"parameter of {spec.name}", key, valid)
        out[key] = parse_value(value)
    return out


#: The module under ``mf_agents.experiments`` that defines each experiment.
_FAMILY: dict[str, str] = {
    **dict.fromkeys(
        ("switching", "heatmap", "fidelity", "thresholds", "value", "kernel"), "model_based"
    ),
    **dict.fromkeys(("reward", "value-change", "sparse", "vi-vs-q"), "model_free"),
    "cross-fidelity": "cross_fidelity",
}


def experiment(name: str) -> Any:
    """The :class:`~mf_agents.experiments.trials.Experiment` called ``name``.

    Raises:
        UnknownNameError: For an unknown id (the message lists them).
    """
    if name not in EXPERIMENTS:
        raise UnknownNameError("experiment", name, list(EXPERIMENTS))
    module = importlib.import_module(f"mf_agents.experiments.{_FAMILY[name]}")
    return module.EXPERIMENTS[name]
