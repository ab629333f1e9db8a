"""Contact geometry (softmpc/model/contact/geometry.py): the primitives' signed distances
against closest points computed another way, their normals against finite differences,
the arm's arcs against the kinematics, and the deepest points (eqs. (G1)-(G3)) against
dense sampling of the arcs."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.model.contact import Box, Cylinder, Plane, Sphere
from softmpc.model.contact.body import PlanarArmBody
from softmpc.model.contact.geometry import (
    BodyArcs,
    arc_points,
    deepest_points,
    fixed,
    plane_contact_points,
    signed_distance,
)
from softmpc.model.contact.shapes import rotation_about
from softmpc.model.kinematics import point_kinematics

ROTATION = rotation_about((1.0, 2.0, -0.5), 0.7)

SHAPES = {
    "plane": Plane((0.01, 0.1, -0.01), (0.3, 1.0, 0.2)),
    "sphere": Sphere((0.02, 0.1, 0.0), 0.03),
    "cylinder": Cylinder((0.0, 0.1, 0.01), (0.2, 0.1, 1.0), 0.02),
    "finite cylinder": Cylinder((0.0, 0.1, 0.01), (0.2, 0.1, 1.0), 0.02, length=0.05),
    "box": Box((0.03, 0.1, 0.0), (0.02, 0.01, 0.03), rotation=ROTATION),
}


def closest_point_distance(shape, x: np.ndarray) -> float:
    """φ(x) from the closest point of the surface (clamping in the shape's frame), one
    point at a time: a different route to the same number."""
    where = fixed(shape)
    p = where.rotation.T @ (x - where.position)
    if isinstance(shape, Plane):
        return float(p[2])
    if isinstance(shape, Sphere):
        return float(np.sqrt(p @ p) - shape.radius)
    if isinstance(shape, Box):
        h = np.array(shape.half_extents)
        if np.all(np.abs(p) <= h):
            return -float(np.min(h - np.abs(p)))
        return float(np.linalg.norm(p - np.clip(p, -h, h)))
    rho, z = float(np.hypot(p[0], p[1])), float(p[2])
    if shape.length is None:
        return rho - shape.radius
    half = 0.5 * shape.length
    if rho <= shape.radius and abs(z) <= half:
        return -min(shape.radius - rho, half - abs(z))
    return float(np.hypot(rho - min(rho, shape.radius), abs(z) - min(abs(z), half)))


@pytest.mark.parametrize("name", SHAPES)
def test_signed_distance_is_the_distance_to_the_closest_surface_point(name, rng) -> None:
    shape = SHAPES[name]
    points = np.array([0.02, 0.1, 0.0]) + rng.uniform(-0.06, 0.06, (400, 3))
    distance, normal = signed_distance(fixed(shape), points)
    expected = [closest_point_distance(shape, x) for x in points]
    np.testing.assert_allclose(distance, expected, rtol=0, atol=1e-15)
    assert np.any(distance < 0)
    assert np.any(distance > 0)
    np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0, rtol=1e-14)
    # n = ∇φ wherever φ is differentiable: away from the medial axis (ties of faces)
    h = 1e-7
    for x, n in zip(points, normal, strict=True):
        grad = np.array(
            [
                closest_point_distance(shape, x + h * e) - closest_point_distance(shape, x - h * e)
                for e in np.eye(3)
            ]
        ) / (2 * h)
        if abs(np.linalg.norm(grad) - 1.0) < 1e-6:  # not on a crease
            np.testing.assert_allclose(n, grad, atol=1e-6)


@pytest.mark.parametrize("name", SHAPES)
def test_signed_distance_is_one_lipschitz(name, rng) -> None:
    """What the broad phase relies on: |φ(x) − φ(y)| ≤ |x − y|."""
    where = fixed(SHAPES[name])
    x = rng.uniform(-0.1, 0.2, (2000, 3))
    y = x + rng.normal(size=(2000, 3)) * 0.02
    dx, _ = signed_distance(where, x)
    dy, _ = signed_distance(where, y)
    assert np.all(np.abs(dx - dy) <= np.linalg.norm(x - y, axis=1) + 1e-15)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_arcs_are_the_kinematics_arcs(n, rng) -> None:
    """p(s) of eq. (G1) is point_kinematics' point at s/L; t(s) is dp/ds."""
    arm = softmpc.SoftArm(segments=softmpc.PAPER_ARM.segments[:1] * n)
    body = PlanarArmBody(arm)
    fractions = (1e-9, 0.1, 0.37, 0.5, 0.81, 1.0)
    for q in (np.zeros(n), rng.uniform(-1.5, 1.5, n), np.full(n, 1e-10)):
        arcs = body.arcs(q)
        P, _ = point_kinematics(q[None], arm, fractions)
        rows = np.repeat(np.arange(n), len(fractions))
        s = arcs.length[rows] * np.tile(fractions, n)
        point, tangent = arc_points(arcs, rows, s)
        np.testing.assert_allclose(point[:, :2], P[0], rtol=0, atol=1e-15)
        assert np.all(point[:, 2] == 0.0)
        h = 1e-7
        plus, _ = arc_points(arcs, rows, s + h)
        minus, _ = arc_points(arcs, rows, s - h)
        np.testing.assert_allclose(tangent, (plus - minus) / (2 * h), atol=1e-8)


def brute_force_deepest(body: PlanarArmBody, q: np.ndarray, shape, samples: int = 200001):
    """(min gap, its arc length) per segment from dense samples of the arcs (p(s) of eq. (G1),
    which test_arcs_are_the_kinematics_arcs checks against the kinematics)."""
    arcs = body.arcs(q)
    rows = np.repeat(np.arange(body.n), samples)
    s = (arcs.length[:, None] * np.linspace(0.0, 1.0, samples)[None, :]).ravel()
    points, _ = arc_points(arcs, rows, s)
    distance, _ = signed_distance(fixed(shape), points)
    gaps = distance.reshape(body.n, samples) - arcs.radius[:, None]
    best = np.argmin(gaps, axis=1)
    return gaps[np.arange(body.n), best], s.reshape(body.n, samples)[np.arange(body.n), best]


PLANAR_SHAPES = {
    "wall": Plane((0.05, 0.0, 0.0), (-1.0, 0.2, 0.0)),
    "ceiling": Plane((0.0, 0.13, 0.0), (0.1, -1.0, 0.0)),
    "sphere": Sphere((0.07, 0.1, 0.0), 0.02),
    "post": Cylinder((0.06, 0.08, 0.0), (0.0, 0.0, 1.0), 0.015),
    "finite cylinder": Cylinder((0.05, 0.09, 0.0), (0.3, 0.0, 1.0), 0.02, length=0.03),
    "box": Box((0.07, 0.09, 0.0), (0.015, 0.02, 0.01), rotation=rotation_about((0, 0, 1), 0.4)),
}


@pytest.mark.parametrize("name", PLANAR_SHAPES)
def test_deepest_points_match_dense_sampling(name, rng) -> None:
    shape = PLANAR_SHAPES[name]
    body = PlanarArmBody(softmpc.PAPER_ARM)
    seen_active = 0
    for _ in range(12):
        q = rng.uniform(-0.2, 1.4, 2)
        found = deepest_points(body.arcs(q), fixed(shape), followed=body.followed())
        gap, s = brute_force_deepest(body, q, shape)
        searched = found.gap <= 0.0
        # the samples (0.4 µm apart) miss a minimum at a crease (deep in a box) by its slope
        # times their spacing, a smooth one by much less
        np.testing.assert_allclose(found.gap[searched], gap[searched], rtol=0, atol=1e-7)
        assert np.all(found.gap[searched] <= gap[searched] + 1e-15)
        assert np.all(found.gap <= gap + 1e-15)  # a skipped arc's bound is below its gap
        # where the backbone is outside the shape (gap > −r: every real contact) φ is C¹ and
        # the minimiser unique; deeper, a box's or a cylinder's may be a whole interval
        outside = searched & (found.gap > -body.arcs(q).radius)
        np.testing.assert_allclose(found.s[outside], s[outside], atol=3e-5)
        seen_active += int(found.active.sum())
    assert seen_active > 0


def test_the_broad_phase_skips_far_primitives() -> None:
    body = PlanarArmBody(softmpc.PAPER_ARM)
    far = Sphere((1.0, 1.0, 0.0), 0.01)
    found = deepest_points(body.arcs(np.array([0.3, 0.4])), fixed(far), followed=body.followed())
    assert not np.any(found.active)
    assert np.all(found.gap > 0.8)  # the bound: a lower bound of the true gap ~1.3 m


def test_a_contact_crossing_a_junction_is_reported_once() -> None:
    """A plane touching the outer side of the bent arm at s0, 0.5 mm deep, moved along it
    across the junction of the segments: the deepest point is s0, one segment has it at a
    time, the first before the junction and the second after (eq. (G3))."""
    body = PlanarArmBody(softmpc.PAPER_ARM)
    arcs = body.arcs(np.array([0.6, 0.6]))
    radius = arcs.radius[0]
    L1 = arcs.length[0]
    for s0 in np.linspace(L1 - 0.01, L1 + 0.01, 41):
        segment = int(s0 >= L1)
        local = s0 - L1 * segment
        centre, tangent = arc_points(arcs, np.array([segment]), np.array([local]))
        outward = np.cross(tangent[0], [0.0, 0.0, 1.0])  # +b(s0): towards the arm's inside
        wall = Plane(centre[0] - (radius - 0.5e-3) * outward, outward)
        found = deepest_points(arcs, fixed(wall), followed=body.followed())
        assert found.active.tolist() == [segment == 0, segment == 1]
        np.testing.assert_allclose(found.gap[segment], -0.5e-3, atol=1e-12)
        np.testing.assert_allclose(found.s[segment], local, atol=1e-9)


def test_plane_contact_points_of_a_box_and_a_cylinder() -> None:
    floor = fixed(Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)))
    box = Box((0.0, 0.0, 0.0), (0.02, 0.01, 0.03))
    points, gaps = plane_contact_points(box, np.array([0.1, 0.0095, 0.0]), np.eye(3), floor)
    assert points.shape == (8, 3)
    np.testing.assert_allclose(np.sort(gaps), [-0.0005] * 4 + [0.0195] * 4, atol=1e-15)
    # a cylinder lying along x: the lowest rim point of each end, and a line of contact
    lying = rotation_about((0.0, 1.0, 0.0), np.pi / 2)
    cylinder = Cylinder((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.01, length=0.04)
    points, gaps = plane_contact_points(cylinder, np.array([0.0, 0.0099, 0.0]), lying, floor)
    touching = points[gaps < 0]
    np.testing.assert_allclose(touching[:, 1], 0.0099 - 0.01, atol=1e-15)
    np.testing.assert_allclose(np.sort(touching[:, 0]), [-0.02, 0.02], atol=1e-15)
    # standing on an end: four rim points at the same depth
    points, gaps = plane_contact_points(
        cylinder, np.array([0.0, 0.0199, 0.0]), rotation_about((1, 0, 0), -np.pi / 2), floor
    )
    np.testing.assert_allclose(np.sort(gaps)[:4], -1e-4, atol=1e-15)
    np.testing.assert_allclose(np.sort(gaps)[4:], 0.0399, atol=1e-15)


@pytest.mark.parametrize("name", SHAPES)
def test_deepest_points_of_arcs_in_space(name, rng) -> None:
    """Arcs in any orientation (what a spatial arm gives) against dense samples of (G1)."""
    k = 24
    tangent = rng.normal(size=(k, 3))
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    bend = np.cross(tangent, rng.normal(size=(k, 3)))
    bend /= np.linalg.norm(bend, axis=1, keepdims=True)
    arcs = BodyArcs(
        origin=np.array([0.02, 0.1, 0.0]) + rng.uniform(-0.06, 0.06, (k, 3)),
        tangent=tangent,
        bend=bend,
        curvature=rng.uniform(-20.0, 20.0, k),
        length=rng.uniform(0.02, 0.08, k),
        radius=np.full(k, 0.008),
    )
    found = deepest_points(arcs, fixed(SHAPES[name]), followed=np.zeros(k, dtype=bool))
    samples = 20001
    rows = np.repeat(np.arange(k), samples)
    s = (arcs.length[:, None] * np.linspace(0.0, 1.0, samples)[None, :]).ravel()
    points, _ = arc_points(arcs, rows, s)
    gaps = signed_distance(fixed(SHAPES[name]), points)[0].reshape(k, samples) - 0.008
    searched = found.gap <= 0.0
    assert np.count_nonzero(searched) >= 3
    best = gaps.min(axis=1)
    assert np.all(found.gap[searched] <= best[searched] + 1e-15)
    # the samples are 4 µm apart: a smooth minimum (backbone outside the shape) to 1e-9 m,
    # one at a crease (deep inside a box) to its slope times the spacing
    smooth = searched & (found.gap > -0.008)
    assert np.any(smooth)
    np.testing.assert_allclose(found.gap[smooth], best[smooth], atol=1e-9)
    np.testing.assert_allclose(found.gap[searched], best[searched], atol=5e-6)
    np.testing.assert_array_equal(found.active, found.gap < 0.0)  # no junctions here
