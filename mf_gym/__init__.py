"""mf_gym: chains of simulators of rising fidelity as Gymnasium environments.

``import mf_gym`` registers every chain and level as ``mf_gym/<Name>-v0``::

    import gymnasium as gym
    import mf_gym

    env = gym.make("mf_gym/ChainWalk-v0")
    chain = env.unwrapped          # the MultiFidelityEnv: set_fidelity, samples_per_fidelity, ...

    agent = gym.make("mf_gym/ChainWalk-v0", switching="agent", cost_penalty=0.01)
    # AgentSwitchingWrapper(CostPenalty(chain)): the agent picks the level (mf_gym.wrappers)

    cartpole = mf_gym.shifted_chain("CartPole-v1", levels=[{"length": 0.8}, {}], costs=[1, 100])
    # any Gymnasium environment, shifted per level (mf_gym.shift); a suite: mf_gym.suite

    chain = mf_gym.random_chain(7, "nav", n_levels=3)   # a chain drawn from a seed
"""

from mf_gym.core import LEVEL_OBS_KEY, ChainError, InvalidObservationError, MultiFidelityEnv
from mf_gym.envs.random import GeneratedChain, random_chain
from mf_gym.registration import CHAIN_IDS, LEVEL_IDS, register_all
from mf_gym.shift import Shift, ShiftedLevel, shifted_chain
from mf_gym.spaces import (
    CellCenterMap,
    CellIndexMap,
    Grid,
    IdentityMap,
    ObservationMap,
    StateMap,
    SubsetMap,
)
from mf_gym.wrappers import AgentSwitchingWrapper, CostPenalty, find_wrapper

__all__ = [
    "CHAIN_IDS",
    "LEVEL_IDS",
    "LEVEL_OBS_KEY",
    "AgentSwitchingWrapper",
    "CellCenterMap",
    "CellIndexMap",
    "ChainError",
    "CostPenalty",
    "GeneratedChain",
    "Grid",
    "IdentityMap",
    "InvalidObservationError",
    "MultiFidelityEnv",
    "ObservationMap",
    "Shift",
    "ShiftedLevel",
    "StateMap",
    "SubsetMap",
    "find_wrapper",
    "random_chain",
    "register_all",
    "shifted_chain",
]
__version__ = "0.1.0"

register_all()
