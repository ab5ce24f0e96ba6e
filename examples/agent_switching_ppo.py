"""Agent-controlled switching: an ordinary SB3 PPO agent chooses the level itself.

``gym.make(chain_id, switching="agent", cost_penalty=c, switch_penalty=p)`` wraps the chain in
``AgentSwitchingWrapper(CostPenalty(chain, c), p)`` (``mf_gym.wrappers``): the action space grows
by two *switch* actions (down and up) and the observation gains the current level, one-hot, so
any SB3 algorithm can decide where to act. A switch takes no sample and pays ``-p``;
``CostPenalty`` subtracts ``c · cost`` from every sample's reward, which is how the agent learns
that the top level is expensive. The chain itself (``env.unwrapped``) still counts every sample.

ChainWalk is a good first test: the cheap level has no obstacle, the top level has one. The
script trains PPO, then runs the greedy policy for a few episodes, starting once at level 0 and
once at the top level, and prints how many samples it spent at each level.

Mind what the agent optimises: a reward earned at a cheap level counts as much as one earned at
the top, so with a large ``cost_penalty`` an agent may learn to stay low (or to switch down)
and collect the simulator's reward rather than the real world's. With ``switch_penalty=0`` it
may also learn to switch instead of acting, as switching is free; the wrapper truncates an
episode after ``2 · (levels - 1)`` switches in a row, so such an agent wastes agent steps but
cannot stall. Judge it by the samples it takes at the top level and by its return there.

Run::

    python examples/agent_switching_ppo.py --steps 20000 --cost-penalty 0.05 --switch-penalty 0.01
    python examples/agent_switching_ppo.py --smoke      # seconds
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO

import mf_gym
from mf_gym import AgentSwitchingWrapper, MultiFidelityEnv, find_wrapper


def evaluate(
    model: PPO, env: gym.Env, episodes: int, start: int = 0, seed: int = 100
) -> tuple[float, list[int]]:
    """Run the greedy policy from level ``start``.

    Returns:
        The mean return and the samples taken per level.
    """
    chain = env.unwrapped
    assert isinstance(chain, MultiFidelityEnv)
    chain.reset_accounting()
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep, options={"fidelity": start})
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns)), chain.samples_per_fidelity.tolist()


def main(argv: list[str] | None = None) -> None:
    """Parse the command line, train PPO with agent switching, print samples per level."""
    parser = argparse.ArgumentParser(description="PPO choosing the fidelity level itself.")
    parser.add_argument("--env", default="mf_gym/ChainWalk-v0", help="a registered chain")
    parser.add_argument("--steps", type=int, default=20_000, help="PPO timesteps")
    parser.add_argument("--cost-penalty", type=float, default=0.05)
    parser.add_argument("--switch-penalty", type=float, default=0.01)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoke", action="store_true", help="a couple of hundred steps only")
    args = parser.parse_args(argv)
    steps = 256 if args.smoke else args.steps

    assert args.env in mf_gym.CHAIN_IDS, f"{args.env} is not a chain"
    penalties = {"cost_penalty": args.cost_penalty, "switch_penalty": args.switch_penalty}
    env = gym.make(args.env, switching="agent", **penalties)
    chain = env.unwrapped
    assert isinstance(chain, MultiFidelityEnv)
    switcher = find_wrapper(env, AgentSwitchingWrapper)
    assert switcher is not None
    print(
        f"{args.env}: actions {env.action_space} (the last two switch), obs {env.observation_space}"
        f", at most {switcher.max_consecutive_switches} switches in a row"
    )

    n_steps = 128 if args.smoke else 1024
    model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=64, seed=args.seed, verbose=0)
    model.learn(total_timesteps=steps)
    print(
        f"training: samples per level {chain.samples_per_fidelity.tolist()}, "
        f"cost per level {chain.cost_per_fidelity.tolist()}"
    )

    mean_return, samples = evaluate(
        model,
        gym.make(args.env, switching="agent", **penalties),
        episodes=2 if args.smoke else 10,
    )
    print(f"evaluation: mean return {mean_return:.1f}, samples per level {samples}")


if __name__ == "__main__":
    main()
