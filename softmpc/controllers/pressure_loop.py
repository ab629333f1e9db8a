"""A pressure loop around a valve: a pressure-commanding controller drives valve openings.

A :class:`~softmpc.model.actuators.ValveChamber` takes valve openings u ∈ [−1, 1], which
set a mass flow, not a pressure. :class:`PressureLoop` closes a proportional loop on the
measured chamber pressure p [Pa] (the plant's actuator state z) around any controller
that commands pressures p_des [Pa] (a torque controller through
:class:`~softmpc.controllers.inverse_actuator.InverseActuator`, or a controller built on a
:class:`~softmpc.model.actuators.PressureLag` plant):

    u = clip(k (p_des − p) / p_s, −1, 1),   p_des clipped to [0, p_max] first

with k the loop gain (dimensionless) and p_s the pressure scale [Pa] (the error that opens
the valve fully is p_s / k). :func:`equivalent_lag` gives the :class:`PressureLag` the
closed loop approximates. Linearised about a chamber pressure p_m (gauge) with the valve
not saturated, the chamber (volume V₀ straight, polytropic index n, gas temperature T)
and the valve's flow W(p_m) per unit opening (ISO 6358, the valve's
:meth:`~softmpc.model.actuators.ValveChamber.mass_flow` at u = ±1) give

    ṗ = (n R T / V₀) W(p_m) u = (n R T k W(p_m) / (V₀ p_s)) (p_des − p),
    T_eq = V₀ p_s / (n R T k W(p_m)),

with W the flow from the supply while filling (T_up) and to the atmosphere while venting
(T_down), at p_m = p_max / 2. Errors larger than p_s / k saturate the valve, which then
fills or vents at most at n R T W / V₀ [Pa/s]: large steps are slower than the lag.
docs/actuation.md derives it and compares it with measured step responses.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive
from softmpc.controllers.base import (
    Controller,
    Reference,
    controller_dt,
    objective_of,
    uses_actuator_state,
)
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators import PressureLag, ValveChamber
from softmpc.model.actuators.parameters import SegmentValue, segment_array
from softmpc.model.actuators.valve_chamber import GAS_CONSTANT
from softmpc.model.plant import Plant, as_plant

__all__ = ["LOOP_GAIN", "PRESSURE_SCALE", "PressureLoop", "equivalent_lag"]

LOOP_GAIN = 5.0
"""The default loop gain k: the valve opens fully at an error of p_s / k = 20 kPa."""

PRESSURE_SCALE = 100e3
"""The default pressure scale p_s [Pa] of the loop's error."""


def _pressure_limit(valve: ValveChamber, p_max: npt.ArrayLike | None) -> np.ndarray:
    """The loop's highest pressure [Pa]: p_max, at most the supply's (gauge)."""
    supply = segment_array(valve.supply_pressure)
    if p_max is None:
        return supply
    limit = np.asarray(p_max, dtype=float)
    if not np.all(np.isfinite(limit)) or np.any(limit <= 0.0):
        raise InvalidParameterError(f"p_max must be > 0 [Pa], got {limit.tolist()}")
    return np.minimum(limit, supply)


def _segment_value(value: np.ndarray) -> SegmentValue:
    return float(value) if value.ndim == 0 else tuple(float(v) for v in value)


def equivalent_lag(
    valve: ValveChamber,
    *,
    gain: float = LOOP_GAIN,
    pressure_scale: float = PRESSURE_SCALE,
    p_max: npt.ArrayLike | None = None,
) -> PressureLag:
    """The :class:`PressureLag` a :class:`PressureLoop` around ``valve`` approximates.

    Gain g the valve's, p_min 0, p_max the loop's highest pressure, T_up and T_down from
    the flow linearised at p_m = p_max / 2 (module docstring).

    Args:
        valve: the valves and chambers (sized or not).
        gain: the loop gain k (dimensionless), > 0.
        pressure_scale: the loop's pressure scale p_s [Pa], > 0.
        p_max: the highest pressure the loop asks for [Pa] (scalar or per segment); None
            or above the supply: the supply's gauge pressure.

    Returns:
        The equivalent lag, sized as ``valve``.

    Raises:
        InvalidParameterError: a gain, scale or p_max that is not > 0.
    """
    k = positive(gain, "gain")
    scale = positive(pressure_scale, "pressure_scale", "Pa")
    top = _pressure_limit(valve, p_max)
    middle = 0.5 * top
    rate = (
        segment_array(valve.polytropic_index)
        * GAS_CONSTANT
        * segment_array(valve.temperature)
        / segment_array(valve.volume)
    )
    fill = np.abs(valve.mass_flow(middle, np.ones_like(middle)))
    vent = np.abs(valve.mass_flow(middle, -np.ones_like(middle)))
    lag = PressureLag(
        gain=valve.gain,
        p_min=0.0,
        p_max=_segment_value(top),
        tau_up=_segment_value(scale / (k * rate * fill)),
        tau_down=_segment_value(scale / (k * rate * vent)),
    )
    return lag.for_segments(valve.n) if valve.n else lag


