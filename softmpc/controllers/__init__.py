"""Controllers: one class per file, all with the interface of :class:`Controller`.

Importing this package imports every controller module, and each registers its
controller in :data:`CONTROLLERS` next to its definition, so the registry is complete:
``CONTROLLERS.build("pid", model, dt=1e-3)``.
"""

from softmpc.controllers.actuator_mpc import ActuatorMPC
from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.controllers.base import Controller, Reference
from softmpc.controllers.computed_torque import ComputedTorque
from softmpc.controllers.constrained_mpc import ConstrainedMPC
from softmpc.controllers.for_plant import ACTUATOR_TAG, plant_controller
from softmpc.controllers.hybrid import HybridController
from softmpc.controllers.integral_mpc import IntegralMPC
from softmpc.controllers.inverse_actuator import InverseActuator
from softmpc.controllers.nonlinear_mpc import NonlinearMPC
from softmpc.controllers.pid import PID
from softmpc.controllers.pressure_loop import PressureLoop
from softmpc.controllers.pressure_pid import PressurePID
from softmpc.controllers.registry import CONTROLLERS, ControllerEntry, ControllerRegistry
from softmpc.controllers.saturation import Saturated

__all__ = [
    "ACTUATOR_TAG",
    "CONTROLLERS",
    "PID",
    "ActuatorMPC",
    "AnalyticMPC",
    "ComputedTorque",
    "ConstrainedMPC",
    "Controller",
    "ControllerEntry",
    "ControllerRegistry",
    "HybridController",
    "IntegralMPC",
    "InverseActuator",
    "NonlinearMPC",
    "PressureLoop",
    "PressurePID",
    "Reference",
    "Saturated",
    "plant_controller",
]
