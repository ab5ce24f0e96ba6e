"""Every learner of ``mf_agents``, in one table.

``mf_agents`` exports the classes named here, ``mfrl run`` and ``mfrl list`` know them by
``name``, the contract suite (``tests/agents/test_contract.py``) tests each of them, and the docs
list them (the table of [Learners](../learners/index.md) and the API page of learners are made
from it). A new learner is a file of its own plus one entry in `LEARNERS`
(see [Write your own learner](../learners/your-own.md)).

Reading the table imports nothing but the standard library; `Learner.load` imports the class.

Example:
    >>> from mf_agents.registry import learner
    >>> learner("gpvi-mfrl").target
    'mf_agents.model_based:GPVIMFRL'
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Literal

__all__ = ["LEARNERS", "Learner", "learner"]

#: Where a learner's family is documented; the families in the order of the docs.
Family = Literal["model-based", "model-free", "deep", "baseline"]


@dataclass(frozen=True)
class Learner:
    """One learner as the package, the command, the tests and the docs know it.

    Attributes:
        name: The command-line name (``mfrl run NAME``): lower case, words joined by ``-``.
        target: ``"module:Class"``: where the class is (``mf_agents`` exports ``Class``).
        family: ``"model-based"``, ``"model-free"``, ``"deep"`` or ``"baseline"``.
        summary: One line: what it learns (``mfrl list``, the docs' table).
        docs: Its page under ``docs/`` (``None``: the API page of learners only).
        levels: The levels it learns in: ``"all"`` (it picks the level: a multi-fidelity
            learner, whose budget counts every level), ``"top only"``, or the baselines' own.
        observations: What it reads: ``"grid"`` (a 1-D ``Box`` on the chain's grid, as a
            planner or a table needs), ``"Box"`` (a flat ``Box``) or ``"any"`` (an inner
            learner's).
        actions: The Gymnasium action spaces it acts in (``"Discrete"``, ``"Box"``).
        wraps: It holds another, single-fidelity learner: ``Class(inner_class, env, ...)``
            (Direct, Frozen, Transferred, AgentSwitching).
    """

    name: str
    target: str
    family: Family
    summary: str
    docs: str | None = None
    levels: str = "all"
    observations: Literal["grid", "Box", "any"] = "Box"
    actions: tuple[str, ...] = ("Discrete",)
    wraps: bool = False

    @property
    def module(self) -> str:
        """The module ``mf_agents`` imports the class from."""
        return self.target.partition(":")[0]

    @property
    def class_name(self) -> str:
        """The class's name, as ``mf_agents`` exports it."""
        return self.target.partition(":")[2]

    @property
    def multi_fidelity(self) -> bool:
        """Whether it picks the level itself (its budget counts every level)."""
        return self.levels == "all"

    def load(self) -> type[Any]:
        """Import the class."""
        cls: type[Any] = getattr(importlib.import_module(self.module), self.class_name)
        return cls


_TOP = "top only"
#: What the learners around another share: they read and act as the learner inside.
_WRAPPER: dict[str, Any] = {"observations": "any", "actions": ("Discrete", "Box"), "wraps": True}

#: Every learner, in the order of ``mfrl list`` and the docs.
LEARNERS: dict[str, Learner] = {
    entry.name: entry
    for entry in (
        Learner(
            "gpvi-mfrl",
            "mf_agents.model_based:GPVIMFRL",
            "model-based",
            "GP-VI-MFRL: GP transition models per level + multi-fidelity value iteration",
            "learners/gpvi-mfrl.md",
            observations="grid",
        ),
        Learner(
            "gpvi",
            "mf_agents.model_based:GPVI",
            "model-based",
            "GP-VI: the top level only",
            "learners/gpvi.md",
            levels=_TOP,
            observations="grid",
        ),
        Learner(
            "rmax-mfrl",
            "mf_agents.model_based:RMaxMFRL",
            "model-based",
            "RMax-MFRL (Cutler et al.): tabular RMax per level",
            "learners/rmax-mfrl.md",
            observations="grid",
        ),
        Learner(
            "rmax",
            "mf_agents.model_based:RMax",
            "model-based",
            "RMax: the top level only",
            "learners/rmax.md",
            levels=_TOP,
            observations="grid",
        ),
        Learner(
            "gpq-mfrl",
            "mf_agents.model_free:GPQMFRL",
            "model-free",
            "GPQ-MFRL: one GP Q function per level",
            "learners/gpq-mfrl.md",
        ),
        Learner(
            "gpq",
            "mf_agents.model_free:GPQ",
            "model-free",
            "GPQ: the top level only",
            "learners/gpq.md",
            levels=_TOP,
        ),
        Learner(
            "direct",
            "mf_agents.baselines:Direct",
            "baseline",
            "Direct: a single-fidelity learner (--param learner=gpq|dqn) at the top only",
            "learners/baselines.md",
            levels=_TOP,
            **_WRAPPER,
        ),
        Learner(
            "frozen",
            "mf_agents.baselines:Frozen",
            "baseline",
            "Frozen: sim_samples in the lowest level, then act frozen at the top",
            "learners/baselines.md",
            levels="lowest, then top",
            **_WRAPPER,
        ),
        Learner(
            "transferred",
            "mf_agents.baselines:Transferred",
            "baseline",
            "Transferred: sim_samples in the lowest level, then keep learning at the top",
            "learners/baselines.md",
            levels="lowest, then top",
            **_WRAPPER,
        ),
        Learner(
            "agent-switching",
            "mf_agents.baselines:AgentSwitching",
            "baseline",
            "AgentSwitching: an SB3 agent (--param learner=dqn|ppo) that picks the level "
            "itself; its budget counts every level",
            "tutorials/agent-switching-ppo.md",
            **_WRAPPER,
        ),
        Learner(
            "mf-dqn",
            "mf_agents.deep:MFDQN",
            "deep",
            "MF-DQN: randomised-prior Q ensembles per level, the paper's switching rule",
            "learners/mf-dqn.md",
        ),
        Learner(
            "mf-sac",
            "mf_agents.deep:MFSAC",
            "deep",
            "MF-SAC: SAC with randomised-prior critic ensembles per level (Box actions)",
            "learners/mf-dqn.md",
            actions=("Box",),
        ),
        Learner(
            "mf-ppo",
            "mf_agents.deep.mfppo:MFPPO",
            "deep",
            "MF-PPO: SB3's PPO up the chain, a control variate from paired cheap episodes",
            "learners/mf-ppo.md",
            actions=("Discrete", "Box"),
        ),
        Learner(
            "tabular-q-mfrl",
            "mf_agents.model_free.tabular_q:TabularQMFRL",
            "model-free",
            "Tabular Q-MFRL: Q-learning in a table per level (the reference learner to copy)",
            "learners/your-own.md",
            observations="grid",
        ),
    )
}


def learner(name: str) -> Learner:
    """The learner called ``name``.

    Raises:
        KeyError: For an unknown name (the message lists the known ones).
    """
    if name not in LEARNERS:
        raise KeyError(f"unknown learner {name!r}; choose from: {', '.join(LEARNERS)}")
    return LEARNERS[name]
