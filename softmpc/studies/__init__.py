"""Studies built on the library: the paper reproduction, the extended comparison and
parameter sweeps (layer 7)."""
