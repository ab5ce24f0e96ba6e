"""The reference returns that define "near-optimal" on a generated chain.

`reference_returns` plans on the top level's *true* dynamics: from the centre of every cell of a
grid (the chain's planner grid refined ``refine`` times per dimension) it samples each action's
outcome ``samples`` times with the level itself, builds the next-cell table, runs value
iteration with γ = 0.99, and rolls the greedy cell policy out on the real top level from its
own start distribution. The better of the planner grid and its refinement is the reference
(``optimal``): a strong reference rather than a proof of optimality, since a cell policy cannot
do better than its cells. ``failure`` is the return of an episode that never arrives and pays
no penalty (the time limit's worth of step rewards), ``random`` the uniform random policy's
mean return, and ``constant`` the best one-action policy's, for the record (a chain where
that one is near-optimal is `Reference.trivial`). A learner is *near-optimal* when its greedy
return reaches
``optimal - NEAR_OPTIMAL_FRACTION · (optimal - failure)`` (`Reference.near_optimal`): within
10 % of the way from the reference down to never arriving, the same in any reward units. (Not
down to chance: on a chain where a random walk arrives too, chance is nearly optimal and the
criterion would ask for the reference's return to the last bump.)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from mf_gym.spaces import Grid

__all__ = ["NEAR_OPTIMAL_FRACTION", "Reference", "reference_returns", "rollout_return"]

#: How far from the reference toward chance a return may lie and still be near-optimal.
NEAR_OPTIMAL_FRACTION = 0.1
#: Discount of the reference planner: long-sighted, since returns are judged undiscounted.
REFERENCE_GAMMA = 0.99


@dataclass(frozen=True)
class Reference:
    """A generated chain's reference returns at the top level (undiscounted, per episode).

    Attributes:
        optimal: Mean return of the reference policy.
        random: Mean return of the uniform random policy.
        failure: Return of an episode that never arrives and pays no penalty.
        episodes: Episodes each mean is taken over.
        constant: Mean return of the best constant-action policy (one action throughout).
    """

    optimal: float
    random: float
    failure: float
    episodes: int
    constant: float = float("-inf")

    @property
    def near_optimal(self) -> float:
        """The return a learner's greedy policy must reach to count as near-optimal."""
        return self.optimal - NEAR_OPTIMAL_FRACTION * abs(self.optimal - self.failure)

    @property
    def trivial(self) -> bool:
        """Whether one action repeated is already near-optimal (an untrained network's greedy
        policy often is such a policy, so such a chain cannot separate deep learners)."""
        return self.constant >= self.near_optimal


def rollout_return(
    env: gym.Env[Any, Any], act: Callable[[Any], int], episodes: int, seed: int = 0
) -> float:
    """Mean undiscounted return of ``act`` over ``episodes`` episodes seeded ``seed, seed+1, …``."""
    total = 0.0
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        while True:
            obs, r, term, trunc, _ = env.step(act(obs))
            total += float(r)
            if term or trunc:
                break
    return total / episodes


def _cell_policy(
    make_top: Callable[[], gym.Env[Any, Any]], grid: Grid, n_actions: int, samples: int, seed: int
) -> NDArray[np.int64]:
    """The greedy policy of value iteration on ``grid`` with the top level's sampled dynamics."""
    env = make_top()
    env.reset(seed=seed)
    centers = grid.centers()
    n = len(centers)
    P = np.zeros((n, n_actions, n))
    R = np.zeros((n, n_actions))
    done = np.zeros((n, n_actions))
    offsets = np.random.default_rng(seed).uniform(-0.25, 0.25, size=(samples, grid.ndim))
    for c, centre in enumerate(centers):
        for a in range(n_actions):
            for k in range(samples):
                start = centre + offsets[k] * grid.width
                env.reset(options={"state": start})
                _, r, term, _, _ = env.step(a)
                state = env.unwrapped.get_state()  # type: ignore[attr-defined]
                P[c, a, int(grid.cell_of(state))] += 1.0 / samples
                R[c, a] += float(r) / samples
                done[c, a] += float(term) / samples
    V = np.zeros(n)
    for _ in range(5000):
        Q = R + REFERENCE_GAMMA * (1.0 - done) * (P @ V)
        V_new = Q.max(axis=1)
        if np.max(np.abs(V_new - V)) <= 1e-9 * max(1.0, float(np.max(np.abs(V_new)))):
            V = V_new
            break
        V = V_new
    Q = R + REFERENCE_GAMMA * (1.0 - done) * (P @ V)
    return np.asarray(Q.argmax(axis=1), dtype=np.int64)


def reference_returns(
    make_top: Callable[[], gym.Env[Any, Any]],
    grid: Grid,
    n_actions: int,
    failure: float,
    episodes: int = 30,
    samples: int = 6,
    refine: int = 2,
    seed: int = 0,
) -> Reference:
    """The reference and random returns of a chain's top level (see the module).

    Args:
        make_top: Builds a fresh copy of the top level (placeable: ``get_state`` and
            ``reset(options={"state": s})``).
        grid: The chain's planner grid.
        n_actions: Number of discrete actions.
        failure: The return of an episode that never arrives (see the module).
        episodes: Episodes per mean.
        samples: Sampled outcomes per cell and action.
        refine: Also plan on the grid refined this many times per dimension (1: only the grid).
        seed: Seeds the sampling and the episodes.
    """
    env = make_top()
    top: Any = env.unwrapped
    best = -np.inf
    for factor in sorted({1, max(1, int(refine))}):
        g = Grid(grid.low, grid.high, tuple(int(s) * factor for s in grid.shape))
        policy = _cell_policy(make_top, g, n_actions, samples, seed)

        def act(obs: Any, p: NDArray[np.int64] = policy, g: Grid = g) -> int:
            return int(p[int(g.cell_of(top.get_state()))])

        value = rollout_return(env, act, episodes, seed)
        best = max(best, value)
    rng = np.random.default_rng(seed)
    rand = rollout_return(env, lambda obs: int(rng.integers(n_actions)), episodes, seed)

    def always(action: int) -> Callable[[Any], int]:
        return lambda obs: action

    constant = max(rollout_return(env, always(a), episodes, seed) for a in range(n_actions))
    return Reference(float(best), float(rand), float(failure), int(episodes), float(constant))
