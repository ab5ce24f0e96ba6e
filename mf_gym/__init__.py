"""mf_gym: chains of simulators of rising fidelity as Gymnasium environments.

``import mf_gym`` registers every chain and level as ``mf_gym/<Name>-v0``::

    import gymnasium as gym
    import mf_gym

    env = gym.make("mf_gym/ChainWalk-v0")
    chain = env.unwrapped          # the MultiFidelityEnv: set_fidelity, samples_per_fidelity, ...
"""

from mf_gym.core import ChainError, InvalidObservationError, MultiFidelityEnv
from mf_gym.registration import CHAIN_IDS, LEVEL_IDS, register_all
from mf_gym.spaces import CellCenterMap, Grid, IdentityMap, StateMap

__all__ = [
    "CHAIN_IDS",
    "LEVEL_IDS",
    "CellCenterMap",
    "ChainError",
    "Grid",
    "IdentityMap",
    "InvalidObservationError",
    "MultiFidelityEnv",
    "StateMap",
    "register_all",
]
__version__ = "0.1.0"

register_all()
