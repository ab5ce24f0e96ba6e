# The single-fidelity learners inside a baseline (Direct, Frozen, Transferred, AgentSwitching:
# `--param learner=dqn|ppo`), in rl-baselines3-zoo's style: one entry per learner, its settings
# over SB3's defaults; the trial's own parameters go on top. Read by mfrl_bench/registry.py
# (INNER_DEFAULTS, DQN_DEFAULTS, PPO_DEFAULTS).
dqn:
  # short budgets: SB3's defaults wait 100 samples and explore for 10 %
  learning_starts: 50
  buffer_size: 20000
  exploration_fraction: 0.3
ppo:
  # SB3's default rollout of 2048 steps would update a policy only a few times in a few
  # thousand samples; 256-step rollouts in minibatches of 64 update it every 256 samples
  # (4 epochs each), with a little entropy bonus to keep exploring
  n_steps: 256
  batch_size: 64
  n_epochs: 4
  ent_coef: 0.01
