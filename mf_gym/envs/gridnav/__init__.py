"""GridNav: the paper's model-based experiments, a 21 × 21 grid world below real physics engines.

Navigate from the start cell ``(1, 1)`` to the goal cell ``(19, 19)`` of a 21 m × 21 m arena:
reward ``0`` per step, ``-50`` for hitting a wall or the border (the episode goes on), ``+100``
for reaching the goal (the episode ends). Actions are ``Discrete(4)`` velocity commands, north,
east, south, west, each meant to move the robot one 1 m cell. The state is the position
``(x, y)`` in metres, the same coordinates at every level; the observation is that position
(``Box(0, 21, (2,), float32)`` at every level).

Levels, lowest fidelity first, with their default cost per step (`GRIDNAV_COSTS`):

=========================  ======================================================  =====
level                      what it is                                              cost
=========================  ======================================================  =====
`GridNavGrid`       point robot on cell centres, two walls, optional noise      1
`GridNavPhysics`    pymunk disc with mass and traction, four walls             10
`GridNavBullet`     pybullet cylinder: ground friction, lag, sensor noise     100
=========================  ======================================================  =====

Chains: `make_gridnav` (Grid → Physics, as in the paper) and `make_gridnav3`
(Grid → Physics → Bullet). With ``tabular=True`` (``mf_gym/GridNavTabular-v0``,
``mf_gym/GridNav3Tabular-v0``) the grid level is `GridNavTabular`, which observes its cell
(``Discrete(441)``) as the paper's tabular Σ1 does; a
[`CellIndexMap`][mf_gym.spaces.CellIndexMap] joins it to the pymunk level's positions, so the
chain's observations (the top's ``Box``) and samples are those of the untabular chain, and
``info["level_obs"]`` holds the cell. Down to the grid a state goes to its cell's centre
([`CellCenterMap`][mf_gym.spaces.CellCenterMap]); between the physics levels it crosses unchanged. A
state that lands inside a wall of the target level (a grid cell that is a wall only at the physics
levels) is moved to the nearest position where the robot fits. The chain's ``reward_fn`` and
``terminal_fn`` are those of the top level's layout; they are functions of the states alone and
equal every level's own reward (how hits are recognised: `mf_gym.envs.gridnav.layout`). The
registered ids end episodes after 200 steps.

Example:
    >>> import gymnasium as gym
    >>> import mf_gym
    >>> env = gym.make("mf_gym/GridNav-v0")
    >>> obs, info = env.reset(seed=0)
    >>> chain = env.unwrapped
    >>> obs, *_ = env.step(1)  # east, at the grid level
    >>> obs.tolist(), chain.reward_fn([1.5, 1.5], 1, obs)
    ([2.5, 1.5], 0.0)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mf_gym.core import MultiFidelityEnv
from mf_gym.envs.gridnav.bullet import GridNavBullet
from mf_gym.envs.gridnav.grid import GridNavGrid
from mf_gym.envs.gridnav.layout import (
    ALL_WALLS,
    GOAL_REWARD,
    GRID_WALLS,
    HIT_REWARD,
    GridNavLayout,
    GridNavReward,
)
from mf_gym.envs.gridnav.physics import GridNavPhysics
from mf_gym.envs.gridnav.tabular import GridNavTabular
from mf_gym.spaces import CellCenterMap, CellIndexMap, Grid, IdentityMap

__all__ = [
    "ALL_WALLS",
    "GOAL_REWARD",
    "GRIDNAV3_PLANNER_RESOLUTION",
    "GRIDNAV_COSTS",
    "GRID_WALLS",
    "HIT_REWARD",
    "GridNavBullet",
    "GridNavGrid",
    "GridNavLayout",
    "GridNavPhysics",
    "GridNavReward",
    "GridNavTabular",
    "make_gridnav",
    "make_gridnav3",
]

#: Default cost of one sample per GridNav level (grid, pymunk, pybullet).
GRIDNAV_COSTS = (1.0, 10.0, 100.0)


def _grid_level(
    noise: float, diagonals: bool, render_mode: str | None, tabular: bool, layout: GridNavLayout
) -> tuple[GridNavGrid, list[CellIndexMap | None] | None]:
    """The grid level, and the observation map to the physics level (``None``: the same
    positions at both)."""
    if not isinstance(tabular, bool | np.bool_):
        raise TypeError(f"tabular must be True or False, got {tabular!r}")
    if not tabular:
        return GridNavGrid(noise, diagonals=diagonals, render_mode=render_mode), None
    level = GridNavTabular(noise, diagonals=diagonals, render_mode=render_mode)
    return level, [CellIndexMap(layout.grid)]


def make_gridnav(
    noise: float = 0.0,
    diagonals: bool = False,
    render_mode: str | None = None,
    tabular: bool = False,
    **chain_kwargs: Any,
) -> MultiFidelityEnv:
    """The paper's grid chain: a 21 × 21 grid world with two walls, then pymunk with four.

    Args:
        noise: Displacement noise of the grid level, in cells (the fidelity experiment's knob).
        diagonals: Add the four diagonal moves at every level (``Discrete(8)``).
        render_mode: ``None`` or ``"rgb_array"``, for every level.
        tabular: The grid level observes its cell (`GridNavTabular`, ``Discrete(441)``),
            joined to the pymunk level by a ``CellIndexMap`` (``mf_gym/GridNavTabular-v0``).
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv] (``costs``
            defaults to ``(1, 10)``).

    Returns:
        The bare `MultiFidelityEnv`; ``gym.make`` of its id takes ``switching``, ``cost_penalty``,
        ``switch_penalty`` and ``max_consecutive_switches`` too (see
        [`make_chain`][mf_gym.wrappers.make_chain]).
    """
    layout = GridNavLayout(ALL_WALLS, diagonals=diagonals)
    grid_level, maps = _grid_level(noise, diagonals, render_mode, tabular, layout)
    envs = [grid_level, GridNavPhysics(diagonals=diagonals, render_mode=render_mode)]
    chain_kwargs.setdefault("costs", GRIDNAV_COSTS[:2])
    chain = MultiFidelityEnv(
        envs,
        state_maps=[CellCenterMap(layout.grid)],
        observation_maps=maps,
        reward_fn=GridNavReward(layout),
        terminal_fn=layout.terminal,
        grid=layout.grid,
        **chain_kwargs,
    )
    return chain


#: Planner cells per grid cell along each axis on GridNav3: pybullet's robot moves about 0.93
#: cells a step and drifts inside its cell, and whether a move ends against a wall depends on
#: where in the cell it starts, which a planner on whole cells cannot see; half-cell planner
#: cells resolve it (docs/results.md, "GridNav3").
GRIDNAV3_PLANNER_RESOLUTION = 2


def make_gridnav3(
    noise: float = 0.0,
    diagonals: bool = False,
    render_mode: str | None = None,
    planner_resolution: int = GRIDNAV3_PLANNER_RESOLUTION,
    tabular: bool = False,
    **chain_kwargs: Any,
) -> MultiFidelityEnv:
    """Three levels: the grid world, pymunk, then pybullet (ground friction, lag, sensor noise).

    Args:
        noise: Displacement noise of the grid level, in cells.
        diagonals: Add the four diagonal moves at every level (``Discrete(8)``).
        render_mode: ``None`` or ``"rgb_array"``, for every level.
        planner_resolution: Planner cells per grid cell along each axis (the chain's ``grid``,
            which the model-based learners plan on); 1 plans on the grid's own cells.
        tabular: The grid level observes its cell (`GridNavTabular`), joined to the pymunk
            level by a ``CellIndexMap`` (``mf_gym/GridNav3Tabular-v0``).
        **chain_kwargs: Passed to [`MultiFidelityEnv`][mf_gym.core.MultiFidelityEnv] (``costs``
            defaults to ``(1, 10, 100)``).

    Returns:
        The bare `MultiFidelityEnv`; ``gym.make`` of its id takes ``switching``, ``cost_penalty``,
        ``switch_penalty`` and ``max_consecutive_switches`` too (see
        [`make_chain`][mf_gym.wrappers.make_chain]).
    """
    if isinstance(planner_resolution, bool) or not isinstance(planner_resolution, int):
        raise TypeError(f"planner_resolution must be a whole number, got {planner_resolution!r}")
    if planner_resolution < 1:
        raise ValueError(f"planner_resolution must be at least 1, got {planner_resolution}")
    layout = GridNavLayout(ALL_WALLS, diagonals=diagonals)
    grid_level, maps = _grid_level(noise, diagonals, render_mode, tabular, layout)
    envs = [
        grid_level,
        GridNavPhysics(diagonals=diagonals, render_mode=render_mode),
        GridNavBullet(diagonals=diagonals, render_mode=render_mode),
    ]
    g = layout.grid
    planner_grid = Grid(g.low, g.high, [n * planner_resolution for n in g.shape])
    chain_kwargs.setdefault("costs", GRIDNAV_COSTS)
    chain = MultiFidelityEnv(
        envs,
        state_maps=[CellCenterMap(layout.grid), IdentityMap()],
        observation_maps=None if maps is None else [*maps, None],
        reward_fn=GridNavReward(layout),
        terminal_fn=layout.terminal,
        grid=planner_grid,
        **chain_kwargs,
    )
    return chain
