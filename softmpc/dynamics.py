"""Curvature-space dynamics of a PCC soft arm, pulled back from Pinocchio's rigid dynamics.

With ξ = m(q) the RPPR joint coordinates (eqs. (4)-(5)), ξ̇ = J q̇ and ξ̈ = J q̈ + J̇ q̇, the
rigid robot's equation B(ξ) ξ̈ + c(ξ, ξ̇) + g_ξ(ξ) = Jᵀ-dual forces pulls back to eq. (2):

    M(q) = Jᵀ B(ξ) J                                  (B from CRBA)
    h(q, q̇) = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q         (Coriolis, gravity, damping, elastic)
    M(q) q̈ + h(q, q̇) = τ + J_tipᵀ f_ext

RNEA at acceleration J̇ q̇ returns B J̇ q̇ + c + g_ξ, so Jᵀ of it is C(q, q̇) q̇ + g(q) in
curvature space. The rigid B is singular (massless links), hence CRBA + RNEA, never ABA.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from softmpc.arm import SoftArm
from softmpc.errors import SoftMPCTypeError
from softmpc.kinematics import half_sinc, tip_jacobian
from softmpc.mapping import JOINTS_PER_SEGMENT, CurvatureMapping
from softmpc.urdf import build_urdf
from softmpc.validation import as_vector

__all__ = ["CurvatureDynamics"]


class CurvatureDynamics:
    """The arm's dynamics in curvature coordinates q (one bending angle per segment).

    Args:
        arm: the soft arm (any number of segments).

    Attributes:
        arm: the arm the dynamics were built from.
        n: number of segments (dimension of q).
        model: the Pinocchio model of the rigid RPPR equivalent (4n joints).
        data: Pinocchio data used by this object's evaluations.
        mapping: the curvature-to-joint mapping m(q).
        urdf: the URDF text the model was built from.
    """

    def __init__(self, arm: SoftArm) -> None:
        if not isinstance(arm, SoftArm):
            raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
        self.arm = arm
        self.n = arm.n_segments
        self.urdf = build_urdf(arm)
        self.model: Any = pin.buildModelFromXML(self.urdf)
        self.model.gravity.linear = np.asarray(arm.gravity, dtype=float)
        self.data: Any = self.model.createData()
        self.mapping = CurvatureMapping(arm.lengths)
        self._stiffness = arm.stiffness
        self._damping = arm.damping
        nxi = JOINTS_PER_SEGMENT * self.n
        if self.model.nq != nxi or self.model.nv != nxi:
            raise RuntimeError(  # a generator bug, not a user error
                f"URDF model must have {nxi} joint coordinates, got nq={self.model.nq}"
            )
        self._zero_xi = np.zeros(nxi)
        # Segment k's four rigid joints form rows 4k..4k+3 of J; summing B's entries over
        # those blocks, weighted by J, gives Jᵀ B J without forming the sparse J.
        self._segment_of_joint = np.repeat(np.arange(self.n), JOINTS_PER_SEGMENT)

    # ---- helpers -------------------------------------------------------------------------

    def _q(self, q: npt.ArrayLike) -> np.ndarray:
        return as_vector(q, "q", self.n)

    def _dq(self, dq: npt.ArrayLike) -> np.ndarray:
        return as_vector(dq, "dq", self.n)

    def _pull_back_matrix(self, B: np.ndarray, jac: np.ndarray) -> np.ndarray:
        """Jᵀ B J for block-diagonal J given by its entries (one per rigid joint)."""
        W = B * jac[:, None] * jac[None, :]
        n, k = self.n, JOINTS_PER_SEGMENT
        return W.reshape(n, k, n, k).sum(axis=(1, 3))

    def _pull_back_vector(self, v: np.ndarray, jac: np.ndarray) -> np.ndarray:
        """Jᵀ v for block-diagonal J given by its entries."""
        result: np.ndarray = (v * jac).reshape(self.n, JOINTS_PER_SEGMENT).sum(axis=1)
        return result

    def _mass_matrix(self, xi: np.ndarray, jac: np.ndarray) -> np.ndarray:
        B = pin.crba(self.model, self.data, xi)
        return self._pull_back_matrix(B, jac)

    def _rnea_terms(
        self, xi: np.ndarray, dxi: np.ndarray, acc: np.ndarray, jac: np.ndarray
    ) -> np.ndarray:
        """Jᵀ RNEA(ξ, ξ̇, J̇ q̇) = C(q, q̇) q̇ + g(q)."""
        return self._pull_back_vector(pin.rnea(self.model, self.data, xi, dxi, acc), jac)

    # ---- public API ----------------------------------------------------------------------

    @cached_property
    def rigid_dof(self) -> int:
        """Number of joints of the rigid RPPR equivalent (4n)."""
        return int(self.model.nv)

    def joint_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """ξ = m(q), the rigid robot's configuration, shape (4n,)."""
        return self.mapping.joint_positions(self._q(q))

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """M(q) = Jᵀ B(m(q)) J, shape (n, n), [kg·m²] (symmetric positive definite)."""
        qv = self._q(q)
        xi, _, _, jac = self.mapping.all_terms(qv, np.zeros(self.n))
        return self._mass_matrix(xi, jac)

    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """g(q) of eq. (2), shape (n,), [N·m]: the generalized gravity torque alone."""
        qv = self._q(q)
        xi, _, _, jac = self.mapping.all_terms(qv, np.zeros(self.n))
        g = pin.computeGeneralizedGravity(self.model, self.data, xi)
        return self._pull_back_vector(g, jac)

    def coriolis(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """C(q, q̇) q̇ of eq. (2), shape (n,), [N·m]: velocity-product forces alone."""
        qv, dqv = self._q(q), self._dq(dq)
        xi, dxi, acc, jac = self.mapping.all_terms(qv, dqv)
        return self._rnea_terms(xi, dxi, acc, jac) - self._pull_back_vector(
            pin.computeGeneralizedGravity(self.model, self.data, xi), jac
        )

    def coriolis_matrix(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """C(q, q̇) as a matrix (Christoffel form), shape (n, n), so that Ṁ - 2C is skew.

        Built from the rigid robot's Coriolis matrix: C = Jᵀ C_ξ(ξ, ξ̇) J + Jᵀ B J̇, with J̇
        the time derivative of the block-diagonal J.
        """
        qv, dqv = self._q(q), self._dq(dq)
        xi, dxi, _, jac = self.mapping.all_terms(qv, dqv)
        C_xi = pin.computeCoriolisMatrix(self.model, self.data, xi, dxi)
        B = pin.crba(self.model, self.data, xi)
        # J̇ has entries d/dt(L s'(q)) = L s''(q) q̇ on the prismatic rows.
        _, _, d2s = half_sinc(qv)
        djac = np.zeros_like(jac).reshape(self.n, JOINTS_PER_SEGMENT)
        djac[:, 1] = djac[:, 2] = self.arm.lengths * d2s * dqv
        djac_flat = djac.reshape(-1)
        n, k = self.n, JOINTS_PER_SEGMENT
        first = (C_xi * jac[:, None] * jac[None, :]).reshape(n, k, n, k).sum(axis=(1, 3))
        second = (B * jac[:, None] * djac_flat[None, :]).reshape(n, k, n, k).sum(axis=(1, 3))
        result: np.ndarray = first + second
        return result

    def bias(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """h(q, q̇) = C(q, q̇) q̇ + D q̇ + g(q) + K q of eq. (2), shape (n,), [N·m]."""
        qv, dqv = self._q(q), self._dq(dq)
        xi, dxi, acc, jac = self.mapping.all_terms(qv, dqv)
        return self._rnea_terms(xi, dxi, acc, jac) + self._damping * dqv + self._stiffness * qv

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and h(q, q̇) in one pass (what the controllers and the integrator need)."""
        qv, dqv = self._q(q), self._dq(dq)
        xi, dxi, acc, jac = self.mapping.all_terms(qv, dqv)
        M = self._mass_matrix(xi, jac)
        h = self._rnea_terms(xi, dxi, acc, jac) + self._damping * dqv + self._stiffness * qv
        return M, h

    def external_torque(self, q: npt.ArrayLike, f_ext: npt.ArrayLike) -> np.ndarray:
        """J_tipᵀ f_ext: generalized torque of a planar force at the tip, shape (n,), [N·m].

        Args:
            q: bending angles, shape (n,), [rad].
            f_ext: force (f_x, f_y) at the tip in the world frame, shape (2,), [N].
        """
        f = as_vector(f_ext, "f_ext", 2)
        result: np.ndarray = tip_jacobian(self._q(q), self.arm).T @ f
        return result

    def forward(
        self,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        tau: npt.ArrayLike,
        f_ext: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """Forward dynamics q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h), eq. (3), shape (n,), [rad/s²].

        Args:
            q: bending angles, shape (n,), [rad].
            dq: bending rates, shape (n,), [rad/s].
            tau: generalized input torques, shape (n,), [N·m].
            f_ext: optional planar tip force (f_x, f_y), shape (2,), [N].
        """
        tauv = as_vector(tau, "tau", self.n)
        M, h = self.mass_matrix_and_bias(q, dq)
        rhs = tauv - h
        if f_ext is not None:
            rhs = rhs + self.external_torque(q, f_ext)
        return np.linalg.solve(M, rhs)

    def inverse(self, q: npt.ArrayLike, dq: npt.ArrayLike, ddq: npt.ArrayLike) -> np.ndarray:
        """Inverse dynamics τ = M(q) q̈ + h(q, q̇), shape (n,), [N·m]."""
        ddqv = as_vector(ddq, "ddq", self.n)
        M, h = self.mass_matrix_and_bias(q, dq)
        result: np.ndarray = M @ ddqv + h
        return result

    def energy(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> dict[str, float]:
        """Mechanical energy [J]: kinetic ½ q̇ᵀ M q̇, gravity potential, elastic ½ qᵀ K q.

        The gravity potential is -Σ mᵢ g·pᵢ over the point masses (zero at the origin).
        """
        qv, dqv = self._q(q), self._dq(dq)
        M = self.mass_matrix(qv)
        xi = self.mapping.joint_positions(qv)
        kinetic = 0.5 * float(dqv @ M @ dqv)
        potential = float(pin.computePotentialEnergy(self.model, self.data, xi))
        elastic = 0.5 * float(qv @ (self._stiffness * qv))
        return {
            "kinetic": kinetic,
            "gravity": potential,
            "elastic": elastic,
            "total": kinetic + potential + elastic,
        }
