"""Shared cases for the tests of the planar model against the hand Lagrangian: random arms,
the special bending angles (zero, the series threshold, either side of it), the reference at a
state, the natural sizes of M, C q̇ and g, and the one comparison with its tolerances."""

from __future__ import annotations

import math

import numpy as np
from lagrangian import ReferenceDynamics, pcc_reference

from softmpc import CurvatureDynamics, Segment, SoftArm
from softmpc.model.half_sinc import SERIES_THRESHOLD

RTOL = 1e-10
# Absolute tolerances are 1e-14 of each quantity's natural size (below). Entries can be
# exactly 0 (g(0) = 0, off-diagonal cancellations), where a pure rtol would demand more
# than float64 can give; the observed disagreement is ~1e-16 of that size (round-off of
# a few dozen float64 operations), so 1e-14 leaves a 100x margin, yet is small enough
# that at q = 1e-12 the gravity torque (~1e-12 of its size) is still checked to 1 %.
ATOL_FRACTION = 1e-14

SPECIAL_Q = [
    0.0,
    1e-12,
    -1e-12,
    1e-8,
    -1e-8,
    1e-4,
    -1e-4,
    SERIES_THRESHOLD * (1 - 1e-9),
    SERIES_THRESHOLD,
    SERIES_THRESHOLD * (1 + 1e-9),
    0.2499,
    0.2501,
    -0.2499,
    -0.2501,
    -SERIES_THRESHOLD * (1 + 1e-9),
]


def random_arm(rng: np.random.Generator, n: int, inertia: bool = False) -> SoftArm:
    """An arm with random lengths, masses, stiffness, damping and in-plane gravity."""
    segs = tuple(
        Segment(
            length=float(rng.uniform(0.03, 0.12)),
            mass=float(rng.uniform(0.005, 0.05)),
            stiffness=float(rng.uniform(0.01, 0.1)),
            damping=float(rng.uniform(0.001, 0.01)),
            inertia=float(rng.uniform(1e-6, 1e-5)) if inertia else 0.0,
        )
        for _ in range(n)
    )
    angle = float(rng.uniform(0.0, 2.0 * math.pi))
    return SoftArm(segments=segs, gravity=(9.81 * math.sin(angle), -9.81 * math.cos(angle), 0.0))


def reference(arm: SoftArm, q: np.ndarray, dq: np.ndarray) -> ReferenceDynamics:
    return pcc_reference(q, dq, arm.lengths, arm.masses, arm.inertias, arm.gravity)


def scales(arm: SoftArm, dq: np.ndarray) -> tuple[float, float, float]:
    """Natural sizes of M [kg·m²], C q̇ and g [N·m]: total mass at the arm's full reach."""
    m, length = float(arm.masses.sum()), arm.total_length
    g = float(np.linalg.norm(arm.gravity))
    inertia = m * length**2 + float(arm.inertias.sum())
    return inertia, inertia * (float(dq @ dq) + 1.0), m * g * length


def assert_matches_reference(dyn: CurvatureDynamics, q: np.ndarray, dq: np.ndarray) -> None:
    arm = dyn.arm
    ref = reference(arm, q, dq)
    m_scale, c_scale, g_scale = scales(arm, dq)
    np.testing.assert_allclose(
        dyn.mass_matrix(q), ref.mass_matrix, rtol=RTOL, atol=ATOL_FRACTION * m_scale
    )
    np.testing.assert_allclose(
        dyn.coriolis(q, dq), ref.coriolis, rtol=RTOL, atol=ATOL_FRACTION * c_scale
    )
    np.testing.assert_allclose(dyn.gravity(q), ref.gravity, rtol=RTOL, atol=ATOL_FRACTION * g_scale)
    expected_bias = ref.coriolis + arm.damping * dq + ref.gravity + arm.stiffness * q
    np.testing.assert_allclose(
        dyn.bias(q, dq), expected_bias, rtol=RTOL, atol=ATOL_FRACTION * (c_scale + g_scale)
    )
    M, h = dyn.mass_matrix_and_bias(q, dq)
    np.testing.assert_allclose(M, ref.mass_matrix, rtol=RTOL, atol=ATOL_FRACTION * m_scale)
    np.testing.assert_allclose(
        h, expected_bias, rtol=RTOL, atol=ATOL_FRACTION * (c_scale + g_scale)
    )
