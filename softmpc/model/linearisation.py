"""The plant linearised about rest: its eigenvalues and time scales.

At rest at q, with τ = h(q, 0) holding it there (gravity and elasticity balanced), the
state x = (q, q̇) evolves as ẋ ≈ A (x − x_eq) with

    A = [[0, I], [−M⁻¹ ∂h/∂q, −M⁻¹ D]]

(∂h/∂q̇ = D at q̇ = 0), computed here by central differences of the forward dynamics. The
eigenvalues tell how stiff the plant is: the fastest one limits an explicit integrator's
step, the slowest one is the arm's swing.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector
from softmpc.errors import SoftMPCTypeError
from softmpc.model.dynamics import RobotDynamics
from softmpc.model.plant import Plant

__all__ = ["fastest_time_constant", "plant_eigenvalues", "state_matrix"]

_STEP = 1e-7  # central-difference step of q [rad] and q̇ [rad/s]


def _dynamics(dyn: object) -> RobotDynamics:
    inner = getattr(dyn, "dynamics", dyn)  # a Plant carries its dynamics
    if not isinstance(inner, RobotDynamics):
        raise SoftMPCTypeError(
            f"dyn must be a CurvatureDynamics or a HybridRobot (the plant), got "
            f"{type(dyn).__name__}"
        )
    return inner


def state_matrix(dyn: RobotDynamics | Plant, q: npt.ArrayLike) -> np.ndarray:
    """A = ∂ẋ/∂x at rest at q, shape (2n, 2n), [1/s] and [1/s²] blocks (module docstring).

    Args:
        dyn: the dynamics (or a Plant: its dynamics).
        q: bending angles, shape (n,), [rad].
    """
    dynamics = _dynamics(dyn)
    n = dynamics.n
    qv = as_vector(q, "q", n)
    zero = np.zeros(n)
    _, tau_eq = dynamics.mass_matrix_and_bias(qv, zero)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    for j in range(2 * n):
        dx = np.zeros(2 * n)
        dx[j] = _STEP
        plus = dynamics.backend.forward(qv + dx[:n], dx[n:], tau_eq)
        minus = dynamics.backend.forward(qv - dx[:n], -dx[n:], tau_eq)
        A[n:, j] = (plus - minus) / (2.0 * _STEP)
    return A


def plant_eigenvalues(dyn: RobotDynamics | Plant, q: npt.ArrayLike) -> np.ndarray:
    """Eigenvalues of :func:`state_matrix` [1/s], complex, sorted by decreasing magnitude.

    Args:
        dyn: the plant's dynamics (or a Plant).
        q: bending angles, shape (n,), [rad].
    """
    eigenvalues = np.linalg.eigvals(state_matrix(dyn, q))
    result: np.ndarray = eigenvalues[np.argsort(-np.abs(eigenvalues))]
    return result


def fastest_time_constant(dyn: RobotDynamics | Plant, q: npt.ArrayLike) -> float:
    """1 / max|λ| over the linearised plant's eigenvalues at rest at q [s].

    For a soft arm this is the decay time of its damped fast mode (the mass matrix's
    smallest eigenvalue against the damping).
    """
    return float(1.0 / np.max(np.abs(plant_eigenvalues(dyn, q))))
