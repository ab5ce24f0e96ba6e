"""Model-free multi-fidelity learners: GPQ-MFRL and its single-level baseline GPQ, and the
parts GPQ-MFRL is built from (its kind of Q function, its kernel fitting, its reward scale)."""

from mf_agents.model_free.cross_fidelity import CrossFidelityGPs
from mf_agents.model_free.fitting import KernelFitting
from mf_agents.model_free.gpq import GPQ, GPQMFRL, LASERNAV_KERNEL, default_kernel
from mf_agents.model_free.level_gps import LevelGPs
from mf_agents.model_free.q_functions import FactoryQFunctions, QFunctionKind
from mf_agents.model_free.qmodel import QFunctionGP
from mf_agents.model_free.scales import RewardScale

__all__ = [
    "GPQ",
    "GPQMFRL",
    "LASERNAV_KERNEL",
    "CrossFidelityGPs",
    "FactoryQFunctions",
    "KernelFitting",
    "LevelGPs",
    "QFunctionGP",
    "QFunctionKind",
    "RewardScale",
    "default_kernel",
]
