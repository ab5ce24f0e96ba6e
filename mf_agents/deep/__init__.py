"""Deep multi-fidelity learners (beyond the paper): MF-DQN and MF-SAC, per-level randomised-prior
ensembles that carry values up, switching on what each level has learnt (`PlateauSwitching`) or
with the paper's rule on the ensemble's spread in place of the GP's σ."""

from mf_agents.deep.base import DEEP_RULES, DeepMultiFidelity, LevelBuffer
from mf_agents.deep.ensemble import (
    SIGMA_SUM_TH_RATIO,
    SIGMA_TH_RATIO,
    EnsembleMLP,
    HeadEnsemble,
    PriorEnsemble,
    thresholds_from_spread,
)
from mf_agents.deep.mfdqn import MFDQN, QLevel
from mf_agents.deep.mfsac import MFSAC, CriticLevel
from mf_agents.deep.switching import PlateauSwitching

__all__ = [
    "DEEP_RULES",
    "MFDQN",
    "MFSAC",
    "SIGMA_SUM_TH_RATIO",
    "SIGMA_TH_RATIO",
    "CriticLevel",
    "DeepMultiFidelity",
    "EnsembleMLP",
    "HeadEnsemble",
    "LevelBuffer",
    "PlateauSwitching",
    "PriorEnsemble",
    "QLevel",
    "thresholds_from_spread",
]
