"""PCC kinematics: half_sinc against mpmath, tip Jacobian against finite differences, the
consistent arc against the literal eq. (1) (docs/paper-notes.md, item 1)."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from model_cases import SPECIAL_Q

from softmpc import PAPER_ARM, Segment, SoftArm
from softmpc.errors import ShapeError
from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.model.kinematics import (
    arc_points,
    half_sinc,
    paper_eq1_tip,
    point_kinematics,
    segment_frames,
    segment_transform,
    tip_jacobian,
    tip_orientation,
    tip_position,
    tip_positions,
)

NEAR_ZERO_AND_THRESHOLD = [*SPECIAL_Q, 0.7, -2.0, 3.0]
"""The model's special angles (zero, the series threshold, either side) and large ones."""


def _exact_half_sinc(x: float) -> list[float]:
    """s, s', s'' of sin(q/2)/q at 40 digits (limits 1/2, 0, -1/24 at q = 0)."""
    if x == 0.0:
        return [0.5, 0.0, -1.0 / 24.0]
    with mpmath.workdps(40):
        f = lambda t: mpmath.sin(t / 2) / t  # noqa: E731
        return [float(mpmath.diff(f, mpmath.mpf(x), k)) for k in range(3)]


@pytest.mark.parametrize("x", NEAR_ZERO_AND_THRESHOLD)
def test_half_sinc_matches_mpmath(x: float) -> None:
    s, ds, d2s = half_sinc(x)
    exact = _exact_half_sinc(x)
    np.testing.assert_allclose(s, exact[0], rtol=1e-15)
    # Just above the threshold the closed forms of s' and s'' cancel ~400-fold (measured
    # error ~7e-14 relative at q = 0.25); 1e-12 bounds that with margin. s' -> 0 at q = 0,
    # so its absolute floor is 1e-17 of its scale |s''| = 1/24.
    np.testing.assert_allclose(ds, exact[1], rtol=1e-12, atol=1e-17)
    np.testing.assert_allclose(d2s, exact[2], rtol=1e-12)


def test_half_sinc_continuous_across_threshold() -> None:
    """The series (below) and the closed forms (above) meet: no jump at the switch."""
    below = np.array(half_sinc(np.nextafter(SERIES_THRESHOLD, 0.0)))
    above = np.array(half_sinc(SERIES_THRESHOLD))
    np.testing.assert_allclose(below, above, rtol=1e-13)


def test_half_sinc_keeps_shape_and_is_even(rng: np.random.Generator) -> None:
    q = rng.uniform(-1.0, 1.0, (3, 4))
    s, ds, d2s = half_sinc(q)
    assert s.shape == ds.shape == d2s.shape == (3, 4)
    ms, mds, md2s = half_sinc(-q)
    np.testing.assert_allclose(ms, s, rtol=1e-15)
    np.testing.assert_allclose(mds, -ds, rtol=1e-15)
    np.testing.assert_allclose(md2s, d2s, rtol=1e-15)


def test_segment_transform_is_a_rigid_arc() -> None:
    q, length = 0.8, 0.1
    T = segment_transform(q, length)
    # Rotation turns clockwise by q: the tip tangent is (sin q, cos q).
    np.testing.assert_allclose(T[:2, :2] @ [0.0, 1.0], [math.sin(q), math.cos(q)], rtol=1e-15)
    np.testing.assert_allclose(
        T[:2, 2], [length * (1 - math.cos(q)) / q, length * math.sin(q) / q], rtol=1e-15
    )
    # The tip lies on the circle of radius L/q centred at (L/q, 0).
    radius = length / q
    np.testing.assert_allclose(np.hypot(T[0, 2] - radius, T[1, 2]), radius, rtol=1e-14)
    np.testing.assert_allclose(
        segment_transform(0.0, length), [[1, 0, 0], [0, 1, length], [0, 0, 1]]
    )


def test_frames_compose_and_orientation_is_sum(rng: np.random.Generator) -> None:
    arm = SoftArm(segments=tuple(Segment(0.05 + 0.01 * i, 0.02, 0.05, 0.003) for i in range(4)))
    q = rng.uniform(-1.5, 1.5, 4)
    frames = segment_frames(q, arm)
    assert frames.shape == (5, 3, 3)
    np.testing.assert_allclose(frames[0], np.eye(3))
    for i in range(4):
        np.testing.assert_allclose(
            frames[i + 1], frames[i] @ segment_transform(q[i], arm.lengths[i]), rtol=1e-15
        )
    angle = tip_orientation(q, arm)
    np.testing.assert_allclose(angle, q.sum(), rtol=1e-15)
    np.testing.assert_allclose(
        frames[-1][:2, :2],
        [[math.cos(angle), math.sin(angle)], [-math.sin(angle), math.cos(angle)]],
        atol=1e-15,
    )
    np.testing.assert_allclose(tip_position(q, arm), frames[-1][:2, 2], rtol=1e-15)


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_tip_jacobian_matches_finite_differences(rng: np.random.Generator, n: int) -> None:
    arm = SoftArm(
        segments=tuple(Segment(float(rng.uniform(0.03, 0.1)), 0.02, 0.05, 0.003) for _ in range(n))
    )
    h = 1e-6  # central differences: error ~h² |p'''| + eps |p| / h ~ 1e-11 m
    for trial in range(6):
        q = rng.uniform(-2.0, 2.0, n)
        if trial == 0:
            q[:] = 0.0
        elif trial == 1:
            q[0] = SERIES_THRESHOLD
        fd = np.column_stack(
            [
                (tip_position(q + h * e, arm) - tip_position(q - h * e, arm)) / (2 * h)
                for e in np.eye(n)
            ]
        )
        np.testing.assert_allclose(
            tip_jacobian(q, arm), fd, rtol=1e-7, atol=1e-9 * arm.total_length
        )


