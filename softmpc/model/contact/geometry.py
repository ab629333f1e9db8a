"""Signed distances, closest points and normals between bodies and the primitives.

Every primitive is measured in its canonical frame (:mod:`softmpc.model.contact.shapes`)
by its exact signed distance φ(x) [m] (negative inside) and its gradient n(x) = ∇φ, the
unit outward normal; φ is 1-Lipschitz, which the broad phase uses: a bounding sphere of
centre c and radius ρ cannot touch a shape where φ(c) > ρ.

The arm's body is a swept sphere (a tube of radius r) along each segment's circular arc;
its end at the tip is the tip cap. An arc starts at o with unit tangent t, bends towards
the unit normal b with curvature κ [1/m] (signed) and has length L; its point and tangent
at arc length s are (x = κ s, :func:`~softmpc.model.half_sinc.half_sinc` for σ(x) =
sin(x/2)/x)

    p(s) = o + 2 s σ(x) (cos(x/2) t + sin(x/2) b),    t(s) = cos(x) t + sin(x) b     (G1)

and the tube's gap to a primitive at s is h(s) = φ(p(s)) − r, with h'(s) = n·t(s). The
contact of a segment with a primitive is at the deepest point s* = argmin h over [0, L]
(G2): found among 9 samples, then by a bracketed secant (Illinois) iteration on h' = 0.
Neighbouring segments share their junction, where the backbone is C¹: a minimum at a
segment's end that goes on descending into the next segment belongs to that segment
(G3), so one contact region is reported once. Points are 3-D: a planar arm's have z = 0.

A free sphere touches a primitive where the tube's points do: at its centre's φ less its
radius. A free box's contact points with a fixed plane are its 8 corners; a free
cylinder's, the deepest point of each end's rim and three more at quarter turns of it (so
a cylinder standing on an end rests on 4 points of that rim, and one lying on its side on
a line through the two deepest points).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from softmpc.errors import InvalidParameterError
from softmpc.model.contact.shapes import Box, Cylinder, Plane, Primitive, Sphere, placement
from softmpc.model.half_sinc import half_sinc

__all__ = [
    "ArcContacts",
    "BodyArcs",
    "Placement",
    "arc_points",
    "cross",
    "deepest_points",
    "fixed",
    "local_signed_distance",
    "plane_contact_points",
    "signed_distance",
]

SAMPLES = 8
"""Intervals per arc of the first search for the deepest point (G2)."""

MAX_ITERATIONS = 40
"""Most secant steps of the search for s* (it converges in 5-10 on smooth shapes)."""

TOLERANCE = 1e-13
"""The search stops when the bracket of s* is shorter than this [m]."""


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b along the last axis (3), broadcasting; np.cross without its axis shuffling."""
    result: np.ndarray = np.stack(
        (
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ),
        axis=-1,
    )
    return result


_FLAT = 1e-12  # |h'| below this at a junction is h' = 0 (the two arcs' round-off differs)


class Placement(NamedTuple):
    """A shape where it is now, and how fast it moves (zero for a fixed one)."""

    shape: Primitive
    position: np.ndarray
    """Origin of the shape's canonical frame, shape (3,), [m]."""
    rotation: np.ndarray
    """Its axes in the world (columns), shape (3, 3)."""
    velocity: np.ndarray
    """Velocity of the origin, shape (3,), [m/s]."""
    angular_velocity: np.ndarray
    """Angular velocity in the world, shape (3,), [rad/s]."""

    def velocity_at(self, points: np.ndarray) -> np.ndarray:
        """The velocity of the shape's material points at ``points`` (m, 3), [m/s]."""
        result: np.ndarray = self.velocity + cross(self.angular_velocity, points - self.position)
        return result


def fixed(shape: Primitive) -> Placement:
    """The placement of a fixed primitive: its own, at rest."""
    position, rotation = placement(shape)
    zero = np.zeros(3)
    return Placement(shape, position, rotation, zero, zero)


