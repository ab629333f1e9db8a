"""Free rigid objects among fixed primitives: Newton–Euler with the contact law.

The reference dynamics of free objects alone (no arm): each object's centre x moves with
m ẍ = m g + Σ f, and its rotation R with the world-frame angular velocity ω,

    Ṙ = [ω]× R,    I_w ω̇ = Σ (x_c − x) × f − ω × I_w ω,    I_w = R I Rᵀ         (F1)

the sums over its contacts with the fixed primitives, whose forces are those of
:mod:`softmpc.model.contact.force` with the primitive's parameters. The rotation is a unit
quaternion (w, x, y, z), renormalised wherever it is used. In a planar world an object
keeps its z and turns about z only, R = R_z(θ) R_0: the state is (x, y, θ) and their rates,
I_w ω̇ becomes I_zz θ̈ = τ_z (the out-of-plane forces and torques are the plane's
reactions), 3 degrees of freedom.

Which pairs touch (docs/contact.md): a sphere touches any primitive; a box or a cylinder
touches planes. :func:`simulate_free_bodies` integrates with :func:`scipy.integrate.solve_ivp`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

from softmpc._validation import as_vector, positive
from softmpc.errors import InvalidParameterError, SimulationDiverged, SoftMPCTypeError
from softmpc.model.contact.force import contact_forces, contact_potential
from softmpc.model.contact.geometry import (
    Placement,
    cross,
    fixed,
    plane_contact_points,
    signed_distance,
)
from softmpc.model.contact.shapes import (
    Box,
    Cylinder,
    Plane,
    Primitive,
    RigidObject,
    Sphere,
)

__all__ = [
    "START_TOLERANCE",
    "FreeBodies",
    "FreeBodyTrajectory",
    "ObjectContacts",
    "matrix_to_quaternion",
    "quaternion_to_matrix",
    "simulate_free_bodies",
]

START_TOLERANCE = 1e-6
"""How far [m] an object may overlap a fixed shape at the start (more is refused)."""


def quaternion_to_matrix(quat: np.ndarray) -> np.ndarray:
    """The rotation matrix of a quaternion (w, x, y, z), normalised first."""
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method:
    divide by the largest of 4w², 4x², 4y², 4z²)."""
    trace = float(np.trace(R))
    if trace > 0.0:
        S = 2.0 * np.sqrt(1.0 + trace)
        quat = np.array(
            [0.25 * S, (R[2, 1] - R[1, 2]) / S, (R[0, 2] - R[2, 0]) / S, (R[1, 0] - R[0, 1]) / S]
        )
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        S = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        quat = np.array(
            [(R[2, 1] - R[1, 2]) / S, 0.25 * S, (R[0, 1] + R[1, 0]) / S, (R[0, 2] + R[2, 0]) / S]
        )
    elif R[1, 1] > R[2, 2]:
        S = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        quat = np.array(
            [(R[0, 2] - R[2, 0]) / S, (R[0, 1] + R[1, 0]) / S, 0.25 * S, (R[1, 2] + R[2, 1]) / S]
        )
    else:
        S = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        quat = np.array(
            [(R[1, 0] - R[0, 1]) / S, (R[0, 2] + R[2, 0]) / S, (R[1, 2] + R[2, 1]) / S, 0.25 * S]
        )
    return quat if quat[0] >= 0.0 else -quat


class ObjectContacts(NamedTuple):
    """The contacts of the free objects at one state, one row per touching point."""

    body: np.ndarray
    """The object of each contact (its index in ``objects``), shape (k,)."""
    primitive: np.ndarray
    """The fixed primitive it touches (its index in ``environment``), shape (k,)."""
    point: np.ndarray
    """Contact point, shape (k, 3), [m]."""
    normal: np.ndarray
    """Unit normal from the primitive towards the object, shape (k, 3)."""
    gap: np.ndarray
    """g [m], negative (only touching points are listed), shape (k,)."""
    force: np.ndarray
    """Force on the object, shape (k, 3), [N]."""


