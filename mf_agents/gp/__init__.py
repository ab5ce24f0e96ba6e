"""GP engine: exact, sparse and cross-fidelity GPs with fast per-sample updates.

``import mf_agents.gp`` loads numpy and scipy only. The SE kernel's hyperparameters are fitted
in numpy (`mf_agents.gp.fitting.fit_se_kernel`); torch, GPyTorch and BoTorch are imported only
inside the AR1 fit and the BoTorch reference fit.
"""

from mf_agents.gp.ar1 import AR1GP
from mf_agents.gp.cholesky import CholeskyError
from mf_agents.gp.exact import ExactGP
from mf_agents.gp.kernel import SEKernel
from mf_agents.gp.sparse import SparseGP

__all__ = ["AR1GP", "CholeskyError", "ExactGP", "SEKernel", "SparseGP"]
