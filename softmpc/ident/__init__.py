"""Identification: an arm's (and its actuator's) parameters fitted to measured data (layer 5).

:func:`fit` runs output-error least squares on the measured curvature
(:mod:`~softmpc.ident.fit`); :mod:`~softmpc.ident.data` reads and checks the records,
:mod:`~softmpc.ident.parameters` maps the parameter vector to an arm,
:mod:`~softmpc.ident.initial_state` sets each simulated stretch's initial state,
:mod:`~softmpc.ident.replay` simulates a record, :mod:`~softmpc.ident.problem` holds the
residuals and the Jacobian, :mod:`~softmpc.ident.solver` minimises them,
:mod:`~softmpc.ident.uncertainty` gives the covariance and intervals,
:mod:`~softmpc.ident.consistency` checks the residual against the noise,
:mod:`~softmpc.ident.validation` runs the fitted model over whole records
(:mod:`~softmpc.ident.result` holds the outcome), :mod:`~softmpc.ident.excite` generates
data for tutorials and tests and :mod:`~softmpc.ident.report` writes a fit's report.
"""

from softmpc.ident.data import Record, load_records
from softmpc.ident.fit import FitResult, fit

__all__ = ["FitResult", "Record", "fit", "load_records"]
