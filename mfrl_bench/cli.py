"""The ``mfrl`` command: run learners on chains and reproduce the paper's experiments.

Commands:
    compare     GP-VI-MFRL, RMax-MFRL, GP-VI and RMax on GridNav; V(s0) figure and table.
    reproduce   one experiment (docs/algorithms.md) over seeds, in parallel, resumable.
    run         one learner on one chain; saves the model, SB3 logs and the switch history,
                with checkpoints that ``run --resume`` continues from.
    list        the chains, learners and experiments.
    demo        step a chain with random actions and print the accounting.

A mistake in the arguments (an unknown name, a bad value, a learner rejecting a parameter, an
output folder that is a file, a results folder of pickled trials from an older version) ends the
command with status 2 and one line saying what it was; a folder that cannot be written to any
more ends it with status 1 and one line, keeping every trial stored so far.

Results folders are data: trials are stored as ``.npz`` (arrays and JSON, read without pickle).
Model archives (``model.zip``) are SB3 archives, which hold pickled objects: load only those
from a trusted source.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from mfrl_bench.registry import (
    CHAINS,
    DEFAULT_CHAIN,
    LEARNERS,
    VALUE_TOP,
    VALUE_TOTAL,
    UsageError,
    experiments,
)

__all__ = ["build_parser", "main"]

_BACKENDS = ("local", "ray")


def _at_least(minimum: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer no smaller than ``minimum``."""

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if n < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {n}")
        return n

    return parse


_POSITIVE, _NON_NEGATIVE = _at_least(1), _at_least(0)


def _out_dir(path: Path) -> Path:
    """``path`` as an output folder, created if need be.

    Raises:
        UsageError: When it is a file, cannot be created or is not writable.
    """
    if path.exists() and not path.is_dir():
        raise UsageError(f"--out {path} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {path}: cannot create the folder ({exc.strerror or exc})") from exc
    if not os.access(path, os.W_OK | os.X_OK):
        raise UsageError(f"--out {path}: the folder is not writable")
    return path


def _check_backend(args: argparse.Namespace) -> None:
    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        raise UsageError("--backend ray needs ray: pip install 'mfrl[ray]'")


