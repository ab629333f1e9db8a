"""Curvature-space dynamics of a PCC soft arm, pulled back from Pinocchio's rigid dynamics.

With ξ = m(q) the RPPR joint coordinates (eqs. (4)-(5)), ξ̇ = J q̇ and ξ̈ = J q̈ + J̇ q̇, the
rigid robot's equation B(ξ) ξ̈ + c(ξ, ξ̇) + g_ξ(ξ) = Jᵀ-dual forces pulls back to eq. (2):

    M(q) = Jᵀ B(ξ) J                                  (B from CRBA)
    h(q, q̇) = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q         (Coriolis, gravity, damping, elastic)
    M(q) q̈ + h(q, q̇) = τ + J_tipᵀ f_ext

RNEA at acceleration J̇ q̇ returns B J̇ q̇ + c + g_ξ, so Jᵀ of it is C(q, q̇) q̇ + g(q) in
curvature space. The rigid B is singular (massless links), hence CRBA + RNEA, never ABA.

M, h and q̈ are evaluated by a backend (:mod:`softmpc.model.backends`): the compiled core
when it was built at install, else the plain NumPy reference; this class validates its
inputs once and hands float arrays to the backend.
"""

from __future__ import annotations

import functools
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from softmpc._validation import as_vector, as_vectors
from softmpc.errors import SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.backends import DynamicsBackend, check_data_memory, make_backend
from softmpc.model.half_sinc import half_sinc
from softmpc.model.kinematics import tip_jacobian
from softmpc.model.mapping import JOINTS_PER_SEGMENT, CurvatureMapping
from softmpc.model.urdf import build_urdf

__all__ = ["CurvatureDynamics"]


class CurvatureDynamics:
    """The arm's dynamics in curvature coordinates q (one bending angle per segment).

    Args:
        arm: the soft arm (any number of segments).
        backend: ``"auto"`` (the compiled core when installed, else NumPy), ``"compiled"``
            or ``"numpy"`` (:mod:`softmpc.model.backends`; the same results to round-off).

    Attributes:
        arm: the arm the dynamics were built from.
        n: number of segments (dimension of q).
        model: the Pinocchio model of the rigid RPPR equivalent (4n joints).
        data: Pinocchio data used by this object's own evaluations.
        mapping: the curvature-to-joint mapping m(q).
        urdf: the URDF text the model was built from.
        backend: the backend evaluating M, h and q̈ (its ``name`` says which).
    """

    def __init__(self, arm: SoftArm, *, backend: str = "auto") -> None:
        if not isinstance(arm, SoftArm):
            raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
        self.arm = arm
        self.n = arm.n_segments
        self.urdf = build_urdf(arm)
        self.model: Any = pin.buildModelFromXML(self.urdf)
        self.model.gravity.linear = np.asarray(arm.gravity, dtype=float)
        check_data_memory(self.model, f"the dynamics of a {self.n}-segment arm")
        self.data: Any = self.model.createData()
        self.mapping = CurvatureMapping(arm.lengths)
        nxi = JOINTS_PER_SEGMENT * self.n
        if self.model.nq != nxi or self.model.nv != nxi:
            raise RuntimeError(  # a generator bug, not a user error
                f"URDF model must have {nxi} joint coordinates, got nq={self.model.nq}"
            )
        self.backend: DynamicsBackend = make_backend(backend, self.model, arm)
        self._zero = np.zeros(self.n)

    def __reduce__(self) -> tuple[Any, tuple[SoftArm]]:
        # Rebuilt from the arm on unpickling (Dask ships plants to workers): the compiled
        # core holds C++ state that does not pickle.
        return functools.partial(CurvatureDynamics, backend=self.backend.name), (self.arm,)

    # ---- helpers -------------------------------------------------------------------------

    def _q(self, q: npt.ArrayLike) -> np.ndarray:
        return as_vector(q, "q", self.n)

    def _dq(self, dq: npt.ArrayLike) -> np.ndarray:
        return as_vector(dq, "dq", self.n)

    def _vectors(self, values: tuple[npt.ArrayLike, ...], names: tuple[str, ...]) -> np.ndarray:
        return as_vectors(values, names, self.n)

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
        M, _ = self.backend.mass_matrix_and_bias(self._q(q), self._zero)
        return M

    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """g(q) of eq. (2), shape (n,), [N·m]: the generalized gravity torque alone."""
        qv = self._q(q)
        xi = self.mapping.joint_positions(qv)
        result: np.ndarray = self.mapping.jacobian(qv).T @ pin.computeGeneralizedGravity(
            self.model, self.data, xi
        )
        return result

    def coriolis(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """C(q, q̇) q̇ of eq. (2), shape (n,), [N·m]: velocity-product forces alone."""
        qv, dqv = self._q(q), self._dq(dq)
        xi, dxi, acc, _ = self.mapping.all_terms(qv, dqv)
        rigid = pin.rnea(self.model, self.data, xi, dxi, acc)
        rigid = rigid - pin.computeGeneralizedGravity(self.model, self.data, xi)
        result: np.ndarray = self.mapping.jacobian(qv).T @ rigid
        return result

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
        qv, dqv = self._vectors((q, dq), ("q", "dq"))
        _, h = self.backend.mass_matrix_and_bias(qv, dqv)
        return h

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and h(q, q̇) in one pass (what the controllers and the integrator need)."""
        qv, dqv = self._vectors((q, dq), ("q", "dq"))
        return self.backend.mass_matrix_and_bias(qv, dqv)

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
        qv, dqv, tauv = self._vectors((q, dq, tau), ("q", "dq", "tau"))
        force = None if f_ext is None else as_vector(f_ext, "f_ext", 2)
        try:
            return self.backend.forward(qv, dqv, tauv, force)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"{exc}, at q = {qv.tolist()}") from exc

    def forward_derivatives(
        self, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q̈ of eq. (3) and its analytical Jacobians (docs/derivatives.md).

        Args:
            q: bending angles, shape (n,), [rad].
            dq: bending rates, shape (n,), [rad/s].
            tau: generalized input torques, shape (n,), [N·m].

        Returns:
            (q̈ (n,) [rad/s²], ∂q̈/∂q (n, n) [1/s²], ∂q̈/∂q̇ (n, n) [1/s],
            ∂q̈/∂τ = M⁻¹ (n, n) [1/(kg·m²)]), exact at q = 0.

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        qv, dqv, tauv = self._vectors((q, dq, tau), ("q", "dq", "tau"))
        try:
            return self.backend.forward_derivatives(qv, dqv, tauv)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"{exc}, at q = {qv.tolist()}") from exc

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
        elastic = 0.5 * float(qv @ (self.arm.stiffness * qv))
        return {
            "kinetic": kinetic,
            "gravity": potential,
            "elastic": elastic,
            "total": kinetic + potential + elastic,
        }
