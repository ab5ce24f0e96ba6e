"""Part of the ``solve`` benchmark (issue 27): some tasks, chains and learners of it.

The trials are the ones ``mfrl reproduce solve`` runs (same experiment, labels and settings), so
they share its cache: ``--out results/solve`` and a later full run reuses them.

    nice -n 15 python benchmarks/solve_budgets.py --tasks CartPole --chains mild \
        --learners Direct Transferred MF-DQN --seeds 5 --jobs 2 --out results/solve
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mfrl_bench.backends import run_trials
from mfrl_bench.solve import EXPERIMENTS, SOLVE_SPECS, solve_trials


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="*", default=None, choices=list(SOLVE_SPECS))
    p.add_argument("--chains", nargs="*", default=None, choices=["mild", "strong", "three"])
    p.add_argument("--learners", nargs="*", default=None)
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--backend", default="local", choices=["local", "ray"])
    p.add_argument("--out", default="results/solve")
    p.add_argument("--smoke", action="store_true")
    args = p.parse_args()
    trials = solve_trials(range(args.seeds), args.smoke, args.tasks, args.chains, args.learners)
    trials.sort(key=lambda t: t.seed)  # seed by seed: every row has as many seeds when stopped
    out = Path(args.out)
    results = run_trials(trials, out, jobs=args.jobs, backend=args.backend)
    for name in EXPERIMENTS[0].analyse(results, out):
        print(out / name)


if __name__ == "__main__":
    main()
