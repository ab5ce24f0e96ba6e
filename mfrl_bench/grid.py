"""The one builder of an experiment's trials: rows (a learner on a chain with its settings, one
curve of the experiment's plots) × seeds → :class:`~mfrl_bench.spec.Trial` s.

Every experiment lists its rows and hands them to :func:`trial_grid`, which walks the rows in
order and each row's seeds in order, so the trials (and the results, and the tables built from
them) come in the order the experiment lists its rows.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

from mfrl_bench.spec import Trial

__all__ = ["Row", "chain_rows", "trial_grid"]

#: The fields of a trial that a row's ``settings`` may set (the rest are the row's own, or the
#: grid's: ``experiment`` and ``seed``).
_SETTINGS = frozenset(f.name for f in fields(Trial)) - {
    "experiment",
    "learner",
    "env_id",
    "steps",
    "seed",
    "label",
    "params",
}


@dataclass(frozen=True)
class Row:
    """One row of an experiment: a learner on a chain with its budget and settings.

    Attributes:
        learner: The learner's command-line name.
        env_id: The chain's registered id.
        steps: The sample budget (:class:`~mfrl_bench.spec.Trial`'s ``steps``).
        label: The curve the row's trials belong to.
        params: Learner parameters, over the chain's defaults.
        settings: The trial's other fields by name (``env_kwargs``, ``top_steps``,
            ``eval_every``, ``eval_episodes``, ``eval_max_steps``, ``extras``, ``max_probes``).
        seeds: Run at most this many of the grid's seeds (the first ones; ``None``: all).

    Raises:
        ValueError: For a name in ``settings`` that is not such a field, or ``seeds`` below 0.

    Example:
        >>> Row("gpq", "mf_gym/ChainWalk-v0", 60, settings={"eval_evry": 20})  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: a row's settings are fields of a trial; 'eval_evry' is not one of: ...
    """

    learner: str
    env_id: str
    steps: int
    label: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    seeds: int | None = None

    def __post_init__(self) -> None:
        for name in self.settings:
            if name not in _SETTINGS:
                raise ValueError(
                    f"a row's settings are fields of a trial; {name!r} is not one of: "
                    + ", ".join(sorted(_SETTINGS))
                )
        if self.seeds is not None and self.seeds < 0:
            raise ValueError(f"a row's seeds must be >= 0, got {self.seeds}")


def trial_grid(experiment: str, rows: Iterable[Row], seeds: Sequence[int]) -> list[Trial]:
    """The trials of ``rows`` × ``seeds``: row by row, each row's seeds in order.

    Example:
        >>> rows = [Row("gpq", "mf_gym/ChainWalk-v0", 60, "a"), Row("gpq-mfrl", "c", 90, seeds=1)]
        >>> [(t.label or t.learner, t.seed) for t in trial_grid("demo", rows, [0, 1])]
        [('a', 0), ('a', 1), ('gpq-mfrl', 0)]
    """
    return [
        Trial(
            experiment,
            row.learner,
            row.env_id,
            row.steps,
            s,
            params=row.params,
            label=row.label,
            **row.settings,
        )
        for row in rows
        for s in list(seeds)[: row.seeds]
    ]


#: One row of a chain's table: ``(label, learner, steps, params, top_steps)``.
ChainRow = tuple[str, str, int, dict[str, Any], int | None]


def chain_rows(
    env_id: str,
    chain_label: str,
    rows: Iterable[ChainRow],
    settings: Mapping[str, Any],
    seeds: int | None = None,
) -> list[Row]:
    """The rows of one chain from its table's ``(label, learner, steps, params, top_steps)``,
    labelled ``"<chain_label>: <label>"``, each with ``settings`` (and its ``top_steps``).

    Example:
        >>> [r.label for r in chain_rows("c", "C", [("GPQ", "gpq", 60, {}, None)], {})]
        ['C: GPQ']
    """
    return [
        Row(
            learner,
            env_id,
            steps,
            f"{chain_label}: {label}",
            params,
            {**settings, "top_steps": top},
            seeds,
        )
        for label, learner, steps, params, top in rows
    ]
