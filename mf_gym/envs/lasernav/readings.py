"""What a planner needs on LaserNav when the state it plans over is the laser readings.

Every model-based learner treats the observation as the state, and a LaserNav observation is the
``n_beams`` readings, not the pose. This module gives the planning inputs of docs/algorithms.md
(What a planner needs) on the readings (as the paper's GP-VI-MFRL plans on laser readings):

* `ReadingReward`: the reward the levels pay, written on the next readings: their sum, or
  `COLLISION_REWARD` in the collision region;
* `reading_terminal`: the collision region, where an episode ends;
* `reading_grid`: a few bins per beam, the lowest bin being exactly the collision region.

**The collision region.** A level ends an episode when the robot's disc (radius `ROBOT_RADIUS`,
0.2 m) touches an edge at the end of a step, and one step moves the robot `STEP_LENGTH`
(0.1 m). The readings cannot tell "touching now" from "about to touch": a beam measures the
distance from the robot's centre along its own direction only, and the step ends where the
robot already is. The region is therefore the smallest reading below
``COLLISION_DISTANCE = ROBOT_RADIUS + STEP_LENGTH`` (0.3 m): a reading that short means an edge
within one step of the disc along that beam, so the next step can end in a collision; and every
collision the fan sees head on leaves a reading below the radius, inside the region. A collision
outside the fan (±67.5° about the heading), a sideways graze, reads nothing close.
``benchmarks/model_based.py --readings`` measures on real transitions how often the region
agrees with the levels' collisions.

Example:
    >>> grid = reading_grid(7)
    >>> grid.shape, [round(float(c), 3) for c in grid.center([0, 1, 2])[:, -1]]
    ((3, 3, 3, 3, 3, 3, 3), [-0.875, 1.475, 3.825])
    >>> reading_terminal(np.array([2.0, 2.0, 0.25, 5.0, 5.0, 5.0, 5.0]))
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mf_gym.envs.lasernav.arena import MAX_RANGE, MIN_RANGE, ROBOT_RADIUS
from mf_gym.envs.lasernav.base import COLLISION_REWARD, CONTROL_PERIOD, LINEAR_SPEED
from mf_gym.spaces import Grid

__all__ = [
    "COLLISION_DISTANCE",
    "READING_BINS",
    "STEP_LENGTH",
    "ReadingReward",
    "reading_grid",
    "reading_terminal",
]

#: Distance one step covers [m] (constant speed × control period).
STEP_LENGTH = LINEAR_SPEED * CONTROL_PERIOD
#: A reading below this [m] puts an edge within one step of the robot's disc: the collision
#: region of the readings (see the module docstring).
COLLISION_DISTANCE = ROBOT_RADIUS + STEP_LENGTH
#: Default bins per beam of `reading_grid` (7 beams: 3^7 = 2187 cells).
READING_BINS = 3


def _readings(s: ArrayLike) -> NDArray[np.float64]:
    """``s`` as an array of readings, ``(d,)`` or ``(N, d)``, checked to be finite."""
    r = np.asarray(s, dtype=np.float64)
    if r.ndim not in (1, 2) or r.shape[-1] < 1:
        raise ValueError(f"readings must have shape (n_beams,) or (N, n_beams), got {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError(f"readings must be finite, got {r.tolist()}")
    return r


def reading_terminal(s: ArrayLike) -> Any:
    """Whether readings lie in the collision region: the smallest below `COLLISION_DISTANCE`.

    Args:
        s: Readings, shape ``(n_beams,)`` or ``(N, n_beams)``.

    Returns:
        A bool for one set of readings, a bool array of shape ``(N,)`` for several.

    Raises:
        ValueError: When ``s`` is not a finite vector or matrix of readings.
    """
    r = _readings(s)
    out = r.min(axis=-1) < COLLISION_DISTANCE
    return bool(out) if r.ndim == 1 else out


class ReadingReward:
    """``reward_fn(s, a, s_next)`` on readings: the sum of ``s_next``, or `COLLISION_REWARD`
    where ``s_next`` is in the collision region (`reading_terminal`).

    The levels pay the sum of the readings and −50 on a collision; a planner that only sees
    readings pays the collision on entering the region instead. The reward depends on
    ``s_next`` only, which ``next_state_only`` says, so a planner may tabulate it per next cell
    (``(n_cells,)``) rather than per transition (``(n_cells, n_actions, n_cells)``).

    Takes one transition (returns a float) or a batch: ``s_next`` of shape ``(N, n_beams)``
    (returns ``(N,)``); ``s`` and ``a`` are not used.

    Example:
        >>> reward = ReadingReward()
        >>> reward(None, 9, np.full(7, 2.0))
        14.0
        >>> reward(None, 9, np.array([2.0, 2.0, 0.1, 2.0, 2.0, 2.0, 2.0]))
        -50.0
    """

    #: The reward depends on ``s_next`` only.
    next_state_only = True

    def __call__(self, s: Any, a: Any, s_next: ArrayLike) -> Any:
        r = _readings(s_next)
        value = np.where(
            r.min(axis=-1) < COLLISION_DISTANCE, COLLISION_REWARD, r.sum(axis=-1, dtype=np.float64)
        )
        return float(value) if r.ndim == 1 else value

    def __repr__(self) -> str:
        return "ReadingReward()"


def reading_grid(
    n_beams: int = 7, bins: int = READING_BINS, beams: Sequence[int] | None = None
) -> Grid:
    """A grid over the readings: ``bins`` equal bins per beam, the lowest the collision region.

    The bins have width ``w = (MAX_RANGE - COLLISION_DISTANCE) / (bins - 1)`` and the lowest
    ends at `COLLISION_DISTANCE`, so it starts below the shortest reading (`MIN_RANGE`): a
    cell is terminal (its centre in the region) exactly when one of its beams lies in the lowest
    bin, and the planner sees collisions although the grid is uniform. With 3 bins: 2.35 m
    wide, ``[-2.05, 0.3)``, ``[0.3, 2.65)``, ``[2.65, 5]``.

    Args:
        n_beams: Number of beams (the grid's dimension).
        bins: Bins per beam, at least 2.
        beams: Only these beams get ``bins`` bins; every other one is a single cell over the
            readings' range, ``[MIN_RANGE, MAX_RANGE]`` (``None``: every beam is binned). A
            laser of many beams whose cheap level reads a few (``mf_gym/LaserNav7Under180-v0``)
            plans on the cheap level's beams: ``bins ** len(beams)`` cells.

    Returns:
        The grid; it has ``bins ** n_beams`` cells (the number can be far too large to plan
        on: 3 bins over 180 beams is 3^180; a learner says so).

    Raises:
        ValueError: When ``n_beams`` is below 1 or ``bins`` below 2.
    """
    if int(n_beams) != n_beams or n_beams < 1:
        raise ValueError(f"n_beams must be a positive whole number, got {n_beams}")
    if int(bins) != bins or bins < 2:
        raise ValueError(
            f"bins must be a whole number of at least 2 (the collision bin and one more), got "
            f"{bins}"
        )
    width = (MAX_RANGE - COLLISION_DISTANCE) / (bins - 1)
    low = COLLISION_DISTANCE - width
    assert low < MIN_RANGE
    n = int(n_beams)
    if beams is None:
        return Grid(low=np.full(n, low), high=np.full(n, MAX_RANGE), shape=(int(bins),) * n)
    binned = np.zeros(n, dtype=bool)
    binned[np.asarray(beams, dtype=np.int64)] = True
    lows = np.where(binned, low, MIN_RANGE)
    return Grid(low=lows, high=np.full(n, MAX_RANGE), shape=np.where(binned, int(bins), 1))
