"""Baselines of Suryan et al. (arXiv 1712.06489): Direct, Frozen, Transferred around any
single-fidelity learner (SB3 or GPQ), and an SB3 agent that switches levels itself."""

from mf_agents.baselines.agent_switching import AgentSwitching, agent_switching_env
from mf_agents.baselines.pinned import PinnedFidelity
from mf_agents.baselines.transfer import Direct, Frozen, SingleFidelityBaseline, Transferred

__all__ = [
    "AgentSwitching",
    "Direct",
    "Frozen",
    "PinnedFidelity",
    "SingleFidelityBaseline",
    "Transferred",
    "agent_switching_env",
]
