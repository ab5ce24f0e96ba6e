"""GridNav's reward table for the planners equals its reward called on every entry."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mf_gym  # noqa: F401  (registers the chains)
from mf_gym import Grid


@pytest.mark.parametrize("kwargs", [{}, {"diagonals": True}])
def test_table_equals_the_reward_on_every_entry(kwargs: dict[str, bool]) -> None:
    chain = gym.make("mf_gym/GridNav-v0", **kwargs).unwrapped
    fn = chain.reward_fn
    # the chain's grid and, with four moves, a finer one (GridNav3 plans on half cells)
    grids = [chain.grid] if kwargs else [chain.grid, Grid([0.0, 0.0], [21.0, 21.0], (42, 21))]
    for grid in grids:
        centers = grid.centers()
        n, A = len(centers), int(chain.action_space.n)
        table = fn.table(centers, A)
        S = np.repeat(centers, A * n, axis=0)
        acts = np.tile(np.repeat(np.arange(A), n), n)
        S2 = np.tile(centers, (n * A, 1))
        np.testing.assert_array_equal(table, fn(S, acts, S2).reshape(n, A, n))
        assert (table == -50.0).any() and (table == 100.0).any()
