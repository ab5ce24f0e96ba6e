"""Shared test setup: headless rendering, registered environments."""

from __future__ import annotations

import os

# One BLAS / OpenMP thread per process: `pytest -n 2` runs one worker per core, and a worker
# whose torch or OpenBLAS starts more threads, which spin while they wait, costs several times the
# CPU on a loaded machine (the contract's 22 analytic learners: 34 s of CPU instead of 4.9 s with
# torch on one thread; tests/gp/test_exact.py and test_fitting.py: 24.5 s instead of 7.5 s with
# OpenBLAS on one). One thread is also what `mfrl` runs trials with, and it makes numpy's sums the
# same on every machine (OpenBLAS's default is a thread per CPU, and the summation order changes
# the last bits, which seeded learning runs amplify). Set before numpy or torch loads;
# subprocesses inherit it.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # "dummy" renders black frames
os.environ.setdefault("MPLBACKEND", "Agg")

import mf_gym  # noqa: F401  (registers the environments)
