"""HybridRobot: a rigid robot carrying PCC soft arms, one Pinocchio model, one q.

The rigid robot (:mod:`softmpc.model.hybrid.robots`) and the arms' RPPR chains are one
Pinocchio model (:mod:`softmpc.model.hybrid.compose`); the coordinates q = (q_rigid,
q_arm0, ...) map to its joints by ξ = (q_rigid, m(q_arm0), ...)
(:mod:`softmpc.model.hybrid.layout`), and the dynamics are the pull-back of eq. (2):

    M(q) = Jᵀ B(ξ) J,   h(q, q̇) = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q,   q̈ = M⁻¹ (τ − h)

with B from CRBA. K is each arm's stiffness on its bending angles and zero on the rigid
joints; D is each arm's damping and, on the rigid joints, the viscous damping of the
URDF's ``<dynamics damping=...>`` (Pinocchio's ``model.damping``; Coulomb friction is not
modelled). With the rigid joints at rest the soft block is the arm's
:class:`~softmpc.model.dynamics.CurvatureDynamics` under the gravity seen in its base frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from softmpc._validation import as_vector, as_vectors
from softmpc.errors import InvalidParameterError, MissingDependencyError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.backends import backend_status, check_data_memory
from softmpc.model.backends.numpy_backend import solve_positive_definite
from softmpc.model.hybrid.compose import (
    Mount,
    append_arms,
    arm_prefix,
    check_not_in_base,
    combined_urdf,
    parse_placement,
)
from softmpc.model.hybrid.layout import CoordinateLayout
from softmpc.model.hybrid.robots import load_robot
from softmpc.model.urdf import base_link_name, build_urdf, tip_frame_name

__all__ = ["HybridRobot"]


class _NumpyHybrid:
    """M, h and q̈ of the hybrid robot with NumPy around Pinocchio's bindings."""

    name = "numpy"

    def __init__(self, model: Any, layout: CoordinateLayout, damping: np.ndarray) -> None:
        self.model = model
        self.data = model.createData()
        self.layout = layout
        self.damping = damping
        self.stiffness = layout.stiffness

    def mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.layout.n
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            return np.full((n, n), np.nan), np.full(n, np.nan)
        xi, dxi, acc, J = self.layout.all_terms(q, dq)
        B = pin.crba(self.model, self.data, xi)
        B = np.triu(B) + np.triu(B, 1).T
        M = J.T @ B @ J
        h = J.T @ pin.rnea(self.model, self.data, xi, dxi, acc)
        return 0.5 * (M + M.T), h + self.damping * dq + self.stiffness * q

    def forward(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        M, h = self.mass_matrix_and_bias(q, dq)
        if not (np.isfinite(M).all() and np.isfinite(tau).all()):
            return np.full(q.shape[0], np.nan)
        return solve_positive_definite(M, tau - h)

    def forward_derivatives(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Refused: a robot's analytical derivatives are the compiled core's."""
        raise MissingDependencyError(
            "the derivatives of a HybridRobot's dynamics need the compiled core "
            "(backend='compiled'); the NumPy reference serves arms alone"
        )


def _rebuild(
    robot: Any, arms: list[tuple[str, SoftArm, Any]], backend: str, package_dirs: Any
) -> HybridRobot:
    return HybridRobot.with_arms(robot, arms, backend=backend, package_dirs=package_dirs)


class HybridRobot:
    """A rigid robot (URDF, example-robot-data name or Pinocchio model) carrying soft arms.

    Args:
        robot: a ``pinocchio.Model``, a path to a URDF file, or an example-robot-data
            name (``"panda"``, ``"ur5"``, ``"double_pendulum"``, ...).
        mount: name of the robot's frame the arm's base is attached to.
        arm: the soft arm.
        placement: the arm's base frame in the mount frame: a ``pinocchio.SE3`` or
            (xyz [m], rpy [rad]); None for the mount frame itself. The finger extends along
            the +y axis of its base frame and bends in that frame's x-y plane.
        backend: ``"auto"`` (the compiled core when installed, else NumPy), ``"compiled"``
            or ``"numpy"``.
        package_dirs: extra folders that ``package://`` mesh paths resolve against.

    Attributes:
        n: dimension of q (rigid joints, then every arm's segments).
        n_rigid: number of rigid joints.
        model: the combined Pinocchio model (the robot, then each arm's RPPR chain).
        data: Pinocchio data for this object's kinematics.
        mounts: one :class:`~softmpc.model.hybrid.compose.Mount` per arm.
        arms: the soft arms, in mount order.
        layout: the mapping q -> ξ.
        rigid_joint_names: the rigid joints' names, in coordinate order.
        coordinate_names: a name per coordinate: the rigid joints', then ``arm<k>_q<i>``.
        gravity: gravity in the world frame [m/s²] (the robot model's).

    Raises:
        InvalidParameterError: an unknown robot name or frame, a bad placement, or a joint
            that is not revolute or prismatic with one coordinate.
        SoftMPCTypeError: an arm that is not a SoftArm.
    """

    def __init__(
        self,
        robot: Any,
        mount: str,
        arm: SoftArm,
        placement: Any = None,
        *,
        backend: str = "auto",
        package_dirs: Sequence[str] | None = None,
    ) -> None:
        self._build(robot, [(mount, arm, placement)], backend, package_dirs)

    @classmethod
    def with_arms(
        cls,
        robot: Any,
        arms: Sequence[tuple[str, SoftArm, Any]],
        *,
        backend: str = "auto",
        package_dirs: Sequence[str] | None = None,
    ) -> HybridRobot:
        """A robot carrying several arms, each given as (mount, arm, placement)."""
        self = cls.__new__(cls)
        self._build(robot, list(arms), backend, package_dirs)
        return self

    def _build(
        self,
        robot: Any,
        arms: list[tuple[str, SoftArm, Any]],
        backend: str,
        package_dirs: Sequence[str] | None,
    ) -> None:
        if not arms:
            raise InvalidParameterError("a HybridRobot needs at least one soft arm, got none")
        self.robot = load_robot(robot, list(package_dirs or []))
        mounts = []
        for k, entry in enumerate(arms):
            try:
                frame, arm, placement = entry
            except (TypeError, ValueError):
                raise InvalidParameterError(
                    f"arm {k} must be (mount, arm, placement), got {entry!r}"
                ) from None
            if not isinstance(arm, SoftArm):
                raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
            mounts.append(Mount(frame, arm, parse_placement(placement)))
        self.mounts = mounts
        self.arms = [m.arm for m in mounts]
        self.model: Any = append_arms(self.robot, mounts)
        check_not_in_base(self.robot, self.model, mounts)
        check_data_memory(self.model, "the robot carrying the arm")
        self.data: Any = self.model.createData()
        n_rigid_joints = self.robot.model.njoints - 1
        self.layout = CoordinateLayout(
            self.model, n_rigid_joints, [(a, arm_prefix(k)) for k, a in enumerate(self.arms)]
        )
        self.n = self.layout.n
        self.n_rigid = self.layout.n_rigid
        self.rigid_joint_names = [str(self.model.names[i]) for i in range(1, 1 + n_rigid_joints)]
        self.gravity = np.array(self.model.gravity.linear, dtype=float)
        damping = self.layout.soft_damping.copy()
        damping[: self.n_rigid] = np.asarray(self.robot.model.damping, dtype=float)
        self.damping = damping
        self._tip_frames = [
            self.model.getFrameId(tip_frame_name(a.n_segments, arm_prefix(k)))
            for k, a in enumerate(self.arms)
        ]
        self._base_frames = [
            self.model.getFrameId(base_link_name(arm_prefix(k))) for k in range(len(self.arms))
        ]
        self.coordinate_names = self.rigid_joint_names + [
            f"{arm_prefix(k)}q{i + 1}" for k, a in enumerate(self.arms) for i in range(a.n_segments)
        ]
        self._source = (robot, [(m.frame, m.arm, m.placement) for m in mounts], package_dirs)
        self._backend_name = backend
        self.backend = self._make_backend(backend)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # Rebuilt from what it was made of on unpickling (Dask ships models to workers):
        # the compiled core holds C++ state that does not pickle.
        robot, arms, package_dirs = self._source
        return _rebuild, (robot, arms, self._backend_name, package_dirs)

    def _make_backend(self, name: str) -> Any:
        if name not in ("auto", "compiled", "numpy"):
            raise InvalidParameterError(
                f"backend must be one of ['auto', 'compiled', 'numpy'], got {name!r}"
            )
        if name == "auto":
            name = "compiled" if backend_status()[0] else "numpy"
        if name == "compiled":
            try:
                from softmpc.model.hybrid.compiled import CompiledHybrid

                return CompiledHybrid(self.model, self.layout, self.damping)
            except ImportError as exc:
                if self._backend_name == "compiled":
                    raise InvalidParameterError(
                        f"backend 'compiled' is not available for the hybrid robot: {exc}"
                    ) from None
        return _NumpyHybrid(self.model, self.layout, self.damping)

    # ---- coordinates ---------------------------------------------------------------------

    def _q(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        return as_vector(q, name, self.n)

    def split(self, q: npt.ArrayLike) -> tuple[np.ndarray, list[np.ndarray]]:
        """(q_rigid, [q_arm0, q_arm1, ...]) of a full coordinate vector."""
        qv = self._q(q)
        return qv[: self.n_rigid].copy(), [
            qv[b.q_start : b.q_start + b.n].copy() for b in self.layout.blocks
        ]

    def soft_slice(self, k: int = 0) -> slice:
        """The slice of q holding arm k's bending angles."""
        block = self.layout.blocks[k]
        return slice(block.q_start, block.q_start + block.n)

    def neutral(self) -> np.ndarray:
        """The robot's neutral configuration with straight arms, shape (n,)."""
        q = np.zeros(self.n)
        q[: self.n_rigid] = pin.neutral(self.robot.model)
        return q

    def joint_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """ξ, the combined rigid model's configuration, shape (nξ,)."""
        return self.layout.joint_positions(self._q(q))

    def effort_limits(self) -> np.ndarray:
        """The rigid joints' effort limits from the URDF, shape (n_rigid,), [N·m] or [N]."""
        return np.asarray(self.robot.model.effortLimit, dtype=float).copy()

    # ---- dynamics ------------------------------------------------------------------------

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """M(q) = Jᵀ B(ξ) J, shape (n, n), symmetric positive definite."""
        M, _ = self.backend.mass_matrix_and_bias(self._q(q), np.zeros(self.n))
        result: np.ndarray = M
        return result

    def bias(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """h(q, q̇): Coriolis, gravity, damping and elastic terms, shape (n,)."""
        return self.mass_matrix_and_bias(q, dq)[1]

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and h(q, q̇) in one pass."""
        qv, dqv = as_vectors((q, dq), ("q", "dq"), self.n)
        result: tuple[np.ndarray, np.ndarray] = self.backend.mass_matrix_and_bias(qv, dqv)
        return result

    def forward(self, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike) -> np.ndarray:
        """q̈ = M⁻¹ (τ − h), shape (n,); τ holds the rigid joints' torques [N·m] or forces
        [N], then the arms' generalized torques [N·m].

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        qv, dqv, tauv = as_vectors((q, dq, tau), ("q", "dq", "tau"), self.n)
        result: np.ndarray = self.backend.forward(qv, dqv, tauv)
        return result

    def inverse(self, q: npt.ArrayLike, dq: npt.ArrayLike, ddq: npt.ArrayLike) -> np.ndarray:
        """τ = M(q) q̈ + h(q, q̇), shape (n,)."""
        M, h = self.mass_matrix_and_bias(q, dq)
        result: np.ndarray = M @ self._q(ddq, "ddq") + h
        return result

    def energy(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> dict[str, float]:
        """Mechanical energy [J]: kinetic, gravity potential, elastic ½ qᵀ K q, and total.

        The kinetic and gravity terms are Pinocchio's on the combined model at (ξ, J q̇),
        computed without CRBA or RNEA (so they check M and h independently).
        """
        qv, dqv = self._q(q), self._q(dq, "dq")
        xi, dxi, _, _ = self.layout.all_terms(qv, dqv)
        kinetic = float(pin.computeKineticEnergy(self.model, self.data, xi, dxi))
        potential = float(pin.computePotentialEnergy(self.model, self.data, xi))
        elastic = 0.5 * float(qv @ (self.layout.stiffness * qv))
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
        """Each arm's tip frame in the world (pinocchio.SE3; the finger bends in its x-y)."""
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
        """The combined model's frame id of each arm's tip."""
        return list(self._tip_frames)

    # ---- geometry and files --------------------------------------------------------------

    @cached_property
    def visual_model(self) -> Any:
        """The combined visual GeometryModel: the robot's meshes and each arm's rods and
        spheres (None for a robot given as a model without a URDF)."""
        return self._geometry("visual")

    @cached_property
    def collision_model(self) -> Any:
        """The combined collision GeometryModel (None without the robot's URDF)."""
        return self._geometry("collision")

    def _geometry(self, kind: str) -> Any:
        rigid = self.robot.geometry(kind)
        if rigid is None:
            return None
        kind_type = pin.GeometryType.VISUAL if kind == "visual" else pin.GeometryType.COLLISION
        model = self.robot.model
        geometry = rigid
        for k, mount in enumerate(self.mounts):
            soft_urdf = build_urdf(mount.arm, prefix=arm_prefix(k))
            soft_model = pin.buildModelFromXML(soft_urdf)
            soft_geometry = pin.buildGeomFromUrdfString(soft_model, soft_urdf, kind_type)
            model, geometry = pin.appendModel(
                model,
                soft_model,
                geometry,
                soft_geometry,
                model.getFrameId(mount.frame),
                mount.placement,
            )
        return geometry

    def urdf(self) -> str:
        """The combined URDF (the robot's own text plus each arm's prefixed RPPR chain)."""
        return combined_urdf(self.robot, self.mounts)

    def __repr__(self) -> str:
        arms = ", ".join(f"{m.arm.n_segments}-segment arm at {m.frame!r}" for m in self.mounts)
        return f"HybridRobot({self.robot.name}: {self.n_rigid} rigid joints; {arms})"
