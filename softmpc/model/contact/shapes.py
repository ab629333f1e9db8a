"""The environment: fixed primitives (Plane, Sphere, Cylinder, Box) and free rigid objects.

Every primitive is fixed in the world and carries the parameters of the contact law of
docs/contact.md (eqs. (C1)-(C3)): ``stiffness`` k and ``damping`` d of the Hunt–Crossley
normal force, ``friction`` μ and ``slip_velocity`` v_s of the regularised Coulomb friction.
A :class:`RigidObject` is a free body whose shape is a Sphere, a Box or a finite Cylinder;
its body frame sits at the shape's centre (its centre of mass: uniform density) with the
shape's axes.

Points, centres, normals and axes are 3-vectors [m]; a 2-vector (x, y) means (x, y, 0),
in the planar arm's plane. Each shape has a placement (position x, rotation R whose
columns are its axes in the world) and a canonical form in its own frame, which
:mod:`softmpc.model.contact.geometry` measures: a plane through the origin with normal +z,
a sphere at the origin, a cylinder along z, an axis-aligned box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from functools import cached_property

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_matrix, as_real, as_vector, non_negative, positive
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError

__all__ = [
    "DEFAULT_DAMPING",
    "DEFAULT_FRICTION",
    "DEFAULT_SLIP_VELOCITY",
    "DEFAULT_STIFFNESS",
    "Box",
    "Cylinder",
    "EnvironmentItem",
    "Plane",
    "Primitive",
    "RigidObject",
    "Sphere",
    "rotation_about",
    "shape_from_table",
    "shape_table",
]

DEFAULT_STIFFNESS = 1.0e5
"""k of eq. (C1) [N/m^1.5]: 1 N presses 0.46 mm, 0.01 N 0.022 mm (docs/contact.md)."""

DEFAULT_DAMPING = 5.0
"""d of eq. (C1) [s/m]: restitution e ≈ 1 − (2/3) d v (0.67 at 0.1 m/s, nearly plastic from
0.3 m/s); a resting contact's ringing decays in ~0.1 s (docs/contact.md)."""

DEFAULT_FRICTION = 0.5
"""μ of eq. (C2) [1]: silicone on a dry rigid surface is 0.5-1."""

DEFAULT_SLIP_VELOCITY = 1.0e-4
"""v_s of eq. (C2) [m/s]: sticking creeps at v_s·r/√(1−r²), r the tangential load over μ f_n."""

_ROTATION_TOLERANCE = 1e-9  # |RᵀR − I| and |det R − 1| a rotation matrix may have


def _in_space(value: npt.ArrayLike, name: str) -> np.ndarray:
    """A 3-vector; a 2-vector (x, y) is taken in the planar arm's plane, z = 0."""
    v = as_vector(value, name)
    if v.shape == (2,):
        return np.array([v[0], v[1], 0.0])
    if v.shape != (3,):
        raise ShapeError(f"{name} must have shape (3,) (or (2,) in the x-y plane), got {v.shape}")
    return v


def _vector3(value: npt.ArrayLike, name: str) -> tuple[float, float, float]:
    v = _in_space(value, name)
    return (float(v[0]), float(v[1]), float(v[2]))


def _unit3(value: npt.ArrayLike, name: str) -> tuple[float, float, float]:
    v = _in_space(value, name)
    norm = float(np.linalg.norm(v))
    if norm == 0.0:
        raise InvalidParameterError(f"{name} must be non-zero, got {v.tolist()}")
    u = v / norm
    return (float(u[0]), float(u[1]), float(u[2]))


def _rotation(value: npt.ArrayLike, name: str) -> tuple[tuple[float, ...], ...]:
    R = as_matrix(value, name, (3, 3))
    orthogonality = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if orthogonality > _ROTATION_TOLERANCE or abs(np.linalg.det(R) - 1.0) > _ROTATION_TOLERANCE:
        raise InvalidParameterError(
            f"{name} must be a rotation matrix (RᵀR = I, det R = +1, to 1e-9), got "
            f"{R.tolist()} (|RᵀR − I| = {orthogonality:.3g}, det R = {np.linalg.det(R):.12g})"
        )
    return tuple(tuple(float(x) for x in row) for row in R)


