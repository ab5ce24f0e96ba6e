"""Model-based learners: GP-VI-MFRL, GP-VI, RMax-MFRL, RMax."""

from mf_agents.model_based.gpvi import GPVI, GPVIMFRL
from mf_agents.model_based.rmax import RMax, RMaxMFRL

__all__ = ["GPVI", "GPVIMFRL", "RMax", "RMaxMFRL"]
