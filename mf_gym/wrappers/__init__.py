"""Gymnasium wrappers around a chain: agent-controlled switching and cost shaping.

They compose with Gymnasium's own wrappers (``TimeLimit``, ``RecordEpisodeStatistics``, ...) and
find the chain through ``env.unwrapped``; the chain keeps counting every sample and its cost.
``gym.make(chain_id, switching="agent", cost_penalty=c, switch_penalty=p)`` builds
``AgentSwitchingWrapper(CostPenalty(chain, c), p)`` (see `wrap_chain`).
"""

from mf_gym.wrappers.agent_switching import AgentSwitchingWrapper
from mf_gym.wrappers.cost_penalty import CostPenalty
from mf_gym.wrappers.make import make_chain, wrap_chain
from mf_gym.wrappers.utils import find_wrapper

__all__ = ["AgentSwitchingWrapper", "CostPenalty", "find_wrapper", "make_chain", "wrap_chain"]
