"""``mfrl`` on a user's mistake: status 2 and one line naming it, never a traceback.

Also what a run keeps when it cannot finish writing (its logs and switches), and a trial cache
file that cannot be read (named, warned, the trial run again).
"""

from __future__ import annotations

import csv
import pickle
from pathlib import Path

import pytest

from mf_agents.common import SwitchEvent
from mfrl_bench.backends import (
    CorruptResultWarning,
    StaleResultWarning,
    code_version,
    load_result,
    result_path,
    run_trials,
    save_result,
)
from mfrl_bench.callbacks import SwitchLog
from mfrl_bench.cli import main, reproduce
from mfrl_bench.registry import learner_spec, parse_params
from mfrl_bench.trials import LearnerParameterError, Trial

CHAIN = ["--env", "mf_gym/ChainWalk-v0"]
RUN = ["run", "gpvi-mfrl", *CHAIN, "--steps", "20"]


def _usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``mfrl argv``; assert status 2 and a single line on stderr; return that line."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and ": error: " in lines[0]
    return lines[0]


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--param", "sigma_th=-1"], "sigma_th=-1"),  # the constructor's ValueError
        (["--param", "sigma_th=abc"], "sigma_th='abc'"),  # float('abc') fails inside
        (["--param", "gamma=2"], "gamma=2"),
        (["--param", "sigma_th"], "KEY=VALUE"),
        (["--param", "=3"], "KEY=VALUE"),
        (["--eval-every", "0"], "--eval-every"),
        (["--seed", "-1"], "--seed"),
        (["--steps", "0"], "--steps"),
        (["--steps", "ten"], "--steps"),
        (["--param", "use_sde=True"], "'use_sde'"),
    ],
)
def test_run_mistakes(
    extra: list[str], named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _usage_error([*RUN, *extra, "--out", str(tmp_path / "run")], capsys)
    assert named in line
    assert not (tmp_path / "run" / "model.zip").exists()


def test_unknown_parameter_lists_only_the_learners_own() -> None:
    valid = learner_spec("gpvi-mfrl").valid_params()
    assert {"sigma_th", "sigma_sum_th", "window", "gamma", "beta"} <= set(valid)
    sb3_internals = {"use_sde", "sde_sample_freq", "policy_kwargs", "learning_rate"}
    assert not sb3_internals & set(valid)
    assert "supported_action_spaces" not in valid and "support_multi_env" not in valid
    # a baseline: its own, `learner`, and the chosen inner learner's
    gpq_inside = set(learner_spec("frozen").valid_params())
    assert {"learner", "sim_samples", "q_init"} <= gpq_inside and "buffer_size" not in gpq_inside
    assert "sim_samples" not in learner_spec("direct").valid_params()
    dqn = learner_spec("direct")
    assert parse_params(["learner=dqn", "buffer_size=100"], dqn)["buffer_size"] == 100
    with pytest.raises(ValueError, match="learner=gpq"):
        parse_params(["learner=gpq", "buffer_size=100"], dqn)


def test_out_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "taken"
    f.write_text("x")
    assert "is a file" in _usage_error([*RUN, "--out", str(f)], capsys)
    assert "cannot create" in _usage_error([*RUN, "--out", str(f / "below")], capsys)
    argv = ["reproduce", "value-change", "--smoke", "--out", str(f)]
    assert "is a file" in _usage_error(argv, capsys)
    assert "is a file" in _usage_error(["compare", "--smoke", "--out", str(f)], capsys)


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "value-change", "--smoke", "--seeds", "0"],
        ["reproduce", "value-change", "--smoke", "--jobs", "0"],
        ["compare", "--smoke", "--seeds", "0"],
        ["compare", "--smoke", "--steps", "0"],
        ["compare", "--smoke", "--top-steps", "-5"],
        ["demo", "--steps", "0"],
        ["demo", "--seed", "-2"],
    ],
)
def test_counts_must_be_positive(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = [] if argv[0] == "demo" else ["--out", str(tmp_path / "o")]
    assert "must be at least" in _usage_error([*argv, *out], capsys)
    assert not (tmp_path / "o").exists()


def test_ray_backend_without_ray(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "ray" else find_spec(name, *a)
    )
    argv = ["reproduce", "value-change", "--smoke", "--backend", "ray", "--out", str(tmp_path)]
    assert "pip install" in _usage_error(argv, capsys)


def test_learner_parameter_error_names_the_parameter_and_pickles() -> None:
    err = LearnerParameterError.rejected(
        "gpq", "mf_gym/ChainWalk-v0", {"window": 0, "gamma": 0.9}, ValueError("window >= 1")
    )
    assert str(err) == "gpq rejected window=0: window >= 1" and err.parameters == {"window": 0}
    back = pickle.loads(pickle.dumps(err))  # raised in worker processes too
    assert str(back) == str(err) and back.parameters == err.parameters
    none = LearnerParameterError.rejected("gpq", "mf_gym/X-v0", {}, ValueError("no grid"))
    assert str(none) == "gpq cannot run on mf_gym/X-v0: no grid"


def test_unwritable_model_keeps_logs_and_switches(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from mf_agents.model_based import GPVIMFRL

    argv = [*RUN[:-1], "200", "--param", "sigma_th=0.3"]
    good, bad = tmp_path / "good", tmp_path / "bad"
    assert main([*argv, "--out", str(good)]) == 0

    def full_disk(self: object, path: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(GPVIMFRL, "save", full_disk)
    capsys.readouterr()
    assert main([*argv, "--out", str(bad)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "model.zip" in err[0] and "progress.csv" in err[0]
    assert not (bad / "model.zip").exists()
    assert (bad / "switches.csv").read_text() == (good / "switches.csv").read_text()
    with (bad / "progress.csv").open() as f:
        assert len(list(csv.DictReader(f))) > 0


def test_switch_log_appends_as_the_run_goes(tmp_path: Path) -> None:
    history: list[SwitchEvent] = []
    log = SwitchLog(tmp_path / "switches.csv", lambda: history)

    def rows() -> list[dict[str, str]]:
        with (tmp_path / "switches.csv").open() as f:
            return list(csv.DictReader(f))

    assert rows() == []
    history.append(SwitchEvent(5, 0, 1, "up"))
    log.flush()
    assert rows() == [{"step": "5", "from_level": "0", "to_level": "1", "reason": "up"}]
    history.append(SwitchEvent(9, 1, 0, "down"))
    log.flush()
    log.flush()  # nothing new: nothing written twice
    assert [r["step"] for r in rows()] == ["5", "9"]


@pytest.mark.parametrize(
    "content", [b"", b"not a pickle", pickle.dumps([1, 2])], ids=["empty", "garbage", "a-list"]
)
def test_unreadable_trial_cache_is_named_and_rerun(tmp_path: Path, content: bytes) -> None:
    trial = Trial("t", "gpq-mfrl", "mf_gym/ChainWalk-v0", 30, 0, eval_every=10)
    path = result_path(tmp_path, trial)
    path.parent.mkdir(parents=True)
    path.write_bytes(content)
    ran: list[Trial] = []
    with pytest.warns(CorruptResultWarning, match=str(path)):
        (result,) = run_trials([trial], tmp_path, progress=False, on_run=ran.append)
    assert ran == [trial] and result["trial"]["learner"] == "gpq-mfrl"
    ran.clear()
    run_trials([trial], tmp_path, progress=False, on_run=ran.append)  # now cached, whole
    assert ran == []


def test_results_cached_by_other_code_are_reused_and_counted(tmp_path: Path) -> None:
    import warnings

    trial = Trial("t", "gpq-mfrl", "mf_gym/ChainWalk-v0", 30, 0, eval_every=10)
    run_trials([trial], tmp_path, progress=False)
    path = result_path(tmp_path, trial)
    assert load_result(path)["code"] == code_version()
    ran: list[Trial] = []
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaleResultWarning)  # the same code: no warning
        run_trials([trial], tmp_path, progress=False, on_run=ran.append)
    save_result({**load_result(path), "code": "other"}, path)
    with pytest.warns(StaleResultWarning, match=r"1 of the 1 cached trials .* other"):
        (again,) = run_trials([trial], tmp_path, progress=False, on_run=ran.append)
    assert ran == [] and again["code"] == "other"  # the cached file, not a new run


def test_reproduce_warns_in_one_line_on_an_empty_cache_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ran: list[Trial] = []
    reproduce("value-change", tmp_path, seeds=1, smoke=True, progress=False, on_run=ran.append)
    path = result_path(tmp_path, ran[0])
    path.write_bytes(b"")  # as a full disk or a killed copy leaves it
    capsys.readouterr()
    argv = ["reproduce", "value-change", "--smoke", "--seeds", "1", "--jobs", "1"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if "mfrl: warning" in ln]
    assert len(err) == 1 and str(path) in err[0] and "EOFError" in err[0]
    assert path.stat().st_size > 0


# ---------------------------------------------------------------------- issue 30: data, not code
class _Payload:
    """A pickle that, when unpickled, writes ``marker``: what a shared results folder could hold."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, ...]:
        return (Path.write_text, (self.marker, "ran"))


def _tiny(seed: int = 0) -> Trial:
    return Trial("t", "gpq-mfrl", "mf_gym/ChainWalk-v0", 20, seed, eval_every=10)


def test_a_crafted_pickle_in_trials_is_refused_and_nothing_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mfrl_bench.backends import LegacyResultError

    marker = tmp_path / "marker"
    trials = tmp_path / "out" / "trials"
    trials.mkdir(parents=True)
    (trials / f"{_tiny().key}.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    ran: list[Trial] = []
    with pytest.raises(LegacyResultError, match=r"pickles .*\(rm .*trials/\*\.pkl\).* rerun"):
        run_trials([_tiny()], tmp_path / "out", progress=False, on_run=ran.append)
    assert ran == [] and not marker.exists()
    argv = ["reproduce", "value-change", "--smoke", "--seeds", "1", "--out", str(tmp_path / "out")]
    line = _usage_error(argv, capsys)  # status 2, one line, nothing run
    assert "not read, as a pickle can run any code" in line and not marker.exists()
    assert sorted(p.name for p in trials.iterdir()) == [f"{_tiny().key}.pkl"]


def test_a_pickle_under_the_new_name_is_not_unpickled_and_its_trial_reruns(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    path = result_path(tmp_path, _tiny())
    path.parent.mkdir(parents=True)
    path.write_bytes(pickle.dumps(_Payload(marker)))
    ran: list[Trial] = []
    with pytest.warns(CorruptResultWarning, match="holds a pickle, not a stored result: not read"):
        run_trials([_tiny()], tmp_path, progress=False, on_run=ran.append)
    assert ran == [_tiny()] and not marker.exists()
    assert load_result(path)["trial"]["seed"] == 0  # now a stored result, read without pickle


def test_a_stored_result_round_trips_arrays_tuples_and_numbers(tmp_path: Path) -> None:
    import numpy as np

    result = {
        "curve": {"step": np.arange(3), "samples": np.ones((3, 2), dtype=np.int64)},
        "trial": {"extras": ("levels",), "top_steps": None, "params": {"beta": [0.5]}},
        "level_rewards": [np.zeros(0), np.array([1.5])],
        "wall_time": np.float64(1.25),
        "nan": float("nan"),
        "keyed": {1: "one"},
    }
    save_result(result, tmp_path / "r.npz")
    back = load_result(tmp_path / "r.npz")
    assert back["trial"] == result["trial"] and back["keyed"] == {1: "one"}
    assert np.array_equal(back["curve"]["samples"], result["curve"]["samples"])
    assert back["curve"]["samples"].dtype == np.int64 and back["wall_time"] == 1.25
    assert [len(r) for r in back["level_rewards"]] == [0, 1] and np.isnan(back["nan"])
    with np.load(tmp_path / "r.npz", allow_pickle=False) as archive:  # nothing pickled in it
        assert all(archive[name].dtype != object for name in archive.files)
    save_result({"x": _Payload(tmp_path / "m")}, tmp_path / "obj.npz")  # an object: its repr
    assert load_result(tmp_path / "obj.npz")["x"].startswith("<") and not (tmp_path / "m").exists()


def _replace_fails_after(monkeypatch: pytest.MonkeyPatch, allowed: int) -> None:
    """The trials folder turns read-only after ``allowed`` results are stored."""
    import os
    import types

    from mfrl_bench import backends

    calls = {"n": 0}

    def replace(src: str, dst: str) -> None:
        calls["n"] += 1
        if calls["n"] > allowed:
            raise PermissionError(13, "Permission denied", str(dst))
        os.replace(src, dst)

    proxy = types.SimpleNamespace(**{**vars(os), "replace": replace})
    monkeypatch.setattr(backends, "os", proxy)


def test_a_folder_turning_read_only_keeps_every_finished_trial(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mfrl_bench.backends import ResultNotSavedError

    trials = [_tiny(0), _tiny(1), _tiny(2)]
    _replace_fails_after(monkeypatch, allowed=1)
    with pytest.raises(ResultNotSavedError, match=r"cannot store .* the 1 results stored .* kept"):
        run_trials(trials, tmp_path, progress=False)
    monkeypatch.undo()
    names = sorted(p.name for p in (tmp_path / "trials").iterdir())
    assert names == [result_path(tmp_path, trials[0]).name]  # whole, no temporary file left
    ran: list[Trial] = []
    results = run_trials(trials, tmp_path, progress=False, on_run=ran.append)
    assert ran == trials[1:] and [r["trial"]["seed"] for r in results] == [0, 1, 2]


def test_mfrl_reproduce_into_a_folder_turning_read_only_ends_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    _replace_fails_after(monkeypatch, allowed=0)
    argv = ["reproduce", "value-change", "--smoke", "--seeds", "1", "--jobs", "1"]
    assert main([*argv, "--out", str(tmp_path)]) == 1
    err = [ln for ln in capsys.readouterr().err.splitlines() if ": error: " in ln]
    assert len(err) == 1 and "cannot store a finished trial" in err[0] and "rerun" in err[0]


def test_mfrl_run_reports_only_the_files_it_wrote(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "model.zip").mkdir()  # SB3's save would write model.zip_2 instead
    assert main([*RUN, "--out", str(tmp_path)]) == 1
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "model.zip: it is a folder" in err[0] and "progress.csv" in err[0]
    assert "wrote" not in captured.out and not (tmp_path / "model.zip_2").exists()
