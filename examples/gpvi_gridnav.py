"""GP-VI-MFRL on GridNav, and where its top-level transition model is still uncertain.

The learner explores the 21 × 21 grid world (level 0, cost 1) and the pymunk simulator (level 1,
cost 10) of ``mf_gym/GridNav-v0``, moving between them by the switching rules. Each level keeps
one GP per action over the transition ``s' = f(s, a)``; ``model.models[level].std()`` is the
posterior standard deviation of that model at every (cell, action), shape
``(n_cells, n_actions)``, in cells. A pair is *known* when it is at most ``sigma_th``.

The script draws that std of the top level, averaged over the actions, on the grid: once before
learning (all cells equally unknown) and once at the end (low where the learner gathered real
samples, typically along its route to the goal). It writes ``gpvi_gridnav_std.png`` into
``--out`` and prints the samples spent per level.

Run::

    python examples/gpvi_gridnav.py --steps 1500 --out figures/
    python examples/gpvi_gridnav.py --smoke --out /tmp/x   # seconds
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents import GPVIMFRL


def std_map(model: GPVIMFRL, level: int) -> NDArray[np.float64]:
    """Posterior std of ``level``'s transition model, mean over actions, on the grid.

    Returns:
        Shape ``grid.shape``, indexed ``[ix, iy]`` (cells are numbered in C order).
    """
    assert model.grid is not None
    return model.models[level].std().mean(axis=1).reshape(model.grid.shape)


def plot_maps(
    before: NDArray[np.float64], after: NDArray[np.float64], sigma_th: float, path: Path
) -> None:
    """Two heatmaps side by side, on one colour scale, with the known cells outlined."""
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.8), constrained_layout=True)
    vmax = float(max(before.max(), after.max()))
    for ax, grid, title in zip(axes, (before, after), ("before learning", "after"), strict=True):
        im = ax.imshow(grid.T, origin="lower", vmin=0.0, vmax=vmax, cmap="viridis")
        ax.contour(grid.T, levels=[sigma_th], colors="white", linewidths=0.8)
        ax.set_title(f"top-level std, {title}")
        ax.set_xlabel("x cell")
        ax.set_ylabel("y cell")
    fig.colorbar(im, ax=axes, shrink=0.8, label="posterior std (cells)")
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """Parse the command line, learn, and draw the heatmaps."""
    parser = argparse.ArgumentParser(description="GP-VI-MFRL on GridNav with std heatmaps.")
    parser.add_argument("--steps", type=int, default=1500, help="samples, all levels together")
    parser.add_argument("--out", type=Path, default=Path("."), help="folder for the PNG")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoke", action="store_true", help="a few dozen steps only")
    args = parser.parse_args(argv)
    steps = 60 if args.smoke else args.steps

    env = gym.make("mf_gym/GridNav-v0")
    model = GPVIMFRL(env, sigma_th=0.5, sigma_sum_th=1.5, window=5, seed=args.seed)
    top = model.n_fidelities - 1
    before = std_map(model, top).copy()
    model.learn(total_timesteps=steps)
    after = std_map(model, top)

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "gpvi_gridnav_std.png"
    plot_maps(before, after, model.sigma_th, path)
    known = float(np.mean(model.models[top].std() <= model.sigma_th))
    print(f"samples per level: {model.samples_per_fidelity.tolist()}")
    print(f"cost per level:    {model.chain.cost_per_fidelity.tolist()}")
    print(f"switches: {len(model.switch_history)}; top-level pairs known: {known:.1%}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
