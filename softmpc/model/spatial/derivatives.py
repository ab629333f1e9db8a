"""Analytical derivatives of a spatial arm's forward dynamics (docs/derivatives.md, spatial).

As for the planar arm (:mod:`softmpc.model.derivatives`), the inverse dynamics in the
arm's coordinates is ID(q, q̇, q̈) = Jᵀ r(ξ, ξ̇, ξ̈) + D q̇ + K q with r the chain's RNEA,
ξ = m(q), ξ̇ = J q̇, ξ̈ = J q̈ + J̇ q̇, and q̈ = M⁻¹ (τ − h) solves ID = τ, so

    ∂q̈/∂q = −M⁻¹ ∂ID/∂q,   ∂q̈/∂q̇ = −M⁻¹ ∂ID/∂q̇,   ∂q̈/∂τ = M⁻¹.

J is a dense block per segment here (8 x 2 or 8 x 3), so the chain rule is written with
the full second-order terms of the mapping: J' = ∂J/∂q (entry [k, a, b] = ∂J_ka/∂q_b),
Ξ = ∂ξ̇/∂q = J' q̇ (entry [k, b] = Σ_a J'_kab q̇_a), and ∂(J̇ q̇)/∂q
(:meth:`~softmpc.model.spatial.chain.SpatialMapping.derivative_terms`):

    ∂ID/∂q = Σ_k J'_k r_k + Jᵀ [∂r/∂ξ J + ∂r/∂ξ̇ Ξ + B (J' q̈ + ∂(J̇ q̇)/∂q)] + K
    ∂ID/∂q̇ = Jᵀ [∂r/∂ξ̇ J + 2 B Ξ] + D

(∂(J̇ q̇)/∂q̇ = 2 Ξ, since J̇ q̇ is q̇ᵀ ∇²ξ q̇). With one column per segment and J' diagonal
this is the planar formula.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg

from softmpc.model.derivatives import ForwardDerivatives
from softmpc.model.spatial.chain import SpatialMapping

__all__ = ["spatial_forward_derivatives"]


def spatial_forward_derivatives(
    model: Any,
    data: Any,
    mapping: SpatialMapping,
    stiffness: np.ndarray,
    damping: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
) -> ForwardDerivatives:
    """q̈ and its Jacobians by q, q̇ and τ (module docstring), for checked inputs.

    Args:
        model: the Pinocchio model of the arm's chain.
        data: a Pinocchio data of that model, for this evaluation's use.
        mapping: the arm's mapping.
        stiffness: the diagonal of K, shape (n,).
        damping: the diagonal of D, shape (n,).
        q: coordinates, shape (n,) (checked, in the valid range).
        dq: rates, shape (n,).
        tau: generalized forces, shape (n,).

    Returns:
        (q̈ (n,), ∂q̈/∂q (n, n), ∂q̈/∂q̇ (n, n), ∂q̈/∂τ = M⁻¹ (n, n)).

    Raises:
        numpy.linalg.LinAlgError: M(q) is not positive definite.
    """
    n = mapping.n
    xi, dxi, acc, J = mapping.all_terms(q, dq)
    d_jac, d_acc = mapping.derivative_terms(q, dq)
    B = pin.crba(model, data, xi)
    M = J.T @ B @ J
    h = J.T @ pin.rnea(model, data, xi, dxi, acc) + damping * dq + stiffness * q
    try:
        factor = scipy.linalg.cho_factor(0.5 * (M + M.T))
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError("M(q) is not positive definite") from None
    ddq = scipy.linalg.cho_solve(factor, tau - h)
    dr_dxi, dr_dv, _ = pin.computeRNEADerivatives(model, data, xi, dxi, J @ ddq + acc)
    r = data.tau
    rates = d_jac @ dq  # Ξ = ∂ξ̇/∂q
    did_dq = (
        np.einsum("kab,k->ab", d_jac, r)
        + J.T @ (dr_dxi @ J + dr_dv @ rates + B @ (d_jac @ ddq + d_acc))
        + np.diag(stiffness)
    )
    did_ddq = J.T @ (dr_dv @ J + 2.0 * B @ rates) + np.diag(damping)
    m_inv = scipy.linalg.cho_solve(factor, np.eye(n))
    m_inv = 0.5 * (m_inv + m_inv.T)
    return ddq, -m_inv @ did_dq, -m_inv @ did_ddq, m_inv
