"""The ideal torque input of the paper: the command is the generalized torque, u = τ [N·m]."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softmpc._validation import positive_int
from softmpc.model.actuators.base import ActuatorJacobians, SegmentActuator

__all__ = ["IdealTorque"]


@dataclass(frozen=True)
class IdealTorque(SegmentActuator):
    """u = τ [N·m], applied at once and in any amount; no actuator state (z is empty).

    Attributes:
        n: number of segments it is sized for (0: not yet sized, see
            :meth:`for_segments`).
    """

    n: int = 0

    @property
    def n_states(self) -> int:
        """0: the ideal input has no state."""
        return 0

    @property
    def n_inputs(self) -> int:
        """One torque per segment."""
        return self.n

    def for_segments(self, n: int) -> IdealTorque:
        """The ideal input for an arm of ``n`` segments."""
        return IdealTorque(positive_int(n, "n"))

    def initial_state(self) -> np.ndarray:
        """The empty state, shape (0,)."""
        return np.zeros(0)

    def state_derivative(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """The empty derivative, shape (0,)."""
        return np.zeros(0)

    def torque(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ = u [N·m]."""
        return u

    def torque_samples(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ = u at many samples at once (rows), shape (S, n)."""
        return np.array(u, dtype=float)

    def command_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) torque [N·m]: unbounded, ±inf, shape (n,) each."""
        return np.full(self.n, -np.inf), np.full(self.n, np.inf)

    def core_parameters(self) -> tuple[str, tuple[np.ndarray, ...]]:
        """The ideal torque as the compiled core drives it: its plant without an actuator.

        Returns:
            (``"ideal_torque"``, no parameters).
        """
        return "ideal_torque", ()

    def jacobians(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> ActuatorJacobians:
        """∂τ/∂u = I; every other Jacobian is zero or empty."""
        n = q.shape[0]
        zero, empty = np.zeros((n, n)), np.zeros((0, n))
        return ActuatorJacobians(
            zero, np.zeros((n, 0)), np.eye(n), empty, empty, np.zeros((0, 0)), empty
        )
