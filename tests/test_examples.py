"""Every tutorial in ``examples/`` runs in its ``--smoke`` mode, so the docs never rot.

The default run executes each script as ``__main__`` (``runpy``) in the test process inside a
temporary folder, and checks that it finishes, prints and writes the files it promises; one fresh
interpreter loads every script's module (its imports and definitions, not its ``main``), so no
script leans on what the test process imported before it. The slow tier runs each script as a
user does, ``python examples/NAME.py --smoke`` in a fresh interpreter (about 2 s of CPU each
for the interpreter and its imports).
"""

from __future__ import annotations

import os
import runpy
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


def _check(script: str, folder: Path, stdout: str) -> None:
    assert stdout.strip(), f"{script} printed nothing"
    for rel in CASES[script][1]:
        path = folder / rel
        assert path.is_file() and path.stat().st_size > 0, f"{script} did not write {rel}"


@pytest.mark.parametrize("script", sorted(CASES))
def test_example_smoke(
    script: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(EXAMPLES / script), "--smoke", *CASES[script][0]])
    try:
        runpy.run_path(str(EXAMPLES / script), run_name="__main__")
    except SystemExit as stop:  # a script may end with sys.exit(0)
        assert stop.code in (None, 0), f"{script} exited with {stop.code}"
    _check(script, tmp_path, capsys.readouterr().out)


def test_every_example_loads_in_a_fresh_interpreter(tmp_path: Path) -> None:
    load = "import runpy, sys\nfor path in sys.argv[1:]:\n    runpy.run_path(path)\n"
    proc = subprocess.run(
        [sys.executable, "-c", load, *(str(EXAMPLES / s) for s in sorted(CASES))],
        cwd=tmp_path,
        env=dict(os.environ, MPLBACKEND="Agg", SDL_VIDEODRIVER="dummy"),
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr


@pytest.mark.slow  # a fresh interpreter per script
@pytest.mark.parametrize("script", sorted(CASES))
def test_example_smoke_in_a_fresh_interpreter(script: str, tmp_path: Path) -> None:
    args, _ = CASES[script]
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
    _check(script, tmp_path, proc.stdout)
