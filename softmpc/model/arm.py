"""Physical parameters of a multi-segment soft bending arm (the paper's Table III).

A :class:`SoftArm` is the one source of truth for the arm: the URDF, the viewer geometry
and the dynamics are all derived from it. Everything is in SI units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from softmpc._validation import as_vector, non_negative, positive
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators.base import Actuator

__all__ = [
    "BRANCH_RANGES",
    "MAX_GRAVITY",
    "PAPER_ARM",
    "SEGMENT_RANGES",
    "STANDARD_GRAVITY",
    "Segment",
    "SoftArm",
]

STANDARD_GRAVITY = 9.81
"""Gravity used by the paper's reproduction [m/s²] (docs/paper-notes.md, item 10)."""

MAX_GRAVITY = 1000.0
"""The largest magnitude of gravity an arm may have [m/s²] (about 100 g): beyond, the plant's
forces overflow its linearisation long before any physical setting (mm/s² written as m/s²?)."""

SEGMENT_RANGES: dict[str, tuple[float, float]] = {
    "length": (1e-6, 100.0),
    "mass": (1e-9, 1e6),
    "stiffness": (0.0, 1e9),
    "damping": (0.0, 1e9),
    "inertia": (0.0, 1e6),
    "radius": (1e-6, 100.0),
}
"""The values a segment's fields may take, [low, high] in SI units (m, kg, N·m/rad,
N·m·s/rad, kg·m², m): outside them a value is far from any soft bending actuator (a value
in the wrong unit), and the plant's forces, its linearisation and its time constants
could overflow or be singular in double precision; within them they stay finite."""

BRANCH_RANGES: dict[str, tuple[float, float]] = {
    "stiffness": (1e-9, 1e9),
    "time_constant": (1e-6, 1e6),
}
"""The values a viscoelastic branch's fields may take (:attr:`Segment.viscoelastic`),
[low, high] in N·m/rad and s: a branch of zero stiffness is no branch (leave it out)."""