def rotation_about(axis: npt.ArrayLike, angle: float) -> np.ndarray:
    """The rotation by ``angle`` [rad] about ``axis`` (right hand; Rodrigues' formula).

    Args:
        axis: the axis, shape (3,), any non-zero length.
        angle: the angle [rad].

    Returns:
        Shape (3, 3).
    """
    a = np.array(_unit3(axis, "rotation axis"))
    theta = as_real(angle, "rotation angle")
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    result: np.ndarray = np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * K @ K
    return result


def _frame_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``axis`` (the shortest turn of z)."""
    z = np.array([0.0, 0.0, 1.0])
    cross = np.cross(z, axis)
    s, c = float(np.linalg.norm(cross)), float(axis @ z)
    if s < 1e-12:
        return np.eye(3) if c > 0.0 else np.diag([1.0, -1.0, -1.0])
    return rotation_about(cross, math.atan2(s, c))


@dataclass(frozen=True, kw_only=True)
class _ContactLaw:
    """The contact parameters every primitive carries (eqs. (C1)-(C2) of docs/contact.md).

    Attributes:
        friction: Coulomb coefficient μ [1], >= 0 (0: frictionless).
        stiffness: k of the normal force k δ^1.5 (1 + d δ̇) [N/m^1.5], > 0.
        damping: Hunt–Crossley damping d [s/m], >= 0.
        slip_velocity: regularisation velocity v_s of the friction [m/s], > 0.
    """

    friction: float = DEFAULT_FRICTION
    stiffness: float = DEFAULT_STIFFNESS
    damping: float = DEFAULT_DAMPING
    slip_velocity: float = DEFAULT_SLIP_VELOCITY

    def _check_contact_law(self) -> None:
        kind = type(self).__name__
        object.__setattr__(self, "friction", non_negative(self.friction, f"{kind} friction"))
        object.__setattr__(
            self, "stiffness", positive(self.stiffness, f"{kind} stiffness", "N/m^1.5")
        )
        object.__setattr__(self, "damping", non_negative(self.damping, f"{kind} damping", "s/m"))
        object.__setattr__(
            self, "slip_velocity", positive(self.slip_velocity, f"{kind} slip_velocity", "m/s")
        )

    @property
    def contact_parameters(self) -> tuple[float, float, float, float]:
        """(stiffness, damping, friction, slip_velocity), the arguments of the force law."""
        return (self.stiffness, self.damping, self.friction, self.slip_velocity)


@dataclass(frozen=True)
class Plane(_ContactLaw):
    """A fixed half-space: the solid is where n·(x − point) < 0.

    Attributes:
        point: a point of the boundary plane, shape (3,), [m].
        normal: the outward normal n (towards free space), shape (3,), any non-zero
            length (stored normalised).
        friction, stiffness, damping, slip_velocity: the contact law (:data:`DEFAULT_FRICTION`,
            ...).
    """

    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _vector3(self.point, "Plane point"))
        object.__setattr__(self, "normal", _unit3(self.normal, "Plane normal"))
        self._check_contact_law()

    @cached_property
    def position(self) -> np.ndarray:
        """The placement's origin, the plane's point, shape (3,), [m]."""
        return np.array(self.point)

    @cached_property
    def rotation(self) -> np.ndarray:
        """The placement's rotation: its third column is the normal, shape (3, 3)."""
        return _frame_with_z(np.array(self.normal))


