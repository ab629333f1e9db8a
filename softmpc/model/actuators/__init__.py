"""Actuators: how a command u becomes the generalized torque τ, with their own state z.

Every actuator implements :class:`~softmpc.model.actuators.base.Actuator`; the default is
:class:`IdealTorque` (u = τ, no state), the paper's input. :class:`PressureLag` (pressure
commands with a first-order lag) and :class:`ValveChamber` (valve openings, ISO 6358 flow
into a polytropic chamber) hold gauge pressures [Pa] in z; :class:`Tendons` (cables at
offsets, their tensions the command) hold the lagged tensions [N] and the capstan
friction's state.
"""

from softmpc.model.actuators.base import Actuator
from softmpc.model.actuators.ideal import IdealTorque
from softmpc.model.actuators.pressure_lag import PressureLag
from softmpc.model.actuators.tendons import Tendons
from softmpc.model.actuators.valve_chamber import ValveChamber

__all__ = ["Actuator", "IdealTorque", "PressureLag", "Tendons", "ValveChamber"]