def test_tip_jacobian_straight_arm_is_lever_arms() -> None:
    """Straight arm: bending segment k moves the tip along +x by (L_k/2 + Σ_{j>k} L_j)."""
    J = tip_jacobian([0.0, 0.0], PAPER_ARM)
    L1, L2 = PAPER_ARM.lengths
    np.testing.assert_allclose(J, [[L1 / 2 + L2, L2 / 2], [0.0, 0.0]], atol=1e-17)


def test_arc_points_run_along_the_backbone(rng: np.random.Generator) -> None:
    q = rng.uniform(-1.5, 1.5, 2)
    pts = arc_points(q, PAPER_ARM, samples_per_segment=10)
    frames = segment_frames(q, PAPER_ARM)
    assert pts.shape == (21, 2)
    for k in range(3):
        np.testing.assert_allclose(pts[10 * k], frames[k][:2, 2], atol=1e-15)
    # Equal arc steps along a circle: all chords within a segment have the same length.
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    np.testing.assert_allclose(steps[:10], steps[0], rtol=1e-12)
    np.testing.assert_allclose(steps[10:], steps[10], rtol=1e-12)
    # ... and the sampled length approaches the arc length from below.
    assert steps[:10].sum() < PAPER_ARM.lengths[0] < steps[:10].sum() * 1.01


@pytest.mark.parametrize("n", [1, 3])
def test_point_kinematics_are_the_arc_points_and_their_derivatives(rng, n: int) -> None:
    """Points at fractions of each segment: on the arcs (arc_points' samples at f = k/10),
    and their Jacobians against central differences, at q = 0 too."""
    segments = tuple(
        Segment(length=0.05 + 0.01 * i, mass=0.02, stiffness=0.07, damping=0.003) for i in range(n)
    )
    arm = SoftArm(segments)
    fractions = (0.3, 0.7, 1.0)
    q = np.vstack((np.zeros(n), rng.uniform(-1.5, 1.5, (4, n))))
    P, J = point_kinematics(q, arm, fractions)
    assert P.shape == (5, 3 * n, 2)
    assert J.shape == (5, 3 * n, 2, n)
    for row, qk in enumerate(q):
        samples = arc_points(qk, arm, samples_per_segment=10)
        for i in range(n):
            for j, f in enumerate(fractions):
                np.testing.assert_allclose(
                    P[row, 3 * i + j], samples[10 * i + round(10 * f)], rtol=0, atol=1e-15
                )
        for k in range(n):
            step = 1e-6
            up, down = qk.copy(), qk.copy()
            up[k] += step
            down[k] -= step
            column = (
                point_kinematics(up[None], arm, fractions)[0]
                - point_kinematics(down[None], arm, fractions)[0]
            )[0] / (2 * step)
            np.testing.assert_allclose(J[row, :, :, k], column, rtol=0, atol=1e-9)


# ---- docs/paper-notes.md, item 1: the literal eq. (1) vs the consistent arc ---------------------


def test_paper_eq1_tip_reproduces_paper_target() -> None:
    tip = paper_eq1_tip((0.35, 0.45), (0.067, 0.077))
    np.testing.assert_allclose(tip * 1e3, [2.087, 141.397], rtol=0, atol=1e-3)  # 1 µm


def test_consistent_tip_differs_from_literal_eq1_and_is_the_rigid_arc() -> None:
    q = np.array([0.35, 0.45])
    L = PAPER_ARM.lengths
    tip = tip_position(q, PAPER_ARM)
    literal = paper_eq1_tip(q, L)
    assert np.linalg.norm(tip - literal) > 1e-3  # more than 1 mm apart (tens of mm in fact)
    # The rigid arc: chord k has length 2 L_k sin(q_k/2)/q_k and points clockwise from +y
    # by (angle of the segment's base) + q_k/2.
    c1, c2 = 2 * L * np.sin(q / 2) / q
    a1, a2 = q[0] / 2, q[0] + q[1] / 2
    expected = c1 * np.array([math.sin(a1), math.cos(a1)]) + c2 * np.array(
        [math.sin(a2), math.cos(a2)]
    )
    np.testing.assert_allclose(tip, expected, rtol=1e-14)
    # Distance from the base by the law of cosines on the two chords.
    np.testing.assert_allclose(
        np.linalg.norm(tip), math.sqrt(c1**2 + c2**2 + 2 * c1 * c2 * math.cos(a2 - a1)), rtol=1e-14
    )


def test_kinematics_reject_wrong_shapes() -> None:
    with pytest.raises(ShapeError, match=r"q must have shape \(2,\), got \(3,\)"):
        tip_position([0.1, 0.2, 0.3], PAPER_ARM)
    with pytest.raises(ShapeError, match=r"q must have shape \(2,\), got \(1,\)"):
        paper_eq1_tip([0.1], (0.067, 0.077))


def test_tip_positions_equal_tip_position_row_by_row(rng: np.random.Generator) -> None:
    arm = PAPER_ARM
    q = np.vstack([np.zeros(2), [1e-9, -1e-9], rng.uniform(-2.5, 2.5, (20, 2))])
    expected = np.array([tip_position(row, arm) for row in q])
    np.testing.assert_allclose(tip_positions(q, arm), expected, rtol=0, atol=1e-15)
    with pytest.raises(ShapeError, match=r"q must have shape \(N, 2\), got \(2,\)"):
        tip_positions(np.zeros(2), arm)
