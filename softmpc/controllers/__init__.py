"""Controllers: one class per file, all with the interface of :class:`Controller`."""

from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.controllers.base import Controller, Reference

__all__ = ["AnalyticMPC", "Controller", "Reference"]
