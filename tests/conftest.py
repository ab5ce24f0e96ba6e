"""Shared test setup: headless rendering, registered environments."""

from __future__ import annotations

import os

# One BLAS / OpenMP thread per process: `pytest -n 2` runs one worker per core, and a worker
# whose torch or OpenBLAS starts a second thread that spin-waits costs several times the CPU (the
# contract's 22 analytic learners' 120 steps: 21 s of CPU instead of 3.4 s on a loaded machine).
# Set before numpy or torch loads; subprocesses (fresh-process checks) inherit it.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # "dummy" renders black frames
os.environ.setdefault("MPLBACKEND", "Agg")

import mf_gym  # noqa: F401  (registers the environments)
