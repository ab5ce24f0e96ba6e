# The reward experiment's budgets per chain (mfrl_bench/model_free.py, RewardBudgets; measured
# choices: docs/results.md): gp_real = real samples of the GP learners; mf_total = GPQ-MFRL's
# budget over all levels (it stops at gp_real real samples); deep_real = real samples of DQN,
# PPO and AgentSwitching; deep_sim = the second, large simulator budget of Frozen / Transferred
# around DQN and PPO; scripted_real = real samples of the random policy and the avoider;
# eval_every, eval_max_steps = the greedy evaluations; families = the inner learners that get
# rows; agent_switching = whether AgentSwitching-DQN gets a row; deep_paper_sim = whether DQN and
# PPO get Frozen / Transferred rows with the paper's 100 simulator samples too.
full:
  mf_gym/LaserNav-v0:
    {gp_real: 1000, mf_total: 6000, deep_real: 4000, deep_sim: 4000, scripted_real: 3000, eval_every: 500, eval_max_steps: 100}
  mf_gym/LaserNav180-v0:
    {gp_real: 300, mf_total: 3000, deep_real: 3000, deep_sim: 3000, scripted_real: 3000, eval_every: 500, eval_max_steps: 100,
     families: [gpq, dqn], agent_switching: false, deep_paper_sim: false}
# --smoke: LaserNav180 has its own, every other chain the first
smoke:
  default:
    {gp_real: 30, mf_total: 120, deep_real: 60, deep_sim: 60, scripted_real: 60, eval_every: 30, eval_max_steps: 10}
  mf_gym/LaserNav180-v0:
    {gp_real: 20, mf_total: 60, deep_real: 30, deep_sim: 30, scripted_real: 30, eval_every: 30, eval_max_steps: 10,
     families: [gpq, dqn], agent_switching: false, deep_paper_sim: false}
