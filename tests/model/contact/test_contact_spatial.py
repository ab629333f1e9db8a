"""A spatial arm's body in contact (softmpc/model/contact/spatial_body.py).

Its arcs against the spatial kinematics' frames (eq. (G1)'s closed form against the jets'
Rodrigues frames), its Jacobians against differences of the arcs it draws, and a spatial
arm bent in one plane against the planar arm's contact model (a different kinematics:
segment frames and point Jacobians of softmpc.model.kinematics).
"""

from __future__ import annotations

import numpy as np
import pytest
from spatial_helpers import spatial_segment

import softmpc
from softmpc.model.arm import SoftArm
from softmpc.model.contact.body import ArmContactModel
from softmpc.model.contact.geometry import arc_points
from softmpc.model.contact.shapes import Plane, Sphere
from softmpc.model.contact.spatial_body import SpatialArmBody
from softmpc.model.kinematics import tip_position
from softmpc.model.spatial.arm import segment_coordinates
from softmpc.model.spatial.kinematics import local_geometry, segment_frames

SEGMENTS = (
    spatial_segment(0.067, 0.02, 0.068, 0.0029, radius=0.008, elongation=True,
                   axial_stiffness=5.0),
    spatial_segment(0.077, 0.0251, 0.07, 0.0029, radius=0.007),
    spatial_segment(0.05, 0.01, 0.05, 0.002, radius=0.006, elongation=True, axial_stiffness=4.0),
)  # fmt: skip
ARM = SoftArm(SEGMENTS)
BODY = SpatialArmBody(ARM)


def _q(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.8, 0.8, ARM.n_coordinates)
    q[[2, 7]] = rng.uniform(-0.1, 0.2, 2)  # the elongations
    return q


@pytest.mark.parametrize("seed", range(4))
def test_the_arcs_end_at_the_spatial_kinematics_frames(seed: int) -> None:
    q = _q(seed)
    arcs = BODY.arcs(q)
    frames = segment_frames(q, ARM)
    ends, tangents = arc_points(arcs, np.arange(3), arcs.length)
    np.testing.assert_allclose(ends, frames[1:, :3, 3], atol=1e-14)
    np.testing.assert_allclose(tangents, frames[1:, :3, 2], atol=1e-13)
    np.testing.assert_allclose(arcs.origin, frames[:-1, :3, 3], atol=1e-15)


def test_a_straight_segment_has_zero_curvature_and_a_unit_bend_direction() -> None:
    arcs = BODY.arcs(np.zeros(ARM.n_coordinates))
    np.testing.assert_array_equal(arcs.curvature, 0.0)
    np.testing.assert_allclose(np.linalg.norm(arcs.bend, axis=1), 1.0)
    np.testing.assert_allclose(np.einsum("ka,ka->k", arcs.bend, arcs.tangent), 0.0, atol=1e-15)


@pytest.mark.parametrize("seed", range(3))
def test_the_jacobians_match_differences_of_the_material_points(seed: int) -> None:
    """J_c: central differences of the point at a fixed fraction of each arc (its length
    changing with e); J_ω: of the point's frame, R(q + h) R(q − h)ᵀ's rotation vector."""
    q = _q(seed)
    segments, fractions = np.array([0, 1, 2, 2, 1]), np.array([0.3, 0.9, 0.5, 1.0, 0.05])
    J_c, J_w = BODY.jacobians(q, segments, fractions)

    def points(x: np.ndarray) -> np.ndarray:
        arcs = BODY.arcs(x)
        return arc_points(arcs, segments, fractions * arcs.length[segments])[0]

    def rotations(x: np.ndarray) -> np.ndarray:
        rows, frames = segment_coordinates(ARM, x), segment_frames(x, ARM)
        out = []
        for i, f in zip(segments, fractions, strict=True):
            _, R_f = local_geometry(rows, ARM.lengths, order=1, fraction=float(f))
            out.append(frames[i, :3, :3] @ R_f.value[i])
        return np.array(out)

    h = 1e-6
    for j in range(ARM.n_coordinates):
        e = np.zeros_like(q)
        e[j] = h
        np.testing.assert_allclose(
            J_c[:, :, j], (points(q + e) - points(q - e)) / (2 * h), atol=1e-9
        )
        turn = np.einsum("kab,kcb->kac", rotations(q + e), rotations(q - e))
        omega = 0.5 * np.stack(
            (turn[:, 2, 1] - turn[:, 1, 2], turn[:, 0, 2] - turn[:, 2, 0],
             turn[:, 1, 0] - turn[:, 0, 1]), axis=1,
        ) / (2 * h)  # fmt: skip
        np.testing.assert_allclose(J_w[:, :, j], omega, atol=1e-8)


def test_bent_in_one_plane_it_meets_what_the_planar_arm_meets() -> None:
    """bx alone bends the spatial arm in its x-z plane as q bends the planar arm in its x-y
    plane: with the obstacles turned alike (planar (x, y, z) = spatial (x, z, −y)), the
    gaps, the forces (turned) and Q on the bx coordinates equal the planar arm's."""
    segments = tuple(
        spatial_segment(s.length, s.mass, s.stiffness, s.damping, radius=s.radius)
        for s in softmpc.PAPER_ARM.segments
    )
    body = SpatialArmBody(SoftArm(segments))
    turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # spatial -> planar
    touched = 0
    for q_planar in ([0.5, 0.6], [0.9, 0.2], [0.3, 1.1]):
        tip = np.r_[tip_position(np.array(q_planar), softmpc.PAPER_ARM), 0.0]
        ball = tip + (0.02 + 0.008 - 1e-3) * tip / np.linalg.norm(tip)  # 1 mm into the cap
        wall = Plane((0.06, 0.0, 0.0), (-1.0, 0.3, 0.0))
        planar = ArmContactModel(softmpc.PAPER_ARM, [wall, Sphere(ball, 0.02)])
        spatial = ArmContactModel(
            body,
            [Plane(turn.T @ wall.point, turn.T @ wall.normal), Sphere(turn.T @ ball, 0.02)],
        )
        q = np.array([q_planar[0], 0.0, q_planar[1], 0.0])
        dq = np.array([0.4, 0.0, -0.3, 0.0])
        mine, Q = spatial.contacts_and_force(q, dq)
        theirs, Q_planar = planar.contacts_and_force(np.array(q_planar), dq[[0, 2]])
        np.testing.assert_allclose(mine.gap, theirs.gap, atol=1e-12)
        np.testing.assert_allclose(mine.force @ turn.T, theirs.force, atol=1e-10)
        np.testing.assert_allclose(Q[[0, 2]], Q_planar, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Q[[1, 3]], 0.0, atol=1e-12)  # nothing out of the plane
        touched += int(mine.active.sum())
    assert touched >= 3


def test_q_s_velocity_jacobian_matches_differences() -> None:
    model = ArmContactModel(
        BODY, [Plane((0.0, 0.0, 0.1), (0.3, 0.2, -1.0)), Sphere((0.05, 0.03, 0.12), 0.03)]
    )
    q, dq = _q(7), np.random.default_rng(8).uniform(-0.5, 0.5, ARM.n_coordinates)
    Q, _, dQ_ddq = model.generalized_force_jacobians(q, dq)
    assert np.abs(Q).max() > 1e-4  # the check is not vacuous
    h = 1e-7
    for j in range(ARM.n_coordinates):
        e = np.zeros_like(dq)
        e[j] = h
        column = (model.generalized_force(q, dq + e) - model.generalized_force(q, dq - e)) / (2 * h)
        np.testing.assert_allclose(dQ_ddq[:, j], column, rtol=1e-5, atol=1e-9)
