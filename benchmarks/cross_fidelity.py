"""Cross-fidelity GPs and cost-aware switching: a thin wrapper of ``mfrl reproduce cross-fidelity``.

The experiment lives in :mod:`mfrl_bench.cross_fidelity` (trials, convergence, costs,
figure and tables); this script only forwards its arguments to the command, so both give the same
results and resume from the same ``trials/`` folder.

Example:
    python benchmarks/cross_fidelity.py --seeds 3 --jobs 2 --out results/cross-fidelity
    python benchmarks/cross_fidelity.py --smoke --seeds 1 --out /tmp/xf
"""

from __future__ import annotations

import sys

from mfrl_bench.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["reproduce", "cross-fidelity", *sys.argv[1:]]))
