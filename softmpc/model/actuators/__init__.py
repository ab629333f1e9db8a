"""Actuators: how a command u becomes the generalized torque τ, with their own state z.

Every actuator implements :class:`~softmpc.model.actuators.base.Actuator`; the default is
:class:`IdealTorque` (u = τ, no state), the paper's input.
"""

from softmpc.model.actuators.base import Actuator
from softmpc.model.actuators.ideal import IdealTorque
from softmpc.model.actuators.pressure_lag import PressureLag

__all__ = ["Actuator", "IdealTorque", "PressureLag"]
