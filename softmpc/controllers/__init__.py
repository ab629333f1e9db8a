"""Controllers: one class per file, all with the interface of :class:`Controller`."""

from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.controllers.base import Controller, Reference
from softmpc.controllers.computed_torque import ComputedTorque
from softmpc.controllers.constrained_mpc import ConstrainedMPC
from softmpc.controllers.integral_mpc import IntegralMPC
from softmpc.controllers.pid import PID

__all__ = [
    "PID",
    "AnalyticMPC",
    "ComputedTorque",
    "ConstrainedMPC",
    "Controller",
    "IntegralMPC",
    "Reference",
]
