"""mf_agents: multi-fidelity learners (GP-VI-MFRL, GPQ-MFRL) and their baselines."""

__version__ = "0.1.0"
