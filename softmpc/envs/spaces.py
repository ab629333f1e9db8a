"""The ranges of a plant's commands and actuator state: the Boxes of the environments.

A command's range is the actuator's own: the torque limit the environment is given for
:class:`~softmpc.model.actuators.IdealTorque` (the ideal input has none of its own), the
valve's pressure range p_min to p_max [Pa] for
:class:`~softmpc.model.actuators.PressureLag`, the opening [−1, 1] for
:class:`~softmpc.model.actuators.ValveChamber`. The actuator state z_a (gauge pressures
[Pa]) stays within the pressures the actuator can reach, and a viscoelastic arm's branch
states w [rad] (after z_a in z) within the range of q, as they follow it.
"""

from __future__ import annotations

import numpy as np

from softmpc.errors import SoftMPCTypeError
from softmpc.model.actuators import IdealTorque, PressureLag, ValveChamber
from softmpc.model.actuators.parameters import segment_array
from softmpc.model.plant import Plant
from softmpc.sim.integrators.base import Q_BOUND

__all__ = ["command_bounds", "state_bounds"]


def _per(value: object, size: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (size,)).astype(float)


def _unknown(plant: Plant) -> SoftMPCTypeError:
    return SoftMPCTypeError(
        "the environment knows the ranges of IdealTorque, PressureLag and ValveChamber, got "
        f"an actuator of type {type(plant.actuator).__name__}"
    )


def command_bounds(plant: Plant, torque_limit: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the command u, each (n_u,), in the actuator's units.

    Args:
        plant: the plant.
        torque_limit: |τ_i| <= this [N·m] for the ideal torque input.

    Raises:
        SoftMPCTypeError: an actuator whose range is not known.
    """
    actuator, size = plant.actuator, plant.n_u
    if isinstance(actuator, IdealTorque):
        return _per(-torque_limit, size), _per(torque_limit, size)
    if isinstance(actuator, PressureLag):
        _, _, p_min, p_max = actuator.static_map_parameters()
        return _per(p_min, size), _per(p_max, size)
    if isinstance(actuator, ValveChamber):
        return _per(-1.0, size), _per(1.0, size)
    raise _unknown(plant)


def state_bounds(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the plant's internal state z, each (n_z,): the actuator's [Pa, gauge],
    then ±:data:`~softmpc.sim.integrators.base.Q_BOUND` [rad] per viscoelastic branch.

    PressureLag's pressures stay between the atmosphere they start at (0) and the
    commands' range; ValveChamber's between a vacuum (−atmosphere) and the supply.

    Raises:
        SoftMPCTypeError: an actuator whose range is not known.
    """
    low, high = _actuator_state_bounds(plant)
    branches = plant.n_z - plant.n_za
    return (
        np.concatenate((low, np.full(branches, -Q_BOUND))),
        np.concatenate((high, np.full(branches, Q_BOUND))),
    )


def _actuator_state_bounds(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    actuator, size = plant.actuator, plant.n_za
    if size == 0:
        return np.zeros(0), np.zeros(0)
    if isinstance(actuator, PressureLag):
        _, _, p_min, p_max = actuator.static_map_parameters()
        return np.minimum(_per(p_min, size), 0.0), np.maximum(_per(p_max, size), 0.0)
    if isinstance(actuator, ValveChamber):
        atmosphere = segment_array(actuator.atmosphere)
        supply = segment_array(actuator.supply_pressure)
        return -_per(atmosphere, size), _per(supply, size)
    raise _unknown(plant)
