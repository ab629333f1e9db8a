"""The NumPy backend: the dynamics written plainly around Pinocchio's Python bindings.

The readable reference the compiled core is tested against, and the backend of an install
without a C++ compiler. Each evaluation is one CRBA and one RNEA on the model's rigid
configuration ξ = m(q) (the coordinate layout's mapping, :mod:`softmpc.model.layout`),
pulled back through the dense J (eq. (2)):

    M = Jᵀ CRBA(ξ) J,   h = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q,   q̈ = M⁻¹ (τ + J_tipᵀ f − h)
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from softmpc.model.derivatives import ForwardDerivatives, forward_derivatives
from softmpc.model.layout import CoordinateLayout

__all__ = ["Evaluation", "NumpyBackend", "rigid_mass_matrix", "solve_positive_definite"]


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


def rigid_mass_matrix(model: Any, data: Any, xi: np.ndarray) -> np.ndarray:
    """B(ξ), the rigid model's mass matrix from CRBA, symmetric (from its upper triangle)."""
    B = pin.crba(model, data, xi)
    result: np.ndarray = np.triu(B) + np.triu(B, 1).T
    return result


class Evaluation(NamedTuple):
    """One evaluation of the model at (q, q̇): the mapping's terms and the rigid dynamics."""

    xi: np.ndarray
    """ξ = m(q), shape (nξ,)."""
    dxi: np.ndarray
    """ξ̇ = J q̇, shape (nξ,)."""
    acc: np.ndarray
    """J̇ q̇, shape (nξ,)."""
    J: np.ndarray
    """J = ∂ξ/∂q, shape (nξ, n)."""
    B: np.ndarray
    """The rigid mass matrix B(ξ), shape (nξ, nξ)."""
    M: np.ndarray
    """M(q) = Jᵀ B J, shape (n, n) [kg·m²]."""
    h: np.ndarray
    """h(q, q̇), shape (n,) [N·m]."""


class NumpyBackend:
    """M, h and q̈ of a model from its Pinocchio model and coordinate layout, with NumPy.

    Args:
        model: the Pinocchio model (the rigid joints, then each arm's chain).
        layout: its coordinate layout (stiffness K and damping D per coordinate too).
    """

    name = "numpy"

    def __init__(self, model: Any, layout: CoordinateLayout) -> None:
        self.model = model
        self.data = model.createData()
        self.layout = layout

    def evaluate(self, q: np.ndarray, dq: np.ndarray) -> Evaluation:
        """The mapping, B, M and h at a finite (q, q̇) (eq. (2))."""
        xi, dxi, acc, J = self.layout.all_terms(q, dq)
        B = rigid_mass_matrix(self.model, self.data, xi)
        M = J.T @ B @ J
        h = J.T @ pin.rnea(self.model, self.data, xi, dxi, acc)
        h = h + self.layout.damping * dq + self.layout.stiffness * q
        return Evaluation(xi, dxi, acc, J, B, 0.5 * (M + M.T), h)

    def mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M(q) [kg·m²] and h(q, q̇) [N·m] (eq. (2)); NaN for a non-finite state."""
        n = self.layout.n
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            return np.full((n, n), np.nan), np.full(n, np.nan)
        evaluation = self.evaluate(q, dq)
        return evaluation.M, evaluation.h

    def forward(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, f_ext: np.ndarray | None = None
    ) -> np.ndarray:
        """q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h) [rad/s²] (eq. (3)); NaN for a non-finite input."""
        M, h = self.mass_matrix_and_bias(q, dq)
        if not (np.isfinite(M).all() and np.isfinite(tau).all()):
            return np.full(q.shape[0], np.nan)
        generalized = tau - h
        if f_ext is not None:
            generalized = generalized + self.layout.tip_force_torque(q, f_ext)
        return solve_positive_definite(M, generalized)

    def forward_derivatives(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
    ) -> ForwardDerivatives:
        """q̈ [rad/s²] and ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ (:mod:`softmpc.model.derivatives`)."""
        return forward_derivatives(self, q, dq, tau)
