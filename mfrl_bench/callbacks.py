"""The callbacks a trial learns with: the library's greedy evaluation with the trial's settings
(:func:`trial_evaluation`), and the switch history as it happens (:class:`SwitchLog`).

Loaded only where a trial runs (they import Stable-Baselines3). Both read the learner through its
public API (:class:`~mf_agents.common.MultiFidelityAlgorithm`: ``value``, ``level_stats``,
``std_table``, ``switch_history``) and the sample counts from the chain only.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.callbacks import BaseCallback

from mf_agents.common import SwitchEvent
from mf_agents.common.callbacks import GreedyEvaluation
from mfrl_bench.spec import HOLD_EXTRA, STOP_EXTRA, Trial, hold_extra, parse_hold

if TYPE_CHECKING:
    from mf_gym import MultiFidelityEnv

__all__ = [
    "HOLD_EXTRA",
    "STOP_EXTRA",
    "SWITCH_FIELDS",
    "SwitchLog",
    "hold_extra",
    "parse_hold",
    "probe_grid",
    "probe_states",
    "switch_record",
    "trial_evaluation",
]

#: The columns of ``switches.csv`` (and the keys of a result's ``switches`` records).
SWITCH_FIELDS = ("step", "from_level", "to_level", "reason")

#: The paper's probe readings per beam sector (Suryan et al. §5.2: ``{1, 3, 5}^7``), as
#: fractions of the observation space's upper bound (LaserNav: 5 m).
PROBE_FRACTIONS = (0.2, 0.6, 1.0)
#: Beam sectors of the probe grid: 7 as in the paper (3^7 = 2187 probes).
PROBE_SECTORS = 7
#: Random-walk observations the ``levels`` extra falls back to when the grid does not apply.
N_PROBES = 32


def probe_grid(space: gym.spaces.Space[Any]) -> NDArray[np.float64] | None:
    """The paper's probe observations ``{1, 3, 5}^7`` on a laser-like observation space.

    For a ``Box`` of ``d`` non-negative readings with finite upper bounds ``high``, every beam
    sector takes each of ``PROBE_FRACTIONS · high`` (LaserNav: ``{1, 3, 5}`` m). With
    ``d = 7`` (the paper's laser) the sectors are the beams: 3^7 = 2187 probes. With more beams
    (LaserNav180) the fan is cut into 7 contiguous sectors of near-equal width and every beam
    of a sector reads its sector's value: the same 2187 coarse scans, at the finer resolution.
    An observation of fewer than 7 dimensions is no laser fan (GridNav's position, ChainWalk's
    cell): no grid.

    Args:
        space: The chain's observation space.

    Returns:
        Shape ``(2187, d)``, or ``None`` when the space is not a flat ``Box`` of at least 7
        non-negative, bounded readings (the caller then uses random-walk probes).

    Example:
        >>> grid = probe_grid(gym.spaces.Box(0.001, 5.0, (7,)))
        >>> grid.shape, sorted(set(grid[:, 0].tolist()))
        ((2187, 7), [1.0, 3.0, 5.0])
        >>> probe_grid(gym.spaces.Box(0.0, 5.0, (180,))).shape
        (2187, 180)
    """
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        return None
    low = np.asarray(space.low, dtype=np.float64)
    high = np.asarray(space.high, dtype=np.float64)
    if not (np.all(np.isfinite(high)) and np.all(low >= 0) and np.all(high > low)):
        return None
    d = int(space.shape[0])
    if d < PROBE_SECTORS:
        return None
    sectors = PROBE_SECTORS
    levels = np.asarray(PROBE_FRACTIONS)
    codes = np.stack(np.meshgrid(*[np.arange(levels.size)] * sectors, indexing="ij"), -1)
    codes = codes.reshape(-1, sectors)  # (3^sectors, sectors)
    sector_of_beam = (np.arange(d) * sectors) // d
    fractions = levels[codes[:, sector_of_beam]]  # (3^sectors, d)
    return np.clip(fractions * high, low, high)


def switch_record(event: SwitchEvent) -> dict[str, Any]:
    """A switch event as a plain record (``switches.csv`` row, result entry).

    Example:
        >>> switch_record(SwitchEvent(12, 0, 1, "up: window known"))
        {'step': 12, 'from_level': 0, 'to_level': 1, 'reason': 'up: window known'}
    """
    return {k: getattr(event, k) for k in SWITCH_FIELDS}


def _stop_return(env: gym.Env) -> float:
    """The near-optimal return of a chain that has a reference (`mf_gym.GeneratedChain`)."""
    reference = getattr(env.unwrapped, "reference", None)
    if not callable(reference):
        raise ValueError(
            f"the {STOP_EXTRA!r} extra needs a chain with a reference return "
            f"(mf_gym.random_chain), got {type(env.unwrapped).__name__}"
        )
    return float(reference().near_optimal)


def probe_states(trial: Trial, env: gym.Env) -> NDArray[np.float64]:
    """The ``levels`` extra's probe observations on ``env`` (a copy of the trial's chain): the
    paper's probe grid (`probe_grid`; at most ``trial.max_probes`` of it, evenly spaced); where
    it does not apply, observations of a seeded random walk at the lowest level, shape
    ``(N_PROBES, d)``."""
    grid = probe_grid(env.observation_space)
    if grid is not None:
        limit = trial.max_probes
        if limit is not None and limit < len(grid):
            return grid[np.linspace(0, len(grid) - 1, max(int(limit), 1)).round().astype(int)]
        return grid
    seed = trial.seed
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed + 20_000, options={"fidelity": 0})
    n_actions = int(env.action_space.n)  # type: ignore[attr-defined]
    out = []
    for _ in range(N_PROBES):
        out.append(np.asarray(obs, dtype=np.float64))
        obs, _, term, trunc, _ = env.step(int(rng.integers(n_actions)))
        if term or trunc:
            obs, _ = env.reset(options={"fidelity": 0})
    return np.stack(out)


def trial_evaluation(
    trial: Trial, chain: MultiFidelityEnv, act: Callable[[Any], Any] | None = None
) -> GreedyEvaluation:
    """The library's [`GreedyEvaluation`][mf_agents.common.callbacks.GreedyEvaluation] with the
    trial's settings: every ``trial.eval_every`` samples, ``trial.eval_episodes`` episodes on a
    fresh copy of the trial's chain from seed ``trial.seed + 10_000`` on, at most
    ``trial.eval_max_steps`` steps each, learning stopped at ``trial.top_steps`` real samples;
    the extras ``levels`` (at :func:`probe_states`), ``std_map``, :data:`STOP_EXTRA` (at the
    chain's near-optimal return) and :func:`~mfrl_bench.spec.hold_extra`.

    Args:
        trial: The trial being run.
        chain: The chain the learner acts in: the only source of sample counts.
        act: As `GreedyEvaluation` takes it (``None``: the learner's ``predict``).

    Raises:
        ValueError: With :data:`STOP_EXTRA` on a chain without a reference return.
    """
    eval_env = gym.make(trial.env_id, **trial.env_kwargs)
    return GreedyEvaluation(
        chain,
        eval_env,
        eval_every=trial.eval_every,
        n_eval_episodes=trial.eval_episodes,
        seed=trial.seed + 10_000,
        max_steps=trial.eval_max_steps,
        act=act,
        top_steps=trial.top_steps,
        probes=probe_states(trial, eval_env) if "levels" in trial.extras else None,
        std_map="std_map" in trial.extras,
        stop_return=_stop_return(eval_env) if STOP_EXTRA in trial.extras else None,
        hold=parse_hold(trial.extras),
    )


class SwitchLog(BaseCallback):
    """Appends the learner's switch events to ``switches.csv`` as they happen.

    An interrupted or failing run thus keeps the switches it made. The file gets its header
    (:data:`SWITCH_FIELDS`) when the callback is made.

    Args:
        path: The CSV file (created, or emptied).
        history: Returns the learner's switch history so far (in order, growing).
    """

    def __init__(self, path: Path, history: Callable[[], Sequence[SwitchEvent]]) -> None:
        super().__init__()
        self.path = Path(path)
        self.history = history
        self.written = 0
        with self.path.open("w", newline="") as f:
            csv.DictWriter(f, fieldnames=SWITCH_FIELDS).writeheader()

    def flush(self) -> None:
        """Append the events not written yet."""
        events = self.history()
        if len(events) <= self.written:
            return
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=SWITCH_FIELDS)
            writer.writerows(switch_record(e) for e in events[self.written :])
        self.written = len(events)

    def _on_step(self) -> bool:
        self.flush()
        return True

    def _on_training_end(self) -> None:
        self.flush()
