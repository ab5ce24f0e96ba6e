"""Ready chains, one folder per chain (a module per level and a chain factory)."""
