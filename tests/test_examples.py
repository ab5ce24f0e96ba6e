"""Every tutorial in ``examples/`` runs in its ``--smoke`` mode, so the docs never rot.

Each script runs in a fresh interpreter inside a temporary folder; the test checks that it exits
with status 0 and writes the files it promises.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: script -> (extra arguments, files it must write, relative to the temporary folder)
CASES: dict[str, tuple[list[str], list[str]]] = {
    "custom_chain.py": ([], []),
    "gpvi_gridnav.py": (["--out", "figures"], ["figures/gpvi_gridnav_std.png"]),
    "gpq_lasernav.py": ([], []),
    "agent_switching_ppo.py": ([], []),
    "sparse_lasernav180.py": ([], []),
    "mf_dqn.py": ([], []),
}


def test_every_example_is_tested() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CASES)


@pytest.mark.parametrize("script", sorted(CASES))
def test_example_smoke(script: str, tmp_path: Path) -> None:
    args, outputs = CASES[script]
    env = dict(os.environ, MPLBACKEND="Agg", SDL_VIDEODRIVER="dummy")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), "--smoke", *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, f"{script} failed:\n{proc.stdout}\n{proc.stderr}"
    assert proc.stdout.strip(), f"{script} printed nothing"
    for rel in outputs:
        path = tmp_path / rel
        assert path.is_file() and path.stat().st_size > 0, f"{script} did not write {rel}"