class PressureLoop:
    """``pressure_controller``'s pressure commands held by valve openings on ``plant``.

    Args:
        pressure_controller: any controller returning pressure commands p_des [Pa], shape
            (n,); if it has ``uses_actuator_state`` it is given the measured pressures too.
        plant: the plant; its actuator a :class:`ValveChamber`.
        gain: the loop gain k (dimensionless), > 0.
        pressure_scale: the pressure scale p_s [Pa], > 0.
        p_max: the highest pressure the loop asks for [Pa] (None: the supply's).

    Attributes:
        controller: the inner pressure controller.
        valve: the plant's valves.
        gain: k.
        pressure_scale: p_s [Pa].
        p_max: the highest pressure asked for [Pa] (scalar or (n,)).
        dt: the inner controller's period [s] (None if it has none).
        uses_actuator_state: True, so :func:`softmpc.simulate` passes the pressures z.
        last_pressure_command: the last p_des after clipping [Pa] (None before a call).

    Raises:
        SoftMPCTypeError: the plant's actuator is not a ValveChamber.
        InvalidParameterError: a gain, scale or p_max that is not > 0.
    """

    uses_actuator_state = True

    def __init__(
        self,
        pressure_controller: Controller,
        plant: Plant | object,
        *,
        gain: float = LOOP_GAIN,
        pressure_scale: float = PRESSURE_SCALE,
        p_max: npt.ArrayLike | None = None,
    ) -> None:
        valve = as_plant(plant).actuator
        if not isinstance(valve, ValveChamber):
            raise SoftMPCTypeError(
                "PressureLoop needs a plant whose actuator is a ValveChamber, got "
                f"{type(valve).__name__}"
            )
        self.controller = pressure_controller
        self.valve = valve
        self.gain = positive(gain, "gain")
        self.pressure_scale = positive(pressure_scale, "pressure_scale", "Pa")
        self.p_max = _pressure_limit(valve, p_max)
        self.dt = controller_dt(pressure_controller)
        self.last_pressure_command: np.ndarray | None = None
        self._inner_z = uses_actuator_state(pressure_controller)

    @property
    def last_objective(self) -> float | None:
        """The inner controller's ``last_objective`` (None if it has none)."""
        return objective_of(self.controller)

    def reset(self) -> None:
        """Reset the inner controller."""
        self.controller.reset()
        self.last_pressure_command = None

    def opening(self, p_des: np.ndarray, z: np.ndarray) -> np.ndarray:
        """u = clip(k (clip(p_des, 0, p_max) − z) / p_s, −1, 1), shape (n,)."""
        target = np.clip(p_des, 0.0, self.p_max)
        self.last_pressure_command = target
        result: np.ndarray = np.clip(self.gain * (target - z) / self.pressure_scale, -1.0, 1.0)
        return result

    def __call__(
        self,
        t: float,
        q: np.ndarray,
        dq: np.ndarray,
        reference: Reference,
        z: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """The valve openings that move the measured pressures z [Pa] to the inner command.

        Raises:
            InvalidParameterError: no measured pressures z.
        """
        if z is None:
            raise InvalidParameterError(
                "PressureLoop needs the measured chamber pressures z [Pa], got None "
                "(simulate passes them to a controller with uses_actuator_state)"
            )
        pressures = np.asarray(z, dtype=float)
        if self._inner_z:
            inner = self.controller(t, q, dq, reference, z=pressures)  # type: ignore[call-arg]
        else:
            inner = self.controller(t, q, dq, reference)
        return self.opening(np.asarray(inner, dtype=float), pressures)
