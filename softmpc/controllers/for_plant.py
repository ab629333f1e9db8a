"""A registered controller built to command a plant's actuator.

:func:`plant_controller` builds a controller of :data:`~softmpc.controllers.CONTROLLERS`
for whatever the plant's segments carry: the ideal torque, lagging pressure chambers
(:class:`~softmpc.model.actuators.PressureLag`) or valves
(:class:`~softmpc.model.actuators.ValveChamber`). A controller tagged :data:`ACTUATOR_TAG`
commands the actuator itself; any other commands torques, turned into the actuator's
commands by :class:`~softmpc.controllers.inverse_actuator.InverseActuator` or a
:class:`~softmpc.controllers.pressure_loop.PressureLoop`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from softmpc.controllers.base import Controller, Reference
from softmpc.controllers.inverse_actuator import InverseActuator
from softmpc.controllers.pressure_loop import LOOP_GAIN, PressureLoop, equivalent_lag
from softmpc.controllers.registry import CONTROLLERS
from softmpc.errors import ControllerError
from softmpc.model.actuators import ValveChamber
from softmpc.model.plant import Plant

__all__ = ["ACTUATOR_TAG", "plant_controller"]

ACTUATOR_TAG = "actuator"
"""The registry tag of controllers that command an actuator directly (built on the Plant)."""


class _NotBuilt:
    """The torque controller's place in an InverseActuator asked for its limits first."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        raise ControllerError("the torque controller was not built")  # never called

    def reset(self) -> None:
        """Nothing to reset."""


def plant_controller(
    name: str,
    plant: Plant,
    *,
    dt: float,
    tau_min: npt.ArrayLike | None = None,
    tau_max: npt.ArrayLike | None = None,
    loop_gain: float = LOOP_GAIN,
    pressure_limit: npt.ArrayLike | None = None,
) -> Controller:
    """The registered controller ``name``, built to command ``plant``'s actuator.

    * the ideal torque: the controller on the plant's dynamics;
    * a :class:`~softmpc.model.actuators.PressureLag`: a controller tagged
      :data:`ACTUATOR_TAG` built on the plant (it returns pressures), any other (a torque
      controller) on the plant's dynamics inside
      :class:`~softmpc.controllers.inverse_actuator.InverseActuator`; one whose limit
      policy is ``required`` (tag ``needs-limits``) and given no limits gets the
      chambers' torque box (:meth:`InverseActuator.torque_limits`);
    * a :class:`~softmpc.model.actuators.ValveChamber`: the controller for the pressure
      loop's equivalent lag (:func:`~softmpc.controllers.pressure_loop.equivalent_lag`),
      inside a :class:`~softmpc.controllers.pressure_loop.PressureLoop`.

    Args:
        name: a registered controller name.
        plant: the plant.
        dt: the control period [s].
        tau_min: lower torque limit [N·m] (scalar or (n,)), or None.
        tau_max: upper torque limit [N·m], or None; give both or neither.
        loop_gain: a valve's pressure-loop gain k (dimensionless).
        pressure_limit: the highest pressure a valve's loop asks for [Pa] (None: the
            supply's).

    Raises:
        InvalidParameterError: an unknown name, bad limits or settings (and what the
            controller's builder raises, e.g. for an actuator controller on a plant it
            cannot command).
    """
    actuator = plant.actuator
    if isinstance(actuator, ValveChamber):
        lag = equivalent_lag(actuator, gain=loop_gain, p_max=pressure_limit)
        inner = plant_controller(
            name, Plant(plant.dynamics, lag), dt=dt, tau_min=tau_min, tau_max=tau_max
        )
        return PressureLoop(inner, plant, gain=loop_gain, p_max=pressure_limit)
    entry = CONTROLLERS[name]
    if ACTUATOR_TAG in entry.tags:
        return entry.build(plant, dt=dt, tau_min=tau_min, tau_max=tau_max)
    if plant.ideal_torque:
        return entry.build(plant.dynamics, dt=dt, tau_min=tau_min, tau_max=tau_max)
    wrapped = InverseActuator(_NotBuilt(), plant)
    if tau_min is None and tau_max is None and entry.limits == "required":
        tau_min, tau_max = wrapped.torque_limits()
    torque = entry.build(plant.dynamics, dt=dt, tau_min=tau_min, tau_max=tau_max)
    return InverseActuator(torque, plant)