@dataclass(frozen=True)
class Sphere(_ContactLaw):
    """A sphere, fixed (an obstacle) or the shape of a :class:`RigidObject`.

    Attributes:
        center: its centre, shape (3,), [m].
        radius: its radius [m], > 0.
        friction, stiffness, damping, slip_velocity: the contact law.
    """

    center: tuple[float, float, float]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "Sphere center"))
        object.__setattr__(self, "radius", positive(self.radius, "Sphere radius", "m"))
        self._check_contact_law()

    @cached_property
    def position(self) -> np.ndarray:
        """The centre, shape (3,), [m]."""
        return np.array(self.center)

    @cached_property
    def rotation(self) -> np.ndarray:
        """The identity (a sphere has no axes of its own), shape (3, 3)."""
        return np.eye(3)

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere about the centre holding the shape [m]."""
        return self.radius

    def unit_inertia(self) -> np.ndarray:
        """Inertia about the centre per unit mass, uniform solid, own frame [m²]."""
        result: np.ndarray = np.eye(3) * (0.4 * self.radius**2)
        return result


@dataclass(frozen=True)
class Cylinder(_ContactLaw):
    """A solid circular cylinder, infinite (``length=None``) or finite with flat ends.

    Attributes:
        center: a point of the axis (the middle of a finite one), shape (3,), [m].
        axis: the axis direction, shape (3,), any non-zero length (stored normalised).
        radius: its radius [m], > 0.
        length: its length along the axis [m], > 0, or None for an infinite cylinder
            (a fixed one only).
        friction, stiffness, damping, slip_velocity: the contact law.
    """

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    length: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "Cylinder center"))
        object.__setattr__(self, "axis", _unit3(self.axis, "Cylinder axis"))
        object.__setattr__(self, "radius", positive(self.radius, "Cylinder radius", "m"))
        if self.length is not None:
            object.__setattr__(self, "length", positive(self.length, "Cylinder length", "m"))
        self._check_contact_law()

    @cached_property
    def position(self) -> np.ndarray:
        """The centre, shape (3,), [m]."""
        return np.array(self.center)

    @cached_property
    def rotation(self) -> np.ndarray:
        """The placement's rotation: its third column is the axis, shape (3, 3)."""
        return _frame_with_z(np.array(self.axis))

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere about the centre holding the shape [m] (inf if
        infinite)."""
        if self.length is None:
            return math.inf
        return math.hypot(self.radius, 0.5 * self.length)

    def unit_inertia(self) -> np.ndarray:
        """Inertia about the centre per unit mass, uniform solid, own frame (axis z) [m²]."""
        if self.length is None:
            raise InvalidParameterError("an infinite Cylinder (length=None) has no inertia")
        r2, l2 = self.radius**2, self.length**2
        result: np.ndarray = np.diag([(3.0 * r2 + l2) / 12.0, (3.0 * r2 + l2) / 12.0, r2 / 2.0])
        return result


@dataclass(frozen=True)
class Box(_ContactLaw):
    """A solid rectangular box.

    Attributes:
        center: its centre, shape (3,), [m].
        half_extents: half its side lengths along its own axes, shape (3,), [m], each > 0.
        rotation: its axes in the world (the columns), shape (3, 3), a rotation matrix;
            None for the world's axes.
        friction, stiffness, damping, slip_velocity: the contact law.
    """

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector3(self.center, "Box center"))
        half = as_vector(self.half_extents, "Box half_extents", 3)
        if np.any(half <= 0.0):
            raise InvalidParameterError(
                f"Box half_extents must be > 0 [m] each, got {half.tolist()}"
            )
        object.__setattr__(self, "half_extents", (float(half[0]), float(half[1]), float(half[2])))
        rotation = np.eye(3) if self.rotation is None else self.rotation
        object.__setattr__(self, "rotation", _rotation(rotation, "Box rotation"))
        self._check_contact_law()

    @cached_property
    def position(self) -> np.ndarray:
        """The centre, shape (3,), [m]."""
        return np.array(self.center)

    @cached_property
    def axes(self) -> np.ndarray:
        """The rotation as an array (its columns the box's axes), shape (3, 3)."""
        return np.array(self.rotation)

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere about the centre holding the shape [m]."""
        return float(np.linalg.norm(self.half_extents))

    def unit_inertia(self) -> np.ndarray:
        """Inertia about the centre per unit mass, uniform solid, own frame [m²]."""
        a2, b2, c2 = (h * h for h in self.half_extents)
        result: np.ndarray = np.diag([b2 + c2, a2 + c2, a2 + b2]) / 3.0
        return result


Primitive = Plane | Sphere | Cylinder | Box
"""A fixed shape of the environment."""

ObjectShape = Sphere | Cylinder | Box


def placement(shape: Primitive) -> tuple[np.ndarray, np.ndarray]:
    """(x (3,) [m], R (3, 3)): where a shape's canonical form sits in the world."""
    if isinstance(shape, Box):
        return shape.position, shape.axes
    return shape.position, shape.rotation


@dataclass(frozen=True)
class RigidObject:
    """A free rigid body: a shape, a mass and an inertia, moving under gravity and contacts.

    The body frame sits at the shape's centre (its centre of mass) with the shape's axes;
    it has 6 degrees of freedom, or 3 in a planar world (x, y and the rotation about z).

    Attributes:
        shape: a :class:`Sphere`, :class:`Box` or finite :class:`Cylinder`; its contact
            parameters apply where the arm touches the object (where the object touches a
            fixed shape, the fixed shape's apply).
        mass: its mass [kg], > 0.
        inertia: its inertia about the centre in the body frame [kg·m²]: principal
            moments, shape (3,), or a symmetric positive-definite (3, 3) matrix; None for a
            uniform solid of the shape.
        pose: its initial placement: None for where the shape is (its centre and axes), a
            position (3,) [m] that moves the shape there with its axes, or a pair
            (position (3,) [m], rotation (3, 3)); a given pose replaces the shape's own centre.
        velocity: the initial velocity of its centre in the world, shape (3,), [m/s].
        angular_velocity: the initial angular velocity in the world, shape (3,), [rad/s].
    """

    shape: ObjectShape
    mass: float
    inertia: tuple[tuple[float, ...], ...] | None = None
    pose: object = None
    velocity: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))
    angular_velocity: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        if not isinstance(self.shape, (Sphere, Box, Cylinder)):
            raise SoftMPCTypeError(
                "RigidObject shape must be a Sphere, Box or Cylinder, got "
                f"{type(self.shape).__name__}"
            )
        if isinstance(self.shape, Cylinder) and self.shape.length is None:
            raise InvalidParameterError(
                "RigidObject shape: a Cylinder object must be finite, got length=None"
            )
        mass = positive(self.mass, "RigidObject mass", "kg")
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "inertia", self._inertia(mass))
        position, rotation = self._pose()
        object.__setattr__(self, "pose", (position, rotation))
        object.__setattr__(self, "velocity", _vector3(self.velocity, "RigidObject velocity"))
        omega = as_vector(self.angular_velocity, "RigidObject angular_velocity", 3)
        object.__setattr__(
            self, "angular_velocity", (float(omega[0]), float(omega[1]), float(omega[2]))
        )

    def _inertia(self, mass: float) -> tuple[tuple[float, ...], ...]:
        if self.inertia is None:
            matrix = mass * self.shape.unit_inertia()
        else:
            given = np.asarray(self.inertia, dtype=float) if _numeric(self.inertia) else None
            if given is not None and given.shape == (3,):
                matrix = np.diag(as_vector(given, "RigidObject inertia", 3))
            elif given is not None and given.shape == (3, 3):
                matrix = as_matrix(given, "RigidObject inertia", (3, 3))
            else:
                shape = None if given is None else given.shape
                raise ShapeError(
                    f"RigidObject inertia must have shape (3,) (principal moments) or (3, 3), "
                    f"got {shape if shape is not None else type(self.inertia).__name__}"
                )
            asymmetry = float(np.max(np.abs(matrix - matrix.T)))
            moments = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
            if asymmetry > 1e-12 * max(1.0, float(np.max(np.abs(matrix)))) or moments[0] <= 0:
                raise InvalidParameterError(
                    "RigidObject inertia must be symmetric positive definite [kg·m²], got "
                    f"{matrix.tolist()} (eigenvalues {moments.tolist()})"
                )
            a, b, c = sorted(moments.tolist())
            if c > a + b + 1e-12 * c:
                raise InvalidParameterError(
                    "RigidObject inertia's principal moments must satisfy the triangle "
                    f"inequality (no rigid body has them otherwise), got {[a, b, c]} [kg·m²]"
                )
        return tuple(tuple(float(x) for x in row) for row in matrix)

    def _pose(self) -> tuple[tuple[float, float, float], tuple[tuple[float, ...], ...]]:
        x0, R0 = placement(self.shape)
        pose = self.pose
        if pose is None:
            return _vector3(x0, "RigidObject pose"), _rotation(R0, "RigidObject pose rotation")
        if isinstance(pose, tuple) and len(pose) == 2 and np.ndim(pose[1]) == 2:
            return _vector3(pose[0], "RigidObject pose position"), _rotation(
                pose[1], "RigidObject pose rotation"
            )
        return _vector3(pose, "RigidObject pose"), _rotation(R0, "RigidObject pose rotation")  # type: ignore[arg-type]

    @property
    def position(self) -> np.ndarray:
        """The initial position of the centre in the world, shape (3,), [m]."""
        return np.array(self.pose[0])  # type: ignore[index]

    @property
    def rotation(self) -> np.ndarray:
        """The initial rotation of the body frame (columns: its axes in the world), (3, 3)."""
        return np.array(self.pose[1])  # type: ignore[index]

    @property
    def inertia_matrix(self) -> np.ndarray:
        """The inertia about the centre in the body frame, shape (3, 3), [kg·m²]."""
        return np.array(self.inertia)

    @property
    def start_shape(self) -> ObjectShape:
        """Its shape where it starts: moved to :attr:`position` and turned to
        :attr:`rotation` (a cylinder's axis along the rotation's third column), which the
        viewers draw and move with the object's poses."""
        x, R = self.position, self.rotation
        centre = (float(x[0]), float(x[1]), float(x[2]))
        if isinstance(self.shape, Box):
            axes = tuple(tuple(float(v) for v in row) for row in R)
            return replace(self.shape, center=centre, rotation=axes)
        if isinstance(self.shape, Cylinder):
            return replace(self.shape, center=centre, axis=(R[0, 2], R[1, 2], R[2, 2]))
        return replace(self.shape, center=centre)


