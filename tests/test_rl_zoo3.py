"""The rl_zoo3 recipe of docs/chains-from-gymnasium.md: train DQN on an mf_gym chain with agent
switching, then ``rl_zoo3.enjoy`` the result.

The default run calls both commands' entry points (``rl_zoo3.train.train`` and
``rl_zoo3.enjoy.enjoy``, what ``python -m`` runs) in the test process with the recipe's
arguments: the same code path without two fresh interpreters, whose start and imports cost
about 4 s of CPU each. The slow tier runs the two commands as subprocesses, as a user runs them.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

if importlib.util.find_spec("rl_zoo3") is None:  # without importing it in every worker
    pytest.skip("rl_zoo3 is not installed", allow_module_level=True)

ENV = "mf_gym/CartPoleMF-v0"
COMMON = ["--algo", "dqn", "--env", ENV, "--gym-packages", "mf_gym"]
AGENT = ["--env-kwargs", "switching:'agent'"]
TRAIN = ["rl_zoo3.train", *COMMON, *AGENT, "-n", "300", "--eval-freq", "-1", "--seed", "0"]
TRAIN += ["--log-folder", "logs", "-params", "learning_starts:50"]
ENJOY = ["rl_zoo3.enjoy", *COMMON, *AGENT, "-f", "logs", "-n", "50", "--no-render"]
RUN_DIR = Path("logs") / "dqn" / "mf_gym-CartPoleMF-v0_1"


def _check(tmp_path: Path, enjoyed: str) -> None:
    assert (tmp_path / RUN_DIR / "mf_gym-CartPoleMF-v0.zip").exists()
    assert "Episodes" in enjoyed or "Mean reward" in enjoyed


def test_rl_zoo3_trains_and_enjoys_a_chain_with_agent_switching(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from rl_zoo3.enjoy import enjoy
    from rl_zoo3.train import train

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", TRAIN)
    train()
    capsys.readouterr()
    monkeypatch.setattr(sys, "argv", ENJOY)
    enjoy()
    _check(tmp_path, capsys.readouterr().out)


def _run(args: list[str], cwd: Path) -> str:
    done = subprocess.run(
        [sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return done.stdout


@pytest.mark.slow  # two fresh interpreters, about 9 s of CPU
def test_rl_zoo3_commands_train_and_enjoy_in_fresh_processes(tmp_path: Path) -> None:
    _run(TRAIN, tmp_path)
    _check(tmp_path, _run(ENJOY, tmp_path))
