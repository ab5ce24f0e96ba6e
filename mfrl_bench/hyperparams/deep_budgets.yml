# The deep experiment's budgets per chain (mfrl_bench/deep.py, DeepBudget; measured choices:
# docs/results.md, "deep"): real = real (top-level) samples of every row; sim = samples at the
# lowest level before the top (Frozen, Transferred); mf_total = the budget over all levels of
# MF-DQN / MF-SAC and AgentSwitching; measure = "reward" (running reward per real sample) or
# "return" (greedy return); window = real samples ("reward") or evaluations ("return") per
# running mean; eval_every = samples between two greedy evaluations; eval_max_steps = cap on an
# evaluation episode; seeds = at most this many seeds on the chain (default 5).
dqn:
  mf_gym/LaserNav-v0:
    {real: 1500, sim: 1500, mf_total: 12000, measure: reward, window: 100, eval_every: 10000, eval_max_steps: 100}
  mf_gym/AcrobotMF-v0:
    {real: 4000, sim: 2000, mf_total: 8000, measure: return, window: 3, eval_every: 500}
  mf_gym/MountainCarMF-v0:
    {real: 4000, sim: 2000, mf_total: 8000, measure: return, window: 3, eval_every: 500}
  # about 1 s a real sample on the shared machine: the fewest samples and seeds
  mf_gym/Highway-v0:
    {real: 60, sim: 200, mf_total: 300, measure: reward, window: 20, eval_every: 10000, eval_max_steps: 10, seeds: 2}
dqn_smoke:
  mf_gym/LaserNav-v0:
    {real: 40, sim: 30, mf_total: 120, measure: reward, window: 10, eval_every: 10000, eval_max_steps: 10}
  mf_gym/AcrobotMF-v0:
    {real: 40, sim: 30, mf_total: 120, measure: return, window: 2, eval_every: 40, eval_max_steps: 50}
# the SAC family's chain (python -m mfrl_bench.deep sac)
sac:
  mf_gym/PendulumMF-v0:
    {real: 2000, sim: 2000, mf_total: 4000, measure: reward, window: 200, eval_every: 1000000000, eval_max_steps: null, seeds: 3}
sac_smoke:
  mf_gym/PendulumMF-v0:
    {real: 40, sim: 30, mf_total: 120, measure: reward, window: 10, eval_every: 1000000000, eval_max_steps: null}
