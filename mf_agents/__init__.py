"""mf_agents: multi-fidelity learners (GP-VI-MFRL, GPQ-MFRL) and their baselines.

The learners are Stable-Baselines3 algorithms: ``Model(env, ...).learn(n)``, ``predict``,
``save`` / ``load``, callbacks and the SB3 logger. Every learner of `mf_agents.registry` is
exported here by its class name; heavy pieces load on first use.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from mf_agents.registry import LEARNERS as _LEARNERS

__version__ = "0.1.0"

_LAZY = {
    **{entry.class_name: entry.module for entry in _LEARNERS.values()},
    "MultiFidelityAlgorithm": "mf_agents.common",
    "GreedyEvaluation": "mf_agents.common.callbacks",
    "LearningCurveCallback": "mf_agents.common.callbacks",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mf_agents' has no attribute {name!r}")
