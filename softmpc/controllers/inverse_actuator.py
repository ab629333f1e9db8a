"""Any torque controller on an actuated plant, through the actuator's inverse static map.

A torque controller returns τ [N·m]; a pressure-commanded chamber (:class:`PressureLag`)
gives τ = (g + g_q q) p at steady state (p = p_cmd once the lag has settled), so the command
that gives τ when it has arrived is

    p_cmd = τ / (g + g_q q),   clipped to [p_min, p_max]

(antagonistic chambers: the positive part of τ to the chamber that bends towards +q, the
negative part to the other). The lag itself is not compensated: that is what an
actuator-aware controller is for. Where g + g_q q <= 0 a chamber cannot give τ of that
sign, and the command is p_min.
"""

from __future__ import annotations

import numpy as np

from softmpc.controllers.base import (
    Controller,
    Reference,
    controller_dt,
    objective_of,
    update_inner_model,
)
from softmpc.errors import SoftMPCTypeError
from softmpc.model.actuators import IdealTorque, PressureLag
from softmpc.model.plant import Plant, as_plant

__all__ = ["InverseActuator"]


class InverseActuator:
    """``torque_controller`` commanding ``plant``'s actuator through its static map.

    Args:
        torque_controller: any controller returning τ [N·m], shape (n,).
        plant: the plant (a Plant or a CurvatureDynamics); its actuator an
            :class:`IdealTorque` (then τ passes through) or a :class:`PressureLag`.

    Attributes:
        controller: the wrapped torque controller.
        actuator: the plant's actuator.
        dt: the wrapped controller's period [s] (None if it has none).

    Raises:
        SoftMPCTypeError: an actuator without a static map from command to torque (a
            valve's opening sets a flow, not a pressure).
    """

    def __init__(self, torque_controller: Controller, plant: Plant | object) -> None:
        self.controller = torque_controller
        self.actuator = as_plant(plant).actuator
        if not isinstance(self.actuator, IdealTorque | PressureLag):
            raise SoftMPCTypeError(
                "InverseActuator needs an actuator with a static map from command to torque "
                f"(IdealTorque or PressureLag), got {type(self.actuator).__name__} (its "
                "command sets a flow: close a pressure loop around it first)"
            )
        self.dt = controller_dt(torque_controller)

    @property
    def last_objective(self) -> float | None:
        """The wrapped controller's ``last_objective`` (None if it has none)."""
        return objective_of(self.controller)

    def reset(self) -> None:
        """Reset the wrapped controller."""
        self.controller.reset()

    def update_model(self, model: object) -> None:
        """Hand ``model`` to the wrapped controller's ``update_model``, and invert the
        chambers of ``model.arm`` (an estimator's adapted arm: its gain) from now on.

        Raises:
            SoftMPCTypeError: the wrapped controller holds no model to update.
        """
        update_inner_model(self.controller, model)
        arm = getattr(model, "arm", None) if isinstance(self.actuator, PressureLag) else None
        if arm is not None and isinstance(arm.actuator, PressureLag):
            self.actuator = arm.actuator

    def torque_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The torques the chambers can give at q = 0, (τ_min, τ_max) [N·m], shape (n,) each.

        One chamber per segment: [g p_min, g p_max]; antagonistic: [−g p_max, g p_max]
        (the other chamber at p_min = 0 gives the extremes). The box of a torque
        controller (ConstrainedMPC) within which the inverse map is not clipped; with
        g_q ≠ 0 the box changes with bending and this is its value straight.

        Raises:
            SoftMPCTypeError: the ideal torque input, which has no box.
        """
        actuator = self.actuator
        if not isinstance(actuator, PressureLag):
            raise SoftMPCTypeError("the ideal torque input has no torque limits")
        gain, _, p_min, p_max = actuator.static_map_parameters()
        n = actuator.n
        low, high = (
            np.broadcast_to(p_min, (actuator.n_inputs,)),
            np.broadcast_to(p_max, (actuator.n_inputs,)),
        )
        g = np.broadcast_to(gain, (n,))
        if actuator.antagonistic:
            tau_min = g * low[:n] - g * high[n:]
            tau_max = g * high[:n] - g * low[n:]
        else:
            tau_min, tau_max = g * low, g * high
        return np.minimum(tau_min, tau_max), np.maximum(tau_min, tau_max)

    def command(self, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The actuator command that gives τ [N·m] at steady state, shape (n_inputs,)."""
        actuator = self.actuator
        if not isinstance(actuator, PressureLag):
            return tau  # the ideal torque input
        gain, gain_q, p_min, p_max = actuator.static_map_parameters()
        effective = gain + gain_q * q
        positive = effective > 0.0
        safe = np.where(positive, effective, 1.0)
        if actuator.antagonistic:
            wanted = np.concatenate((np.maximum(tau, 0.0), np.maximum(-tau, 0.0)))
            pressure = wanted / np.concatenate((safe, safe))
            positive = np.concatenate((positive, positive))
        else:
            pressure = tau / safe
        pressure = np.where(positive, pressure, -np.inf)
        result: np.ndarray = np.clip(pressure, p_min, p_max)
        return result

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        """The wrapped controller's τ at (t, q, q̇), as the actuator's command."""
        tau = np.asarray(self.controller(t, q, dq, reference), dtype=float)
        return self.command(q, tau)
