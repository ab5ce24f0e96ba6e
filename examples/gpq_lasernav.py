"""GPQ-MFRL against the Direct, Frozen and Transferred baselines (DQN) on LaserNav.

LaserNav is the paper's laser chain: a kinematic simulator (cost 1), pymunk (10) and pybullet
(100, "the real world"); 7 range readings, 19 turn rates, reward the sum of the readings and −50
on a collision. The question is how good a policy each method finds for the real samples it
spends.

* **GPQ-MFRL** (:class:`~mf_agents.model_free.GPQMFRL`) chooses the level itself; ``--steps``
  counts its samples at all levels.
* **Direct** trains DQN at the top level only.
* **Frozen** trains DQN ``--sim-samples`` in the kinematic simulator, then runs it frozen at the
  top.
* **Transferred** trains DQN ``--sim-samples`` in the simulator, then keeps training at the top.

Each baseline gets as many top-level samples as GPQ-MFRL took there (at least
``--min-top``). Afterwards every greedy policy is run at the top level for ``--eval-episodes``
episodes of at most ``--horizon`` steps, and the script prints the real samples spent and the
mean return. One seed is an anecdote: the ``mfrl reproduce`` experiments average several.

Run::

    python examples/gpq_lasernav.py --steps 1000 --sim-samples 5000
    python examples/gpq_lasernav.py --smoke     # seconds
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN

import mf_gym
from mf_agents.baselines import Direct, Frozen, Transferred
from mf_agents.model_free import GPQMFRL

ENV_ID = "mf_gym/LaserNav-v0"


def evaluate_top(model: Any, episodes: int, horizon: int, seed: int = 1000) -> float:
    """Mean return of ``model``'s greedy policy at the top level of a fresh chain."""
    env = gym.make(ENV_ID)
    chain = env.unwrapped
    assert isinstance(chain, mf_gym.MultiFidelityEnv)
    top = chain.n_fidelities - 1
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep, options={"fidelity": top})
        total = 0.0
        for _ in range(horizon):
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(int(action))
            total += float(reward)
            if terminated or truncated:
                break
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def main(argv: list[str] | None = None) -> None:
    """Parse the command line, train the four methods, print samples and returns."""
    parser = argparse.ArgumentParser(description="GPQ-MFRL vs Direct/Frozen/Transferred.")
    parser.add_argument("--steps", type=int, default=1000, help="GPQ-MFRL samples, all levels")
    parser.add_argument("--sim-samples", type=int, default=5000, help="baselines' simulator phase")
    parser.add_argument("--min-top", type=int, default=100, help="least top samples per baseline")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=200, help="steps per evaluation episode")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoke", action="store_true", help="tiny budgets, seconds")
    args = parser.parse_args(argv)
    if args.smoke:
        args.steps, args.sim_samples, args.min_top = 30, 60, 20
        args.eval_episodes, args.horizon = 1, 10

    rows: list[tuple[str, Any, float]] = []
    start = time.perf_counter()
    gpq = GPQMFRL(gym.make(ENV_ID), seed=args.seed).learn(args.steps)
    rows.append(("GPQ-MFRL", gpq, time.perf_counter() - start))
    top_budget = max(int(gpq.samples_per_fidelity[-1]), args.min_top)

    dqn_kwargs: dict[str, Any] = {"learning_starts": 50, "seed": args.seed, "verbose": 0}
    baselines = {
        "Direct": lambda: Direct(DQN, gym.make(ENV_ID), **dqn_kwargs),
        "Frozen": lambda: Frozen(DQN, gym.make(ENV_ID), sim_samples=args.sim_samples, **dqn_kwargs),
        "Transferred": lambda: Transferred(
            DQN, gym.make(ENV_ID), sim_samples=args.sim_samples, **dqn_kwargs
        ),
    }
    for name, build in baselines.items():
        start = time.perf_counter()
        model = build().learn(top_budget)
        rows.append((name, model, time.perf_counter() - start))

    print(f"{'method':<12}{'samples per level':>22}{'top':>6}{'return at top':>15}{'s':>7}")
    for name, model, seconds in rows:
        samples = model.samples_per_fidelity.tolist()
        ret = evaluate_top(model, args.eval_episodes, args.horizon)
        print(f"{name:<12}{samples!s:>22}{samples[-1]:>6}{ret:>15.1f}{seconds:>7.1f}")


if __name__ == "__main__":
    main()
