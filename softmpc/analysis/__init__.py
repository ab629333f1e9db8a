"""Analysis of recorded runs: metrics and figures (layer 5)."""
