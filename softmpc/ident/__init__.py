"""Identification: an arm's (and its actuator's) parameters fitted to measured data (layer 5).

:func:`fit` runs output-error least squares on the measured curvature
(:mod:`~softmpc.ident.fit`); :mod:`~softmpc.ident.data` reads and checks the records,
:mod:`~softmpc.ident.parameters` maps the parameter vector to an arm,
:mod:`~softmpc.ident.replay` simulates a record, :mod:`~softmpc.ident.excite` generates
data for tutorials and tests and :mod:`~softmpc.ident.report` writes a fit's report.
"""

from softmpc.ident.data import Record, load_records
from softmpc.ident.fit import FitResult, fit

__all__ = ["FitResult", "Record", "fit", "load_records"]
