"""Render the levels of every shipped chain and of the suite, for the docs.

Shipped chains (`CHAINS`): each level is made with ``render_mode="rgb_array"``, reset with a
fixed seed, rendered once and saved as a small PNG under ``docs/img/levels/``
(``<Chain>-<level>.png``).

Suite chains (`SUITE_CHAINS`, `mf_gym.suite`): the levels of one chain look alike (a shift
changes the physics, not the picture), so their figure shows what the shift *does*: every level
starts in the same state (the lowest level's seeded start, carried to the others as a switch
carries it) and takes the same fixed actions (`PROBE_ACTIONS`); one row per level, one column per
moment, ``docs/img/levels/<Chain>.png``. MuJoCo renders headless with ``MUJOCO_GL=egl`` (set
here unless the caller chose).

Run from the repository root::

    python docs/scripts/render_levels.py            # every chain
    python docs/scripts/render_levels.py --only GridNav3 LaserNav PendulumMF3
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

# pygame's "dummy" video driver renders highway-env frames all black; "offscreen" draws them.
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
# MuJoCo's headless renderer (glfw needs a display)
os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import mf_gym
from mf_gym.shift import ShiftedLevel
from mf_gym.suite import SUITE

#: The chains pictured (the 3-level variants hold every level of their family).
CHAINS = ("ChainWalk3", "GridNav3", "LaserNav", "Highway")
#: The suite chains pictured: the 3-level variant where there is one (its lowest and top levels
#: are the 2-level chain's).
SUITE_CHAINS = (
    "CartPoleMF3",
    "MountainCarMF3",
    "AcrobotMF3",
    "PendulumMF3",
    "LunarLanderMF",
    "HalfCheetahMF",
    "HopperMF",
)
#: Per suite chain: the action every level repeats (a list: a sequence of Discrete actions,
#: repeated; ``"random"``: one seeded sequence of random actions, the same at every level), what
#: it is, and the steps pictured.
PROBE_ACTIONS: dict[str, tuple[Any, str, tuple[int, ...]]] = {
    "CartPoleMF3": (1, "push right", (0, 8, 16, 24)),
    "MountainCarMF3": (2, "full throttle right", (0, 30, 60, 90)),
    "AcrobotMF3": ([2] * 6 + [0] * 6, "torque +1 for 6 steps, -1 for 6, repeated", (0, 20, 40, 60)),
    "PendulumMF3": ([2.0], "full torque +2", (0, 15, 30, 60)),
    "LunarLanderMF": (0, "no engine (it falls)", (0, 25, 50, 75)),
    "HalfCheetahMF": ("random", "the same seeded random torques", (0, 30, 60, 90)),
    "HopperMF": ("random", "the same seeded random torques", (0, 15, 30, 45)),
}
OUT = Path(__file__).resolve().parents[1] / "img" / "levels"


def render_chain(name: str, out: Path, width_in: float = 3.0) -> list[Path]:
    """Render every level of ``mf_gym/<name>-v0`` once and save one PNG per level.

    Args:
        name: Registered chain name without the ``mf_gym/`` prefix and ``-v0`` suffix.
        out: Folder for the PNGs.
        width_in: Width of each figure in inches (at 80 dpi).

    Returns:
        The paths written.
    """
    env = gym.make(f"mf_gym/{name}-v0", render_mode="rgb_array")
    chain = env.unwrapped
    assert isinstance(chain, mf_gym.MultiFidelityEnv)
    written = []
    for k, level in enumerate(chain.envs):
        level.reset(seed=0)
        if name == "Highway":  # let the traffic appear on screen
            level.step(1)
        frame = np.asarray(level.render())
        h, w = frame.shape[:2]
        fig, ax = plt.subplots(figsize=(width_in, width_in * h / w + 0.3), dpi=80)
        ax.imshow(frame)
        ax.set_axis_off()
        ax.set_title(f"level {k}: {type(level).__name__}", fontsize=9)
        path = out / f"{name}-{k}.png"
        fig.savefig(path, bbox_inches="tight", dpi=80)
        plt.close(fig)
        written.append(path)
    env.close()
    return written


def _thumbnail(frame: np.ndarray, width: int = 200) -> np.ndarray:
    """``frame`` shrunk to about ``width`` pixels across (every n-th pixel)."""
    step = max(1, frame.shape[1] // width)
    return frame[::step, ::step]


def render_suite_chain(name: str, out: Path, width_in: float = 7.0) -> list[Path]:
    """One figure of the suite chain ``name``: every level from the same state, taking the same
    actions (`PROBE_ACTIONS`), pictured at a few moments.

    Args:
        name: A key of `mf_gym.suite.SUITE` that `PROBE_ACTIONS` holds.
        out: Folder for the PNG.
        width_in: Width of the figure in inches (at 80 dpi).

    Returns:
        The path written.
    """
    entry = SUITE[name]
    action, what, moments = PROBE_ACTIONS[name]
    make: dict[str, object] = {"render_mode": "rgb_array"}
    if entry.env_id.startswith(("HalfCheetah", "Hopper")):
        make.update(width=240, height=240)
    levels = [
        ShiftedLevel(entry.env_id, {**shift, "make_kwargs": make}, name=f"{name} level {k}")
        for k, shift in enumerate(entry.levels)
    ]
    levels[0].reset(seed=0)
    start = levels[0].get_state()
    for level in levels[1:]:
        level.reset(seed=0, options={"state": start})
    rows, cols = len(levels), len(moments)
    fig, axes = plt.subplots(rows, cols, figsize=(width_in, width_in * rows / cols * 0.75), dpi=80)
    space = levels[0].action_space
    space.seed(0)
    if action == "random":
        actions = [space.sample() for _ in range(max(moments))]
    elif isinstance(space, gym.spaces.Box):
        actions = [np.asarray(action, dtype=space.dtype)] * max(moments)
    elif isinstance(action, list):  # a sequence of Discrete actions, repeated
        actions = [int(action[t % len(action)]) for t in range(max(moments))]
    else:
        actions = [int(action)] * max(moments)
    for k, level in enumerate(levels):
        t, ended = 0, None
        for j, moment in enumerate(moments):
            while t < moment and ended is None:
                _, _, terminated, truncated, _ = level.step(actions[t])
                t += 1
                if terminated or truncated:
                    ended = t
            ax = axes[k, j]
            ax.imshow(_thumbnail(np.asarray(level.render())))
            ax.set_xticks([])
            ax.set_yticks([])
            if k == 0:
                ax.set_title(f"step {moment}", fontsize=8)
            if ended is not None and moment > ended:
                ax.text(
                    0.5,
                    0.05,
                    f"ended at step {ended}",
                    transform=ax.transAxes,
                    ha="center",
                    fontsize=7,
                    color="crimson",
                    bbox={"facecolor": "white", "alpha": 0.85, "linewidth": 0},
                )
        shift = {key: v for key, v in entry.levels[k].items() if key != "make_kwargs"}
        label = "\n".join(f"{key}={v}" for key, v in shift.items()) or "unchanged\n(the top)"
        axes[k, 0].set_ylabel(f"level {k}\n{label}", fontsize=6)
        level.close()
    fig.suptitle(f"{name} ({entry.env_id}): the same start, {what} at every level", fontsize=9)
    fig.tight_layout()
    path = out / f"{name}.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return [path]


def main(argv: list[str] | None = None) -> None:
    """Parse the command line and render the chains asked for."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    every = [*CHAINS, *SUITE_CHAINS]
    parser.add_argument("--only", nargs="*", default=every, help="chains to render")
    parser.add_argument("--out", type=Path, default=OUT, help="output folder")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.only) - set(every))
    if unknown:
        parser.error(f"unknown chain(s) {', '.join(unknown)}; known: {', '.join(every)}")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.only:
        render = render_suite_chain if name in SUITE_CHAINS else render_chain
        for path in render(name, args.out):
            print(path)


if __name__ == "__main__":
    main()
