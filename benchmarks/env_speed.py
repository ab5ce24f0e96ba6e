"""Steps per second of every registered level and chain, with random actions.

Each level is made with ``gym.make`` (so the time includes Gymnasium's wrappers) and stepped with
actions sampled from its action space, resetting when an episode ends. A chain is timed at each of
its fidelities in turn (``reset(options={"fidelity": k})``). Ids whose module does not exist yet,
or whose simulator is not installed, are skipped with a message; a level stops after
``--max-seconds`` and reports the steps it managed.

Usage::

    python benchmarks/env_speed.py                      # every id, up to 2000 steps each
    python benchmarks/env_speed.py --steps 500 --ids mf_gym/GridNav-Grid-v0 mf_gym/GridNav-v0
"""

from __future__ import annotations

import argparse
import importlib
import time
import warnings
from collections.abc import Sequence

import gymnasium as gym

import mf_gym
from mf_gym.registration import ENV_SPECS


def missing_module(entry_point: str) -> str | None:
    """Why an entry point's module cannot be imported, or ``None`` when it can."""
    module = entry_point.split(":")[0]
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        return f"module {exc.name} not found"
    return None


def steps_per_second(
    env: gym.Env,
    steps: int,
    seed: int = 0,
    fidelity: int | None = None,
    max_seconds: float = float("inf"),
) -> tuple[float, int]:
    """Time up to ``steps`` random steps (after one untimed reset); resets count in the time.

    Returns:
        Steps per second and the number of steps timed (fewer than ``steps`` when
        ``max_seconds`` ran out first).
    """
    options = None if fidelity is None else {"fidelity": fidelity}
    env.reset(seed=seed, options=options)
    env.action_space.seed(seed)
    start = time.perf_counter()
    done = 0
    while done < steps and time.perf_counter() - start < max_seconds:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done += 1
        if terminated or truncated:
            env.reset(options=options)
    return done / (time.perf_counter() - start), done


def main(argv: Sequence[str] | None = None) -> None:
    """Parse arguments, time every id, print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per level (default 2000)")
    parser.add_argument(
        "--max-seconds",
        type=float,
        default=30.0,
        help="stop timing a level after this long (default 30)",
    )
    parser.add_argument(
        "--ids", nargs="+", default=None, help="ids to time (default: every level and chain)"
    )
    args = parser.parse_args(argv)
    specs = {s.id: s for s in ENV_SPECS}
    ids = list(args.ids) if args.ids else [*mf_gym.LEVEL_IDS, *mf_gym.CHAIN_IDS]
    unknown = [i for i in ids if i not in specs]
    if unknown:
        parser.error(f"unknown ids: {', '.join(unknown)}")

    rows: list[tuple[str, str, float, int]] = []
    for env_id in ids:
        why = missing_module(specs[env_id].entry_point)
        if why is not None:
            print(f"skipping {env_id}: {why}", flush=True)
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make(env_id)
            chain = env.unwrapped
            if isinstance(chain, mf_gym.MultiFidelityEnv):
                for k in range(chain.n_fidelities):
                    name = type(chain.envs[k]).__name__
                    sps, n = steps_per_second(env, args.steps, 0, k, args.max_seconds)
                    rows.append((env_id, f"{k} {name}", sps, n))
            else:
                sps, n = steps_per_second(env, args.steps, max_seconds=args.max_seconds)
                rows.append((env_id, "-", sps, n))
            env.close()

    width = max([len(r[0]) for r in rows] + [2])
    lwidth = max([len(r[1]) for r in rows] + [5])
    print(f"{'id':<{width}}  {'level':<{lwidth}}  {'steps/s':>10}  {'steps':>7}")
    for env_id, lvl, sps, n in rows:
        print(f"{env_id:<{width}}  {lvl:<{lwidth}}  {sps:>10.0f}  {n:>7}")


if __name__ == "__main__":
    main()
