"""The experiments of the paper as code, and the ``mfrl`` command."""
