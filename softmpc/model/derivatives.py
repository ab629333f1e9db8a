"""Analytical derivatives of the curvature-space forward dynamics (docs/derivatives.md).

With the inverse dynamics in curvature space (ξ = m(q), ξ̇ = J q̇, ξ̈ = J q̈ + J̇ q̇)

    ID(q, q̇, q̈) = Jᵀ r(ξ, ξ̇, ξ̈) + D q̇ + K q,    r = RNEA of the rigid RPPR chain,

the forward dynamics q̈ = M⁻¹ (τ − h) solves ID(q, q̇, q̈) = τ, so (implicit functions)

    ∂q̈/∂q = −M⁻¹ ∂ID/∂q,   ∂q̈/∂q̇ = −M⁻¹ ∂ID/∂q̇,   ∂q̈/∂τ = M⁻¹,

at the solution q̈. Pinocchio's ``computeRNEADerivatives`` gives ∂r/∂ξ, ∂r/∂ξ̇ and
∂r/∂ξ̈ = B at (ξ, ξ̇, ξ̈), and the chain rule through the block-diagonal mapping gives

    ∂ID/∂q = diag(J'ᵀ r) + Jᵀ [∂r/∂ξ J + ∂r/∂ξ̇ J' q̇ + B (J' q̈ + ∂(J̇ q̇)/∂q)] + K
    ∂ID/∂q̇ = Jᵀ [∂r/∂ξ̇ J + 2 B J' q̇] + D

with J' = ∂J/∂q (its entries [0, L s'', L s'', 0] per segment, each acting on its own
segment's q) and ∂(J̇ q̇)/∂q with entries [0, L s''' q̇², L s''' q̇², 0]
(:meth:`~softmpc.model.mapping.CurvatureMapping.derivative_terms`, exact at q = 0 through
the series of :mod:`softmpc.model.half_sinc`). This module is the NumPy reference of the
backends' ``forward_derivatives``; the compiled core does the same arithmetic in C++.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg

from softmpc.model.arm import SoftArm
from softmpc.model.mapping import JOINTS_PER_SEGMENT, CurvatureMapping

__all__ = ["ForwardDerivatives", "forward_derivatives", "pull_back"]

ForwardDerivatives = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(q̈ (n,) [rad/s²], ∂q̈/∂q (n, n) [1/s²], ∂q̈/∂q̇ (n, n) [1/s], ∂q̈/∂τ (n, n) [1/(kg·m²)])."""


def pull_back(matrix: np.ndarray, left: np.ndarray, right: np.ndarray, n: int) -> np.ndarray:
    """Lᵀ X R for block-diagonal L, R (4n, n) given by their entries ``left``, ``right`` (4n,).

    Entry (i, k) is Σ_{j ∈ segment i, l ∈ segment k} left_j X_jl right_l.
    """
    k = JOINTS_PER_SEGMENT
    product = left[:, None] * matrix * right[None, :]
    result: np.ndarray = product.reshape(n, k, n, k).sum(axis=(1, 3))
    return result


def _segment_sum(values: np.ndarray, n: int) -> np.ndarray:
    result: np.ndarray = values.reshape(n, JOINTS_PER_SEGMENT).sum(axis=1)
    return result


def forward_derivatives(
    model: Any,
    data: Any,
    mapping: CurvatureMapping,
    arm: SoftArm,
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
) -> ForwardDerivatives:
    """q̈ and its Jacobians by q, q̇ and τ (module docstring), NaN for a non-finite input.

    Args:
        model: the Pinocchio model of the RPPR chain.
        data: a Pinocchio data of that model, for this evaluation's use.
        mapping: the arm's curvature mapping.
        arm: the arm (stiffness K, damping D).
        q: bending angles, shape (n,), [rad] (unchecked).
        dq: bending rates, shape (n,), [rad/s] (unchecked).
        tau: generalized torques, shape (n,), [N·m] (unchecked).

    Raises:
        numpy.linalg.LinAlgError: M(q) is not positive definite.
    """
    n = mapping.n
    if not (np.isfinite(q).all() and np.isfinite(dq).all() and np.isfinite(tau).all()):
        nan = np.full((n, n), np.nan)
        return np.full(n, np.nan), nan, nan.copy(), nan.copy()
    xi, dxi, acc, jac = mapping.all_terms(q, dq)
    djac, dacc = mapping.derivative_terms(q, dq)
    B = pin.crba(model, data, xi)
    M = pull_back(B, jac, jac, n)
    h = _segment_sum(jac * pin.rnea(model, data, xi, dxi, acc), n)
    h = h + arm.damping * dq + arm.stiffness * q
    try:
        factor = scipy.linalg.cho_factor(M)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError("M(q) is not positive definite") from None
    ddq = scipy.linalg.cho_solve(factor, tau - h)
    repeat = np.repeat(np.arange(n), JOINTS_PER_SEGMENT)
    ddxi = jac * ddq[repeat] + acc
    dr_dxi, dr_dv, _ = pin.computeRNEADerivatives(model, data, xi, dxi, ddxi)
    r = data.tau
    dq_rep = dq[repeat]
    did_dq = (
        np.diag(_segment_sum(djac * r, n) + arm.stiffness)
        + pull_back(dr_dxi, jac, jac, n)
        + pull_back(dr_dv, jac, djac * dq_rep, n)
        + pull_back(B, jac, djac * ddq[repeat] + dacc, n)
    )
    did_ddq = (
        pull_back(dr_dv, jac, jac, n)
        + pull_back(B, jac, 2.0 * djac * dq_rep, n)
        + np.diag(arm.damping)
    )
    m_inv = scipy.linalg.cho_solve(factor, np.eye(n))
    m_inv = 0.5 * (m_inv + m_inv.T)
    return ddq, -m_inv @ did_dq, -m_inv @ did_ddq, m_inv
