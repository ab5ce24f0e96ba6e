"""GP engine: exact, sparse and cross-fidelity GPs with fast per-sample updates.

``import mf_agents.gp`` loads numpy and scipy only; torch, GPyTorch and BoTorch are imported
inside the hyperparameter-fitting functions.
"""

from mf_agents.gp.ar1 import AR1GP
from mf_agents.gp.cholesky import CholeskyError
from mf_agents.gp.exact import ExactGP
from mf_agents.gp.kernel import SEKernel
from mf_agents.gp.sparse import SparseGP

__all__ = ["AR1GP", "CholeskyError", "ExactGP", "SEKernel", "SparseGP"]
