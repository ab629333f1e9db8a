"""A model's dynamics in its coordinates q, pulled back from Pinocchio's rigid dynamics.

A model is one Pinocchio model, a rigid robot's joints (none for an arm alone) and each
soft arm's equivalent rigid chain, with the coordinate layout ξ = m(q)
(:mod:`softmpc.model.layout`: the identity on the rigid joints, eqs. (4)-(5) on each planar
arm). With ξ̇ = J q̇ and ξ̈ = J q̈ + J̇ q̇, the rigid model's equation
B(ξ) ξ̈ + c(ξ, ξ̇) + g_ξ(ξ) = Jᵀ-dual forces pulls back to eq. (2):

    M(q) = Jᵀ B(ξ) J                                  (B from CRBA)
    h(q, q̇) = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q         (Coriolis, gravity, damping, elastic)
    M(q) q̈ + h(q, q̇) = τ + J_tipᵀ f_ext

RNEA at acceleration J̇ q̇ returns B J̇ q̇ + c + g_ξ, so Jᵀ of it is C(q, q̇) q̇ + g(q) in the
model's coordinates. The rigid B is singular (massless links), hence CRBA + RNEA, never ABA.

:class:`RobotDynamics` is that model, whatever it carries; :class:`CurvatureDynamics`
builds it for an arm alone (no rigid joints) and
:class:`~softmpc.model.hybrid.HybridRobot` for a rigid robot carrying arms. M, h and q̈
are evaluated by a backend (:mod:`softmpc.model.backends`): the compiled core when it was
built at install, else the plain NumPy reference; the model validates its inputs once and
hands float arrays to the backend.
"""

from __future__ import annotations

import functools
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from softmpc._validation import as_vector, as_vectors
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.backends import DynamicsBackend, check_data_memory, make_backend
from softmpc.model.backends.numpy_backend import rigid_mass_matrix
from softmpc.model.kinematics import tip_jacobian
from softmpc.model.layout import CoordinateLayout

__all__ = ["CurvatureDynamics", "RobotDynamics"]


