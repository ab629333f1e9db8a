"""A controller fed by an estimator inside :func:`softmpc.simulate` (the loop's layer holds
it: :mod:`softmpc.sim.estimated`, which ``simulate(..., estimator=...)`` runs)."""

from softmpc.sim.estimated import EstimatedFeedback

__all__ = ["EstimatedFeedback"]
