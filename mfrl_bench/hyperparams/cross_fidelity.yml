# The cross-fidelity experiment's learner settings (mfrl_bench/cross_fidelity.py).
variants:
  # variant name -> learner parameters over the defaults
  paper: {}
  cross: {cross_fidelity: true}
  cost: {cost_aware: true}
  cross+cost: {cross_fidelity: true, cost_aware: true}
short_kernel:
  # GridNav3's pybullet level moves about 0.94 cells a step, with lag: the default kernel
  # (length scale 2.5) smooths its wall hits over whole corridors, the learner settles at the
  # top on a model with no way to the goal and spends most of its budget there (measured: 5435
  # of 6000 samples at the top, greedy return 0 throughout), so GridNav3 keeps the short kernel
  kernel_lengthscale: 0.7
  sigma_th: 0.3
  sigma_sum_th: 1.0
