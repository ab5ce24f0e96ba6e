"""Where trials run: local processes (the default) or Ray tasks; results cached on disk.

Each finished trial's result is pickled to ``<out>/trials/<trial.key>.pkl``, written to a
temporary file first and moved into place, so an interrupted ``reproduce`` leaves only whole
files and a rerun skips the trials that finished. A cached file that cannot be read (empty,
truncated by a full disk, overwritten) is named in a :class:`CorruptResultWarning` and its trial
runs again. A trial's file name hashes its settings, not the code that ran it: each result
records `code_version` (a hash of the ``mf_agents`` and ``mf_gym`` sources), and results reused
from other code are counted in a :class:`StaleResultWarning` (delete them, or give a new
``--out``, to run them again).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mf_agents.experiments.trials import Result, Trial, run_trial

__all__ = [
    "BACKENDS",
    "CorruptResultWarning",
    "StaleResultWarning",
    "code_version",
    "load_result",
    "result_path",
    "run_trials",
]

BACKENDS = ("local", "ray")


class CorruptResultWarning(UserWarning):
    """A cached trial result could not be read; the trial runs again."""


class StaleResultWarning(UserWarning):
    """Cached trial results were run with other code than this one's; they are reused."""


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
    return out_dir / "trials" / f"{trial.key}.pkl"


def load_result(path: Path) -> Result:
    """Read a result written by :func:`run_trials`."""
    with path.open("rb") as f:
        result: Result = pickle.load(f)
    return result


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


def _write_atomic(path: Path, result: Result) -> None:
    result = {**result, "code": code_version()}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("wb") as f:
        pickle.dump(result, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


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
        One result per trial, as :func:`~mf_agents.experiments.trials.run_trial` returns it.

    Warns:
        CorruptResultWarning: For each cached result that cannot be read (its trial runs again).
        StaleResultWarning: Once, when cached results were run with other code (they are
            reused; how many and where is in the message).

    Raises:
        ValueError: For an unknown backend.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from: {', '.join(BACKENDS)}")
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
                _write_atomic(result_path(out_dir, t), run_trial(t))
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
        for fut in as_completed(futures):
            _write_atomic(result_path(out_dir, futures[fut]), fut.result())
            bar.update()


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
            _write_atomic(result_path(out_dir, pending.pop(ref)), ray.get(ref))
            bar.update()