def _box_distance(excess: np.ndarray, signs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance and gradient of an axis-aligned box in any dimension.

    Args:
        excess: |p| − half extents, shape (m, d).
        signs: ±1 per coordinate of p (the octant), shape (m, d).
    """
    outside = np.maximum(excess, 0.0)
    out_norm = np.linalg.norm(outside, axis=1)
    inner = np.max(excess, axis=1)
    is_out = inner > 0.0
    distance = np.where(is_out, out_norm, inner)
    grad = np.zeros_like(excess)
    safe = np.where(out_norm > 0.0, out_norm, 1.0)
    grad[is_out] = (outside / safe[:, None])[is_out]
    face = np.argmax(excess, axis=1)
    rows = np.flatnonzero(~is_out)
    grad[rows, face[rows]] = 1.0
    return distance, grad * signs


def local_signed_distance(shape: Primitive, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """φ and n = ∇φ of a primitive in its canonical frame.

    Args:
        shape: the primitive (its size; its placement is not used).
        points: points in the shape's frame, shape (m, 3), [m].

    Returns:
        (φ (m,) [m], n (m, 3) unit), n in the shape's frame.
    """
    m = points.shape[0]
    if isinstance(shape, Plane):
        normal = np.zeros((m, 3))
        normal[:, 2] = 1.0
        return points[:, 2].copy(), normal
    if isinstance(shape, Sphere):
        rho = np.linalg.norm(points, axis=1)
        normal = np.zeros((m, 3))
        normal[:, 2] = 1.0  # the centre itself: any direction is a gradient
        away = rho > 0.0
        normal[away] = points[away] / rho[away, None]
        return rho - shape.radius, normal
    if isinstance(shape, Cylinder):
        rho = np.hypot(points[:, 0], points[:, 1])
        radial = np.zeros((m, 3))
        radial[:, 0] = 1.0  # on the axis: any radial direction is a gradient
        away = rho > 0.0
        radial[away, :2] = points[away, :2] / rho[away, None]
        if shape.length is None:
            return rho - shape.radius, radial
        excess = np.stack((rho - shape.radius, np.abs(points[:, 2]) - 0.5 * shape.length), axis=1)
        signs = np.stack((np.ones(m), np.where(points[:, 2] >= 0.0, 1.0, -1.0)), axis=1)
        distance, grad = _box_distance(excess, signs)
        normal = grad[:, :1] * radial
        normal[:, 2] += grad[:, 1]
        return distance, normal
    if isinstance(shape, Box):
        excess = np.abs(points) - np.array(shape.half_extents)
        return _box_distance(excess, np.where(points >= 0.0, 1.0, -1.0))
    raise InvalidParameterError(f"not a primitive: {type(shape).__name__}")


def signed_distance(where: Placement, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """φ and its gradient n of a placed primitive at world points.

    Args:
        where: the shape and its placement.
        points: shape (m, 3), [m], in the world.

    Returns:
        (φ (m,) [m], n (m, 3)): the signed distance (negative inside) and the unit outward
        normal in the world.
    """
    local = (points - where.position) @ where.rotation
    distance, normal = local_signed_distance(where.shape, local)
    return distance, normal @ where.rotation.T


class BodyArcs(NamedTuple):
    """The body as swept spheres along circular arcs, one per segment (eq. (G1)).

    Each field has one row per arc.
    """

    origin: np.ndarray
    """Start o, shape (k, 3), [m]."""
    tangent: np.ndarray
    """Unit tangent t at the start, shape (k, 3)."""
    bend: np.ndarray
    """Unit normal b the arc bends towards (⊥ t), shape (k, 3)."""
    curvature: np.ndarray
    """κ, shape (k,), [1/m] (negative bends towards −b)."""
    length: np.ndarray
    """L, shape (k,), [m]."""
    radius: np.ndarray
    """Tube radius r, shape (k,), [m]."""


def arc_points(arcs: BodyArcs, rows: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p(s) and t(s) of eq. (G1) on arcs ``rows`` at arc lengths ``s``.

    Args:
        arcs: the arcs.
        rows: which arc each point is on, shape (m,), integers.
        s: arc length from the arc's start, shape (m,), [m].

    Returns:
        (p (m, 3) [m], t (m, 3)).
    """
    x = arcs.curvature[rows] * s
    sigma, _, _ = half_sinc(x)
    half_cos, half_sin = np.cos(0.5 * x), np.sin(0.5 * x)
    t0, b0 = arcs.tangent[rows], arcs.bend[rows]
    chord = (2.0 * s * sigma)[:, None]
    point = arcs.origin[rows] + chord * (half_cos[:, None] * t0 + half_sin[:, None] * b0)
    tangent = np.cos(x)[:, None] * t0 + np.sin(x)[:, None] * b0
    return point, tangent


class ArcContacts(NamedTuple):
    """The deepest point of each arc against one primitive (eqs. (G2)-(G3)); one row per arc."""

    s: np.ndarray
    """Arc length of the deepest point s*, shape (k,), [m]."""
    gap: np.ndarray
    """h(s*) = φ(p(s*)) − r [m], negative when penetrating; for an arc the broad phase
    skipped, a lower bound of the gap (> 0)."""
    backbone: np.ndarray
    """The backbone point p(s*), shape (k, 3), [m]."""
    normal: np.ndarray
    """n at p(s*), from the primitive towards the body, shape (k, 3)."""
    point: np.ndarray
    """The contact point, midway through the overlap: p(s*) − (r + gap/2) n, (k, 3), [m]."""
    active: np.ndarray
    """Whether the arc penetrates the primitive there and the contact is this arc's (G3),
    shape (k,), bool."""


def _gap(
    arcs: BodyArcs, where: Placement, rows: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """h, h', p and n at arc lengths s on arcs ``rows``."""
    point, tangent = arc_points(arcs, rows, s)
    distance, normal = signed_distance(where, point)
    return distance - arcs.radius[rows], np.einsum("ij,ij->i", normal, tangent), point, normal


def deepest_points(arcs: BodyArcs, where: Placement, *, followed: np.ndarray) -> ArcContacts:
    """Each arc's deepest point against one primitive (eqs. (G2)-(G3)).

    Args:
        arcs: the body's arcs.
        where: the primitive and its placement.
        followed: whether arc i's end continues into arc i+1 (the junction rule (G3)
            hands a minimum there, still descending, to the next arc), shape (k,), bool;
            an arc is preceded by arc i−1 when that one is followed.

    Returns:
        One row per arc.
    """
    k = arcs.length.shape[0]
    rows = np.arange(k)
    half = 0.5 * arcs.length
    centre, _ = arc_points(arcs, rows, half)
    bound, bound_normal = signed_distance(where, centre)
    lower = bound - half - arcs.radius  # φ is 1-Lipschitz: the gap is at least this
    s_star = half.copy()
    gap, backbone, normal = lower.copy(), centre, bound_normal
    active = np.zeros(k, dtype=bool)
    near = np.flatnonzero(lower <= 0.0)  # the broad phase
    if near.size:
        s_n, gap_n, slope_end, back_n, normal_n = _search(arcs, where, near)
        s_star[near], gap[near] = s_n, gap_n
        backbone, normal = backbone.copy(), normal.copy()
        backbone[near], normal[near] = back_n, normal_n
        preceded = np.concatenate(([False], followed[:-1]))
        at_end = s_n >= arcs.length[near]
        at_start = s_n <= 0.0
        # A junction itself (h' = 0 there, to round-off) is the next arc's.
        handed_on = (at_end & followed[near] & (slope_end < _FLAT)) | (
            at_start & preceded[near] & (slope_end > _FLAT)
        )
        active[near] = (gap_n < 0.0) & ~handed_on
    point = backbone - (arcs.radius + 0.5 * gap)[:, None] * normal
    return ArcContacts(s_star, gap, backbone, normal, point, active)


def _search(
    arcs: BodyArcs, where: Placement, rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """s*, h(s*), h'(s*), p(s*), n(s*) of eq. (G2) on the arcs ``rows``."""
    m = rows.shape[0]
    grid = np.linspace(0.0, 1.0, SAMPLES + 1)
    s_grid = (arcs.length[rows][:, None] * grid[None, :]).ravel()
    r_grid = np.repeat(rows, SAMPLES + 1)
    h, dh, _, _ = _gap(arcs, where, r_grid, s_grid)
    h, dh, s_grid = (a.reshape(m, SAMPLES + 1) for a in (h, dh, s_grid))
    j = np.argmin(h, axis=1)
    idx = np.arange(m)
    s_j, dh_j = s_grid[idx, j], dh[idx, j]
    # The bracket of h' = 0 beside the lowest sample, on the side h' points to.
    left = np.where(dh_j > 0.0, np.maximum(j - 1, 0), j)
    right = np.where(dh_j > 0.0, j, np.minimum(j + 1, SAMPLES))
    a, b = s_grid[idx, left], s_grid[idx, right]
    ga, gb = dh[idx, left], dh[idx, right]
    bracketed = (ga < 0.0) & (gb > 0.0)
    s = s_j.copy()
    if np.any(bracketed):
        s[bracketed] = _illinois(
            arcs, where, rows[bracketed], a[bracketed], b[bracketed], ga[bracketed], gb[bracketed]
        )
    # Without a sign change of h' the lowest sample is the minimum at an end of the arc
    # (h' >= 0 at s = 0 or <= 0 at s = L); inside, h' jumps (a crease of φ deep inside a
    # box or a cylinder): golden sections of h between the neighbouring samples.
    creased = ~bracketed & (j > 0) & (j < SAMPLES)
    if np.any(creased):
        at, j_at = idx[creased], j[creased]  # 0 < j < SAMPLES on these rows only
        s[creased] = _golden(arcs, where, rows[creased], s_grid[at, j_at - 1], s_grid[at, j_at + 1])
    gap, slope, backbone, normal = _gap(arcs, where, rows, s)
    return s, gap, slope, backbone, normal


def _golden(
    arcs: BodyArcs, where: Placement, rows: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """The minimiser of h in [a, b] by golden sections (h unimodal there)."""
    ratio = 0.5 * (np.sqrt(5.0) - 1.0)
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    hc, hd = _gap(arcs, where, rows, c)[0], _gap(arcs, where, rows, d)[0]
    for _ in range(4 * MAX_ITERATIONS):
        if np.all(b - a <= TOLERANCE):
            break
        left = hc < hd  # the minimum is in [a, d]
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = np.where(left, b - ratio * (b - a), d)
        d_new = np.where(left, c, a + ratio * (b - a))
        c, d = c_new, d_new
        fresh = np.where(left, c, d)
        h_fresh = _gap(arcs, where, rows, fresh)[0]
        hc, hd = np.where(left, h_fresh, hd), np.where(left, hc, h_fresh)
    result: np.ndarray = 0.5 * (a + b)
    return result


def _illinois(
    arcs: BodyArcs,
    where: Placement,
    rows: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    ga: np.ndarray,
    gb: np.ndarray,
) -> np.ndarray:
    """The root of h' in [a, b] (h'(a) < 0 < h'(b)) by the Illinois variant of regula falsi."""
    side = np.zeros(rows.shape[0], dtype=np.int8)  # which end moved last: -1 a, +1 b
    c = 0.5 * (a + b)
    for _ in range(MAX_ITERATIONS):
        open_ = (b - a) > TOLERANCE
        if not np.any(open_):
            break
        c = np.where(open_, b - gb * (b - a) / (gb - ga), c)
        c = np.clip(c, a, b)
        _, gc, _, _ = _gap(arcs, where, rows, c)
        move_b = open_ & (gc > 0.0)
        move_a = open_ & (gc < 0.0)
        exact = open_ & (gc == 0.0)
        ga = np.where(move_b & (side == 1), 0.5 * ga, ga)
        gb = np.where(move_a & (side == -1), 0.5 * gb, gb)
        b, gb = np.where(move_b, c, b), np.where(move_b, gc, gb)
        a, ga = np.where(move_a, c, a), np.where(move_a, gc, ga)
        a, b = np.where(exact, c, a), np.where(exact, c, b)
        side = np.where(move_b, 1, np.where(move_a, -1, side)).astype(np.int8)
        converged = open_ & (np.abs(gc) < 1e-15)
        a, b = np.where(converged, c, a), np.where(converged, c, b)
    result: np.ndarray = np.where((b - a) > TOLERANCE, c, 0.5 * (a + b))
    return result


_CORNERS = np.array(
    [[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)]
)


def plane_contact_points(
    shape: Primitive, position: np.ndarray, rotation: np.ndarray, plane: Placement
) -> tuple[np.ndarray, np.ndarray]:
    """The points of a free box or cylinder that can touch a plane, and their gaps.

    Args:
        shape: the object's Box or finite Cylinder.
        position: the object's centre, shape (3,), [m].
        rotation: its axes in the world, shape (3, 3).
        plane: the plane's placement (its third axis is the normal).

    Returns:
        (points (m, 3) [m], gaps (m,) [m]): the candidate points of the object's surface in
        the world and their signed distances to the plane.
    """
    normal = plane.rotation[:, 2]
    if isinstance(shape, Box):
        points = position + (_CORNERS * shape.half_extents) @ rotation.T
    elif isinstance(shape, Cylinder) and shape.length is not None:
        axis = rotation[:, 2]
        across = normal - (normal @ axis) * axis
        norm = float(np.linalg.norm(across))
        # Standing on an end (the normal along the axis) every rim point is deepest; the
        # object's own x axis then stands in for the direction.
        u = across / norm if norm > 1e-12 else rotation[:, 0]
        w = np.cross(axis, u)
        rim = np.array([-u, -w, u, w]) * shape.radius
        ends = np.array([-0.5, 0.5])[:, None] * shape.length * axis
        points = position + (ends[:, None, :] + rim[None, :, :]).reshape(-1, 3)
    else:
        raise InvalidParameterError(
            f"plane contact points are those of a Box or a finite Cylinder, got {shape!r}"
        )
    return points, (points - plane.position) @ normal
