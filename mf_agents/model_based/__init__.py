"""Model-based learners: GP-VI-MFRL, GP-VI, RMax-MFRL, RMax, on their shared base."""

from mf_agents.model_based.base import ModelBasedAlgorithm
from mf_agents.model_based.gpvi import GPVI, GPVIMFRL
from mf_agents.model_based.rmax import RMax, RMaxMFRL

__all__ = ["GPVI", "GPVIMFRL", "ModelBasedAlgorithm", "RMax", "RMaxMFRL"]
