"""Where trials run: local processes (the default) or Ray tasks; results cached on disk.

Each finished trial's result is stored in ``<out>/trials/<trial.key>.npz``: a NumPy archive of
its arrays and one JSON text of everything else (`save_result`), read back with
``allow_pickle=False`` (`load_result`), so a results folder is data, never code: a file in it
that holds a pickle is refused, not run. It is written to a temporary file first and moved into
place, so an interrupted ``reproduce`` leaves only whole files and a rerun skips the trials
that finished. A cached file that cannot be read (empty, truncated by a full disk, overwritten,
a pickle under the new name) is named in a :class:`CorruptResultWarning` and its trial runs
again. Results of older versions (``trials/*.pkl``, pickles) are refused with
:class:`LegacyResultError`, which says how to run them again. A trial's file name hashes its
settings, not the code that ran it: each result records `code_version` (a hash of the
``mf_agents`` and ``mf_gym`` sources), and results reused from other code are counted in a
:class:`StaleResultWarning` (delete them, or give a new ``--out``, to run them again). A folder
that cannot be written to ends the run with :class:`ResultNotSavedError`; the results already
stored stay.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.registry import UsageError
from mfrl_bench.trials import Result, Trial, run_trial

__all__ = [
    "BACKENDS",
    "RESULT_SUFFIX",
    "CorruptResultWarning",
    "LegacyResultError",
    "ResultNotSavedError",
    "StaleResultWarning",
    "check_no_legacy_results",
    "code_version",
    "load_result",
    "result_path",
    "run_trials",
    "save_result",
    "store_result",
]

#: The suffix of a stored trial result.
RESULT_SUFFIX = ".npz"

BACKENDS = ("local", "ray")


class CorruptResultWarning(UserWarning):
    """A cached trial result could not be read; the trial runs again."""


class StaleResultWarning(UserWarning):
    """Cached trial results were run with other code than this one's; they are reused."""


class LegacyResultError(UsageError):
    """The results folder holds trial results of an older version (pickles, ``trials/*.pkl``),
    which are not read: a pickle runs whatever it holds. The message says how to rerun them."""


class ResultNotSavedError(OSError):
    """A finished trial's result could not be written (a folder made read-only, a full disk);
    the results stored before it are kept, and a rerun runs only the trials missing."""


# ---------------------------------------------------------------------- the stored format
_ARRAY, _TUPLE, _DICT, _REPR = "__array__", "__tuple__", "__dict__", "__repr__"
_META = "result.json"


