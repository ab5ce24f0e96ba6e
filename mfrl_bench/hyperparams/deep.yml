# The deep family's settings (`mfrl reproduce deep`, `python -m mfrl_bench.deep sac`, and the
# suite's DQN and SAC rows), rl-baselines3-zoo style: one entry per SB3 algorithm, shared by
# every row of that family (Direct / Frozen / Transferred / AgentSwitching) and by the
# multi-fidelity learner built on it (MF-DQN, MF-SAC), whose defaults they are. Read by
# mfrl_bench/deep.py (DQN_SETTINGS, SAC_SETTINGS).
dqn:
  # 64x64 networks, Adam 1e-3, batches of 64 every 4 samples after 200, a target copy every
  # 250 samples, epsilon from 1 to 0.05 over the first 20 % of the budget, gamma = 0.99
  learning_rate: 0.001
  batch_size: 64
  buffer_size: 20000
  learning_starts: 200
  train_freq: 4
  target_update_interval: 250
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
  gamma: 0.99
  policy_kwargs:
    net_arch: [64, 64]
sac:
  # 64x64 networks, Adam 1e-3, a batch of 64 every sample after 200, tau = 0.005 (SB3's),
  # automatic entropy, gamma = 0.99
  learning_rate: 0.001
  batch_size: 64
  buffer_size: 20000
  learning_starts: 200
  train_freq: 1
  gamma: 0.99
  policy_kwargs:
    net_arch: [64, 64]
