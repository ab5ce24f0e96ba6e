# The random-chains experiment's learners by label (mfrl_bench/random_chains.py, LEARNERS):
# the command-line learner and its parameters over the defaults (GP-VI-MFRL's defaults are the
# paper's Algorithm 1, its former defaults beside them). The order is the order of the
# tables. The fitted, self-correcting rows are gpvi.yml's `fitted` option set.
GP-VI-MFRL: {learner: gpvi-mfrl, params: {}}
GP-VI: {learner: gpvi, params: {}}
GP-VI-MFRL (fitted, self-correcting):
  {learner: gpvi-mfrl, params: {self_correcting: true, fit_kernel: true}}
GP-VI (fitted, self-correcting): {learner: gpvi, params: {self_correcting: true, fit_kernel: true}}
GP-VI-MFRL (cross-fidelity): {learner: gpvi-mfrl, params: {cross_fidelity: true}}
# the two former defaults one at a time (ablations, not in PAIRS)
GP-VI-MFRL (fitted kernel): {learner: gpvi-mfrl, params: {fit_kernel: true}}
GP-VI-MFRL (self-correcting): {learner: gpvi-mfrl, params: {self_correcting: true}}
GPQ-MFRL: {learner: gpq-mfrl, params: {}}
GPQ: {learner: gpq, params: {}}
# Algorithm 2 as published: the constant prior (and the paper's up rule, the default)
GPQ-MFRL (paper): {learner: gpq-mfrl, params: {prior_from_below: false}}
# up once a level has settled (chosen on the tuning chains, not confirmed held out)
GPQ-MFRL (settled): {learner: gpq-mfrl, params: {up_when_settled: true}}
GPQ-MFRL (cross-fidelity): {learner: gpq-mfrl, params: {cross_fidelity: true}}
# ablations of GPQ-MFRL's defaults
GPQ-MFRL (paper targets): {learner: gpq-mfrl, params: {known_targets: false}}
GPQ-MFRL (width kernel): {learner: gpq-mfrl, params: {reach_samples: null}}
# the up rule the settled test was chosen against on the tuning chains (not in PAIRS)
GPQ-MFRL (window 20): {learner: gpq-mfrl, params: {window: 20}}
# the deep family (not in PAIRS by default: see DEEP_PAIRS)
MF-DQN: {learner: mf-dqn, params: {}}
Direct DQN: {learner: direct, params: {learner: dqn}}
