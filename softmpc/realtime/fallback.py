"""The supervisor's safe fallbacks: commands that no delay can destabilise.

* :class:`StaticHold`, the gravity-and-elasticity hold: the command that holds the
  reference pose at rest, τ = h(q_d(t), 0) = K q_d + G(q_d) (the arm's elastic and
  gravity torques at q_d, the bias of eq. (13) at rest), through a pressure chamber's
  inverse static map at q_d for pressure commands
  (:class:`~softmpc.controllers.inverse_actuator.InverseActuator`). It does not read the
  measurement, so the loop is the arm's own, damped and stable, whatever the delay; the
  arm follows the reference with its own time constants (docs/hardware.md).
* :class:`RampToSafe`: from the command held when it took over to the safe command, in a
  straight line over ``duration`` (for a valve, whose opening sets a flow, not a torque).

Both have the controller interface (``controller(t, q, dq, reference)``, ``reset()``) and
``engage(t, command)``, which the supervisor calls when it switches to them.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive
from softmpc.controllers.base import Reference
from softmpc.controllers.inverse_actuator import InverseActuator
from softmpc.model.actuators import IdealTorque, PressureLag
from softmpc.model.plant import Plant
from softmpc.realtime.limits import command_limits

__all__ = ["RAMP_TIME", "RampToSafe", "StaticHold", "fallback_for"]

RAMP_TIME = 0.2
"""How long :class:`RampToSafe` takes to reach the safe command [s]."""


class StaticHold:
    """The gravity-and-elasticity hold of the reference pose (module docstring).

    Args:
        plant: the plant (ideal torque or :class:`~softmpc.model.actuators.PressureLag`).
    """

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self._zero = np.zeros(plant.n)
        self._inverse = (
            None if isinstance(plant.actuator, IdealTorque) else InverseActuator(_Zero(), plant)
        )

    def engage(self, t: float, command: np.ndarray) -> None:
        """Nothing to remember: the hold depends on the reference alone."""
        del t, command

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        """The command holding q_d(t) at rest (q and q̇ are not used)."""
        del q, dq
        q_d = np.asarray(reference(t), float)
        tau = self.plant.dynamics.bias(q_d, self._zero)
        return tau if self._inverse is None else self._inverse.command(q_d, tau)


class RampToSafe:
    """From the command held at :meth:`engage` to the safe one over ``duration`` [s].

    Args:
        safe_command: the safe command, shape (n_u,).
        duration: the ramp's length [s].
    """

    def __init__(self, safe_command: npt.ArrayLike, duration: float = RAMP_TIME) -> None:
        self.safe = np.asarray(safe_command, float)
        self.duration = positive(duration, "duration", "s")
        self._from = self.safe.copy()
        self._t0 = 0.0

    def engage(self, t: float, command: np.ndarray) -> None:
        """Start the ramp at t [s] from ``command``."""
        self._t0, self._from = t, np.asarray(command, float).copy()

    def reset(self) -> None:
        """Forget the ramp's start (hold the safe command)."""
        self._from = self.safe.copy()

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        """The ramp's command at t (q, q̇ and the reference are not used)."""
        del q, dq, reference
        s = min(max((t - self._t0) / self.duration, 0.0), 1.0)
        return (1.0 - s) * self._from + s * self.safe


def fallback_for(plant: Plant) -> StaticHold | RampToSafe:
    """The hold when the actuator has a static map (ideal torque, pressure), else the ramp."""
    if isinstance(plant.actuator, IdealTorque | PressureLag):
        return StaticHold(plant)
    return RampToSafe(command_limits(plant)[0])


class _Zero:
    """A torque controller of no torque (InverseActuator needs one; only its map is used)."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        del t, dq, reference
        return np.zeros_like(q)

    def reset(self) -> None:
        """Nothing to reset."""
