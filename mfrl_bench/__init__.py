"""The benchmark: the paper's experiments as code (trials, tables, figures) and the ``mfrl``
command. It builds on the library (``mf_agents``, ``mf_gym``), which never imports it."""
