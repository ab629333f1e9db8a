"""Simulation: the sampled-data loop, the integrators and the recorded result (layer 4)."""
