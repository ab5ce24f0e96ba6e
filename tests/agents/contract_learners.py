"""Every learner of `mf_agents.registry` as the contract suite covers it, built the same way in
the test process and in the fresh processes it starts (``python tests/agents/contract_learners.py
...``). A learner registered there is covered here with its defaults, unless `SMALL` gives it
faster settings; one that holds another learner needs its cases in `WRAPPED`.

A case is named ``"<learner>@<chain id>"``; `build` makes it with small, fast settings and a
seed, `probe_observations` gives the fixed observations whose actions are compared.

Run as a script it answers for the fresh-process tests, one JSON line on stdout:

* ``load ARCHIVE_DIR NAME...``: loads ``ARCHIVE_DIR/<i>.zip`` onto a new chain for each name and
  prints the greedy actions on the probe observations and the chain's counts;
* ``learn STEPS NAME...``: builds each learner with seed 0, learns ``STEPS`` samples and prints
  the same;
* ``load-and-learn ARCHIVE_DIR STEPS NAME...``: both in one process, as
  ``{"load": [...], "learn": [...]}``.
"""

from __future__ import annotations

import importlib
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.registry import LEARNERS as REGISTRY

DQN_KWARGS: dict[str, Any] = {
    "learning_starts": 20,
    "buffer_size": 2000,
    "train_freq": 4,
    "target_update_interval": 50,
}
#: MF-DQN / MF-SAC: small ensembles that start training after a few samples.
DEEP_KWARGS: dict[str, Any] = {
    "learning_starts": 20,
    "batch_size": 16,
    "n_members": 3,
    "net_arch": (16, 16),
}


#: Small, fast settings of the learners that need them; a registered learner not named here runs
#: with its constructor's defaults.
SMALL: dict[str, dict[str, Any]] = {
    "gpq-mfrl": {"q_init": 100.0},
    "gpq": {"q_init": 100.0},
    "mf-dqn": DEEP_KWARGS,
    "mf-sac": DEEP_KWARGS,
}
#: A learner that holds another (``wraps``) is tested with one inner learner each:
#: case name -> (registered name, inner learner, settings).
WRAPPED: dict[str, tuple[str, str, dict[str, Any]]] = {
    "direct-dqn": ("direct", "stable_baselines3:DQN", DQN_KWARGS),
    "frozen-ppo": (
        "frozen",
        "stable_baselines3:PPO",
        {"sim_samples": 40, "n_steps": 32, "batch_size": 16, "n_epochs": 2},
    ),
    "transferred-gpq": ("transferred", "mf_agents:GPQ", {"sim_samples": 40, "q_init": 100.0}),
    "agent-switching-dqn": (
        "agent-switching",
        "stable_baselines3:DQN",
        {"cost_penalty": 0.01, "switch_penalty": 0.1, **DQN_KWARGS},
    ),
}


def _load(target: str) -> Any:
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def _maker(cls: Any, inner: str | None, kwargs: dict[str, Any]) -> Callable[..., Any]:
    if inner is None:
        return lambda env, seed: cls(env, seed=seed, **kwargs)
    return lambda env, seed: cls(_load(inner), env, seed=seed, **kwargs)


def _learners() -> dict[str, tuple[Callable[..., Any], Any]]:
    """``case name -> (build(env, seed), class with load)`` for every registered learner."""
    out: dict[str, tuple[Callable[..., Any], Any]] = {}
    for entry in REGISTRY.values():
        cls = entry.load()
        if not entry.wraps:
            out[entry.name] = (_maker(cls, None, SMALL.get(entry.name, {})), cls)
        for case, (name, inner, kwargs) in WRAPPED.items():
            if name == entry.name:
                out[case] = (_maker(cls, inner, kwargs), cls)
    return out


def cases_of(entry: Any) -> list[str]:
    """The contract cases of a registered learner: its name, or its wrapped cases."""
    if not entry.wraps:
        return [entry.name]
    return [case for case, (name, _, _) in WRAPPED.items() if name == entry.name]


def split(case: str) -> tuple[str, str]:
    name, _, chain = case.partition("@")
    return name, chain