def _encode(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    """``value`` as JSON, its arrays moved to ``arrays`` (named ``a0``, ``a1``, ...)."""
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            return {_ARRAY: None, "list": _encode(value.tolist(), arrays)}
        name = f"a{len(arrays)}"
        arrays[name] = value
        return {_ARRAY: name}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        if all(isinstance(k, str) for k in value) and not (
            {_ARRAY, _TUPLE, _DICT, _REPR} & set(value)
        ):
            return {k: _encode(v, arrays) for k, v in value.items()}
        return {_DICT: [[_encode(k, arrays), _encode(v, arrays)] for k, v in value.items()]}
    if isinstance(value, tuple):
        return {_TUPLE: [_encode(v, arrays) for v in value]}
    if isinstance(value, list):
        return [_encode(v, arrays) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    # anything else (a class in a trial's settings, say) is kept as its repr: text, not code,
    # and the trial's measurements are not lost for it
    return {_REPR: repr(value)}


def _decode(value: Any, arrays: Any) -> Any:
    if isinstance(value, list):
        return [_decode(v, arrays) for v in value]
    if isinstance(value, dict):
        if _ARRAY in value:
            name = value[_ARRAY]
            return (
                np.asarray(_decode(value["list"], arrays), dtype=object)
                if name is None
                else (arrays[name])
            )
        if _TUPLE in value:
            return tuple(_decode(v, arrays) for v in value[_TUPLE])
        if _DICT in value:
            return {_hashable(_decode(k, arrays)): _decode(v, arrays) for k, v in value[_DICT]}
        if _REPR in value:
            return str(value[_REPR])
        return {k: _decode(v, arrays) for k, v in value.items()}
    return value


def _hashable(key: Any) -> Any:
    return tuple(_hashable(k) for k in key) if isinstance(key, list) else key


def save_result(result: Result, file: Any) -> None:
    """Write ``result`` to ``file`` (a path or a binary file object) as an ``.npz``: its arrays,
    and a JSON text of the rest; nothing in it is pickled. Dicts, lists, tuples, numbers,
    strings and ``None`` come back as they were (numpy scalars as Python numbers); anything
    else (a class in a trial's settings) comes back as its ``repr``, a string."""
    arrays: dict[str, np.ndarray] = {}
    meta = json.dumps(_encode(result, arrays))
    np.savez(file, allow_pickle=False, **{_META: np.asarray(meta)}, **arrays)


def load_result(path: Path) -> Result:
    """Read a result written by :func:`save_result`, never unpickling anything.

    Raises:
        LegacyResultError: For a ``.pkl`` file of an older version (not opened).
        ValueError: When the file is not such a result (a pickle under the new name, a damaged
            or foreign archive).
    """
    path = Path(path)
    if path.suffix == ".pkl":
        raise _legacy_error(path.parent, [path])
    try:
        archive = np.load(path, allow_pickle=False)
    except ValueError as exc:
        if "pickle" not in str(exc):
            raise
        raise ValueError(
            f"{path} holds a pickle, not a stored result: not read (a pickle can run any code)"
        ) from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ValueError(f"{path} is not a stored trial result (a bare array)")
    with archive:
        if _META not in archive.files:
            raise ValueError(f"{path} is not a stored trial result (no {_META})")
        meta = json.loads(str(archive[_META][()]))
        arrays = {name: archive[name] for name in archive.files if name != _META}
    result = _decode(meta, arrays)
    if not isinstance(result, dict):
        raise ValueError(f"{path} is not a stored trial result")
    return result


def _legacy_error(trials_dir: Path, files: list[Path]) -> LegacyResultError:
    out = trials_dir.parent
    return LegacyResultError(
        f"{trials_dir} holds {len(files)} trial result(s) stored as pickles by an older mfrl "
        f"(e.g. {files[0].name}); they are not read, as a pickle can run any code. To run those "
        f"trials again, delete them (rm {trials_dir}/*.pkl) or give another --out, and rerun "
        f"the same command (results stored as {RESULT_SUFFIX} in {out} are kept)"
    )


def check_no_legacy_results(out_dir: Path) -> None:
    """Refuse a results folder holding old pickled trials (see :class:`LegacyResultError`).

    Raises:
        LegacyResultError: Naming the folder, a file and how to rerun.
    """
    trials_dir = Path(out_dir) / "trials"
    if trials_dir.is_dir():
        old = sorted(trials_dir.glob("*.pkl"))
        if old:
            raise _legacy_error(trials_dir, old)


@functools.cache
def code_version() -> str:
    """A hash of the Python sources of ``mf_agents`` and ``mf_gym`` (what a trial's result
    depends on besides its settings and seed)."""
    import mf_agents
    import mf_gym

    digest = hashlib.sha1()
    for package in (mf_agents, mf_gym):
        root = Path(str(package.__file__)).parent
        for path in sorted(root.rglob("*.py")):
            digest.update(path.relative_to(root.parent).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def result_path(out_dir: Path, trial: Trial) -> Path:
    """Where ``trial``'s result lives under ``out_dir``."""
    return out_dir / "trials" / f"{trial.key}{RESULT_SUFFIX}"


def _read_cached(path: Path) -> Result | None:
    """The cached result at ``path``; ``None`` when there is none or it cannot be read (warned)."""
    if not path.exists():
        return None
    try:
        result = load_result(path)
        if not isinstance(result, dict) or "curve" not in result:
            raise ValueError(f"not a trial result: {type(result).__name__}")
    except Exception as exc:  # any unreadable file: the trial is simply run again
        reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        warnings.warn(
            f"cannot read the cached trial {path} ({reason}); running that trial again",
            CorruptResultWarning,
            stacklevel=3,
        )
        return None
    return result


def store_result(path: Path, result: Result) -> None:
    """Store ``result`` at ``path`` through a temporary file (whole or not at all).

    Raises:
        ResultNotSavedError: When the folder cannot be written; the temporary file is removed.
    """
    result = {**result, "code": code_version()}
    buffer = io.BytesIO()
    save_result(result, buffer)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tmp.open("wb") as f:
            f.write(buffer.getvalue())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        trials_dir = path.parent
        kept = len(list(trials_dir.glob(f"*{RESULT_SUFFIX}"))) if trials_dir.is_dir() else 0
        raise ResultNotSavedError(
            f"cannot store a finished trial in {trials_dir} ({exc.strerror or exc}); the "
            f"{kept} results stored there are kept: make the folder writable (or free space) "
            "and rerun the same command to run only the trials missing"
        ) from exc


def _init_worker() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    os.environ.setdefault("MPLBACKEND", "Agg")


def run_trials(
    trials: Sequence[Trial],
    out_dir: Path,
    jobs: int = 1,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    on_run: Callable[[Trial], None] | None = None,
) -> list[Result]:
    """Run every trial not finished yet under ``out_dir``; return all results in order.

    Args:
        trials: The trials.
        out_dir: The experiment's folder (results go to ``trials/``).
        jobs: Parallel processes (local backend; ``1`` runs in this process).
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address (``None``: start or join a local instance).
        progress: Show a progress bar across runs (tqdm).
        on_run: Called with each trial about to run (tests count executions with it).

    Returns:
        One result per trial, as :func:`~mfrl_bench.trials.run_trial` returns it.

    Warns:
        CorruptResultWarning: For each cached result that cannot be read (its trial runs again).
        StaleResultWarning: Once, when cached results were run with other code (they are
            reused; how many and where is in the message).

    Raises:
        ValueError: For an unknown backend.
        LegacyResultError: When ``out_dir/trials`` holds pickled results of an older version
            (nothing runs; the message says how to rerun them).
        ResultNotSavedError: When a finished trial cannot be stored (the results stored
            before it are kept).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from: {', '.join(BACKENDS)}")
    check_no_legacy_results(out_dir)
    cached = {t.key: r for t in trials if (r := _read_cached(result_path(out_dir, t))) is not None}
    todo = [t for t in trials if t.key not in cached]
    stale = sum(r.get("code") != code_version() for r in cached.values())
    if stale:
        warnings.warn(
            f"{stale} of the {len(cached)} cached trials under {out_dir / 'trials'} were run "
            f"with other mf_agents / mf_gym code than this one ({code_version()}); their results "
            "are reused: delete those files, or give a new --out, to run them again",
            StaleResultWarning,
            stacklevel=2,
        )
    from tqdm.auto import tqdm

    bar = tqdm(
        total=len(trials),
        initial=len(trials) - len(todo),
        disable=not progress,
        desc=f"{out_dir.name} runs",
        unit="run",
    )
    try:
        if backend == "ray":
            _run_ray(todo, out_dir, address, bar, on_run)
        elif jobs <= 1 or len(todo) <= 1:
            for t in todo:
                if on_run is not None:
                    on_run(t)
                store_result(result_path(out_dir, t), run_trial(t))
                bar.update()
        else:
            _run_pool(todo, out_dir, jobs, bar, on_run)
    finally:
        bar.close()
    return [cached.get(t.key) or load_result(result_path(out_dir, t)) for t in trials]


def _run_pool(
    todo: list[Trial], out_dir: Path, jobs: int, bar: Any, on_run: Callable[[Trial], None] | None
) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker) as pool:
        futures = {}
        for t in todo:
            if on_run is not None:
                on_run(t)
            futures[pool.submit(run_trial, t)] = t
        try:
            for fut in as_completed(futures):
                store_result(result_path(out_dir, futures[fut]), fut.result())
                bar.update()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)  # nothing more can be stored
            raise


def _run_ray(
    todo: list[Trial],
    out_dir: Path,
    address: str | None,
    bar: Any,
    on_run: Callable[[Trial], None] | None,
) -> None:
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("the ray backend needs ray: pip install 'mfrl[ray]'") from exc
    if not ray.is_initialized():
        env_vars = {v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
        ray.init(address=address, runtime_env={"env_vars": env_vars}, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(run_trial)
    pending = {}
    for t in todo:
        if on_run is not None:
            on_run(t)
        pending[remote.remote(t)] = t
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            store_result(result_path(out_dir, pending.pop(ref)), ray.get(ref))
            bar.update()
