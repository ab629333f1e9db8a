"""softmpc bench: the performance measurements and their targets (layer 7)."""
