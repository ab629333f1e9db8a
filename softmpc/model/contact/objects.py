"""Free rigid objects in a planar arm's plant: their Pinocchio model and their state.

In a planar world each :class:`~softmpc.model.contact.shapes.RigidObject` has three degrees
of freedom, o = (x, y, θ): its centre in the x-y plane (its z fixed) and its turn about z
from its initial rotation, R(θ) = R_z(θ) R_0. Its rigid model is a Pinocchio chain of a
prismatic joint along x, one along y and a revolute joint about z carrying the body (its
mass, and its inertia about the centre, R_0 I R_0ᵀ), under the arm's gravity, so that

    M_o ö = τ_g + Σ J_o(x_c)ᵀ f_c                                              (O1)

is Pinocchio's articulated-body algorithm (``pinocchio.aba``) with the contact forces f_c
at the points x_c given as external forces of the revolute joint (in its frame). The
forces come from the object's contacts with the fixed primitives (those of
:class:`~softmpc.model.contact.free_body.FreeBodies`, whose own Newton–Euler form (F1) is
the reference these accelerations are tested against) and from the arm: the reaction −f of
each arm–object pair at its contact point (eq. (C4) gives the arm +f).

The objects' state in the plant is o and its rate, 6 entries per object, in the order of
:class:`FreeBodies`' planar state: (x, y, θ, ẋ, ẏ, θ̇).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from softmpc.errors import InvalidParameterError
from softmpc.model.contact.free_body import FreeBodies
from softmpc.model.contact.geometry import Placement, cross
from softmpc.model.contact.shapes import Primitive, RigidObject

__all__ = ["PlanarObjects"]


class PlanarObjects:
    """Free objects in a planar world: their Pinocchio model, state and contacts.

    Args:
        objects: the free objects (at least one).
        fixed: the fixed primitives they may touch (their contact law applies there).
        gravity: the world's gravity [m/s²], shape (3,), in the x-y plane.

    Attributes:
        objects: the objects, in order.
        size: the length of their state, 6 per object.
        model: their Pinocchio model (three joints per object: x, y, θ).

    Raises:
        InvalidParameterError: as :class:`FreeBodies` (gravity out of the plane, an object
            out of the plane or starting inside a fixed shape, a pair not modelled).
    """

    def __init__(
        self,
        objects: Sequence[RigidObject],
        fixed: Sequence[Primitive],
        gravity: Sequence[float],
    ) -> None:
        self.objects = tuple(objects)
        if not self.objects:
            raise InvalidParameterError("PlanarObjects needs at least one object")
        self.world = FreeBodies(self.objects, fixed, gravity=gravity, planar=True)
        self.size = self.world.size
        self.model = self._rigid_model()
        self._data = self.model.createData()
        self._tau = np.zeros(self.model.nv)
        self._joints = [3 * c + 3 for c in range(len(self.objects))]  # each revolute joint

    def _rigid_model(self) -> pin.Model:
        model = pin.Model()
        model.gravity = pin.Motion(np.asarray(self.world.gravity, dtype=float), np.zeros(3))
        for c, obj in enumerate(self.objects):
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
        return model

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
        """(x [m], y [m], θ [rad]) of each object at state o, shape (objects, 3)."""
        return np.asarray(o, dtype=float).reshape(len(self.objects), 6)[:, :3].copy()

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
        m = len(self.objects)
        state = np.asarray(o, dtype=float).reshape(m, 6)
        q, v = state[:, :3].reshape(-1), state[:, 3:].reshape(-1)
        external = [pin.Force.Zero() for _ in range(self.model.njoints)]
        for c in range(m):
            mine = bodies == c
            if not mine.any():
                continue
            position = np.array([state[c, 0], state[c, 1], self.objects[c].position[2]])
            turn = _rotation_z(state[c, 2])
            total = forces[mine].sum(axis=0)
            moment = cross(points[mine] - position, forces[mine]).sum(axis=0)
            external[self._joints[c]] = pin.Force(turn.T @ total, turn.T @ moment)
        accelerations = pin.aba(self.model, self._data, q, v, self._tau, external)
        rates = np.empty((m, 6))
        rates[:, :3] = state[:, 3:]
        rates[:, 3:] = np.asarray(accelerations).reshape(m, 3)
        return rates.reshape(-1)


def _rotation_z(angle: float) -> np.ndarray:
    cos, sin = np.cos(angle), np.sin(angle)
    return np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
