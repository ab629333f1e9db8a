"""Free rigid objects in an arm's plant: their Pinocchio model and their state.

Each :class:`~softmpc.model.contact.shapes.RigidObject` is a Pinocchio body whose motion

    M_o ö = τ_g + Σ J_o(x_c)ᵀ f_c                                              (O1)

is Pinocchio's articulated-body algorithm (``pinocchio.aba``) with the contact forces f_c
at the points x_c given as external forces of the body's joint (in its frame). The forces
come from the object's contacts with the fixed primitives (those of
:class:`~softmpc.model.contact.free_body.FreeBodies`, whose own Newton–Euler form (F1) is
the reference these accelerations are tested against) and from the arm: the reaction −f of
each arm–object pair at its contact point (eq. (C4) gives the arm +f).

- In a planar world (:class:`PlanarObjects`, a planar arm's) an object has three degrees
  of freedom, o = (x, y, θ): its centre in the x-y plane (its z fixed) and its turn about z
  from its initial rotation, R(θ) = R_z(θ) R_0. Its chain is a prismatic joint along x, one
  along y and a revolute joint about z carrying the body (its mass, and its inertia about
  the centre, R_0 I R_0ᵀ). Its state is (x, y, θ, ẋ, ẏ, θ̇), 6 entries.
- In a spatial world (:class:`SpatialObjects`, a spatial arm's) an object has six: one
  free-flyer joint (``pinocchio.JointModelFreeFlyer``) carrying the body with its inertia
  I in the body frame. Its state is FreeBodies' spatial one, 13 entries: the centre x
  [m], the unit quaternion (w, x, y, z) of its rotation R, the centre's velocity ẋ [m/s]
  and the angular velocity ω [rad/s], both in the world. The free-flyer's velocity is in
  the body frame, v_b = Rᵀ ẋ and ω_b = Rᵀ ω, and its acceleration a_b = dv_b/dt, so

      ẍ = R (a_b,lin + ω_b × v_b),   ω̇ = R a_b,ang,   q̇uat = ½ (0, ω) ⊗ quat      (O2)

  (the quaternion's rate keeps its norm; the rotation is read from it normalised).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from softmpc.errors import InvalidParameterError
from softmpc.model.contact.free_body import FreeBodies, quaternion_to_matrix
from softmpc.model.contact.geometry import Placement, cross
from softmpc.model.contact.shapes import Primitive, RigidObject, rotation_about

__all__ = ["FreeObjects", "PlanarObjects", "SpatialObjects", "free_objects"]


class FreeObjects:
    """Free objects in an arm's world: their Pinocchio model, state and contacts.

    The shared part of :class:`PlanarObjects` and :class:`SpatialObjects`, which give the
    chain of each object and the map between the plant's state and Pinocchio's.

    Args:
        objects: the free objects (at least one).
        fixed: the fixed primitives they may touch (their contact law applies there).
        gravity: the world's gravity [m/s²], shape (3,).

    Attributes:
        objects: the objects, in order.
        size: the length of their state (:attr:`width` per object).
        model: their Pinocchio model.
        world: the objects' :class:`FreeBodies` (their contacts with the fixed primitives).

    Raises:
        InvalidParameterError: as :class:`FreeBodies` (an object starting inside a fixed
            shape, a pair not modelled; in a planar world gravity or an object out of the
            plane).
    """

    planar: bool = True
    width: int = 6
    """The state's entries per object."""
    pose_width: int = 3
    """The entries of one object's pose in :meth:`poses`."""

    def __init__(
        self,
        objects: Sequence[RigidObject],
        fixed: Sequence[Primitive],
        gravity: Sequence[float],
    ) -> None:
        self.objects = tuple(objects)
        if not self.objects:
            raise InvalidParameterError(f"{type(self).__name__} needs at least one object")
        self.world = FreeBodies(self.objects, fixed, gravity=gravity, planar=self.planar)
        self.size = self.world.size
        self.model = pin.Model()
        self.model.gravity = pin.Motion(np.asarray(self.world.gravity, dtype=float), np.zeros(3))
        self._joints = [self._add_object(c, obj) for c, obj in enumerate(self.objects)]
        self._data = self.model.createData()
        self._tau = np.zeros(self.model.nv)

    def _add_object(self, c: int, obj: RigidObject) -> int:
        """Add object c's chain to :attr:`model`; its last joint's id (which carries it)."""
        raise NotImplementedError

    def initial_state(self) -> np.ndarray:
        """The objects' state at their initial poses and velocities, shape (size,)."""
        return self.world.initial_state()

    def placements(self, o: np.ndarray) -> list[Placement]:
        """Each object's shape where it is at state o, with its velocity (for the arm's
        contact pairs with it)."""
        placed = []
        for c, obj in enumerate(self.objects):
            position, rotation, velocity, omega = self.world.pose(o, c)
            placed.append(Placement(obj.shape, position, rotation, velocity, omega))
        return placed

    def poses(self, o: np.ndarray) -> np.ndarray:
        """Each object's pose at state o, shape (objects, :attr:`pose_width`)."""
        raise NotImplementedError

    def state_derivative(
        self,
        o: np.ndarray,
        body: np.ndarray,
        point: np.ndarray,
        force: np.ndarray,
    ) -> np.ndarray:
        """ȯ of eq. (O1) at state o, with the fixed primitives' contact forces and the extra
        forces ``force`` (k, 3) [N] at ``point`` (k, 3) [m] on the objects ``body`` (k,)
        (the arm's reactions).

        Raises:
            numpy.linalg.LinAlgError: never for positive masses (kept for the plant's
                contract of a failed evaluation).
        """
        world = self.world.contacts(o)
        bodies = np.concatenate((world.body, body)).astype(int)
        points = np.concatenate((world.point, point))
        forces = np.concatenate((world.force, force))
        state = np.asarray(o, dtype=float).reshape(len(self.objects), self.width)
        q, v = self._configuration(state)
        external = [pin.Force.Zero() for _ in range(self.model.njoints)]
        for c in range(len(self.objects)):
            mine = bodies == c
            if not mine.any():
                continue
            position, _, _, _ = self.world.pose(o, c)
            frame = self._joint_rotation(state[c])
            total = forces[mine].sum(axis=0)
            moment = cross(points[mine] - position, forces[mine]).sum(axis=0)
            external[self._joints[c]] = pin.Force(frame.T @ total, frame.T @ moment)
        accelerations = pin.aba(self.model, self._data, q, v, self._tau, external)
        return self._rates(state, np.asarray(accelerations)).reshape(-1)

    def _configuration(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's (q, v) of the objects' states (objects, width)."""
        raise NotImplementedError

    def _joint_rotation(self, row: np.ndarray) -> np.ndarray:
        """The rotation of the joint carrying an object of state ``row`` (its external
        force is given in that frame), (3, 3)."""
        raise NotImplementedError

    def _rates(self, state: np.ndarray, accelerations: np.ndarray) -> np.ndarray:
        """The states' rates (objects, width) from Pinocchio's accelerations (nv,)."""
        raise NotImplementedError


class PlanarObjects(FreeObjects):
    """Free objects in a planar world: (x, y, θ) each, a chain of two prismatic joints and
    a revolute one about z (eq. (O1)); gravity in the x-y plane.

    Args and attributes: as :class:`FreeObjects`; ``poses`` give (x [m], y [m], θ [rad]).
    """

    def _add_object(self, c: int, obj: RigidObject) -> int:
        model = self.model
        start = pin.SE3(np.eye(3), np.array([0.0, 0.0, obj.position[2]]))
        joint = model.addJoint(0, pin.JointModelPX(), start, f"object{c}_x")
        model.appendBodyToJoint(joint, pin.Inertia.Zero(), pin.SE3.Identity())
        joint = model.addJoint(joint, pin.JointModelPY(), pin.SE3.Identity(), f"object{c}_y")
        model.appendBodyToJoint(joint, pin.Inertia.Zero(), pin.SE3.Identity())
        joint = model.addJoint(joint, pin.JointModelRZ(), pin.SE3.Identity(), f"object{c}_z")
        inertia = obj.rotation @ obj.inertia_matrix @ obj.rotation.T
        model.appendBodyToJoint(
            joint, pin.Inertia(obj.mass, np.zeros(3), inertia), pin.SE3.Identity()
        )
        return int(joint)

    def poses(self, o: np.ndarray) -> np.ndarray:
        """(x [m], y [m], θ [rad]) of each object at state o, shape (objects, 3)."""
        return np.asarray(o, dtype=float).reshape(len(self.objects), 6)[:, :3].copy()

    def _configuration(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return state[:, :3].reshape(-1), state[:, 3:].reshape(-1)

    def _joint_rotation(self, row: np.ndarray) -> np.ndarray:
        return rotation_about((0.0, 0.0, 1.0), float(row[2]))  # R_z(θ); the body holds R_0

    def _rates(self, state: np.ndarray, accelerations: np.ndarray) -> np.ndarray:
        rates = np.empty_like(state)
        rates[:, :3] = state[:, 3:]
        rates[:, 3:] = accelerations.reshape(-1, 3)
        return rates


class SpatialObjects(FreeObjects):
    """Free objects in a spatial world: 6 degrees of freedom each, one free-flyer joint
    (eqs. (O1)-(O2)); the state FreeBodies' spatial one (13 entries per object).

    Args and attributes: as :class:`FreeObjects`; ``poses`` give (x, y, z [m], and the unit
    quaternion w, x, y, z of the rotation).
    """

    planar = False
    width = 13
    pose_width = 7

    def _add_object(self, c: int, obj: RigidObject) -> int:
        joint = self.model.addJoint(
            0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), f"object{c}_free"
        )
        self.model.appendBodyToJoint(
            joint, pin.Inertia(obj.mass, np.zeros(3), obj.inertia_matrix), pin.SE3.Identity()
        )
        return int(joint)

    def poses(self, o: np.ndarray) -> np.ndarray:
        """(x, y, z [m], w, x, y, z of the unit quaternion) of each object at state o,
        shape (objects, 7)."""
        state = np.asarray(o, dtype=float).reshape(len(self.objects), 13)
        poses = state[:, :7].copy()
        poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
        return poses

    def _configuration(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = state.shape[0]
        q, v = np.empty((m, 7)), np.empty((m, 6))
        for c in range(m):
            quat = state[c, 3:7] / np.linalg.norm(state[c, 3:7])
            rotation = quaternion_to_matrix(quat)
            q[c, :3], q[c, 3:6], q[c, 6] = state[c, :3], quat[1:], quat[0]
            v[c, :3], v[c, 3:] = rotation.T @ state[c, 7:10], rotation.T @ state[c, 10:13]
        return q.reshape(-1), v.reshape(-1)

    def _joint_rotation(self, row: np.ndarray) -> np.ndarray:
        return quaternion_to_matrix(row[3:7])

    def _rates(self, state: np.ndarray, accelerations: np.ndarray) -> np.ndarray:
        rates = np.empty_like(state)
        a = accelerations.reshape(-1, 6)
        for c in range(state.shape[0]):
            quat = state[c, 3:7] / np.linalg.norm(state[c, 3:7])
            rotation = quaternion_to_matrix(quat)
            velocity, omega = state[c, 7:10], state[c, 10:13]
            omega_b = rotation.T @ omega
            w, axis = quat[0], quat[1:]
            rates[c, :3] = velocity
            rates[c, 3] = -0.5 * float(omega @ axis)
            rates[c, 4:7] = 0.5 * (w * omega + cross(omega, axis))
            rates[c, 7:10] = rotation @ (a[c, :3] + cross(omega_b, rotation.T @ velocity))
            rates[c, 10:13] = rotation @ a[c, 3:]
        return rates


def free_objects(
    objects: Sequence[RigidObject],
    fixed: Sequence[Primitive],
    gravity: Sequence[float],
    *,
    planar: bool,
) -> FreeObjects:
    """The objects' model for a planar world (:class:`PlanarObjects`) or a spatial one
    (:class:`SpatialObjects`)."""
    kind = PlanarObjects if planar else SpatialObjects
    return kind(objects, fixed, gravity)
