"""Model-free multi-fidelity learners: GPQ-MFRL and its single-level baseline GPQ."""

from mf_agents.model_free.gpq import GPQ, GPQMFRL, LASERNAV_KERNEL, default_kernel
from mf_agents.model_free.qmodel import QFunctionGP

__all__ = ["GPQ", "GPQMFRL", "LASERNAV_KERNEL", "QFunctionGP", "default_kernel"]
