"""The rl_zoo3 recipe of docs/chains-from-gymnasium.md: train DQN on an mf_gym chain with agent
switching, then ``rl_zoo3.enjoy`` the result (both as subprocesses, as a user runs them)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rl_zoo3")

ENV = "mf_gym/CartPoleMF-v0"
COMMON = ["--algo", "dqn", "--env", ENV, "--gym-packages", "mf_gym"]
AGENT = ["--env-kwargs", "switching:'agent'"]


def _run(args: list[str], cwd: Path) -> str:
    done = subprocess.run(
        [sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return done.stdout


def test_rl_zoo3_trains_and_enjoys_a_chain_with_agent_switching(tmp_path: Path) -> None:
    train = ["rl_zoo3.train", *COMMON, *AGENT, "-n", "300", "--eval-freq", "-1", "--seed", "0"]
    _run([*train, "--log-folder", "logs", "-params", "learning_starts:50"], tmp_path)
    run_dir = tmp_path / "logs" / "dqn" / "mf_gym-CartPoleMF-v0_1"
    assert (run_dir / "mf_gym-CartPoleMF-v0.zip").exists()
    out = _run(
        ["rl_zoo3.enjoy", *COMMON, *AGENT, "-f", "logs", "-n", "50", "--no-render"], tmp_path
    )
    assert "Episodes" in out or "Mean reward" in out
