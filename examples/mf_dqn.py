"""MF-DQN on AcrobotMF against DQN at the top only, and MF-SAC on PendulumMF.

AcrobotMF is Gymnasium's Acrobot in two levels: a simulator whose second link is 30 % lighter
and first 20 % shorter (cost 1 a sample) and the unchanged Acrobot ("the real world", cost 100).

* **MF-DQN** (:class:`~mf_agents.deep.MFDQN`) keeps a randomised-prior ensemble of Q networks
  per level; their spread is σ for the paper's switching rule. It learns in the simulator until
  the last few pairs it tried are known, goes up, and comes back down when the real world shows
  it a pair the simulator does not know. ``--steps`` counts its samples at all levels; it stops
  at ``--real`` real samples.
* **Direct DQN** learns in the real world only, with the same network and DQN settings
  (``mfrl_bench.deep.DQN_SETTINGS``), for the
  same number of real samples as MF-DQN took.
* **MF-SAC** (:class:`~mf_agents.deep.MFSAC`) is the same idea for continuous actions, on
  PendulumMF (gravity and mass 20 % lower in the simulator).

Afterwards each greedy policy runs ``--eval-episodes`` episodes at the top level and the script
prints the real samples spent, the simulator samples, the thresholds MF-DQN derived from its
ensemble, and the mean return. One seed is an anecdote: ``mfrl reproduce deep`` averages
several.

Run::

    python examples/mf_dqn.py --steps 8000 --real 4000
    python examples/mf_dqn.py --smoke     # seconds
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback

import mf_gym
from mf_agents.baselines import Direct
from mf_agents.deep import MFDQN, MFSAC
from mfrl_bench.deep import DQN_SETTINGS

ACROBOT, PENDULUM = "mf_gym/AcrobotMF-v0", "mf_gym/PendulumMF-v0"


class StopAtRealSamples(BaseCallback):
    """Stop learning once the chain has taken ``limit`` samples at its top level."""

    def __init__(self, chain: mf_gym.MultiFidelityEnv, limit: int) -> None:
        super().__init__()
        self.chain, self.limit = chain, limit

    def _on_step(self) -> bool:
        return int(self.chain.samples_per_fidelity[-1]) < self.limit


def evaluate_top(model: Any, env_id: str, episodes: int, seed: int = 1000) -> float:
    """Mean return of ``model``'s greedy policy at the top level of a fresh chain."""
    env = gym.make(env_id)
    top = env.unwrapped.n_fidelities - 1  # type: ignore[attr-defined]
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep, options={"fidelity": top})
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8000, help="MF-DQN samples, all levels")
    parser.add_argument("--real", type=int, default=4000, help="real samples at most")
    parser.add_argument("--sac-steps", type=int, default=3000, help="MF-SAC samples")
    parser.add_argument("--eval-episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoke", action="store_true", help="tiny budgets (seconds)")
    args = parser.parse_args()
    torch.set_num_threads(1)  # networks this small run fastest on one thread
    settings: dict[str, Any] = {"learning_starts": 200}
    if args.smoke:
        args.steps, args.real, args.sac_steps, args.eval_episodes = 300, 100, 100, 1
        settings = {"learning_starts": 50, "n_members": 3}

    env = gym.make(ACROBOT)
    chain = env.unwrapped
    assert isinstance(chain, mf_gym.MultiFidelityEnv)
    start = time.perf_counter()
    model = MFDQN(env, seed=args.seed, **settings)
    model.learn(args.steps, callback=StopAtRealSamples(chain, args.real))
    wall = time.perf_counter() - start
    spf = model.samples_per_fidelity.tolist()
    print(f"MF-DQN: samples per level {spf}, {len(model.switch_history)} switches, {wall:.0f} s")
    print(
        f"  thresholds from the ensemble's initial spread {model.initial_spread:.2f}: "
        f"sigma_th {model.sigma_th:.2f}, sigma_sum_th {model.sigma_sum_th:.2f} (Q span "
        f"{model.q_span:.0f})"
    )
    mf_return = evaluate_top(model, ACROBOT, args.eval_episodes)
    print(f"  greedy return at the top: {mf_return:.1f}")

    real = max(int(spf[-1]), 1)
    # the same network and DQN settings as MF-DQN's defaults (mfrl reproduce deep uses them)
    dqn_kwargs = {**DQN_SETTINGS, "learning_starts": settings["learning_starts"]}
    direct = Direct(DQN, gym.make(ACROBOT), seed=args.seed, **dqn_kwargs)
    direct.learn(real)
    print(
        f"Direct DQN: {real} real samples, greedy return at the top: "
        f"{evaluate_top(direct, ACROBOT, args.eval_episodes):.1f}"
    )

    sac = MFSAC(gym.make(PENDULUM), seed=args.seed, **settings).learn(args.sac_steps)
    print(
        f"MF-SAC on PendulumMF: samples per level {sac.samples_per_fidelity.tolist()}, "
        f"greedy return at the top {evaluate_top(sac, PENDULUM, args.eval_episodes):.1f}"
    )


if __name__ == "__main__":
    main()
