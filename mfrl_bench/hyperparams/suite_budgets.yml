# The suite's budgets per chain (mfrl_bench/suite.py, ChainBudgets), sized for a two-core
# machine shared with four other jobs (measured CPU rates there: PPO about 800 samples a second,
# DQN 300, SAC 50-100, a GP Q learner about 50 at a thousand samples):
# docs/chains-from-gymnasium.md gives the run's wall-clock. CartPole: a chain without a gap;
# Acrobot, MountainCar, LunarLander, Pendulum, HalfCheetah and Hopper: cheap levels whose
# policies are wrong at the top by the measured gaps (docs/chains-from-gymnasium.md). No GP Q
# rows on LunarLander (a GP Q function over its 8 dimensions needs more samples than the budget)
# nor on the Box-action chains (GPQ-MFRL enumerates its actions). MuJoCo: SAC takes about 50
# samples a CPU second there, so those chains run fewer real samples and 3 seeds.
# Fields: real, sim, total, gp_real, gp_total, eval_every, eval_max_steps (null: the chain's),
# gpvi_real, gpvi_total, gpvi_gamma (GP-VI rows: 0 = none), families (the SB3 algorithms of
# Direct / Frozen / Transferred), deep (the deep experiment's settings and an MF-DQN / MF-SAC
# row), seeds (at most this many); see ChainBudgets.
full:
  mf_gym/CartPoleMF-v0:
    {real: 1500, sim: 3000, total: 4500, gp_real: 600, gp_total: 1800, eval_every: 250, families: [ppo]}
  mf_gym/AcrobotMF-v0:
    {real: 1500, sim: 3000, total: 4500, gp_real: 600, gp_total: 1800, eval_every: 250, families: [ppo]}
  mf_gym/MountainCarMF-v0:
    {real: 1500, sim: 3000, total: 4500, gp_real: 600, gp_total: 1800, eval_every: 250, eval_max_steps: null,
     gpvi_real: 1000, gpvi_total: 2000, gpvi_gamma: 0.99, families: [ppo]}
  # the 3-level chains take their two-level version's budgets
  mf_gym/MountainCarMF3-v0:
    {real: 1500, sim: 3000, total: 4500, gp_real: 600, gp_total: 1800, eval_every: 250, eval_max_steps: null,
     gpvi_real: 1000, gpvi_total: 2000, gpvi_gamma: 0.99, families: [ppo]}
  mf_gym/CartPoleMF3-v0:
    {real: 1500, sim: 3000, total: 4500, gp_real: 600, gp_total: 1800, eval_every: 250, families: [ppo]}
  mf_gym/AcrobotMF3-v0:
    {real: 1500, sim: 3000, total: 4500, gp_real: 600, gp_total: 1800, eval_every: 250, families: [ppo]}
  mf_gym/PendulumMF3-v0:
    {real: 1000, sim: 1000, total: 2000, gp_real: 0, gp_total: 0, eval_every: 250, families: [sac]}
  mf_gym/LunarLanderMF-v0:
    {real: 1500, sim: 3000, total: 4500, gp_real: 0, gp_total: 0, eval_every: 500, eval_max_steps: 400, families: [ppo]}
  mf_gym/PendulumMF-v0:
    {real: 1000, sim: 1000, total: 2000, gp_real: 0, gp_total: 0, eval_every: 250, families: [sac]}
  mf_gym/HalfCheetahMF-v0:
    {real: 1000, sim: 1000, total: 2000, gp_real: 0, gp_total: 0, eval_every: 250, eval_max_steps: 300,
     families: [sac], seeds: 3}
  mf_gym/HopperMF-v0:
    {real: 1000, sim: 1000, total: 2000, gp_real: 0, gp_total: 0, eval_every: 250, eval_max_steps: 300,
     families: [sac], seeds: 3}
# --smoke: one discrete and one Box-action chain, a few dozen samples
smoke:
  mf_gym/MountainCarMF-v0:
    {real: 30, sim: 40, total: 80, gp_real: 20, gp_total: 40, eval_every: 30, eval_max_steps: 20,
     gpvi_real: 20, gpvi_total: 40, gpvi_gamma: 0.99, families: [ppo]}
  mf_gym/PendulumMF-v0:
    {real: 30, sim: 40, total: 80, gp_real: 0, gp_total: 0, eval_every: 30, eval_max_steps: 20, families: [sac]}
# Highway: its full level (15 Hz simulation, 50 vehicles) takes 2-4 samples a second on a busy
# two-core machine, its fast level about 20, and every greedy evaluation drives the full level;
# 60 real samples (1.5 episodes of 40) per row is what a few minutes per run allow
highway:
  mf_gym/Highway-v0:
    {real: 60, sim: 500, total: 300, gp_real: 40, gp_total: 200, eval_every: 200, eval_max_steps: 15, deep: false}
highway_smoke:
  mf_gym/Highway-v0:
    {real: 8, sim: 8, total: 16, gp_real: 6, gp_total: 12, eval_every: 8, eval_max_steps: 4, deep: false}
