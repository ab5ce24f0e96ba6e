"""Baselines of Suryan et al. (arXiv 1712.06489): Direct, Frozen, Transferred around any
single-fidelity learner (SB3 or GPQ), an SB3 agent that switches levels itself, and scripted
policies (random, an obstacle avoider) as the floor and ceiling of a table."""

from mf_agents.baselines.agent_switching import AgentSwitching, agent_switching_env
from mf_agents.baselines.pinned import PinnedFidelity
from mf_agents.baselines.scripted import ObstacleAvoider, RandomPolicy, ScriptedPolicy
from mf_agents.baselines.transfer import Direct, Frozen, SingleFidelityBaseline, Transferred

__all__ = [
    "AgentSwitching",
    "Direct",
    "Frozen",
    "ObstacleAvoider",
    "PinnedFidelity",
    "RandomPolicy",
    "ScriptedPolicy",
    "SingleFidelityBaseline",
    "Transferred",
    "agent_switching_env",
]
