"""Pieces shared by the multi-fidelity learners: the SB3 base class and the switching rules."""

from mf_agents.common.base import GreedyPolicy, MultiFidelityAlgorithm
from mf_agents.common.callbacks import merge_callbacks
from mf_agents.common.switching import SwitchEvent, SwitchingRule

__all__ = [
    "GreedyPolicy",
    "MultiFidelityAlgorithm",
    "SwitchEvent",
    "SwitchingRule",
    "merge_callbacks",
]
