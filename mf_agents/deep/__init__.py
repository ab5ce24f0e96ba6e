"""Deep multi-fidelity learners (beyond the paper): MF-DQN and MF-SAC, the paper's switching rule
with the spread of a randomised-prior ensemble in place of the GP's σ."""

from mf_agents.deep.base import DeepMultiFidelity, LevelBuffer
from mf_agents.deep.ensemble import (
    SIGMA_SUM_TH_RATIO,
    SIGMA_TH_RATIO,
    EnsembleMLP,
    PriorEnsemble,
    thresholds_from_spread,
)
from mf_agents.deep.mfdqn import MFDQN, QLevel
from mf_agents.deep.mfsac import MFSAC, CriticLevel

__all__ = [
    "MFDQN",
    "MFSAC",
    "SIGMA_SUM_TH_RATIO",
    "SIGMA_TH_RATIO",
    "CriticLevel",
    "DeepMultiFidelity",
    "EnsembleMLP",
    "LevelBuffer",
    "PriorEnsemble",
    "QLevel",
    "thresholds_from_spread",
]
