"""The ``mfrl`` command: every experiment in smoke mode, resuming, bad arguments, run, Ray."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mfrl_bench.backends import result_path, run_trials
from mfrl_bench.cli import main, reproduce
from mfrl_bench.convergence import (
    convergence_index,
    samples_to_convergence,
    samples_to_target,
)
from mfrl_bench.registry import experiment, experiments
from mfrl_bench.tables import convergence_rows, top_samples_to_best
from mfrl_bench.trials import Trial, run_trial

EXPERIMENTS = list(experiments())


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _md_table(text: str) -> list[dict[str, str]]:
    """The first markdown table of ``text``, as rows of strings."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("|"))
    block = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        block.append(ln)
    keys = _cells(block[0])
    return [dict(zip(keys, _cells(ln), strict=True)) for ln in block[2:]]


def _check_outputs(name: str, folder: Path, files: list[str]) -> None:
    """Figures, tables and a summary, none empty; the summary's table is the summary CSV."""
    kinds = {Path(f).suffix for f in files}
    assert {".png", ".csv", ".md"} <= kinds
    for f in files:
        assert (folder / f).stat().st_size > 0, f
    summary = (folder / "summary.md").read_text()
    assert summary.startswith(f"# {name}")
    with (folder / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert _md_table(summary) == rows


#: A cap on the greedy evaluation episodes of the default run's smoke trials that set none: a
#: smoke run's greedy policy that reaches GridNav's goal does so well within it, one that does
#: not would walk the chain's 200 steps at every evaluation (on GridNav3's physics level about
#: 1.5 s of CPU per trial); the slow tier's full smoke runs them uncapped.
EVAL_CAP = 50


def _capped(t: Trial) -> Trial:
    return t if t.eval_max_steps is not None else dataclasses.replace(t, eval_max_steps=EVAL_CAP)


def _small_smoke_trials(name: str) -> list[Trial]:
    """The experiment's smallest smoke trial of each learner on each chain (every label the
    analysis pairs is there), evaluation episodes capped at :data:`EVAL_CAP` steps;
    cross-fidelity without GridNav3's four trials (about 10 s each: the learner tabulates
    GridNav3's rewards), whose settings ``test_cross_fidelity_smoke_runs_every_chain_and_variant``
    checks; random-chains-tune on its RandomNav chain only (its analysis is random-chains', whose
    test runs both families; the RandomControl half costs about 1.5 s of CPU)."""
    trials = [_capped(t) for t in experiment(name).make_trials([0], True)]
    if name == "cross-fidelity":
        return [t for t in trials if t.env_id != "mf_gym/GridNav3-v0"]
    if name == "random-chains-tune":
        trials = [t for t in trials if t.env_id == "mf_gym/RandomNav-v0"]
    smallest: dict[tuple[str, str], Trial] = {}
    for t in trials:
        key = (t.learner, t.env_id)
        if key not in smallest or t.steps < smallest[key].steps:
            smallest[key] = t
    return [t for t in trials if t in smallest.values()]


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_smoke_writes_figures_tables_summary(name: str, tmp_path: Path) -> None:
    """Every experiment's analysis on a few small smoke trials of its own (every trial of every
    experiment in smoke mode: ``test_smoke_runs_every_trial``, slow)."""
    results = run_trials(_small_smoke_trials(name), tmp_path, progress=False)
    files = experiment(name).analyse(results, tmp_path)
    _check_outputs(name, tmp_path, files)
    if name == "cross-fidelity":
        from mfrl_bench.cross_fidelity import CROSS_CHAINS

        chains = [c for c in CROSS_CHAINS if c != "mf_gym/GridNav3-v0"]
        assert len(chains) == len(CROSS_CHAINS) - 1
        _check_cross_fidelity(tmp_path, files, chains)


@pytest.mark.slow  # about 170 s of CPU over the 17 experiments
@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_smoke_runs_every_trial(name: str, tmp_path: Path) -> None:
    """``mfrl reproduce NAME --smoke --seeds 1``: every trial of the experiment, analysed."""
    files = reproduce(name, tmp_path, seeds=1, smoke=True, progress=False)
    _check_outputs(name, tmp_path, files)
    if name == "cross-fidelity":
        from mfrl_bench.cross_fidelity import CROSS_CHAINS

        _check_cross_fidelity(tmp_path, files, list(CROSS_CHAINS))


def test_resumed_run_skips_finished_trials(tmp_path: Path) -> None:
    ran: list[Trial] = []
    reproduce("value-change", tmp_path, seeds=1, smoke=True, progress=False, on_run=ran.append)
    assert len(ran) == 1
    path = result_path(tmp_path, ran[0])
    mtime = path.stat().st_mtime_ns
    reproduce("value-change", tmp_path, seeds=1, smoke=True, progress=False, on_run=ran.append)
    assert len(ran) == 1 and path.stat().st_mtime_ns == mtime
    path.unlink()
    reproduce("value-change", tmp_path, seeds=1, smoke=True, progress=False, on_run=ran.append)
    assert len(ran) == 2 and path.exists()


def test_parallel_processes_resume(tmp_path: Path) -> None:
    trials = [Trial("t", "gpq-mfrl", "mf_gym/ChainWalk-v0", 60, s, eval_every=20) for s in range(3)]
    done = run_trials(trials[:1], tmp_path, jobs=2, progress=False)
    ran: list[Trial] = []
    results = run_trials(trials, tmp_path, jobs=2, progress=False, on_run=ran.append)
    assert ran == trials[1:]
    _assert_same(done[0], results[0])


@pytest.mark.parametrize(
    ("argv", "valid"),
    [
        (["run", "nope"], "gpvi-mfrl"),
        (["run", "gpvi", "--env", "mf_gym/Nope-v0"], "mf_gym/GridNav-v0"),
        (["run", "gpvi", "--param", "nope=1"], "sigma_th"),
        (["reproduce", "nope"], "switching"),
    ],
)
def test_bad_arguments_exit_2_listing_choices(
    argv: list[str], valid: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "choose from" in err and valid in err


def test_bad_backend_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["compare", "--backend", "nope"])
    assert exc.value.code == 2
    assert "local" in capsys.readouterr().err


def test_run_saves_model_logs_and_switches(tmp_path: Path) -> None:
    import gymnasium as gym

    from mf_agents.model_based import GPVIMFRL

    argv = ["run", "gpvi-mfrl", "--env", "mf_gym/ChainWalk-v0", "--steps", "200"]
    assert main([*argv, "--param", "sigma_th=0.3", "--out", str(tmp_path)]) == 0
    for name in ("model.zip", "progress.csv", "switches.csv"):
        assert (tmp_path / name).exists(), name
    with (tmp_path / "switches.csv").open() as f:
        switches = list(csv.DictReader(f))
    assert switches and set(switches[0]) == {"step", "from_level", "to_level", "reason"}
    model = GPVIMFRL.load(tmp_path / "model.zip", env=gym.make("mf_gym/ChainWalk-v0"))
    assert model.predict(np.array([2.0], dtype=np.float32))[0] in (0, 1)


def test_list_and_demo(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "gpq-mfrl" in out and "vi-vs-q" in out and "mf_gym/LaserNav-v0" in out
    for exp in experiments().values():
        assert f"  {exp.name:<14} {exp.description}" in out
    assert main(["demo", "--steps", "20"]) == 0


def test_registry_collects_each_module_experiments_once() -> None:
    import importlib

    from mfrl_bench.registry import EXPERIMENT_MODULES

    defined = [
        e.name
        for m in EXPERIMENT_MODULES
        for e in importlib.import_module(f"mfrl_bench.{m}").EXPERIMENTS
    ]
    assert defined == EXPERIMENTS  # in module order, none lost, none twice
    assert EXPERIMENTS == [
        "switching",
        "heatmap",
        "fidelity",
        "thresholds",
        "value",
        "gridnav3",
        "kernel",
        "reward",
        "value-change",
        "sparse",
        "vi-vs-q",
        "cross-fidelity",
        "deep",
        "suite",
        "highway",
        "random-chains",
        "random-chains-tune",
        "solve",
    ]
    assert all(experiment(n).name == n and experiment(n).description for n in EXPERIMENTS)


def test_convergence_definition() -> None:
    assert convergence_index([0.0, 50.0, 100.0, 100.0, 100.0]) == 2
    assert convergence_index([100.0, 100.0, 100.0]) == 0
    assert convergence_index([0.0, 100.0, 0.0, 100.0, 0.0]) == 4  # never settles: the budget
    assert samples_to_convergence([0, 10, 20, 30], [-50.0, 96.0, 100.0, 100.0]) == 10.0


def test_samples_to_target_counts_a_run_stuck_on_a_poor_policy_at_its_budget() -> None:
    assert samples_to_target([0, 10, 20], [0.0, 97.0, 100.0], 100.0) == (10.0, True)
    assert samples_to_target([0, 10, 20], [100.0, 100.0, 0.0], 100.0) == (20.0, False)
    with pytest.raises(ValueError, match="as many samples as returns"):
        samples_to_target([0, 10], [1.0], 100.0)

    def run(label: str, top: list[int], g: list[float]) -> dict[str, Any]:
        curve = {"top": top, "step": top, "greedy_return": g, "value": [0.0] * len(g)}
        return {"trial": {"label": label, "learner": label}, "curve": curve}

    # "fast" settles early on a policy that never reaches the goal; "slow" gets there
    groups = {
        "fast": [run("fast", [0, 10, 20, 30, 40], [-5.0, 0.0, 0.0, 0.0, 0.0])],
        "slow": [run("slow", [0, 10, 20, 30, 40], [-5.0, 0.0, 100.0, 100.0, 100.0])],
    }
    assert top_samples_to_best(groups) == {"fast": [(40.0, False)], "slow": [(20.0, True)]}
    rows, means = convergence_rows(groups)
    assert means == {"fast": 10.0, "slow": 20.0}  # by convergence alone "fast" looks better
    assert rows[0]["top samples to the best return"] == "40 ± 0 (1 never: a lower bound)"
    assert rows[1]["top samples to the best return"] == "20 ± 0"


def _assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a["trial"] == b["trial"]
    assert a["switches"] == b["switches"]
    np.testing.assert_array_equal(a["samples_per_fidelity"], b["samples_per_fidelity"])
    np.testing.assert_array_equal(a["top_rewards"], b["top_rewards"])
    for key in a["curve"]:
        if key != "wall":
            np.testing.assert_array_equal(a["curve"][key], b["curve"][key], err_msg=key)


def test_trials_are_deterministic_per_seed() -> None:
    trial = Trial("t", "gpq-mfrl", "mf_gym/ChainWalk-v0", 80, 3, eval_every=20)
    _assert_same(run_trial(trial), run_trial(trial))


@pytest.mark.slow  # starting Ray costs about 8 s of one worker; the local backend is tested here
def test_ray_backend_equals_local(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    trials = [Trial("t", "gpvi-mfrl", "mf_gym/ChainWalk-v0", 80, s, eval_every=20) for s in (0, 1)]
    local = run_trials(trials, tmp_path / "local", progress=False)
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_trials(trials, tmp_path / "ray", backend="ray", progress=False)
    finally:
        ray.shutdown()
    for a, b in zip(local, remote, strict=True):
        _assert_same(a, b)


@pytest.mark.parametrize("every_trial", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_compare_smoke_writes_figure_and_table(
    every_trial: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``mfrl compare --smoke``: in the default run on two of its seven trials (GP-VI-MFRL and
    GP-VI with their defaults, one pair, evaluation capped), the CLI's path from arguments to
    files; the analysis of every pair is the value experiment's (its smoke test runs each
    learner); the slow tier runs all seven trials."""
    if not every_trial:
        from mfrl_bench import model_based

        value_trials = model_based.value_trials

        def one_pair(*args: Any, **kwargs: Any) -> list[Trial]:
            trials = value_trials(*args, **kwargs)
            pair = [t for t in trials if t.learner in ("gpvi-mfrl", "gpvi") and not t.params]
            assert len(pair) == 2
            return [_capped(t) for t in pair]

        monkeypatch.setattr(model_based, "value_trials", one_pair)
    argv = ["compare", "--smoke", "--seeds", "1", "--jobs", "1", "--out", str(tmp_path)]
    assert main(argv) == 0
    for name in ("compare.png", "compare.csv", "ratios.csv", "summary.md"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "gpvi-mfrl" in (tmp_path / "summary.md").read_text()


def test_registry_lists_every_registered_chain() -> None:
    import mf_gym
    from mfrl_bench.registry import CHAINS

    assert set(CHAINS) == set(mf_gym.CHAIN_IDS)


def _check_cross_fidelity(folder: Path, files: list[str], chains: list[str]) -> None:
    """Every chain with every variant in the runs; a ratio row per chain and non-paper variant."""
    from mfrl_bench.cross_fidelity import VARIANTS

    assert {"cross_fidelity.png", "runs.csv", "ratios.csv"} <= set(files)
    with (folder / "runs.csv").open() as f:
        runs = list(csv.DictReader(f))
    assert {(r["env"], r["variant"]) for r in runs} == {(e, v) for e in chains for v in VARIANTS}
    for r in runs:
        assert float(r["total_cost"]) >= float(r["cost_to_conv"]) >= 0.0
    with (folder / "ratios.csv").open() as f:
        assert len(list(csv.DictReader(f))) == len(chains) * (len(VARIANTS) - 1)


def test_cross_fidelity_smoke_runs_every_chain_and_variant() -> None:
    """The smoke grid is every chain × variant; GridNav3's trials keep its short kernel."""
    from mfrl_bench.cross_fidelity import CROSS_CHAINS, VARIANTS

    trials = experiment("cross-fidelity").make_trials([0], True)
    assert {t.label for t in trials} == {
        f"{c.split('/')[1].removesuffix('-v0')} {v}" for c in CROSS_CHAINS for v in VARIANTS
    }
    params = {t.label: t.params for t in trials}
    assert params["GridNav cross+cost"] == {"cross_fidelity": True, "cost_aware": True}
    assert params["LaserNav paper"] == {}
    # GridNav3 keeps the short kernel in every variant
    g3 = params["GridNav3 cross+cost"]
    assert g3["cross_fidelity"] and g3["cost_aware"] and g3["sigma_th"] == 0.3
    assert g3["kernel"].lengthscale == 0.7