class FreeBodies:
    """Free rigid objects among fixed primitives, with their state vector and energy.

    Args:
        objects: the free objects.
        environment: the fixed primitives (their contact parameters apply).
        gravity: the gravity vector [m/s²], shape (3,).
        planar: objects move in x-y and turn about z only (3 degrees of freedom each).

    Raises:
        SoftMPCTypeError: an object or primitive of the wrong type.
        InvalidParameterError: a pair whose contact is not modelled (a box or cylinder and a
            fixed shape other than a plane), an object overlapping a fixed shape at the start
            by more than :data:`START_TOLERANCE`, or in a planar world gravity or an initial
            velocity out of the x-y plane.
    """

    def __init__(
        self,
        objects: Sequence[RigidObject],
        environment: Sequence[Primitive],
        *,
        gravity: npt.ArrayLike = (0.0, -9.81, 0.0),
        planar: bool = False,
    ) -> None:
        self.objects = tuple(objects)
        self.environment = tuple(environment)
        for i, obj in enumerate(self.objects):
            if not isinstance(obj, RigidObject):
                raise SoftMPCTypeError(
                    f"objects[{i}] must be a RigidObject, got {type(obj).__name__}"
                )
        for j, item in enumerate(self.environment):
            if not isinstance(item, (Plane, Sphere, Cylinder, Box)):
                raise SoftMPCTypeError(
                    f"environment[{j}] must be a Plane, Sphere, Cylinder or Box, got "
                    f"{type(item).__name__}"
                )
            for i, obj in enumerate(self.objects):
                if not isinstance(obj.shape, Sphere) and not isinstance(item, Plane):
                    raise InvalidParameterError(
                        f"objects[{i}] ({type(obj.shape).__name__}) against environment[{j}] "
                        f"({type(item).__name__}): a box or cylinder object's contacts are "
                        "modelled with planes only (a sphere object touches any primitive)"
                    )
        self.gravity = as_vector(gravity, "gravity", 3)
        self.planar = bool(planar)
        self._fixed = tuple(fixed(item) for item in self.environment)
        self._law = [np.array(item.contact_parameters) for item in self.environment]
        self._inertia = [obj.inertia_matrix for obj in self.objects]
        self._rotation0 = [obj.rotation for obj in self.objects]
        self.dof = 3 if self.planar else 6
        if self.planar:
            self._check_planar()
        self.check_state(self.initial_state())

    def check_state(self, x: np.ndarray) -> None:
        """Refuse a start state x with an object inside a fixed shape.

        Raises:
            InvalidParameterError: an object overlaps a fixed shape by more than
                :data:`START_TOLERANCE` (the message names both and the depth).
        """
        for c in range(len(self.objects)):
            for j, gaps in self._overlaps(x, c):
                if gaps.min() < -START_TOLERANCE:
                    raise InvalidParameterError(
                        f"objects[{c}] starts inside environment[{j}] "
                        f"({type(self.environment[j]).__name__}): it overlaps it by "
                        f"{-gaps.min():.6g} m (at most {START_TOLERANCE:g} m is allowed)"
                    )

    def _check_planar(self) -> None:
        if self.gravity[2] != 0.0:
            raise InvalidParameterError(
                f"gravity must lie in the x-y plane in a planar world, got {self.gravity.tolist()}"
            )
        for i, obj in enumerate(self.objects):
            if obj.velocity[2] != 0.0 or obj.angular_velocity[0] or obj.angular_velocity[1]:
                raise InvalidParameterError(
                    f"objects[{i}] must move in the x-y plane in a planar world (velocity z = 0, "
                    f"angular velocity along z), got velocity {list(obj.velocity)} and angular "
                    f"velocity {list(obj.angular_velocity)}"
                )

    @property
    def size(self) -> int:
        """Length of the state vector: 6 per object planar, 13 spatial."""
        return len(self.objects) * (6 if self.planar else 13)

    def initial_state(self) -> np.ndarray:
        """The objects' state at their initial pose and velocities."""
        parts: list[np.ndarray] = []
        for obj in self.objects:
            if self.planar:
                x, v = obj.position, obj.velocity
                parts.append(np.array([x[0], x[1], 0.0, v[0], v[1], obj.angular_velocity[2]]))
            else:
                quat = matrix_to_quaternion(obj.rotation)
                parts.append(
                    np.concatenate((obj.position, quat, obj.velocity, obj.angular_velocity))
                )
        return np.concatenate(parts) if parts else np.zeros(0)

    def pose(self, x: np.ndarray, c: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3), velocity (3,), angular velocity (3,)) of object c."""
        obj = self.objects[c]
        if self.planar:
            s = x[6 * c : 6 * c + 6]
            position = np.array([s[0], s[1], obj.position[2]])
            cos, sin = np.cos(s[2]), np.sin(s[2])
            turn = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
            rotation = turn @ self._rotation0[c]
            return position, rotation, np.array([s[3], s[4], 0.0]), np.array([0.0, 0.0, s[5]])
        s = x[13 * c : 13 * c + 13]
        return s[:3], quaternion_to_matrix(s[3:7]), s[7:10], s[10:13]

    def _points(
        self, shape: Primitive, position: np.ndarray, rotation: np.ndarray, where: Placement
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Candidate contact points of an object against one primitive: (x, g, n)."""
        if isinstance(shape, Sphere):
            distance, normal = signed_distance(where, position[None, :])
            gap = distance - shape.radius
            point = position[None, :] - (shape.radius + 0.5 * gap)[:, None] * normal
            return point, gap, normal
        points, gap = plane_contact_points(shape, position, rotation, where)
        normal = np.broadcast_to(where.rotation[:, 2], points.shape)
        return points - 0.5 * gap[:, None] * normal, gap, normal

    def _overlaps(self, x: np.ndarray, c: int) -> list[tuple[int, np.ndarray]]:
        position, rotation, _, _ = self.pose(x, c)
        return [
            (j, self._points(self.objects[c].shape, position, rotation, where)[1])
            for j, where in enumerate(self._fixed)
        ]

    def contacts(self, x: np.ndarray) -> ObjectContacts:
        """Every touching point at state x, with its force."""
        rows: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        for c, obj in enumerate(self.objects):
            position, rotation, velocity, omega = self.pose(x, c)
            bound = obj.shape.bounding_radius
            for j, where in enumerate(self._fixed):
                if signed_distance(where, position[None, :])[0][0] > bound:
                    continue  # the broad phase: the bounding sphere is clear
                point, gap, normal = self._points(obj.shape, position, rotation, where)
                touching = gap < 0.0
                if not np.any(touching):
                    continue
                point, gap, normal = point[touching], gap[touching], normal[touching]
                v = velocity + cross(omega, point - position)
                law = np.broadcast_to(self._law[j], (gap.shape[0], 4))
                force = contact_forces(gap, normal, v, *law.T)
                rows.append((c, j, point, normal, gap, force))
        if not rows:
            empty = np.zeros((0, 3))
            return ObjectContacts(
                np.zeros(0, int), np.zeros(0, int), empty, empty, np.zeros(0), empty
            )
        return ObjectContacts(
            np.concatenate([np.full(r[4].shape[0], r[0]) for r in rows]),
            np.concatenate([np.full(r[4].shape[0], r[1]) for r in rows]),
            *(np.concatenate([r[i] for r in rows]) for i in (2, 3, 4, 5)),
        )

    def derivative(self, t: float, x: np.ndarray) -> np.ndarray:
        """ẋ of eq. (F1) at state x (t is unused: the environment is fixed)."""
        contacts = self.contacts(x)
        dx = np.empty_like(x)
        for c, obj in enumerate(self.objects):
            position, rotation, velocity, omega = self.pose(x, c)
            mine = contacts.body == c
            force = obj.mass * self.gravity + contacts.force[mine].sum(axis=0)
            torque = cross(contacts.point[mine] - position, contacts.force[mine]).sum(axis=0)
            inertia = rotation @ self._inertia[c] @ rotation.T
            if self.planar:
                dx[6 * c : 6 * c + 6] = (
                    velocity[0],
                    velocity[1],
                    omega[2],
                    force[0] / obj.mass,
                    force[1] / obj.mass,
                    torque[2] / inertia[2, 2],
                )
                continue
            quat = x[13 * c + 3 : 13 * c + 7]
            quat = quat / np.linalg.norm(quat)
            w, v = quat[0], quat[1:]
            dquat = 0.5 * np.concatenate(([-omega @ v], w * omega + cross(omega, v)))
            domega = np.linalg.solve(inertia, torque - cross(omega, inertia @ omega))
            dx[13 * c : 13 * c + 13] = np.concatenate((velocity, dquat, force / obj.mass, domega))
        return dx

    def energy(self, x: np.ndarray) -> dict[str, float]:
        """Kinetic, gravity (−m g·x) and contact (eq. (C3)) energy [J], and their total."""
        kinetic = gravity = 0.0
        for c, obj in enumerate(self.objects):
            position, rotation, velocity, omega = self.pose(x, c)
            inertia = rotation @ self._inertia[c] @ rotation.T
            kinetic += 0.5 * obj.mass * float(velocity @ velocity) + 0.5 * float(
                omega @ inertia @ omega
            )
            gravity -= obj.mass * float(self.gravity @ position)
        contacts = self.contacts(x)
        stiffness = np.array([self._law[j][0] for j in contacts.primitive])
        elastic = float(contact_potential(contacts.gap, stiffness).sum()) if stiffness.size else 0.0
        return {
            "kinetic": kinetic,
            "gravity": gravity,
            "contact": elastic,
            "total": kinetic + gravity + elastic,
        }


