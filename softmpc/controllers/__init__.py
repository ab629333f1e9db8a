"""Controllers: one class per file, all with the interface of :class:`Controller`."""

from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.controllers.base import Controller, Reference
from softmpc.controllers.pid import PID

__all__ = ["PID", "AnalyticMPC", "Controller", "Reference"]
