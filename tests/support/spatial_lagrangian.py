"""Hand-derived reference dynamics of an arm of spatial PCC segments (not a test file).

Independent of softmpc's spatial code: no rigid chain, no Euler angles, no Pinocchio, no
half-sinc series, no jets. Everything follows from the issue's geometry, evaluated with
mpmath at :data:`DIGITS` significant digits:

* segment i has coordinates (bx, by) or (bx, by, e), ω = (−by, bx, 0), w = bx² + by²;
  in its base frame its tip is p = L (1 + e) (bx c(w), by c(w), s(w)) and its tip frame is
  R = I + s(w) [ω]× + c(w) [ω]×² (Rodrigues), with s = sin θ/θ and c = (1 − cos θ)/θ²
  (θ = √w) written so that nothing cancels, at DIGITS digits (:func:`sinc_and_versine`);
* its mass sits at p/2 (the chord midpoint); its inertia diag(I, I, I_axial) is carried by
  the base frame turned by half the bending, I + s(w/4) [ω/2]× + c(w/4) [ω/2]×²;
* T(q, q̇) = Σ ½ m_i |ṙ_i|² + ½ Ω_iᵀ I_i Ω_i (Ω_i the body angular velocity of that
  frame, vee(R_iᵀ Ṙ_i)), V(q) = −Σ m_i g·r_i;
* M = ∂²T/∂q̇² = Σ m_i J_iᵀ J_i + J_Ωᵀ I J_Ω, and the Euler-Lagrange equations at q̈ = 0:
  C q̇ = (d/dt ∂T/∂q̇) − ∂T/∂q = (∂(M q̇)/∂q) q̇ − ∂T/∂q, g = ∂V/∂q.

The derivatives are central differences at DIGITS digits: velocities (ṙ, Ṙ, the columns
of J) with step 1e-25 (truncation ~1e-50, round-off ~1e-35 relative), the outer
derivatives by q with step 1e-12 (truncation ~1e-24, round-off ~1e-23), far below float64.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mpmath
import numpy as np

DIGITS = 60
"""Working precision [significant decimal digits]."""

_INNER = mpmath.mpf("1e-25")  # step of the velocity differences
_OUTER = mpmath.mpf("1e-12")  # step of the differences by q

Vec = tuple[mpmath.mpf, mpmath.mpf, mpmath.mpf]
Mat = tuple[Vec, Vec, Vec]  # rows


@dataclass(frozen=True)
class SegmentParameters:
    """What the reference needs of one segment (SI units)."""

    length: float
    mass: float
    inertia: float = 0.0
    axial_inertia: float = 0.0
    elongation: bool = False


@dataclass(frozen=True)
class SpatialReference:
    """Reference quantities at one state, rounded to float64."""

    mass_matrix: np.ndarray
    coriolis: np.ndarray
    gravity: np.ndarray
    kinetic: float
    potential: float
    tip: np.ndarray
    tip_rotation: np.ndarray


def sinc_and_versine(w: mpmath.mpf) -> tuple[mpmath.mpf, mpmath.mpf]:
    """s(w) = sin θ/θ and c(w) = (1 − cos θ)/θ² at w = θ², to DIGITS digits.

    As sin θ/θ and 2 (sin(θ/2)/θ)², which cancel nowhere (a sine of a small angle is
    accurate to its last digit), with their limits 1 and 1/2 at θ = 0 exactly.
    """
    if w == 0:
        return mpmath.mpf(1), mpmath.mpf(1) / 2
    theta = mpmath.sqrt(w)
    half = mpmath.sin(theta / 2) / theta
    return mpmath.sin(theta) / theta, 2 * half * half


def _add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(k: mpmath.mpf, a: Vec) -> Vec:
    return (k * a[0], k * a[1], k * a[2])


def _mat_vec(m: Mat, v: Vec) -> Vec:
    return tuple(r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in m)  # type: ignore[return-value]


def _mat_mat(a: Mat, b: Mat) -> Mat:
    cols = [(b[0][j], b[1][j], b[2][j]) for j in range(3)]
    return tuple(tuple(r[0] * c[0] + r[1] * c[1] + r[2] * c[2] for c in cols) for r in a)  # type: ignore[return-value]


def _rodrigues(wx: mpmath.mpf, wy: mpmath.mpf) -> Mat:
    """exp([ω]×) for ω = (wx, wy, 0): I + s [ω]× + c [ω]×²."""
    w = wx * wx + wy * wy
    s, c = sinc_and_versine(w)
    one = mpmath.mpf(1)
    # [ω]× = [[0, 0, wy], [0, 0, −wx], [−wy, wx, 0]];  [ω]×² = ω ωᵀ − w I.
    return (
        (one + c * (wx * wx - w), c * wx * wy, s * wy),
        (c * wx * wy, one + c * (wy * wy - w), -s * wx),
        (-s * wy, s * wx, one - c * w),
    )


def _kinematics(
    q: Sequence[mpmath.mpf], segments: Sequence[SegmentParameters]
) -> tuple[list[Vec], list[Mat], Vec, Mat]:
    """Mass positions and frames of every segment, and the tip's position and frame."""
    origin: Vec = (mpmath.mpf(0), mpmath.mpf(0), mpmath.mpf(0))
    one, zero = mpmath.mpf(1), mpmath.mpf(0)
    frame: Mat = ((one, zero, zero), (zero, one, zero), (zero, zero, one))
    masses, frames = [], []
    k = 0
    for seg in segments:
        bx, by = q[k], q[k + 1]
        e = q[k + 2] if seg.elongation else zero
        k += 3 if seg.elongation else 2
        s, c = sinc_and_versine(bx * bx + by * by)
        arc = seg.length * (1 + e)
        tip = (arc * bx * c, arc * by * c, arc * s)
        masses.append(_add(origin, _mat_vec(frame, _scale(mpmath.mpf("0.5"), tip))))
        frames.append(_mat_mat(frame, _rodrigues(-by / 2, bx / 2)))
        origin = _add(origin, _mat_vec(frame, tip))
        frame = _mat_mat(frame, _rodrigues(-by, bx))
    return masses, frames, origin, frame


