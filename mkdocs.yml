site_name: mfrl
site_description: Multi-fidelity reinforcement learning with Gaussian processes, on Gymnasium and Stable-Baselines3.
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - The algorithms, precisely: algorithms.md
  - Architecture: architecture.md
  - Bad input: bad-input.md
  - Chains: chains.md
  - Chains from Gymnasium environments: chains-from-gymnasium.md
  - Learners:
      - learners/index.md
      - GP-VI-MFRL: learners/gpvi-mfrl.md
      - GP-VI: learners/gpvi.md
      - RMax-MFRL: learners/rmax-mfrl.md
      - RMax: learners/rmax.md
      - GPQ-MFRL: learners/gpq-mfrl.md
      - GPQ: learners/gpq.md
      - MF-DQN and MF-SAC: learners/mf-dqn.md
      - MF-PPO: learners/mf-ppo.md
      - Direct, Frozen, Transferred: learners/baselines.md
      - Write your own learner: learners/your-own.md
  - Tutorials:
      - A chain of your own: tutorials/custom-chain.md
      - Your tabular simulator under your physics simulator: tutorials/tabular-under-physics.md
      - GP-VI-MFRL on GridNav: tutorials/gpvi-gridnav.md
      - GPQ-MFRL vs baselines on LaserNav: tutorials/gpq-lasernav.md
      - Agent switching with PPO: tutorials/agent-switching-ppo.md
      - Sparse GPs on LaserNav180: tutorials/sparse-lasernav180.md
  - Results: results.md
  - Cross-fidelity results: results_cross_fidelity.md
  - API reference:
      - mf_gym: api/mf_gym.md
      - Learners (the registry): api/learners.md
      - mf_agents.common: api/common.md
      - mf_agents.model_based: api/model_based.md
      - mf_agents.model_free: api/model_free.md
      - mf_agents.baselines: api/baselines.md
      - mf_agents.gp: api/gp.md

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
      dedent_subsections: true

hooks:
  - docs/scripts/registry_pages.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_toc_entry: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            heading_level: 2