def _demo(args: argparse.Namespace) -> int:
    """Random actions, moving up one level every ``steps / d`` samples; prints the accounting."""
    import gymnasium as gym
    import numpy as np

    import mf_gym

    np.set_printoptions(precision=3)
    env = gym.make(args.env)
    chain = env.unwrapped
    if not isinstance(chain, mf_gym.MultiFidelityEnv):
        raise UsageError(f"{args.env} is not a multi-fidelity chain")
    env.reset(seed=args.seed)
    env.action_space.seed(args.seed)
    per_level = max(1, args.steps // chain.n_fidelities)
    for t in range(args.steps):
        k = min(t // per_level, chain.n_fidelities - 1)
        if k != chain.fidelity:
            chain.set_fidelity(k)
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset(options={"fidelity": chain.fidelity})
    print(f"{'level':>5} {'samples':>8} {'cost':>10}")
    for k in range(chain.n_fidelities):
        print(f"{k:>5} {chain.samples_per_fidelity[k]:>8} {chain.cost_per_fidelity[k]:>10.1f}")
    print(f"{'total':>5} {chain.total_samples:>8} {chain.total_cost:>10.1f}")
    env.close()
    return 0


def _list(args: argparse.Namespace) -> int:
    print("chains:")
    for c in CHAINS:
        print(f"  {c}")
    print("learners:")
    for spec in LEARNERS.values():
        print(f"  {spec.name:<12} {spec.description}")
    print("experiments:")
    for exp in experiments().values():
        print(f"  {exp.name:<14} {exp.description}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from mfrl_bench.registry import check_chain, learner_spec, parse_params
    from mfrl_bench.trials import Trial, run_trial

    spec = learner_spec(args.learner)
    check_chain(args.env)
    params = parse_params(args.param, spec)
    out = _out_dir(Path(args.out))
    trial = Trial(
        "run", spec.name, args.env, args.steps, args.seed, params=params, eval_every=args.eval_every
    )
    names = ("model.zip", "progress.csv", "switches.csv")
    before = {n: _stamp(out / n) for n in names}
    every = args.checkpoint_every or None
    if args.resume:
        from mf_agents.common.checkpoint import latest_checkpoint

        found = latest_checkpoint(out / "checkpoints")
        if found is None:
            print(f"no checkpoint in {out / 'checkpoints'}: starting from the beginning")
        else:
            print(f"resuming from {found}")
    result = run_trial(trial, out_dir=str(out), checkpoint_every=every, resume=args.resume)
    spf = result["samples_per_fidelity"].tolist()
    print(
        f"{spec.name} on {args.env}: samples per level {spf}, "
        f"{len(result['switches'])} switches, {result['wall_time']:.1f} s"
    )
    # only what this run wrote: a file that is not there, or not new, is not reported
    wrote = [str(out / n) for n in names if _stamp(out / n) not in (None, before[n])]
    print(f"wrote {', '.join(wrote) or 'nothing'}")
    return 0


def _stamp(path: Path) -> int | None:
    """``path``'s modification time in ns, or ``None`` when it is not a file."""
    return path.stat().st_mtime_ns if path.is_file() else None


def reproduce(
    name: str,
    out: Path,
    seeds: int | None = None,
    jobs: int = 1,
    smoke: bool = False,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    on_run: Any = None,
) -> list[str]:
    """Run (or resume) an experiment and analyse it; returns the files written under ``out``.

    Args:
        name: The experiment id.
        out: Its output folder.
        seeds: Number of seeds (default the experiment's).
        jobs: Parallel processes (local backend).
        smoke: Shrink the experiment to seconds.
        backend: ``"local"`` or ``"ray"``.
        address: Ray address.
        progress: Show the progress bar.
        on_run: Called with each trial about to run.

    Raises:
        UnknownNameError: For an unknown experiment.
        LearnerParameterError: When a learner rejects a parameter of the experiment.
    """
    from mfrl_bench.backends import run_trials
    from mfrl_bench.registry import experiment

    exp = experiment(name)
    n = exp.default_seeds if seeds is None else seeds
    trials = exp.make_trials(list(range(n)), smoke)
    out.mkdir(parents=True, exist_ok=True)
    results = run_trials(
        trials, out, jobs=jobs, backend=backend, address=address, progress=progress, on_run=on_run
    )
    files: list[str] = exp.analyse(results, out)
    return files


def _reproduce(args: argparse.Namespace) -> int:
    from mfrl_bench.registry import experiment

    experiment(args.experiment)  # an unknown name is a mistake before any folder is made
    _check_backend(args)
    out = Path(args.out) / args.experiment if args.nest else Path(args.out)
    _out_dir(out)
    files = reproduce(
        args.experiment, out, args.seeds, args.jobs, args.smoke, args.backend, args.address
    )
    print((out / "summary.md").read_text())
    print(f"wrote {', '.join(str(out / f) for f in files)}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from mfrl_bench.backends import run_trials
    from mfrl_bench.model_based import value_analyse, value_trials

    _check_backend(args)
    out = _out_dir(Path(args.out))
    trials = value_trials(
        list(range(args.seeds)), args.smoke, top=args.top_steps, total=args.steps, name="compare"
    )
    results = run_trials(trials, out, jobs=args.jobs, backend=args.backend, address=args.address)
    files = value_analyse(results, out, name="compare")
    print((out / "summary.md").read_text())
    print(f"wrote {', '.join(str(out / f) for f in files)}")
    return 0


class _Parser(argparse.ArgumentParser):
    """Reports a mistake in one line (``PROG: error: ...``) and exits with status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_backend(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--jobs",
        type=_POSITIVE,
        default=max(1, min(2, os.cpu_count() or 1)),
        help="parallel processes (local backend)",
    )
    p.add_argument("--backend", choices=_BACKENDS, default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (--backend ray)")
    p.add_argument("--smoke", action="store_true", help="shrink to seconds (for tests)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mfrl``."""
    parser = _Parser(
        prog="mfrl", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("compare", help="the model-based learners on GridNav: figure + table")
    p.add_argument("--seeds", type=_POSITIVE, default=3)
    p.add_argument(
        "--steps",
        type=_POSITIVE,
        default=VALUE_TOTAL,
        help="budget of the MFRL learners (all levels)",
    )
    p.add_argument(
        "--top-steps",
        type=_POSITIVE,
        default=VALUE_TOP,
        help="top-level samples per learner (at most)",
    )
    p.add_argument("--out", default="results/compare")
    _add_backend(p)
    p.set_defaults(func=_compare, parser=p)

    p = sub.add_parser("reproduce", help="one experiment (mfrl list), over seeds")
    p.add_argument("experiment", help=f"one of: {', '.join(experiments())}")
    p.add_argument(
        "--seeds", type=_POSITIVE, default=None, help="number of seeds (default: per exp.)"
    )
    p.add_argument("--out", default=None, help="output folder (default results/EXPERIMENT)")
    p.add_argument("--nest", action="store_true", help="write to OUT/EXPERIMENT")
    _add_backend(p)
    p.set_defaults(func=_reproduce, parser=p)

    p = sub.add_parser("run", help="one learner on one chain")
    p.add_argument("learner", help=f"one of: {', '.join(LEARNERS)}")
    p.add_argument("--env", default=DEFAULT_CHAIN, help=f"one of: {', '.join(CHAINS)}")
    p.add_argument("--steps", type=_POSITIVE, default=1000)
    p.add_argument("--seed", type=_NON_NEGATIVE, default=0)
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--eval-every", type=_POSITIVE, default=100)
    p.add_argument("--out", default="results/run")
    p.add_argument(
        "--checkpoint-every",
        type=_NON_NEGATIVE,
        default=1000,
        metavar="N",
        help="write a checkpoint to OUT/checkpoints every N samples of the budget (0: never)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run killed in OUT from its last checkpoint (same arguments)",
    )
    p.set_defaults(func=_run, parser=p)

    p = sub.add_parser("list", help="chains, learners, experiments")
    p.set_defaults(func=_list, parser=p)

    p = sub.add_parser("demo", help="step a chain with random actions, print the accounting")
    p.add_argument("--env", default="mf_gym/ChainWalk-v0", choices=CHAINS)
    p.add_argument("--steps", type=_POSITIVE, default=200)
    p.add_argument("--seed", type=_NON_NEGATIVE, default=0)
    p.set_defaults(func=_demo, parser=p)
    return parser


def _one_line_warnings(shown: Callable[..., None]) -> Callable[..., None]:
    """A ``warnings.showwarning`` printing ours (an unreadable cached trial) as ``mfrl: warning:
    ...``, one line, and passing the others to ``shown``."""
    from mfrl_bench.backends import CorruptResultWarning

    def show(message: Warning | str, category: type[Warning], *args: Any, **kw: Any) -> None:
        if issubclass(category, CorruptResultWarning):
            print(f"mfrl: warning: {message}", file=sys.stderr)
        else:
            shown(message, category, *args, **kw)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mfrl`` console script.

    Returns:
        The exit status: 0, or 1 when a file could not be written: a run's ``model.zip`` (its
        logs were), a finished trial or an analysis file of ``reproduce`` (the folder became
        read-only or full: the trials stored before stay, and a rerun resumes).

    Raises:
        SystemExit: With status 2 for a mistake in the arguments, after one line on stderr
            naming it (argparse's ``error``).
    """
    from mfrl_bench.backends import ResultNotSavedError
    from mfrl_bench.trials import ModelNotSavedError

    args = build_parser().parse_args(argv)
    if args.command == "reproduce" and args.out is None:
        args.out, args.nest = "results", True
    command: argparse.ArgumentParser = args.parser
    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warnings(warnings.showwarning)
        try:
            return int(args.func(args))
        except UsageError as exc:
            command.error(str(exc))
        except (ModelNotSavedError, ResultNotSavedError) as exc:
            print(f"{command.prog}: error: {exc}", file=sys.stderr)
            return 1
        except OSError as exc:  # an analysis file, a log: the folder changed under the run
            if exc.filename is None:
                raise
            print(
                f"{command.prog}: error: cannot write {exc.filename} ({exc.strerror or exc}); "
                "the trials finished so far are stored and a rerun of the same command resumes",
                file=sys.stderr,
            )
            return 1


if __name__ == "__main__":
    raise SystemExit(main())
