"""The dynamics of a spatial arm, pulled back from Pinocchio's rigid dynamics of its chain.

The prototype of the spatial kind (docs/model.md, section 11): exactly the planar
pull-back of :mod:`softmpc.model.dynamics`, on the chain of
:mod:`softmpc.model.spatial.chain` (eight joints per segment) and its dense-block mapping:

    M(q) = Jᵀ B(ξ) J                                   (B from CRBA)
    h(q, q̇) = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q
    M(q) q̈ + h(q, q̇) = τ + J_tipᵀ f_ext

with q = (bx, by[, e]) per segment, K = diag(K_bx, K_by[, K_e]) and D likewise. Seven of
each segment's eight links are massless, so B is singular: CRBA and RNEA, never ABA.
Everything runs on Pinocchio's Python bindings and NumPy: it is the reference the
compiled core's spatial path will be checked against.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from softmpc._validation import as_vector
from softmpc.errors import SoftMPCTypeError
from softmpc.model.backends.numpy_backend import solve_positive_definite
from softmpc.model.derivatives import ForwardDerivatives
from softmpc.model.spatial.arm import SpatialArm
from softmpc.model.spatial.chain import JOINTS_PER_SEGMENT, SpatialMapping
from softmpc.model.spatial.derivatives import spatial_forward_derivatives
from softmpc.model.spatial.kinematics import tip_jacobian
from softmpc.model.spatial.urdf import build_spatial_urdf

__all__ = ["SpatialDynamics"]


class SpatialDynamics:
    """A spatial arm's dynamics in its coordinates q (bending vectors and elongations).

    Args:
        arm: the spatial arm (any number of segments).

    Attributes:
        arm: the arm the dynamics were built from.
        n: dimension of q (2 per segment, 3 for a segment that elongates).
        urdf: the URDF text of the rigid chain.
        model: its Pinocchio model (8 joints per segment).
        data: Pinocchio data for this object's evaluations.
        mapping: q -> ξ and its derivatives.
    """

    def __init__(self, arm: SpatialArm) -> None:
        if not isinstance(arm, SpatialArm):
            raise SoftMPCTypeError(f"arm must be a SpatialArm, got {type(arm).__name__}")
        self.arm = arm
        self.n = arm.n_coordinates
        self.urdf = build_spatial_urdf(arm)
        self.model: Any = pin.buildModelFromXML(self.urdf)
        self.model.gravity.linear = np.asarray(arm.gravity, dtype=float)
        self.data: Any = self.model.createData()
        self.mapping = SpatialMapping(arm)
        nxi = JOINTS_PER_SEGMENT * arm.n_segments
        if self.model.nq != nxi or self.model.nv != nxi:
            raise RuntimeError(  # a generator bug, not a user error
                f"URDF model must have {nxi} joint coordinates, got nq={self.model.nq}"
            )
        self._stiffness = arm.stiffness
        self._damping = arm.damping
        self._zero = np.zeros(self.n)

    # ---- checked inputs ------------------------------------------------------------------

    def _q(self, q: npt.ArrayLike) -> np.ndarray:
        return self.arm.check_configuration(q)  # shape, finiteness and the valid range

    def _rate(self, value: npt.ArrayLike, name: str) -> np.ndarray:
        return as_vector(value, name, self.n)

    # ---- evaluations on checked inputs ---------------------------------------------------

    def _mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xi, dxi, acc, J = self.mapping.all_terms(q, dq)
        B = pin.crba(self.model, self.data, xi)
        M = J.T @ B @ J
        h = J.T @ pin.rnea(self.model, self.data, xi, dxi, acc)
        return 0.5 * (M + M.T), h + self._damping * dq + self._stiffness * q

    # ---- public API ----------------------------------------------------------------------

    def joint_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """ξ = m(q), the chain's configuration, shape (8 n_segments,)."""
        return self.mapping.joint_positions(q)

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """M(q) = Jᵀ B(m(q)) J, shape (n, n) (symmetric positive definite).

        Units: [kg·m²] on the bending rows and columns, [kg·m] between bending and
        elongation, [kg·m²] on elongation (e is a ratio of the length).
        """
        return self._mass_matrix_and_bias(self._q(q), self._zero)[0]

    def bias(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """h(q, q̇) = C(q, q̇) q̇ + D q̇ + g(q) + K q, shape (n,), [N·m]."""
        return self._mass_matrix_and_bias(self._q(q), self._rate(dq, "dq"))[1]

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and h(q, q̇) in one pass."""
        return self._mass_matrix_and_bias(self._q(q), self._rate(dq, "dq"))

    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """g(q) = Jᵀ g_ξ(m(q)), the generalized gravity force alone, shape (n,), [N·m]."""
        qv = self._q(q)
        xi, _, _, J = self.mapping.all_terms(qv, self._zero)
        result: np.ndarray = J.T @ pin.computeGeneralizedGravity(self.model, self.data, xi)
        return result

    def coriolis(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """C(q, q̇) q̇, the velocity-product forces alone, shape (n,), [N·m]."""
        qv, dqv = self._q(q), self._rate(dq, "dq")
        xi, dxi, acc, J = self.mapping.all_terms(qv, dqv)
        rigid = pin.rnea(self.model, self.data, xi, dxi, acc)
        rigid = rigid - pin.computeGeneralizedGravity(self.model, self.data, xi)
        result: np.ndarray = J.T @ rigid
        return result

    def external_torque(self, q: npt.ArrayLike, f_ext: npt.ArrayLike) -> np.ndarray:
        """J_tipᵀ f_ext: the generalized force of a force at the tip, shape (n,).

        Args:
            q: the arm's coordinates, shape (n,).
            f_ext: force at the tip in the world frame, shape (3,), [N].
        """
        f = as_vector(f_ext, "f_ext", 3)
        result: np.ndarray = tip_jacobian(q, self.arm).T @ f
        return result

    def forward(
        self,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        tau: npt.ArrayLike,
        f_ext: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h), shape (n,).

        Args:
            q: coordinates, shape (n,).
            dq: rates, shape (n,).
            tau: generalized forces, shape (n,) ([N·m] on b and on e).
            f_ext: optional force at the tip in the world frame, shape (3,), [N].

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        qv, dqv, tauv = self._q(q), self._rate(dq, "dq"), self._rate(tau, "tau")
        M, h = self._mass_matrix_and_bias(qv, dqv)
        generalized = tauv - h
        if f_ext is not None:
            generalized = generalized + self.external_torque(qv, f_ext)
        try:
            return solve_positive_definite(M, generalized)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"{exc}, at q = {qv.tolist()}") from exc

    def forward_derivatives(
        self, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike
    ) -> ForwardDerivatives:
        """q̈ and its analytical Jacobians ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ = M⁻¹, each (n, n)
        (:mod:`softmpc.model.spatial.derivatives`)."""
        qv, dqv, tauv = self._q(q), self._rate(dq, "dq"), self._rate(tau, "tau")
        return spatial_forward_derivatives(
            self.model, self.data, self.mapping, self._stiffness, self._damping, qv, dqv, tauv
        )

    def inverse(self, q: npt.ArrayLike, dq: npt.ArrayLike, ddq: npt.ArrayLike) -> np.ndarray:
        """τ = M(q) q̈ + h(q, q̇), shape (n,)."""
        M, h = self.mass_matrix_and_bias(q, dq)
        result: np.ndarray = M @ self._rate(ddq, "ddq") + h
        return result

    def energy(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> dict[str, float]:
        """Mechanical energy [J]: kinetic ½ q̇ᵀ M q̇, gravity −Σ m_i g·r_i, elastic ½ qᵀ K q."""
        qv, dqv = self._q(q), self._rate(dq, "dq")
        M, _ = self._mass_matrix_and_bias(qv, self._zero)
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
