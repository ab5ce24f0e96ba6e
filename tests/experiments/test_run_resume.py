"""``mfrl run --resume``: a run killed with SIGKILL after its first checkpoint, rerun with
``--resume``, ends with what the uninterrupted run of the same seed ends with: the same model
(learned state and greedy actions), switch history, samples per level and logs (timings aside).
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from mf_agents import GPQMFRL
from mfrl_bench.cli import main

CHAIN = "mf_gym/ChainWalk-v0"
RUN = ["run", "gpq-mfrl", "--env", CHAIN, "--steps", "300", "--seed", "1", "--eval-every", "100"]
EVERY = ["--checkpoint-every", "50"]


def _rows(path: Path) -> list[dict[str, str]]:
    """``progress.csv`` without the columns that measure time."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    timed = {"time/fps", "time/time_elapsed"}
    return [{k: v for k, v in r.items() if k not in timed} for r in rows]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return bool(a.shape == b.shape and np.array_equal(a, b))
    return bool(a == b)


def _kill_after_first_checkpoint(out: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "mfrl_bench.cli", *RUN, *EVERY, "--out", str(out)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    latest = out / "checkpoints" / "latest.json"
    deadline = time.monotonic() + 120
    try:
        while not latest.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        assert proc.poll() is None, "the run ended before it could be killed"
        assert latest.exists(), "no checkpoint within two minutes"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "model.zip").exists()


def test_a_sigkilled_run_resumes_to_the_uninterrupted_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    killed, whole = tmp_path / "killed", tmp_path / "whole"
    _kill_after_first_checkpoint(killed)

    assert main([*RUN, *EVERY, "--out", str(killed), "--resume"]) == 0
    resumed_out = capsys.readouterr().out
    assert f"resuming from {killed / 'checkpoints'}" in resumed_out
    assert main([*RUN, *EVERY, "--out", str(whole)]) == 0
    whole_out = capsys.readouterr().out
    # "gpq-mfrl on ...: samples per level [...], N switches, T s": the same but for T
    summary = [
        next(line for line in out.splitlines() if line.startswith("gpq-mfrl on")).rsplit(",", 1)[0]
        for out in (resumed_out, whole_out)
    ]
    assert summary[0] == summary[1]

    assert (killed / "switches.csv").read_text() == (whole / "switches.csv").read_text()
    assert _rows(killed / "progress.csv") == _rows(whole / "progress.csv")
    a = GPQMFRL.load(killed / "model.zip", env=gym.make(CHAIN))
    b = GPQMFRL.load(whole / "model.zip", env=gym.make(CHAIN))
    assert a.samples_per_fidelity.tolist() == b.samples_per_fidelity.tolist()
    assert sum(a.samples_per_fidelity) == 300
    assert a.accounting() == b.accounting()
    assert a.switch_history == b.switch_history and a.switch_history
    assert _same(a._learned_state(), b._learned_state())
    obs = np.asarray([gym.make(CHAIN).reset(seed=s)[0] for s in range(5)])
    assert a.predict(obs)[0].tolist() == b.predict(obs)[0].tolist()


def test_resume_without_a_checkpoint_starts_afresh(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    short = ["run", "gpq-mfrl", "--env", CHAIN, "--steps", "30", "--out", str(tmp_path)]
    assert main([*short, "--checkpoint-every", "0", "--resume"]) == 0
    assert "no checkpoint in" in capsys.readouterr().out
    assert (tmp_path / "model.zip").is_file()
    assert not (tmp_path / "checkpoints").exists()


def test_resume_refuses_the_checkpoint_of_another_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    short = ["run", "gpq-mfrl", "--env", CHAIN, "--steps", "30", "--out", str(tmp_path)]
    assert main([*short, "--checkpoint-every", "10"]) == 0
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([*short, "--seed", "2", "--checkpoint-every", "10", "--resume"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "of another run" in err[0], err
