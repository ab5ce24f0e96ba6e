"""The callbacks a trial learns with: greedy evaluations, and the switch history as it happens.

Loaded only where a trial runs (they import Stable-Baselines3). Both read the learner through its
public API (:class:`~mf_agents.common.MultiFidelityAlgorithm`: ``value``, ``level_stats``,
``std_table``, ``switch_history``) and the sample counts from the chain only.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.callbacks import BaseCallback

from mf_agents.baselines import PinnedFidelity
from mf_agents.common import MultiFidelityAlgorithm, SwitchEvent
from mf_agents.model_based.base import ModelBasedAlgorithm
from mfrl_bench.spec import HOLD_EXTRA, STOP_EXTRA, Trial, hold_extra, parse_hold

if TYPE_CHECKING:
    from mf_gym import MultiFidelityEnv

__all__ = [
    "HOLD_EXTRA",
    "STOP_EXTRA",
    "SWITCH_FIELDS",
    "GreedyEvaluation",
    "SwitchLog",
    "hold_extra",
    "parse_hold",
    "probe_grid",
    "switch_record",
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


class GreedyEvaluation(BaseCallback):
    """Every ``trial.eval_every`` samples: the greedy top-level return and what the plots need.

    The greedy policy runs on a separate copy of the chain pinned at the top level (those samples
    are not counted). Learning stops once ``trial.top_steps`` top-level samples were taken.

    Args:
        trial: The trial being run (its evaluation settings and extras).
        chain: The chain the learner acts in: the only source of sample counts.
        act: The greedy action for a top-level observation (``None``: the calling learner's
            ``predict(obs, deterministic=True)``); an agent that switches levels itself is
            evaluated with its best non-switching action at the top this way.

    Attributes:
        records: One dict per evaluation: ``step`` (samples, all levels), ``top``, ``samples``
            (per level), ``greedy_return``, ``value`` (``V(s0)``, NaN for a learner without
            one), ``wall`` and the trial's extras (``std_map``; ``sum_v`` and ``mean_std``).
    """

    def __init__(
        self,
        trial: Trial,
        chain: MultiFidelityEnv,
        act: Callable[[Any], Any] | None = None,
    ) -> None:
        super().__init__()
        self.trial = trial
        self.chain = chain
        self.act = act
        self.top = chain.n_fidelities - 1
        eval_env = gym.make(trial.env_id, **trial.env_kwargs)
        self.eval_env = PinnedFidelity(eval_env, self.top)
        self.s0 = self.eval_env.reset(seed=trial.seed + 10_000)[0]
        self.records: list[dict[str, Any]] = []
        self.probes = self._probe_states(eval_env) if "levels" in trial.extras else None
        self.stop_return = self._stop_return(eval_env) if STOP_EXTRA in trial.extras else None
        self.reached: dict[str, Any] | None = None
        self.hold = parse_hold(trial.extras)
        self.start = time.perf_counter()
        self._last = -1

    @staticmethod
    def _stop_return(env: gym.Env) -> float:
        """The near-optimal return of a chain that has a reference (`mf_gym.GeneratedChain`)."""
        reference = getattr(env.unwrapped, "reference", None)
        if not callable(reference):
            raise ValueError(
                f"the {STOP_EXTRA!r} extra needs a chain with a reference return "
                f"(mf_gym.random_chain), got {type(env.unwrapped).__name__}"
            )
        return float(reference().near_optimal)

    def _probe_states(self, env: gym.Env) -> Any:
        """The paper's probe grid (`probe_grid`; at most ``trial.max_probes`` of it, evenly
        spaced); where it does not apply, observations of a seeded random walk at the lowest
        level, shape ``(N_PROBES, d)``."""
        grid = probe_grid(env.observation_space)
        if grid is not None:
            limit = self.trial.max_probes
            if limit is not None and limit < len(grid):
                return grid[np.linspace(0, len(grid) - 1, max(int(limit), 1)).round().astype(int)]
            return grid
        seed = self.trial.seed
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

    def _env_action(self, action: Any) -> Any:
        """The learner's action as the evaluation level takes it: an ``int`` for ``Discrete``,
        an array of the space's shape for ``Box`` (continuous-action learners such as MF-SAC)."""
        if isinstance(self.eval_env.action_space, gym.spaces.Discrete):
            return int(np.asarray(action))
        space = self.eval_env.action_space
        return np.asarray(action, dtype=space.dtype).reshape(space.shape)

    def _greedy_return(self) -> float:
        trial = self.trial
        total = 0.0
        for ep in range(trial.eval_episodes):
            obs, _ = self.eval_env.reset(seed=trial.seed + 10_000 + ep)
            t = 0
            while True:
                if self.act is not None:
                    action = self.act(obs)
                else:
                    action, _ = self.model.predict(obs, deterministic=True)
                obs, r, term, trunc, _ = self.eval_env.step(self._env_action(action))
                total += float(r)
                t += 1
                cap = trial.eval_max_steps is not None and t >= trial.eval_max_steps
                if term or trunc or cap:
                    break
        return total / trial.eval_episodes

    def record(self) -> None:
        """Evaluate now, unless nothing was sampled since the last evaluation."""
        samples = np.asarray(self.chain.samples_per_fidelity, dtype=np.int64)
        if int(samples.sum()) == self._last:
            return
        if self.stop_return is not None and self.records:
            # judged on top-level samples: the policy is only checked again once it has new ones
            if int(samples[self.top]) == self.records[-1]["top"]:
                return
        self._last = int(samples.sum())
        # the learner that calls back: a baseline's inner learner (GPQ, DQN) for a baseline
        model = self.model
        learner = model if isinstance(model, MultiFidelityAlgorithm) else None
        rec: dict[str, Any] = {
            "step": int(samples.sum()),
            "top": int(samples[self.top]),
            "samples": samples.tolist(),
            "greedy_return": self._greedy_return(),
            "value": float(learner.value(self.s0)) if learner is not None else np.nan,
            "wall": time.perf_counter() - self.start,
        }
        extras = self.trial.extras
        if "std_map" in extras and isinstance(model, ModelBasedAlgorithm):
            rec["std_map"] = np.asarray(model.std_table()).mean(axis=1)
        if "levels" in extras and learner is not None:
            stats = learner.level_stats(self.probes)
            rec["sum_v"] = [float(x) for x in stats["sum_v"]]
            rec["mean_std"] = [float(x) for x in stats["mean_std"]]
        self.records.append(rec)
        if self.stop_return is not None and self.reached is None:
            if rec["greedy_return"] >= self.stop_return:
                self.reached = rec

    def checkpoint_state(self) -> dict[str, Any]:
        """What a resumed run needs to go on evaluating as this one would (records so far)."""
        return {
            "records": list(self.records),
            "last": self._last,
            "reached": self.reached,
            "elapsed": time.perf_counter() - self.start,
        }

    def restore_state(self, state: dict[str, Any]) -> None:
        """Take over what `checkpoint_state` returned (a run resumed from a checkpoint)."""
        self.records = list(state["records"])
        self._last = int(state["last"])
        self.reached = state["reached"]
        self.start = time.perf_counter() - float(state["elapsed"])

    def _held(self) -> bool:
        """Whether the hold extra's last ``checks`` evaluations all reached its target."""
        if self.hold is None:
            return False
        target, checks = self.hold
        last = self.records[-checks:]
        return len(last) == checks and all(r["greedy_return"] >= target for r in last)

    def _on_training_start(self) -> None:
        if not self.records:
            self.record()

    def _on_step(self) -> bool:
        samples = np.asarray(self.chain.samples_per_fidelity)
        if int(samples.sum()) % self.trial.eval_every == 0:
            self.record()
        if self.reached is not None or self._held():
            return False
        top_steps = self.trial.top_steps
        return not (top_steps is not None and samples[self.top] >= top_steps)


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
