"""CPU time per sample of MF-DQN and MF-SAC beside the SB3 algorithm each extends, at the same
settings (issue 27, item 5). It measures; it asserts nothing.

Each pair learns the same number of samples on the same task: SB3's DQN / SAC on the Gymnasium
task, the multi-fidelity learner on its ``mf_gym/Solve-v0`` mild chain (the cheap level is the
same task under half the gravity), with rl-baselines3-zoo's settings for the task (read from the
``rl_zoo3`` package) for everything the two share: network, learning rate, batch, discount,
replay size, ``learning_starts``, ``train_freq``, ``gradient_steps``, ``target_update_interval``
/ ``tau`` and DQN's exploration schedule. One torch thread, process CPU time
(``time.process_time``) around ``learn``; the multi-fidelity learner's ensemble options are its
defaults (``n_members=5``, ``shared_torso=True``) unless ``--separate`` asks for ``K``
independent networks.

    nice -n 15 python benchmarks/deep_cpu.py --samples 20000 --seeds 1
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

import mf_gym  # noqa: F401
from mf_agents.deep import MFDQN, MFSAC

#: family -> (task, Gymnasium id, zoo id)
PAIRS = {"dqn": ("CartPole", "CartPole-v1"), "sac": ("Pendulum", "Pendulum-v1")}
#: the zoo keys both learners take under the same name
COMMON = (
    "learning_rate",
    "batch_size",
    "buffer_size",
    "learning_starts",
    "gamma",
    "train_freq",
    "gradient_steps",
    "target_update_interval",
    "exploration_fraction",
    "exploration_final_eps",
    "tau",
)


def zoo(family: str, zoo_id: str) -> tuple[dict[str, Any], list[int]]:
    """The zoo's settings both learners share, and its ``net_arch`` (SB3's default if none)."""
    import importlib.resources

    import yaml

    text = (importlib.resources.files("rl_zoo3") / "hyperparams" / f"{family}.yml").read_text()
    entry = yaml.safe_load(text)[zoo_id]
    settings = {k: entry[k] for k in COMMON if k in entry}
    for k in ("buffer_size", "learning_starts", "train_freq", "gradient_steps", "batch_size"):
        if k in settings:
            settings[k] = int(settings[k])
    arch = [64, 64] if family == "dqn" else [256, 256]  # SB3's defaults
    if "policy_kwargs" in entry:
        import re

        found = re.search(r"net_arch=\[([0-9, ]+)\]", str(entry["policy_kwargs"]))
        if found:
            arch = [int(x) for x in found.group(1).split(",")]
    return settings, arch


def _cpu(fn: Any) -> float:
    t = time.process_time()
    fn()
    return time.process_time() - t


def measure(family: str, samples: int, seed: int, separate: bool) -> dict[str, float]:
    """CPU seconds per 1000 samples of the SB3 learner and the multi-fidelity one."""
    import stable_baselines3 as sb3

    task, gym_id = PAIRS[family]
    settings, arch = zoo(family, gym_id)
    sb3_cls = sb3.DQN if family == "dqn" else sb3.SAC
    ref = sb3_cls(
        "MlpPolicy", gym.make(gym_id), policy_kwargs={"net_arch": arch}, seed=seed, **settings
    )
    ref_s = _cpu(lambda: ref.learn(samples))
    mf_cls = MFDQN if family == "dqn" else MFSAC
    if family == "sac":
        settings.setdefault("learning_starts", 100)  # SB3's SAC default
    chain = gym.make("mf_gym/Solve-v0", task=task, chain="mild")
    mf = mf_cls(chain, net_arch=arch, seed=seed, shared_torso=not separate, **settings)
    mf_s = _cpu(lambda: mf.learn(samples))
    return {
        "sb3_ms": 1e3 * ref_s / samples,
        "mf_ms": 1e3 * mf_s / samples,
        "ratio": mf_s / ref_s,
        "real_share": float(mf.samples_per_fidelity[-1] / samples),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--families", nargs="*", default=["dqn", "sac"], choices=list(PAIRS))
    p.add_argument("--samples", type=int, default=20_000)
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--separate", action="store_true", help="K independent member networks")
    args = p.parse_args()
    th.set_num_threads(1)
    print("| pair | samples | SB3 ms/sample | MF ms/sample | MF / SB3 | MF real share |")
    print("|---|---|---|---|---|---|")
    for family in args.families:
        rows = [measure(family, args.samples, s, args.separate) for s in range(args.seeds)]
        mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        name = "MF-DQN / DQN" if family == "dqn" else "MF-SAC / SAC"
        print(
            f"| {name} ({PAIRS[family][0]}) | {args.samples} x {args.seeds} | "
            f"{mean['sb3_ms']:.2f} | {mean['mf_ms']:.2f} | {mean['ratio']:.2f} | "
            f"{mean['real_share']:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
