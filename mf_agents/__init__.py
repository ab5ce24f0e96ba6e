"""mf_agents: multi-fidelity learners (GP-VI-MFRL, GPQ-MFRL) and their baselines.

The learners are Stable-Baselines3 algorithms: ``Model(env, ...).learn(n)``, ``predict``,
``save`` / ``load``, callbacks and the SB3 logger. Heavy pieces load on first use.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "GPVIMFRL": "mf_agents.model_based",
    "GPVI": "mf_agents.model_based",
    "RMax": "mf_agents.model_based",
    "RMaxMFRL": "mf_agents.model_based",
    "GPQMFRL": "mf_agents.model_free",
    "GPQ": "mf_agents.model_free",
    "Direct": "mf_agents.baselines",
    "Frozen": "mf_agents.baselines",
    "Transferred": "mf_agents.baselines",
    "AgentSwitching": "mf_agents.baselines",
    "MultiFidelityAlgorithm": "mf_agents.common",
    "LearningCurveCallback": "mf_agents.common.callbacks",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mf_agents' has no attribute {name!r}")
