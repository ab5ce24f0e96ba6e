"""What a trial and an experiment are: the benchmark's types, and its usage errors.

The leaf of the benchmark: it imports nothing else of ``mfrl_bench`` (nor of the library), so
every other module can import it at the top. :mod:`mfrl_bench.trials` runs a :class:`Trial`,
:mod:`mfrl_bench.registry` collects the :class:`Experiment` s, :mod:`mfrl_bench.backends` runs
many trials and caches their results under :attr:`Trial.key`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = [
    "EXTRAS",
    "HOLD_EXTRA",
    "STOP_EXTRA",
    "Experiment",
    "Result",
    "Trial",
    "UnknownNameError",
    "UsageError",
    "hold_extra",
    "parse_hold",
]

#: One trial's result, as :func:`mfrl_bench.trials.run_trial` returns it.
Result = dict[str, Any]

#: Extras a trial can ask to record at every evaluation.
EXTRAS = ("std_map", "levels")
#: The extra that stops a trial once its greedy return reaches the chain's near-optimal return
#: (chains with a reference, `mf_gym.random_chain`); the policy is then evaluated only after new
#: top-level samples.
STOP_EXTRA = "stop_near_optimal"
#: The prefix of the extra that stops a trial once its greedy return has reached a target
#: and held it: ``"hold=475.0x2"`` stops after two consecutive evaluations at 475 or more (the
#: ``solve`` experiment; the target is the task's solved threshold).
HOLD_EXTRA = "hold="


def hold_extra(target: float, checks: int) -> str:
    """The extra that stops a trial once ``checks`` consecutive evaluations reach ``target``.

    Example:
        >>> hold_extra(-200.0, 2), parse_hold(("levels", hold_extra(-200.0, 2)))
        ('hold=-200.0x2', (-200.0, 2))
    """
    return f"{HOLD_EXTRA}{float(target)!r}x{int(checks)}"


def parse_hold(extras: Sequence[str]) -> tuple[float, int] | None:
    """``(target, checks)`` of a trial's hold extra (`hold_extra`), ``None`` without one."""
    for extra in extras:
        if extra.startswith(HOLD_EXTRA):
            target, _, checks = extra.removeprefix(HOLD_EXTRA).rpartition("x")
            return float(target), int(checks)
    return None


class UsageError(ValueError):
    """A mistake in what the user asked for: ``mfrl`` prints the message in one line, exits 2."""


class UnknownNameError(UsageError):
    """A name the command does not know; the message lists the valid ones."""

    def __init__(self, what: str, name: str, choices: list[str] | tuple[str, ...]) -> None:
        super().__init__(f"unknown {what} {name!r}; choose from: {', '.join(choices)}")
        self._init_args = (what, name, tuple(choices))

    def __reduce__(self) -> tuple[Any, ...]:
        # raised in worker processes too: pickle with the constructor's arguments
        return (type(self), self._init_args)


@dataclass(frozen=True)
class Trial:
    """Everything that defines one run.

    Attributes:
        experiment: The experiment id it belongs to (or ``"run"``).
        learner: The learner's command-line name (see :mod:`mfrl_bench.registry`).
        env_id: The chain's registered id.
        steps: Sample budget: over all levels for a multi-fidelity learner, top-level samples for
            a baseline (its simulator phase comes on top).
        seed: Seeds the learner, the chain and the evaluation copy.
        env_kwargs: Passed to ``gym.make`` (e.g. ``{"noise": 0.2}``).
        params: Learner parameters, over the chain's defaults.
        label: The curve this trial belongs to in the experiment's plots.
        top_steps: Stop once this many top-level samples were taken (``None``: the budget only).
        eval_every: Samples between two greedy evaluations.
        eval_episodes: Episodes per evaluation.
        eval_max_steps: Cap on the length of an evaluation episode (``None``: the chain's).
        extras: What else to record: ``"std_map"`` (top-level posterior std per cell, grid
            learners) and ``"levels"`` (per level: sum of V and mean std over probe states);
            and when to stop (:data:`STOP_EXTRA`, :func:`hold_extra`).
        max_probes: ``"levels"`` only: evaluate on at most this many probe states, evenly
            spaced through the probe grid (``None``: all of them; the paper's 2187 on LaserNav).
    """

    experiment: str
    learner: str
    env_id: str
    steps: int
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    top_steps: int | None = None
    eval_every: int = 100
    eval_episodes: int = 1
    eval_max_steps: int | None = None
    extras: tuple[str, ...] = ()
    max_probes: int | None = None

    @property
    def key(self) -> str:
        """A stable file name for the trial's result (its settings, hashed).

        Example:
            >>> Trial("run", "gpq", "mf_gym/ChainWalk-v0", 60, 0).key
            'gpq-s0-3dff465782'
        """
        text = json.dumps(asdict(self), sort_keys=True, default=str)
        digest = hashlib.sha1(text.encode()).hexdigest()[:10]
        name = self.label or self.learner
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
        return f"{safe}-s{self.seed}-{digest}"


@dataclass(frozen=True)
class Experiment:
    """An experiment (docs/algorithms.md): its trials and the analysis that turns results into
    files.

    Attributes:
        name: The experiment id (``mfrl reproduce NAME``).
        description: One line for ``mfrl list``.
        make_trials: ``make_trials(seeds, smoke)``: the trials, ``smoke`` shrinking them to
            seconds.
        analyse: ``analyse(results, out_dir)``: writes PNGs, CSVs and ``summary.md``; returns
            the names of the files written.
        default_seeds: Seeds when ``--seeds`` is not given.
    """

    name: str
    description: str
    make_trials: Any
    analyse: Any
    default_seeds: int = 5
