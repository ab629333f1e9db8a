"""Physical parameters of an arm of spatial constant-curvature segments, and its coordinates.

A spatial segment bends in any direction: its coordinates are its bending vector
b = (bx, by) [rad] and, when it elongates, its elongation e [-] (arc length L (1 + e)).
θ = |b| is the bending angle; the segment bends towards (cos φ, sin φ, 0), φ = atan2(by, bx),
in its base frame, whose +z is the backbone's tangent. The arm's q stacks the segments'
coordinates, base to tip: (bx1, by1[, e1], bx2, by2[, e2], ...). The world frame is the
first segment's base frame; gravity is given in it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector, non_negative, positive
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.arm import STANDARD_GRAVITY

__all__ = ["MAX_BENDING", "SpatialArm", "SpatialSegment"]

MAX_BENDING = 2.0 * math.pi
"""Every segment's bending angle θ = |b| must stay below this [rad].

At θ = 2π the arc closes into a circle (its chord has zero length) and the Y-Z-X joint
angles of the rigid chain (:mod:`softmpc.model.spatial.chain`) are singular; below it they
are smooth. States at or beyond it are refused.
"""


@dataclass(frozen=True)
class SpatialSegment:
    """One constant-curvature segment that bends in any direction and may elongate.

    Attributes:
        length: rest arc length L [m].
        mass: mass, lumped at the chord midpoint [kg].
        stiffness: bending stiffness K_b for bx (and for by unless ``stiffness_y`` is
            given): the elastic torque is K_b b [N·m/rad].
        damping: bending damping D_b for ḃx (and ḃy unless ``damping_y`` is given)
            [N·m·s/rad].
        stiffness_y: bending stiffness for by, for a section that is stiffer one way
            [N·m/rad]; None: ``stiffness``.
        damping_y: bending damping for ḃy [N·m·s/rad]; None: ``damping``.
        elongation: whether the segment has the elongation coordinate e (length L (1 + e)).
        axial_stiffness: K_e of the elastic force K_e e conjugate to e [N·m] (only with
            ``elongation``).
        axial_damping: D_e of the damping force D_e ė [N·m·s] (only with ``elongation``).
        inertia: rotational inertia about the two axes across the chord, at the chord
            midpoint [kg·m²] (the planar model's inertia about its bending axis).
        axial_inertia: rotational inertia about the chord, at its midpoint [kg·m²].
        radius: outer radius, for visual geometry only [m].
    """

    length: float
    mass: float
    stiffness: float
    damping: float
    stiffness_y: float | None = None
    damping_y: float | None = None
    elongation: bool = False
    axial_stiffness: float = 0.0
    axial_damping: float = 0.0
    inertia: float = 0.0
    axial_inertia: float = 0.0
    radius: float = 0.008

    def __post_init__(self) -> None:
        def check(name: str, rule: Callable[[object, str, str], float], unit: str) -> None:
            object.__setattr__(self, name, rule(getattr(self, name), f"segment {name}", unit))

        check("length", positive, "m")
        check("mass", positive, "kg")
        check("stiffness", non_negative, "N·m/rad")
        check("damping", non_negative, "N·m·s/rad")
        for name, unit in (("stiffness_y", "N·m/rad"), ("damping_y", "N·m·s/rad")):
            if getattr(self, name) is not None:
                check(name, non_negative, unit)
        if not isinstance(self.elongation, bool):
            raise SoftMPCTypeError(
                f"segment elongation must be True or False, got {self.elongation!r}"
            )
        check("axial_stiffness", non_negative, "N·m")
        check("axial_damping", non_negative, "N·m·s")
        if not self.elongation and (self.axial_stiffness or self.axial_damping):
            raise InvalidParameterError(
                "segment axial_stiffness and axial_damping act on the elongation e, which a "
                "segment has only with elongation=True; got axial_stiffness="
                f"{self.axial_stiffness}, axial_damping={self.axial_damping} without it"
            )
        check("inertia", non_negative, "kg·m²")
        check("axial_inertia", non_negative, "kg·m²")
        check("radius", positive, "m")

    @property
    def n_coordinates(self) -> int:
        """Coordinates of the segment: 2 (bx, by), or 3 (bx, by, e) with elongation."""
        return 3 if self.elongation else 2

    @property
    def coordinate_stiffness(self) -> tuple[float, ...]:
        """The diagonal of K on the segment's coordinates: K_bx, K_by[, K_e]."""
        ky = self.stiffness if self.stiffness_y is None else self.stiffness_y
        return (self.stiffness, ky, self.axial_stiffness)[: self.n_coordinates]

    @property
    def coordinate_damping(self) -> tuple[float, ...]:
        """The diagonal of D on the segment's coordinates: D_bx, D_by[, D_e]."""
        dy = self.damping if self.damping_y is None else self.damping_y
        return (self.damping, dy, self.axial_damping)[: self.n_coordinates]


@dataclass(frozen=True)
class SpatialArm:
    """An arm of spatial constant-curvature segments; segment 1's base frame is the world.

    Attributes:
        segments: the segments from base to tip (at least one).
        gravity: gravity in the world frame [m/s²]; the straight arm points along +z, so
            the default (0, 0, −9.81) stands it upright.
    """

    segments: tuple[SpatialSegment, ...]
    gravity: tuple[float, float, float] = field(default=(0.0, 0.0, -STANDARD_GRAVITY))

    def __post_init__(self) -> None:
        segs = self.segments
        if isinstance(segs, SpatialSegment) or not isinstance(segs, Sequence):
            raise SoftMPCTypeError(
                f"segments must be a sequence of SpatialSegment, got {type(segs).__name__}"
            )
        segs = tuple(segs)
        if len(segs) < 1:
            raise InvalidParameterError("segments must hold at least one SpatialSegment, got 0")
        for i, seg in enumerate(segs):
            if not isinstance(seg, SpatialSegment):
                raise SoftMPCTypeError(
                    f"segments[{i}] must be a SpatialSegment, got {type(seg).__name__}"
                )
        object.__setattr__(self, "segments", segs)
        g = as_vector(self.gravity, "gravity", 3)
        object.__setattr__(self, "gravity", (float(g[0]), float(g[1]), float(g[2])))

    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return len(self.segments)

    @property
    def n_coordinates(self) -> int:
        """Dimension of q: 2 per segment, 3 for a segment that elongates."""
        return sum(s.n_coordinates for s in self.segments)

    @property
    def lengths(self) -> np.ndarray:
        """Rest arc lengths, shape (n_segments,), [m]."""
        return np.array([s.length for s in self.segments])

    @property
    def masses(self) -> np.ndarray:
        """Masses, shape (n_segments,), [kg]."""
        return np.array([s.mass for s in self.segments])

    @property
    def total_length(self) -> float:
        """Sum of the rest lengths [m]."""
        return float(self.lengths.sum())

    @property
    def stiffness(self) -> np.ndarray:
        """The diagonal of K, shape (n_coordinates,), [N·m/rad] on b, [N·m] on e."""
        return np.array([k for s in self.segments for k in s.coordinate_stiffness])

    @property
    def damping(self) -> np.ndarray:
        """The diagonal of D, shape (n_coordinates,), [N·m·s/rad] on ḃ, [N·m·s] on ė."""
        return np.array([d for s in self.segments for d in s.coordinate_damping])

    @property
    def coordinate_columns(self) -> np.ndarray:
        """Where each segment's (bx, by, e) sit in q, shape (n_segments, 3), −1 for no e."""
        return self._columns.copy()

    @cached_property
    def _columns(self) -> np.ndarray:
        columns = np.full((self.n_segments, 3), -1, dtype=int)
        start = 0
        for i, seg in enumerate(self.segments):
            columns[i, : seg.n_coordinates] = np.arange(start, start + seg.n_coordinates)
            start += seg.n_coordinates
        return columns

    def check_configuration(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        """q checked: a finite vector of the arm's size within the valid range.

        Args:
            q: the arm's coordinates, shape (n_coordinates,), [rad] on b, [-] on e.
            name: the quantity's name in error messages.

        Returns:
            q as a new float array, shape (n_coordinates,).

        Raises:
            ShapeError, NonFiniteError, SoftMPCTypeError: q is not a finite vector of
                the arm's size.
            InvalidParameterError: a bending angle |b| >= 2π (:data:`MAX_BENDING`) or an
                elongation e <= −1 (a length that is not positive).
        """
        qv = as_vector(q, name, self.n_coordinates)
        rows = spread(qv, self._columns)
        theta = np.hypot(rows[:, 0], rows[:, 1])
        for i in np.flatnonzero(theta >= MAX_BENDING):
            raise InvalidParameterError(
                f"bending angle |b| of segment {i + 1} must be < 2π = {MAX_BENDING:.6f} [rad], "
                f"got {theta[i]:.6g} (b = {rows[i, :2].tolist()}, in {name} = {qv.tolist()})"
            )
        for i in np.flatnonzero(rows[:, 2] <= -1.0):
            raise InvalidParameterError(
                f"elongation e of segment {i + 1} must be > −1 (length L (1 + e) > 0), got "
                f"{rows[i, 2]:.6g} (in {name} = {qv.tolist()})"
            )
        return qv

    def segment_coordinates(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        """q checked (:meth:`check_configuration`) and laid out per segment as rows
        (bx, by, e), e = 0 where a segment has none.

        Returns:
            Shape (n_segments, 3).
        """
        return spread(self.check_configuration(q, name), self._columns)


def spread(values: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """A vector over q laid out as rows (bx, by, e) per segment, 0 where a column is −1.

    Args:
        values: shape (n_coordinates,) (q, q̇, ...).
        columns: :attr:`SpatialArm.coordinate_columns`.

    Returns:
        Shape (n_segments, 3).
    """
    padded = np.append(values, 0.0)  # column −1 reads the appended 0
    result: np.ndarray = padded[columns]
    return result
