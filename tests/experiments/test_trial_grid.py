"""The one trial-grid builder (``mfrl_bench.grid``): rows × seeds in order, seed caps, settings
checked by name, and every experiment's trials built through it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from mfrl_bench.grid import Row, trial_grid
from mfrl_bench.spec import Trial

BENCH = Path(__file__).resolve().parents[2] / "mfrl_bench"


def test_rows_then_seeds_in_order_with_each_rows_cap() -> None:
    rows = [
        Row("gpq", "mf_gym/ChainWalk-v0", 60, "a", {"window": 4}, {"eval_every": 20}),
        Row("gpq-mfrl", "mf_gym/ChainWalk-v0", 90, "b", seeds=2),
        Row("gpq", "mf_gym/ChainWalk-v0", 60, "c", seeds=0),
    ]
    trials = trial_grid("demo", rows, [3, 1, 2])
    assert [(t.label, t.seed) for t in trials] == [("a", 3), ("a", 1), ("a", 2), ("b", 3), ("b", 1)]
    assert trials[0] == Trial(
        "demo", "gpq", "mf_gym/ChainWalk-v0", 60, 3, params={"window": 4}, label="a", eval_every=20
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"settings": {"seed": 1}}, "'seed' is not one of: env_kwargs"),
        ({"settings": {"label": "x"}}, "'label' is not one of"),
        ({"seeds": -1}, "a row's seeds must be >= 0, got -1"),
    ],
)
def test_a_bad_row_names_the_culprit(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Row("gpq", "mf_gym/ChainWalk-v0", 60, **kwargs)  # type: ignore[arg-type]


def test_experiments_build_their_trials_through_the_grid() -> None:
    """No module of the benchmark but the grid (and ``mfrl run``'s one trial) calls ``Trial``."""
    callers = set()
    for path in sorted(BENCH.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "Trial":
                callers.add(path.name)
    assert callers == {"grid.py", "cli.py"}