class FreeBodyTrajectory(NamedTuple):
    """A run of :func:`simulate_free_bodies`, sampled at the times t."""

    t: np.ndarray
    """Sample times, shape (N,), [s]."""
    state: np.ndarray
    """The state at each sample, shape (N, size)."""
    position: np.ndarray
    """Each object's centre, shape (N, objects, 3), [m]."""
    rotation: np.ndarray
    """Each object's rotation, shape (N, objects, 3, 3)."""
    velocity: np.ndarray
    """Each object's centre velocity, shape (N, objects, 3), [m/s]."""
    energy: np.ndarray
    """Total energy of :meth:`FreeBodies.energy`, shape (N,), [J]."""


def simulate_free_bodies(
    world: FreeBodies,
    t_final: float,
    *,
    sample_dt: float = 1e-3,
    method: str = "LSODA",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_step: float = 5e-4,
) -> FreeBodyTrajectory:
    """Integrate free objects from their initial state with :func:`scipy.integrate.solve_ivp`.

    Args:
        world: the objects and primitives.
        t_final: the end time [s], > 0.
        sample_dt: the spacing of the returned samples [s], > 0.
        method: the solve_ivp method (LSODA switches to a stiff method where the contacts'
            friction makes the motion stiff).
        rtol: its relative tolerance.
        atol: its absolute tolerance.
        max_step: its largest step [s] (free flight alone would step past an impact).

    Raises:
        InvalidParameterError: a non-positive time.
        SimulationDiverged: the integrator failed (its message is kept).
    """
    t_end = positive(t_final, "t_final", "s")
    dt = positive(sample_dt, "sample_dt", "s")
    times = np.arange(0.0, t_end + 0.5 * dt, dt)
    times = times[times <= t_end]
    solution = solve_ivp(
        world.derivative,
        (0.0, t_end),
        world.initial_state(),
        method=method,
        t_eval=times,
        rtol=rtol,
        atol=atol,
        max_step=positive(max_step, "max_step", "s"),
    )
    if not solution.success:
        raise SimulationDiverged(f"free-body integration failed: {solution.message}")
    states = solution.y.T
    count = len(world.objects)
    poses = [[world.pose(x, c) for c in range(count)] for x in states]
    position = np.array([[p[0] for p in row] for row in poses]).reshape(len(times), count, 3)
    rotation = np.array([[p[1] for p in row] for row in poses]).reshape(len(times), count, 3, 3)
    velocity = np.array([[p[2] for p in row] for row in poses]).reshape(len(times), count, 3)
    energy = np.array([world.energy(x)["total"] for x in states])
    return FreeBodyTrajectory(solution.t, states, position, rotation, velocity, energy)