def _reference_model(
    segments: Sequence[SegmentParameters], gravity: Sequence[float]
) -> tuple[Callable[..., object], ...]:
    g = [mpmath.mpf(float(v)) for v in gravity]
    mass = [mpmath.mpf(s.mass) for s in segments]
    inertia = [(mpmath.mpf(s.inertia), mpmath.mpf(s.axial_inertia)) for s in segments]

    def moved(q: list[mpmath.mpf], direction: list[mpmath.mpf], step: mpmath.mpf) -> list:
        return [a + step * b for a, b in zip(q, direction, strict=True)]

    def velocities(
        q: list[mpmath.mpf], dq: list[mpmath.mpf], frames: list[Mat] | None = None
    ) -> tuple[list[Vec], list[Vec]]:
        """ṙ_i and the body angular velocities Ω_i along q̇ (central differences)."""
        up = _kinematics(moved(q, dq, _INNER), segments)
        down = _kinematics(moved(q, dq, -_INNER), segments)
        if frames is None:
            frames = _kinematics(q, segments)[1]
        rates, spins = [], []
        for i in range(len(segments)):
            rates.append(_scale(1 / (2 * _INNER), _add(up[0][i], _scale(-1, down[0][i]))))
            R = frames[i]
            dR = tuple(
                tuple((up[1][i][a][b] - down[1][i][a][b]) / (2 * _INNER) for b in range(3))
                for a in range(3)
            )
            body = _mat_mat(tuple(zip(*R, strict=True)), dR)  # type: ignore[arg-type]
            spins.append((body[2][1], body[0][2], body[1][0]))
        return rates, spins

    def kinetic(q: list[mpmath.mpf], dq: list[mpmath.mpf]) -> mpmath.mpf:
        rates, spins = velocities(q, dq)
        total = mpmath.mpf(0)
        for m, (it, ia), v, om in zip(mass, inertia, rates, spins, strict=True):
            total += m * (v[0] ** 2 + v[1] ** 2 + v[2] ** 2) / 2
            total += (it * (om[0] ** 2 + om[1] ** 2) + ia * om[2] ** 2) / 2
        return total

    def potential(q: list[mpmath.mpf]) -> mpmath.mpf:
        total = mpmath.mpf(0)
        for m, r in zip(mass, _kinematics(q, segments)[0], strict=True):
            total -= m * (g[0] * r[0] + g[1] * r[1] + g[2] * r[2])
        return total

    def mass_matrix(q: list[mpmath.mpf]) -> mpmath.matrix:
        n = len(q)
        frames = _kinematics(q, segments)[1]
        columns = []
        for j in range(n):
            unit = [mpmath.mpf(1) if i == j else mpmath.mpf(0) for i in range(n)]
            columns.append(velocities(q, unit, frames))
        M = mpmath.matrix(n, n)
        for a in range(n):
            for b in range(a, n):
                total = mpmath.mpf(0)
                for i, (m, (it, ia)) in enumerate(zip(mass, inertia, strict=True)):
                    va, vb = columns[a][0][i], columns[b][0][i]
                    wa, wb = columns[a][1][i], columns[b][1][i]
                    total += m * (va[0] * vb[0] + va[1] * vb[1] + va[2] * vb[2])
                    total += it * (wa[0] * wb[0] + wa[1] * wb[1]) + ia * wa[2] * wb[2]
                M[a, b] = M[b, a] = total
        return M

    return kinetic, potential, mass_matrix


