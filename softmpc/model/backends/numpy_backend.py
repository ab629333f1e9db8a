"""The NumPy backend: the dynamics written plainly around Pinocchio's Python bindings.

The readable reference the compiled core is tested against, and the backend of an install
without a C++ compiler. Each evaluation is one CRBA and one RNEA (eq. (2)):

    M = Jᵀ CRBA(ξ) J,   h = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q,   q̈ = M⁻¹ (τ + J_tipᵀ f − h)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from softmpc.model.arm import SoftArm
from softmpc.model.derivatives import ForwardDerivatives, forward_derivatives
from softmpc.model.kinematics import tip_jacobian
from softmpc.model.mapping import JOINTS_PER_SEGMENT, CurvatureMapping

__all__ = ["NumpyBackend", "solve_positive_definite"]


def solve_positive_definite(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x = matrix⁻¹ rhs by Cholesky, for a symmetric positive definite matrix (M(q)).

    Raises:
        numpy.linalg.LinAlgError: the matrix is not positive definite (or not finite).
    """
    try:
        np.linalg.cholesky(matrix)  # raises unless positive definite
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError("M(q) is not positive definite") from None
    result: np.ndarray = np.linalg.solve(matrix, rhs)
    return result


class NumpyBackend:
    """M, h and q̈ of an arm from its Pinocchio model, with NumPy.

    Args:
        model: the Pinocchio model of the arm's RPPR chain (4n joints).
        arm: the arm (lengths for the mapping, stiffness K and damping D).
    """

    name = "numpy"

    def __init__(self, model: Any, arm: SoftArm) -> None:
        self.model = model
        self.data = model.createData()
        self.arm = arm
        self.mapping = CurvatureMapping(arm.lengths)

    def mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M(q) [kg·m²] and h(q, q̇) [N·m] (eq. (2)); NaN for a non-finite state."""
        n = self.mapping.n
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            return np.full((n, n), np.nan), np.full(n, np.nan)
        xi, dxi, acc, entries = self.mapping.all_terms(q, dq)
        J = np.zeros((self.mapping.nxi, n))
        J[np.arange(self.mapping.nxi), np.repeat(np.arange(n), JOINTS_PER_SEGMENT)] = entries
        B = pin.crba(self.model, self.data, xi)
        M = J.T @ B @ J
        h = J.T @ pin.rnea(self.model, self.data, xi, dxi, acc)
        h = h + self.arm.damping * dq + self.arm.stiffness * q
        return 0.5 * (M + M.T), h

    def forward(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, f_ext: np.ndarray | None = None
    ) -> np.ndarray:
        """q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h) [rad/s²] (eq. (3)); NaN for a non-finite input."""
        M, h = self.mass_matrix_and_bias(q, dq)
        if not (np.isfinite(M).all() and np.isfinite(tau).all()):
            return np.full(q.shape[0], np.nan)
        generalized = tau - h
        if f_ext is not None:
            generalized = generalized + tip_jacobian(q, self.arm).T @ f_ext
        return solve_positive_definite(M, generalized)

    def forward_derivatives(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
    ) -> ForwardDerivatives:
        """q̈ [rad/s²] and ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ (:mod:`softmpc.model.derivatives`)."""
        return forward_derivatives(self.model, self.data, self.mapping, self.arm, q, dq, tau)
