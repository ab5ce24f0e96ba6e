# GP-VI-MFRL's (and GP-VI's) named option sets, written out here so that listing the
# experiments imports no learner. Read by mfrl_bench/model_based.py (PAPER, FITTED) and
# mfrl_bench/random_chains.py.
paper:
  # the paper's Algorithm 1 (mf_agents.model_based.gpvi.PAPER_ALGORITHM): no self-correction,
  # the fixed 2.5-cell kernel
  self_correcting: false
  fit_kernel: false
fitted:
  # the defaults until 2026-12-22, beyond the paper (mf_agents.model_based.gpvi.
  # FITTED_SELF_CORRECTING): kernels fitted from data, knowledge that corrects itself
  self_correcting: true
  fit_kernel: true
