"""Drifting plants for the estimators' tests and demonstrations (their home is the loop's
layer, :mod:`softmpc.sim.drift`, which the simulated device also uses)."""

from softmpc.sim.drift import DRIFTABLE, LEVELS, Drift, DriftRun, drifted_arm, run_drifting

__all__ = ["DRIFTABLE", "LEVELS", "Drift", "DriftRun", "drifted_arm", "run_drifting"]
