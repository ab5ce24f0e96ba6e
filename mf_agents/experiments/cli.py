"""The ``mfrl`` command."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

import mf_gym

__all__ = ["main"]


def _demo(args: argparse.Namespace) -> int:
    """Random actions, moving up one level every ``steps / d`` samples; prints the accounting."""
    env = gym.make(args.env)
    chain = env.unwrapped
    if not isinstance(chain, mf_gym.MultiFidelityEnv):
        print(f"mfrl: {args.env} is not a multi-fidelity chain", file=sys.stderr)
        return 2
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mfrl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="step a chain with random actions, print the accounting")
    demo.add_argument("--env", default="mf_gym/ChainWalk-v0", choices=sorted(mf_gym.CHAIN_IDS))
    demo.add_argument("--steps", type=int, default=200)
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mfrl`` console script."""
    args = build_parser().parse_args(argv)
    np.set_printoptions(precision=3)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