def spatial_reference(
    q: Sequence[float],
    dq: Sequence[float],
    segments: Sequence[SegmentParameters],
    gravity: Sequence[float],
) -> SpatialReference:
    """M(q), C(q, q̇) q̇, g(q), T, V, the tip and its frame, from the Lagrangian.

    Args:
        q, dq: the coordinates (bx, by[, e] per segment) [rad, -] and their rates.
        segments: each segment's length, mass, inertias and whether it elongates.
        gravity: gravity in the world (segment 1's base) frame [m/s²].
    """
    n = len(q)
    kinetic, potential, mass_matrix = _reference_model(segments, gravity)
    with mpmath.workdps(DIGITS):
        qm = [mpmath.mpf(float(v)) for v in q]
        dqm = [mpmath.mpf(float(v)) for v in dq]
        M = mass_matrix(qm)
        step = _OUTER

        def shifted(direction: list[mpmath.mpf], sign: int) -> list[mpmath.mpf]:
            return [a + sign * step * b for a, b in zip(qm, direction, strict=True)]

        momentum_rate = (mass_matrix(shifted(dqm, 1)) - mass_matrix(shifted(dqm, -1))) / (2 * step)
        p_dot = momentum_rate * mpmath.matrix(dqm)
        coriolis, grav = [], []
        for i in range(n):
            unit = [mpmath.mpf(1) if k == i else mpmath.mpf(0) for k in range(n)]
            dT = (kinetic(shifted(unit, 1), dqm) - kinetic(shifted(unit, -1), dqm)) / (2 * step)
            dV = (potential(shifted(unit, 1)) - potential(shifted(unit, -1))) / (2 * step)
            coriolis.append(p_dot[i] - dT)
            grav.append(dV)
        _, _, tip, tip_frame = _kinematics(qm, segments)
        return SpatialReference(
            mass_matrix=np.array([[float(M[a, b]) for b in range(n)] for a in range(n)]),
            coriolis=np.array([float(v) for v in coriolis]),
            gravity=np.array([float(v) for v in grav]),
            kinetic=float(kinetic(qm, dqm)),
            potential=float(potential(qm)),
            tip=np.array([float(v) for v in tip]),
            tip_rotation=np.array([[float(v) for v in row] for row in tip_frame]),
        )
