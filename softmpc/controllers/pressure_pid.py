"""The paper's PID in pressure units, with anti-windup on the chambers' pressure box.

Through chambers whose torque is τ = g p (:class:`~softmpc.model.actuators.PressureLag`),
a torque PID with gains K becomes a pressure PID with gains K / g: the same law
(:class:`~softmpc.controllers.pid.PID`, Table II by default) in [Pa], whose output the
chambers' box [p_min, p_max] limits. Unlike a torque PID through the inverse map
(:class:`~softmpc.controllers.inverse_actuator.InverseActuator`), its integral knows the
box: anti-windup by conditional integration where the command sits on a limit.

One chamber per segment: p_cmd = clip(u, p_min, p_max) with u the PID's output.
Antagonistic chambers: u is the net pressure p₁ − p₂ within [p_min − p_max, p_max − p_min];
its positive part goes to the chamber bending towards +q, its negative part to the other
(each offset by p_min). The gains are scaled by g straight (q = 0); with g_q ≠ 0 the loop
gain changes with bending.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc.controllers.base import Reference
from softmpc.controllers.pid import PID, TABLE_II_KD, TABLE_II_KI, TABLE_II_KP
from softmpc.controllers.registry import CONTROLLERS
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators import PressureLag
from softmpc.model.plant import Plant, as_plant

__all__ = ["PressurePID"]


class PressurePID:
    """A PID per segment whose output is a chamber pressure command [Pa].

    Args:
        plant: the plant (a Plant, or a CurvatureDynamics whose arm carries one) with
            :class:`~softmpc.model.actuators.PressureLag` chambers.
        kp: proportional gain [Pa/rad], scalar or (n,), >= 0 (None: Table II's 4 N·m/rad / g).
        ki: integral gain [Pa/(rad·s)] (None: Table II's 1 N·m/(rad·s) / g).
        kd: derivative gain [Pa·s/rad] (None: Table II's 0).
        dt: control period Δt [s].

    Attributes:
        pid: the PID law in pressure units, with the box as its output limits.
        dt: the control period [s].
        last_objective: always None.

    Raises:
        SoftMPCTypeError: the plant's actuator is not a PressureLag.
        InvalidParameterError: a negative gain, dt <= 0, or g = 0 on a segment (no
            scaling of the default gains).
    """

    last_objective: float | None = None

    def __init__(
        self,
        plant: Plant | Any,
        *,
        kp: npt.ArrayLike | None = None,
        ki: npt.ArrayLike | None = None,
        kd: npt.ArrayLike | None = None,
        dt: float = 1e-3,
    ) -> None:
        actuator = as_plant(plant).actuator
        if not isinstance(actuator, PressureLag):
            raise SoftMPCTypeError(
                "PressurePID needs a plant with PressureLag chambers (pressure commands), got "
                f"{type(actuator).__name__}"
            )
        self.actuator = actuator
        n = actuator.n
        gain, _, p_min, p_max = actuator.static_map_parameters()
        g = np.broadcast_to(gain, (n,)).astype(float)
        if (kp is None or ki is None or kd is None) and np.any(g == 0.0):
            raise InvalidParameterError(
                f"PressurePID scales Table II's gains by 1/gain, got gain = {g.tolist()} "
                "[N·m/Pa]; give kp, ki and kd [Pa/rad, Pa/(rad·s), Pa·s/rad]"
            )
        safe = np.where(g == 0.0, 1.0, g)  # g = 0 only with every gain given
        defaults = [value / safe for value in (TABLE_II_KP, TABLE_II_KI, TABLE_II_KD)]
        self._low = np.broadcast_to(p_min, (actuator.n_inputs,)).astype(float)
        self._high = np.broadcast_to(p_max, (actuator.n_inputs,)).astype(float)
        if actuator.antagonistic:
            span = self._high[:n] - self._low[:n]
            net_min, net_max = -(self._high[n:] - self._low[n:]), span
        else:
            net_min, net_max = self._low, self._high
        self.pid = PID(
            kp=defaults[0] if kp is None else kp,
            ki=defaults[1] if ki is None else ki,
            kd=defaults[2] if kd is None else kd,
            dt=dt,
            tau_min=net_min,
            tau_max=net_max,
        )
        self.dt = self.pid.dt

    def reset(self) -> None:
        """Clear the PID's integral and previous error."""
        self.pid.reset()

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        """The pressure commands [Pa], shape (n_inputs,), within [p_min, p_max]."""
        net = self.pid(t, q, dq, reference)
        if not self.actuator.antagonistic:
            return net
        n = self.actuator.n
        result: np.ndarray = np.concatenate(
            (self._low[:n] + np.maximum(net, 0.0), self._low[n:] + np.maximum(-net, 0.0))
        )
        return result

    def __repr__(self) -> str:
        return f"PressurePID({self.pid!r})"


CONTROLLERS.add(
    "pressure-pid",
    label="Pressure PID",
    color="tab:pink",
    controller=PressurePID,
    limits="refuse",
    tags=("actuator",),
    description="the paper's PID in pressure units, anti-windup on the pressure box",
)