class RobotDynamics:
    """The dynamics of a model in its coordinates q (the rigid joints, then every arm's).

    Args:
        model: the Pinocchio model: the rigid joints, then each arm's chain, as ``layout``
            says (:meth:`~softmpc.model.layout.CoordinateLayout.check`).
        layout: the coordinate layout.
        backend: ``"auto"`` (the compiled core when installed, else NumPy), ``"compiled"``
            or ``"numpy"`` (:mod:`softmpc.model.backends`; the same results to round-off).

    Attributes:
        n: dimension of q.
        n_rigid: number of rigid joints (0 for an arm alone).
        arms: the soft arms, in the order of their coordinates.
        layout: the coordinate layout (which entries of q belong to what; ξ = m(q)).
        model: the Pinocchio model.
        data: Pinocchio data for this object's own evaluations (energy, kinematics).
        stiffness: K per coordinate, shape (n,), [N·m/rad] (zero on the rigid joints).
        damping: D per coordinate, shape (n,) (the rigid joints' viscous damping, then the
            arms').
        backend: the backend evaluating M, h and q̈ (its ``name`` says which).
    """

    def __init__(self, model: Any, layout: CoordinateLayout, *, backend: str = "auto") -> None:
        layout.check(model)
        self.model: Any = model
        self.data: Any = model.createData()
        self.layout = layout
        self.n = layout.n
        self.n_rigid = layout.n_rigid
        self.arms = list(layout.arms)
        self.stiffness = layout.stiffness
        self.damping = layout.damping
        self.backend: DynamicsBackend = make_backend(backend, model, layout)
        self._zero = np.zeros(self.n)  # q̇ = 0 of mass_matrix (the backends do not keep it)
        bases, tips = layout.frame_names()
        self._base_frames = [int(model.getFrameId(name)) for name in bases]
        self._tip_frames = [int(model.getFrameId(name)) for name in tips]

    def __reduce__(self) -> tuple[Any, ...]:
        # Rebuilt from its parts on unpickling (Dask ships models to workers): the compiled
        # core holds C++ state that does not pickle.
        return functools.partial(RobotDynamics, backend=self.backend.name), (
            self.model,
            self.layout,
        )

    def copy(self) -> RobotDynamics:
        """A new model of the same robot and arms on the same backend, with its own
        workspace (a compiled core keeps per-call state: one per thread)."""
        rebuild, args = self.__reduce__()[:2]
        result: RobotDynamics = rebuild(*args)
        return result

    # ---- coordinates ---------------------------------------------------------------------

    def _q(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        qv = as_vector(q, name, self.n)
        self.layout.check_coordinates(qv, name)
        return qv

    @cached_property
    def rigid_dof(self) -> int:
        """Number of joints of the rigid model (nξ: the rigid joints and 4 per segment)."""
        return int(self.model.nv)

    @property
    def rigid_joint_names(self) -> list[str]:
        """The rigid joints' names, in coordinate order."""
        return list(self.layout.rigid_joints)

    @property
    def coordinate_names(self) -> list[str]:
        """A name per coordinate: the rigid joints', then ``<prefix>q<i>`` per segment."""
        return self.layout.coordinate_names

    def soft_slice(self, k: int = 0) -> slice:
        """The slice of q holding arm k's coordinates."""
        return self.layout.blocks[k].q_slice

    def split(self, q: npt.ArrayLike) -> tuple[np.ndarray, list[np.ndarray]]:
        """(q_rigid, [q_arm0, q_arm1, ...]) of a full coordinate vector."""
        qv = self._q(q)
        return qv[: self.n_rigid].copy(), [qv[b.q_slice].copy() for b in self.layout.blocks]

    def neutral(self) -> np.ndarray:
        """The rigid joints' neutral configuration with straight arms, shape (n,)."""
        q = np.zeros(self.n)
        q[: self.n_rigid] = pin.neutral(self.model)[: self.n_rigid]
        return q

    def joint_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """ξ = m(q), the rigid model's configuration, shape (nξ,)."""
        return self.layout.joint_positions(self._q(q))

    def effort_limits(self) -> np.ndarray:
        """The rigid joints' effort limits from the URDF, shape (n_rigid,), [N·m] or [N]."""
        return np.asarray(self.model.effortLimit, dtype=float)[: self.n_rigid].copy()

    # ---- dynamics ------------------------------------------------------------------------

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """M(q) = Jᵀ B(m(q)) J, shape (n, n), [kg·m²] (symmetric positive definite)."""
        M, _ = self.backend.mass_matrix_and_bias(self._q(q), self._zero)
        return M

    def bias(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """h(q, q̇) = C(q, q̇) q̇ + D q̇ + g(q) + K q of eq. (2), shape (n,), [N·m]."""
        qv, dqv = self._q(q), as_vector(dq, "dq", self.n)
        _, h = self.backend.mass_matrix_and_bias(qv, dqv)
        return h

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and h(q, q̇) in one pass (what the controllers and the integrator need)."""
        qv, dqv = self._q(q), as_vector(dq, "dq", self.n)
        return self.backend.mass_matrix_and_bias(qv, dqv)

    def forward(
        self,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        tau: npt.ArrayLike,
        f_ext: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """Forward dynamics q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h), eq. (3), shape (n,).

        Args:
            q: coordinates, shape (n,) (the rigid joints [rad] or [m], then the arms' [rad]).
            dq: their rates, shape (n,).
            tau: generalized forces, shape (n,) (the rigid joints' torques [N·m] or forces
                [N], then the arms' generalized torques [N·m]).
            f_ext: optional tip force in the world frame on an arm alone [N]: (f_x, f_y),
                shape (2,), on a planar arm, shape (3,) on a spatial one.

        Raises:
            InvalidParameterError: f_ext on a model that is not an arm alone.
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        qv, dqv, tauv = as_vectors((q, dq, tau), ("q", "dq", "tau"), self.n)
        self.layout.check_coordinates(qv)
        force = None if f_ext is None else self._tip_force(f_ext)
        try:
            return self.backend.forward(qv, dqv, tauv, force)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"{exc}, at q = {qv.tolist()}") from exc

    def _tip_force(self, f_ext: npt.ArrayLike) -> np.ndarray:
        if not self.layout.takes_tip_force:
            raise InvalidParameterError(
                f"f_ext is a tip force on an arm alone; this model has {self.n_rigid} "
                f"rigid joints and {len(self.arms)} arm(s), got f_ext = {f_ext!r}"
            )
        return as_vector(f_ext, "f_ext", self.layout.tip_force_size)

    def forward_derivatives(
        self, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q̈ of eq. (3) and its analytical Jacobians (docs/derivatives.md).

        Args:
            q: coordinates, shape (n,).
            dq: their rates, shape (n,).
            tau: generalized forces, shape (n,).

        Returns:
            (q̈ (n,), ∂q̈/∂q (n, n), ∂q̈/∂q̇ (n, n), ∂q̈/∂τ = M⁻¹ (n, n)), exact at q = 0.

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        qv, dqv, tauv = as_vectors((q, dq, tau), ("q", "dq", "tau"), self.n)
        self.layout.check_coordinates(qv)
        try:
            return self.backend.forward_derivatives(qv, dqv, tauv)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"{exc}, at q = {qv.tolist()}") from exc

    def inverse(self, q: npt.ArrayLike, dq: npt.ArrayLike, ddq: npt.ArrayLike) -> np.ndarray:
        """Inverse dynamics τ = M(q) q̈ + h(q, q̇), shape (n,)."""
        ddqv = as_vector(ddq, "ddq", self.n)
        M, h = self.mass_matrix_and_bias(q, dq)
        result: np.ndarray = M @ ddqv + h
        return result

    def gravity_torque(self, q: npt.ArrayLike) -> np.ndarray:
        """g(q) of eq. (2), shape (n,), [N·m]: the generalized gravity force alone."""
        qv = self._q(q)
        xi, _, _, J = self.layout.all_terms(qv, np.zeros(self.n))
        result: np.ndarray = J.T @ pin.computeGeneralizedGravity(self.model, self.data, xi)
        return result

    def coriolis(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """C(q, q̇) q̇ of eq. (2), shape (n,), [N·m]: velocity-product forces alone."""
        qv, dqv = self._q(q), as_vector(dq, "dq", self.n)
        xi, dxi, acc, J = self.layout.all_terms(qv, dqv)
        rigid = pin.rnea(self.model, self.data, xi, dxi, acc)
        rigid = rigid - pin.computeGeneralizedGravity(self.model, self.data, xi)
        result: np.ndarray = J.T @ rigid
        return result

    def coriolis_matrix(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """C(q, q̇) as a matrix (Christoffel form), shape (n, n), so that Ṁ - 2C is skew.

        Built from the rigid model's Coriolis matrix: C = Jᵀ C_ξ(ξ, ξ̇) J + Jᵀ B J̇, with J̇
        the time derivative of the mapping's Jacobian.
        """
        qv, dqv = self._q(q), as_vector(dq, "dq", self.n)
        xi, dxi, _, J = self.layout.all_terms(qv, dqv)
        C_xi = pin.computeCoriolisMatrix(self.model, self.data, xi, dxi)
        B = rigid_mass_matrix(self.model, self.data, xi)
        zero = np.zeros(self.n)
        J_rate, _, _ = self.layout.second_order_terms(qv, dqv, zero, np.zeros(self.layout.nxi))
        result: np.ndarray = J.T @ C_xi @ J + J.T @ B @ J_rate
        return result

    def energy(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> dict[str, float]:
        """Mechanical energy [J]: kinetic, gravity potential, elastic ½ qᵀ K q, and total.

        The kinetic and gravity terms are Pinocchio's on the rigid model at (ξ, J q̇)
        (the gravity potential -Σ mᵢ g·pᵢ over the masses, zero at the origin), computed
        without CRBA or RNEA (so they check M and h independently).
        """
        qv, dqv = self._q(q), as_vector(dq, "dq", self.n)
        xi, dxi, _, _ = self.layout.all_terms(qv, dqv)
        kinetic = float(pin.computeKineticEnergy(self.model, self.data, xi, dxi))
        potential = float(pin.computePotentialEnergy(self.model, self.data, xi))
        elastic = 0.5 * float(qv @ (self.stiffness * qv))
        return {
            "kinetic": kinetic,
            "gravity": potential,
            "elastic": elastic,
            "total": kinetic + potential + elastic,
        }

    # ---- kinematics ----------------------------------------------------------------------

    def _frames(self, q: npt.ArrayLike) -> None:
        pin.framesForwardKinematics(self.model, self.data, self.joint_positions(q))

    def tip_placements(self, q: npt.ArrayLike) -> list[Any]:
        """Each arm's tip frame in the world (pinocchio.SE3; a planar arm bends in its x-y)."""
        self._frames(q)
        return [pin.SE3(self.data.oMf[f]) for f in self._tip_frames]

    def tip_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """Each arm's tip in the world frame, shape (number of arms, 3), [m]."""
        return np.array([p.translation for p in self.tip_placements(q)])

    def tip_position(self, q: npt.ArrayLike, k: int = 0) -> np.ndarray:
        """Arm k's tip in the world frame, shape (3,), [m]."""
        result: np.ndarray = self.tip_positions(q)[k]
        return result

    def base_placements(self, q: npt.ArrayLike) -> list[Any]:
        """Each arm's base frame in the world (pinocchio.SE3)."""
        self._frames(q)
        return [pin.SE3(self.data.oMf[f]) for f in self._base_frames]

    def tip_frame_ids(self) -> list[int]:
        """The model's frame id of each arm's tip."""
        return list(self._tip_frames)


class CurvatureDynamics(RobotDynamics):
    """The dynamics of an arm alone in its coordinates q (one bending angle per planar
    segment, (bx, by[, e]) per spatial one): the model without rigid joints.

    Args:
        arm: the soft arm (any number of segments).
        backend: ``"auto"`` (the compiled core when installed, else NumPy), ``"compiled"``
            or ``"numpy"`` (:mod:`softmpc.model.backends`; the same results to round-off).

    Attributes:
        arm: the arm the dynamics were built from.
        n: dimension of q (the number of segments of a planar arm).
        model: the Pinocchio model of the rigid equivalent (the RPPR chain, 4 joints per
            planar segment; 8 per spatial one), under the arm's gravity; its world frame
            is the arm's base frame.
        data: Pinocchio data used by this object's own evaluations.
        mapping: the coordinates-to-joints mapping m(q) (a
            :class:`~softmpc.model.mapping.CurvatureMapping` for a planar arm, a
            :class:`~softmpc.model.spatial.chain.SpatialMapping` for a spatial one).
        urdf: the URDF text the model was built from.
        backend: the backend evaluating M, h and q̈ (its ``name`` says which).
    """

    def __init__(self, arm: SoftArm, *, backend: str = "auto") -> None:
        if not isinstance(arm, SoftArm):
            raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
        layout = CoordinateLayout([arm], [""])
        (block,) = layout.blocks
        self.arm = arm
        self.urdf = block.kind.urdf(arm)
        model = pin.buildModelFromXML(self.urdf)
        model.gravity.linear = np.asarray(arm.gravity, dtype=float)
        check_data_memory(model, f"the dynamics of a {arm.n_segments}-segment arm")
        super().__init__(model, layout, backend=backend)
        self.mapping = block.mapping

    def __reduce__(self) -> tuple[Any, tuple[SoftArm]]:
        # Rebuilt from the arm on unpickling (Dask ships plants to workers).
        return functools.partial(CurvatureDynamics, backend=self.backend.name), (self.arm,)

    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """g(q) of eq. (2), shape (n,), [N·m]: the generalized gravity torque alone."""
        return self.gravity_torque(q)

    def external_torque(self, q: npt.ArrayLike, f_ext: npt.ArrayLike) -> np.ndarray:
        """J_tipᵀ f_ext: generalized force of a force at the tip, shape (n,), [N·m].

        Args:
            q: the arm's coordinates, shape (n,).
            f_ext: force at the tip in the world frame [N]: (f_x, f_y), shape (2,), on a
                planar arm; shape (3,) on a spatial one.
        """
        f = as_vector(f_ext, "f_ext", self.layout.tip_force_size)
        result: np.ndarray = tip_jacobian(self._q(q), self.arm).T @ f
        return result