def _chains(entry: Any) -> tuple[str, ...]:
    """The two analytic chains for all, one physics chain where the learner applies (a
    learner on the chain's grid: GridNav; the others LaserNav); a learner of ``Box`` actions
    only: the suite's Box-action chains (two and three levels)."""
    if "Discrete" not in entry.actions:
        return ("mf_gym/PendulumMF-v0", "mf_gym/PendulumMF3-v0")
    physics = "mf_gym/GridNav-v0" if entry.observations == "grid" else "mf_gym/LaserNav-v0"
    return ("mf_gym/ChainWalk-v0", "mf_gym/ChainWalk3-v0", physics)


#: Every registered learner × its chains.
CASES: tuple[str, ...] = tuple(
    f"{name}@{chain}"
    for entry in REGISTRY.values()
    for name in cases_of(entry)
    for chain in _chains(entry)
)
#: A chain whose levels see the world differently (issue 28): level 0 observes a table index.
MIXED_CHAIN = "mf_gym/ChainWalkTabular-v0"
CASES += tuple(f"{split(c)[0]}@{MIXED_CHAIN}" for c in CASES if c.endswith("/ChainWalk-v0"))


def build(case: str, seed: int = 0) -> Any:
    """The learner of ``case`` on a new chain."""
    name, chain = split(case)
    make, _ = _learners()[name]
    return make(gym.make(chain), seed)


def learner_class(case: str) -> Any:
    return _learners()[split(case)[0]][1]


def chain_of(model: Any) -> Any:
    """The learner's chain (a baseline's through its ``chain``)."""
    chain = getattr(model, "chain", None)
    return chain if chain is not None else model.get_env().envs[0].unwrapped


def probe_observations(case: str) -> np.ndarray:
    """Fixed observations of the chain's observation space (the learner's view of it)."""
    _, chain = split(case)
    env = gym.make(chain)
    obs = [env.reset(seed=s)[0] for s in range(3)]
    space = env.observation_space
    space.seed(123)
    obs += [space.sample() for _ in range(3)]
    return np.asarray(obs, dtype=space.dtype)


def learner_observations(case: str, model: Any) -> np.ndarray:
    """The probe observations as the learner sees them (agent switching appends the level)."""
    obs = probe_observations(case)
    space = getattr(model.policy, "observation_space", None)
    if space is not None and space.shape and obs.shape[1:] != space.shape:
        extra = space.shape[0] - obs.shape[1]
        onehot = np.zeros((len(obs), extra), dtype=obs.dtype)
        onehot[:, -1] = 1  # at the top level
        obs = np.concatenate([obs, onehot], axis=1)
    return obs


def actions(case: str, model: Any) -> list[int | list[float]]:
    acts, _ = model.predict(learner_observations(case, model), deterministic=True)
    return np.asarray(acts).tolist()


def counts(model: Any) -> list[int]:
    return [int(n) for n in chain_of(model).samples_per_fidelity]


def _main(argv: list[str]) -> None:
    from threadpoolctl import threadpool_limits

    def load(folder: Path, names: list[str]) -> list[dict[str, Any]]:
        out = []
        for i, case in enumerate(names):
            model = learner_class(case).load(folder / f"{i}.zip", env=gym.make(split(case)[1]))
            out.append({"actions": actions(case, model), "counts": counts(model)})
        return out

    def learn(steps: int, names: list[str]) -> list[dict[str, Any]]:
        out = []
        for case in names:
            model = build(case, seed=0).learn(steps)
            out.append({"actions": actions(case, model), "counts": counts(model)})
        return out

    with threadpool_limits(1):
        result: Any
        if argv[0] == "load":
            result = load(Path(argv[1]), argv[2:])
        elif argv[0] == "learn":
            result = learn(int(argv[1]), argv[2:])
        elif argv[0] == "load-and-learn":
            names = argv[3:]
            result = {"load": load(Path(argv[1]), names), "learn": learn(int(argv[2]), names)}
        else:
            raise SystemExit(f"unknown command {argv[0]!r}")
    print(json.dumps(result))


if __name__ == "__main__":
    _main(sys.argv[1:])