def _numeric(value: object) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


EnvironmentItem = Plane | Sphere | Cylinder | Box | RigidObject
"""What ``environment=[...]`` holds: fixed primitives and free objects."""


SHAPE_TYPES: dict[str, type] = {"plane": Plane, "sphere": Sphere, "cylinder": Cylinder, "box": Box}
"""The fixed shapes by their type name in a table (a scene file's ``type``)."""


def shape_table(item: Primitive) -> dict[str, object]:
    """A fixed shape as a table of plain values: its ``type`` and every field (None ones
    left out), which :func:`shape_from_table` (and a scene file) read back to an equal shape.

    Raises:
        SoftMPCTypeError: not a Plane, Sphere, Cylinder or Box.
    """
    names = {cls: name for name, cls in SHAPE_TYPES.items()}
    if type(item) not in names:
        raise SoftMPCTypeError(
            f"shape must be a Plane, Sphere, Cylinder or Box, got {type(item).__name__}"
        )
    table: dict[str, object] = {"type": names[type(item)]}
    for entry in fields(item):
        value = getattr(item, entry.name)
        if value is not None:
            table[entry.name] = np.asarray(value, dtype=float).tolist()
    return table


def shape_from_table(table: dict[str, object]) -> Primitive:
    """The shape of a :func:`shape_table` table.

    Raises:
        InvalidParameterError: an unknown ``type``; the shape's own errors for its fields.
    """
    kind = table.get("type")
    if kind not in SHAPE_TYPES:
        raise InvalidParameterError(
            f"shape type must be one of {sorted(SHAPE_TYPES)}, got {kind!r}"
        )
    shape: Primitive = SHAPE_TYPES[str(kind)](**{k: v for k, v in table.items() if k != "type"})
    return shape