def _branches(value: object) -> tuple[tuple[float, float], ...]:
    """``value`` as a tuple of (stiffness [N·m/rad], time_constant [s]) pairs, each checked."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise SoftMPCTypeError(
            "segment viscoelastic must be a sequence of (stiffness, time_constant) pairs, got "
            f"{type(value).__name__}"
        )
    pairs = []
    for j, pair in enumerate(value):
        where = f"segment viscoelastic[{j}]"
        if isinstance(pair, (str, bytes)) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise SoftMPCTypeError(
                f"{where} must be a (stiffness [N·m/rad], time_constant [s]) pair, got {pair!r}"
            )
        checked = []
        for name, raw, unit in zip(
            ("stiffness", "time_constant"), pair, ("N·m/rad", "s"), strict=True
        ):
            x = positive(raw, f"{where} {name}", unit)
            low, high = BRANCH_RANGES[name]
            if not low <= x <= high:
                raise InvalidParameterError(
                    f"{where} {name} must be in [{low:g}, {high:g}] [{unit}], got {x!r}"
                )
            checked.append(x)
        pairs.append((checked[0], checked[1]))
    return tuple(pairs)


@dataclass(frozen=True)
class Segment:
    """One constant-curvature soft bending actuator.

    Every field lies within its range of :data:`SEGMENT_RANGES`.

    Attributes:
        length: arc length of the segment [m].
        mass: mass of the segment, lumped at the chord midpoint [kg].
        stiffness: bending stiffness K of eq. (2) [N·m/rad].
        damping: bending damping D of eq. (2) [N·m·s/rad].
        inertia: optional rotational inertia about z at the chord midpoint [kg·m²]
            (0 in the paper's point-mass model).
        radius: outer radius of the actuator, for visual geometry only [m]; it has no
            effect on the dynamics.
        viscoelastic: the Maxwell branches in parallel with the spring K, each a pair
            (stiffness k_j [N·m/rad], time_constant τ_j [s]): a spring k_j in series with
            a dashpot of k_j τ_j [N·m·s/rad] (docs/viscoelasticity.md, eqs. (V1)-(V3));
            one branch is the standard linear solid, several a Prony series. Empty (the
            default): the segment is the paper's spring and damper alone.
    """

    length: float
    mass: float
    stiffness: float
    damping: float
    inertia: float = 0.0
    radius: float = 0.008
    viscoelastic: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        checks = (
            ("length", positive, "m"),
            ("mass", positive, "kg"),
            ("stiffness", non_negative, "N·m/rad"),
            ("damping", non_negative, "N·m·s/rad"),
            ("inertia", non_negative, "kg·m²"),
            ("radius", positive, "m"),
        )
        for name, sign, unit in checks:
            value = sign(getattr(self, name), f"segment {name}", unit)
            low, high = SEGMENT_RANGES[name]
            if not low <= value <= high:
                raise InvalidParameterError(
                    f"segment {name} must be in [{low:g}, {high:g}] [{unit}] (a soft bending "
                    f"segment, in SI units), got {value!r}"
                )
            object.__setattr__(self, name, value)
        object.__setattr__(self, "viscoelastic", _branches(self.viscoelastic))


@dataclass(frozen=True)
class SoftArm:
    """A planar arm of constant-curvature segments, base at the origin pointing +y.

    Attributes:
        segments: the segments from base to tip (at least one).
        gravity: gravity vector in the world frame [m/s²], of magnitude at most
            :data:`MAX_GRAVITY`; the arm bends in the x-y plane.
        actuator: the arm's actuator (e.g. a pressure chamber per segment), sized for its
            segments; None for the paper's ideal torque input. ``Plant(dynamics)`` uses it.
    """

    segments: tuple[Segment, ...]
    gravity: tuple[float, float, float] = field(default=(0.0, -STANDARD_GRAVITY, 0.0))
    actuator: Actuator | None = None

    def __post_init__(self) -> None:
        segs = self.segments
        if isinstance(segs, Segment) or not isinstance(segs, Sequence):
            raise SoftMPCTypeError(
                f"segments must be a sequence of Segment, got {type(segs).__name__}"
            )
        segs = tuple(segs)
        if len(segs) < 1:
            raise InvalidParameterError("segments must hold at least one Segment, got 0")
        for i, seg in enumerate(segs):
            if not isinstance(seg, Segment):
                raise SoftMPCTypeError(f"segments[{i}] must be a Segment, got {type(seg).__name__}")
        object.__setattr__(self, "segments", segs)
        g = as_vector(self.gravity, "gravity", 3)
        # The largest entry first: the norm of a huge vector overflows.
        if float(np.abs(g).max()) > MAX_GRAVITY or float(np.linalg.norm(g)) > MAX_GRAVITY:
            raise InvalidParameterError(
                f"gravity must have a magnitude <= {MAX_GRAVITY:g} [m/s²], got {g.tolist()}"
            )
        object.__setattr__(self, "gravity", (float(g[0]), float(g[1]), float(g[2])))
        if self.actuator is not None:
            if not isinstance(self.actuator, Actuator):
                raise SoftMPCTypeError(
                    "actuator must implement the Actuator protocol or be None, got "
                    f"{type(self.actuator).__name__}"
                )
            object.__setattr__(self, "actuator", self.actuator.for_segments(len(segs)))

    @property
    def n_segments(self) -> int:
        """Number of segments n (the dimension of q)."""
        return len(self.segments)

    @property
    def lengths(self) -> np.ndarray:
        """Segment lengths, shape (n,), [m]."""
        return np.array([s.length for s in self.segments])

    @property
    def masses(self) -> np.ndarray:
        """Segment masses, shape (n,), [kg]."""
        return np.array([s.mass for s in self.segments])

    @property
    def stiffness(self) -> np.ndarray:
        """Diagonal of K, shape (n,), [N·m/rad]."""
        return np.array([s.stiffness for s in self.segments])

    @property
    def damping(self) -> np.ndarray:
        """Diagonal of D, shape (n,), [N·m·s/rad]."""
        return np.array([s.damping for s in self.segments])

    @property
    def is_viscoelastic(self) -> bool:
        """Whether any segment has a viscoelastic branch (:attr:`Segment.viscoelastic`)."""
        return any(s.viscoelastic for s in self.segments)

    @property
    def inertias(self) -> np.ndarray:
        """Rotational inertias at the chord midpoints, shape (n,), [kg·m²]."""
        return np.array([s.inertia for s in self.segments])

    @property
    def total_length(self) -> float:
        """Sum of the segment lengths [m]."""
        return float(self.lengths.sum())

    def scaled(self, *, mass: float = 1.0, stiffness: float = 1.0, damping: float = 1.0) -> SoftArm:
        """A copy with every segment's mass, stiffness and damping scaled (model mismatch).

        Args:
            mass: factor on every mass (and inertia).
            stiffness: factor on every stiffness (and every viscoelastic branch's).
            damping: factor on every damping.
        """
        factors = {"mass": mass, "stiffness": stiffness, "damping": damping}
        for name, value in factors.items():
            positive(value, f"{name} scale")
        segs = tuple(
            Segment(
                length=s.length,
                mass=s.mass * mass,
                stiffness=s.stiffness * stiffness,
                damping=s.damping * damping,
                inertia=s.inertia * mass,
                radius=s.radius,
                viscoelastic=tuple((k * stiffness, tau) for k, tau in s.viscoelastic),
            )
            for s in self.segments
        )
        return SoftArm(segments=segs, gravity=self.gravity, actuator=self.actuator)


PAPER_ARM = SoftArm(
    segments=(
        Segment(length=0.067, mass=0.020, stiffness=0.068, damping=0.0029),
        Segment(length=0.077, mass=0.0251, stiffness=0.070, damping=0.0029),
    ),
    gravity=(0.0, -STANDARD_GRAVITY, 0.0),
)
"""The paper's two-segment arm, Table III in SI units, gravity along -y."""
