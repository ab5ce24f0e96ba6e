"""Shared test setup: headless rendering, registered environments."""

from __future__ import annotations

import os

# One OpenMP thread per process (torch's intra-op pool): `pytest -n 2` runs one worker per core,
# and a worker whose torch starts a second, spin-waiting thread costs several times the CPU (the
# contract's 22 analytic learners, 120 steps each: 34 s of CPU instead of 4.9 s on the loaded
# machine). Set before torch loads; subprocesses inherit it. OpenBLAS falls back on
# OMP_NUM_THREADS when its own variable is unset, and its thread count changes the last bits of
# numpy's sums, which seeded learning runs amplify (test_known_targets' seed 3 misses the goal on
# one thread): it keeps its default, a thread per CPU.
os.environ.setdefault(
    "OPENBLAS_NUM_THREADS",
    str(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1),
)
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # "dummy" renders black frames
os.environ.setdefault("MPLBACKEND", "Agg")

import mf_gym  # noqa: F401  (registers the environments)
