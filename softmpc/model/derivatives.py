"""Analytical derivatives of a model's forward dynamics (docs/derivatives.md).

With the inverse dynamics in the model's coordinates (ξ = m(q) the coordinate layout's
mapping, ξ̇ = J q̇, ξ̈ = J q̈ + J̇ q̇)

    ID(q, q̇, q̈) = Jᵀ r(ξ, ξ̇, ξ̈) + D q̇ + K q,    r = RNEA of the rigid model,

the forward dynamics q̈ = M⁻¹ (τ − h) solves ID(q, q̇, q̈) = τ, so (implicit functions)

    ∂q̈/∂q = −M⁻¹ ∂ID/∂q,   ∂q̈/∂q̇ = −M⁻¹ ∂ID/∂q̇,   ∂q̈/∂τ = M⁻¹,

at the solution q̈. Pinocchio's ``computeRNEADerivatives`` gives ∂r/∂ξ, ∂r/∂ξ̇ and
∂r/∂ξ̈ = B at (ξ, ξ̇, ξ̈), and the chain rule through the mapping gives

    ∂ID/∂q = ∂(Jᵀ r)/∂q + Jᵀ [∂r/∂ξ J + ∂r/∂ξ̇ ∂ξ̇/∂q + B ∂ξ̈/∂q] + K
    ∂ID/∂q̇ = Jᵀ [∂r/∂ξ̇ J + 2 B ∂ξ̇/∂q] + D

(∂ξ̇/∂q̇ = J and ∂ξ̈/∂q̇ = 2 ∂ξ̇/∂q), with the mapping's second-order terms from the layout
(:meth:`~softmpc.model.layout.CoordinateLayout.second_order_terms`; for a planar arm
[0, L s'', L s'', 0] q̇ and [0, L s''', L s''', 0] q̇² per segment, exact at q = 0 through the
series of :mod:`softmpc.model.half_sinc`; zero on rigid joints). This module is the NumPy
reference of the backends' ``forward_derivatives``; the compiled core does the same
arithmetic in C++ (``softmpc/model/_core/derivatives.hpp``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import scipy.linalg

if TYPE_CHECKING:
    from softmpc.model.backends.numpy_backend import NumpyBackend

__all__ = ["ForwardDerivatives", "forward_derivatives"]

ForwardDerivatives = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(q̈ (n,) [rad/s²], ∂q̈/∂q (n, n) [1/s²], ∂q̈/∂q̇ (n, n) [1/s], ∂q̈/∂τ (n, n) [1/(kg·m²)])."""


def forward_derivatives(
    backend: NumpyBackend, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
) -> ForwardDerivatives:
    """q̈ and its Jacobians by q, q̇ and τ (module docstring), NaN for a non-finite input.

    Args:
        backend: the NumPy backend of the model (its Pinocchio model, data and layout).
        q: coordinates, shape (n,) (unchecked).
        dq: their rates, shape (n,) (unchecked).
        tau: generalized forces, shape (n,) (unchecked).

    Raises:
        numpy.linalg.LinAlgError: M(q) is not positive definite.
    """
    n = backend.layout.n
    if not (np.isfinite(q).all() and np.isfinite(dq).all() and np.isfinite(tau).all()):
        nan = np.full((n, n), np.nan)
        return np.full(n, np.nan), nan, nan.copy(), nan.copy()
    xi, dxi, acc, J, B, M, h = backend.evaluate(q, dq)
    try:
        factor = scipy.linalg.cho_factor(M)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError("M(q) is not positive definite") from None
    ddq = scipy.linalg.cho_solve(factor, tau - h)
    ddxi = J @ ddq + acc
    model, data, layout = backend.model, backend.data, backend.layout
    dr_dxi, dr_dv, _ = pin.computeRNEADerivatives(model, data, xi, dxi, ddxi)
    dxi_dq, ddxi_dq, transpose = layout.second_order_terms(q, dq, ddq, data.tau)
    did_dq = (
        transpose + J.T @ (dr_dxi @ J + dr_dv @ dxi_dq + B @ ddxi_dq) + np.diag(layout.stiffness)
    )
    did_ddq = J.T @ (dr_dv @ J + 2.0 * B @ dxi_dq) + np.diag(layout.damping)
    m_inv = scipy.linalg.cho_solve(factor, np.eye(n))
    m_inv = 0.5 * (m_inv + m_inv.T)
    return ddq, -m_inv @ did_dq, -m_inv @ did_ddq, m_inv
