"""The command range of a plant's actuator: what the runner clips to, what a device takes.

:func:`command_limits` gives the runner the safe command and the limits it enforces on
every command (none for the ideal torque: the controller's own limits apply).
:func:`device_range` gives a device the range of commands it accepts at all: the
actuator's physical range for pressures and valves, and for the ideal torque
±:data:`TORQUE_RANGE_FACTOR` × the torque the arm's stiffness needs to hold it bent to the
integrators' bound |q| = 4π rad (per coordinate: a spatial arm's K on bx and by, K_e on
e), far above any command a controller gives and far below
where the plant's integration breaks down (docs/hardware.md gives the figures).
"""

from __future__ import annotations

import numpy as np

from softmpc.model.actuators import PressureLag, Tendons, ValveChamber
from softmpc.model.plant import Plant
from softmpc.sim.integrators.base import Q_BOUND

__all__ = ["TORQUE_RANGE_FACTOR", "command_limits", "device_range"]

TORQUE_RANGE_FACTOR = 100.0
"""A device takes torques up to this multiple of K_i × 4π rad (module docstring)."""


def command_limits(plant: Plant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(safe command, lowest, highest command) of ``plant``'s actuator, each shape (n_u,).

    The safe command takes the arm to rest unactuated: zero torque for the ideal torque
    input, zero gauge pressure (vented; p_min if that is above zero) for pressure chambers,
    a valve fully open to the atmosphere (u = −1) for valves, slack tendons (0 N). Limits:
    none for the torque, [p_min, p_max] for pressure commands, [−1, 1] for valve openings,
    [0, tension_max] for tendon tensions.
    """
    n_u = plant.n_u
    actuator = plant.actuator
    if isinstance(actuator, PressureLag | ValveChamber | Tendons):
        low, high = actuator.command_box()
        safe = -np.ones(n_u) if isinstance(actuator, ValveChamber) else np.clip(0.0, low, high)
        return safe, low, high
    return np.zeros(n_u), np.full(n_u, -np.inf), np.full(n_u, np.inf)


def device_range(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) command a device accepts, each finite, shape (n_u,) (module docstring)."""
    _, low, high = command_limits(plant)
    if plant.ideal_torque:
        high = TORQUE_RANGE_FACTOR * plant.arm.stiffness * Q_BOUND  # per coordinate
        low = -high
    return low, high
