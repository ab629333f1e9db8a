"""HybridRobot: a rigid robot carrying PCC soft arms, one Pinocchio model, one q.

The rigid robot (:mod:`softmpc.model.hybrid.robots`) and the arms' RPPR chains are one
Pinocchio model (:mod:`softmpc.model.hybrid.compose`); the coordinates q = (q_rigid,
q_arm0, ...) map to its joints by ξ = (q_rigid, m(q_arm0), ...) (the coordinate layout,
:mod:`softmpc.model.layout`), and the dynamics are those of every model
(:class:`~softmpc.model.dynamics.RobotDynamics`), the pull-back of eq. (2):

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
import pinocchio as pin

from softmpc._validation import as_vector
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.backends import check_data_memory
from softmpc.model.dynamics import RobotDynamics
from softmpc.model.hybrid.compose import (
    Mount,
    append_arms,
    arm_prefix,
    arm_urdf,
    check_not_in_base,
    combined_urdf,
    parse_placement,
)
from softmpc.model.hybrid.robots import load_robot
from softmpc.model.layout import CoordinateLayout

__all__ = ["HybridRobot"]


def _rebuild(
    robot: Any,
    arms: list[tuple[str, SoftArm, Any]],
    backend: str,
    package_dirs: Any,
    gravity: Any = None,
) -> HybridRobot:
    return HybridRobot.with_arms(
        robot, arms, backend=backend, package_dirs=package_dirs, gravity=gravity
    )


class HybridRobot(RobotDynamics):
    """A rigid robot (URDF, example-robot-data name or Pinocchio model) carrying soft arms.

    The model of :class:`~softmpc.model.dynamics.RobotDynamics` with rigid joints: its
    dynamics, coordinates and kinematics are every model's; this class loads the robot,
    mounts the arms and keeps what a robot has beyond them (its meshes, its URDF).

    Args:
        robot: a ``pinocchio.Model``, a path to a URDF file, a URDF text, or an
            example-robot-data name (``"panda"``, ``"ur5"``, ``"double_pendulum"``, ...).
        mount: name of the robot's frame the arm's base is attached to.
        arm: the soft arm.
        placement: the arm's base frame in the mount frame: a ``pinocchio.SE3`` or
            (xyz [m], rpy [rad]); None for the mount frame itself. The finger extends along
            the +y axis of its base frame and bends in that frame's x-y plane.
        backend: ``"auto"`` (the compiled core when installed, else NumPy), ``"compiled"``
            or ``"numpy"``.
        package_dirs: extra folders that ``package://`` mesh paths resolve against.
        gravity: the world's gravity [m/s²], shape (3,) (None: the robot model's, URDF's
            (0, 0, −9.81)).

    Attributes:
        n: dimension of q (rigid joints, then every arm's segments).
        n_rigid: number of rigid joints.
        robot: the rigid robot alone (:class:`~softmpc.model.hybrid.robots.LoadedRobot`).
        model: the combined Pinocchio model (the robot, then each arm's RPPR chain).
        data: Pinocchio data for this object's kinematics.
        mounts: one :class:`~softmpc.model.hybrid.compose.Mount` per arm.
        arms: the soft arms, in mount order.
        layout: the mapping q -> ξ.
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
        gravity: Any = None,
    ) -> None:
        self._build(robot, [(mount, arm, placement)], backend, package_dirs, gravity)

    @classmethod
    def with_arms(
        cls,
        robot: Any,
        arms: Sequence[tuple[str, SoftArm, Any]],
        *,
        backend: str = "auto",
        package_dirs: Sequence[str] | None = None,
        gravity: Any = None,
    ) -> HybridRobot:
        """A robot carrying several arms, each given as (mount, arm, placement); the other
        arguments as the constructor's."""
        self = cls.__new__(cls)
        self._build(robot, list(arms), backend, package_dirs, gravity)
        return self

    def _build(
        self,
        robot: Any,
        arms: list[tuple[str, SoftArm, Any]],
        backend: str,
        package_dirs: Sequence[str] | None,
        gravity: Any = None,
    ) -> None:
        if not arms:
            raise InvalidParameterError("a HybridRobot needs at least one soft arm, got none")
        self.robot = load_robot(robot, list(package_dirs or []))
        if gravity is not None:
            g = as_vector(gravity, "gravity", size=3)
            self.robot.model.gravity = pin.Motion(g, np.zeros(3))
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
        model = append_arms(self.robot, mounts)
        check_not_in_base(self.robot, model, mounts)
        check_data_memory(model, "the robot carrying the arm")
        rigid = self.robot.model
        layout = CoordinateLayout(
            [m.arm for m in mounts],
            [arm_prefix(k) for k in range(len(mounts))],
            rigid_joints=[str(rigid.names[i]) for i in range(1, rigid.njoints)],
            rigid_damping=np.asarray(rigid.damping, dtype=float),
        )
        self.gravity = np.array(model.gravity.linear, dtype=float)
        self._source = (
            robot,
            [(m.frame, m.arm, m.placement) for m in mounts],
            package_dirs,
            None if gravity is None else self.gravity.copy(),
        )
        super().__init__(model, layout, backend=backend)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # Rebuilt from what it was made of on unpickling (Dask ships models to workers):
        # the compiled core holds C++ state that does not pickle.
        robot, arms, package_dirs, gravity = self._source
        return _rebuild, (robot, arms, self.backend.name, package_dirs, gravity)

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
            soft_urdf = arm_urdf(mount.arm, arm_prefix(k))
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
