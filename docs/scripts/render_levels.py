"""Render one picture of every level of every shipped chain, for the chains page.

Each level is made with ``render_mode="rgb_array"``, reset with a fixed seed, rendered once and
saved as a small PNG under ``docs/img/levels/`` (``<Chain>-<level>.png``).

Run from the repository root::

    python docs/scripts/render_levels.py            # every chain
    python docs/scripts/render_levels.py --only GridNav3 LaserNav
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

# pygame's "dummy" video driver renders highway-env frames all black; "offscreen" draws them.
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import mf_gym

#: The chains pictured (the 3-level variants hold every level of their family).
CHAINS = ("ChainWalk3", "GridNav3", "LaserNav", "Highway")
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


def main(argv: list[str] | None = None) -> None:
    """Parse the command line and render the chains asked for."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=list(CHAINS), help="chains to render")
    parser.add_argument("--out", type=Path, default=OUT, help="output folder")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.only:
        for path in render_chain(name, args.out):
            print(path)


if __name__ == "__main__":
    main()
