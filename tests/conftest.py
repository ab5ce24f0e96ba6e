"""Shared test setup: headless rendering, registered environments."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # "dummy" renders black frames
os.environ.setdefault("MPLBACKEND", "Agg")

import mf_gym  # noqa: F401  (registers the environments)
