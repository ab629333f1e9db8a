"""SpatialDynamics (CRBA/RNEA of the eight-joint chain pulled back through J) against an
independent Lagrangian (tests/support/spatial_lagrangian.py: the arc geometry, T and V, the
Euler-Lagrange equations at 60 digits; no chain, no Euler angles, no Pinocchio)."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from spatial_helpers import (
    ELONGATION,
    bending,
    random_arm,
    random_state,
    reference,
    scales,
    spatial_segment,
)
from spatial_lagrangian import SegmentParameters, sinc_and_versine, spatial_reference

from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.model.spatial.half_angle import SQUARE_SERIES_THRESHOLD
from softmpc.model.spatial.kinematics import tip_position, tip_rotation

RTOL = 1e-10
# As in tests/model/test_dynamics.py: entries can vanish (g at the straight pose under a
# vertical gravity, off-diagonal cancellations), where only an absolute floor works; 1e-14
# of each quantity's natural size is ~100x the disagreement observed, small enough that a
# term of 1e-12 of that size is still checked to 1 %.
ATOL_FRACTION = 1e-14

SPECIAL_THETA = [
    0.0,
    1e-12,
    1e-8,
    1e-4,
    SERIES_THRESHOLD * (1 - 1e-9),
    SERIES_THRESHOLD * (1 + 1e-9),
    SQUARE_SERIES_THRESHOLD * (1 - 1e-9),  # σ's switch
    SQUARE_SERIES_THRESHOLD * (1 + 1e-9),
    2 * SQUARE_SERIES_THRESHOLD * (1 - 1e-9),  # κ's switch (σ at θ/2)
    2 * SQUARE_SERIES_THRESHOLD * (1 + 1e-9),
]
"""Bending angles [rad] at and near the straight pose and on both sides of each switch."""


def assert_matches_reference(
    dyn: CurvatureDynamics,
    q: np.ndarray,
    dq: np.ndarray,
    rtol: float = RTOL,
    atol_fraction: float = ATOL_FRACTION,
) -> None:
    """M, C q̇, g, h, the energies, the tip and its frame equal the reference's."""
    arm = dyn.arm
    ref = reference(arm, q, dq)
    m_size, c_size, g_size = (atol_fraction * s for s in scales(arm, dq))
    M = dyn.mass_matrix(q)
    np.testing.assert_allclose(M, ref.mass_matrix, rtol=rtol, atol=m_size)
    np.testing.assert_allclose(dyn.coriolis(q, dq), ref.coriolis, rtol=rtol, atol=c_size)
    np.testing.assert_allclose(dyn.gravity(q), ref.gravity, rtol=rtol, atol=g_size)
    expected_bias = ref.coriolis + ref.gravity + arm.damping * dq + arm.stiffness * q
    M2, h = dyn.mass_matrix_and_bias(q, dq)
    np.testing.assert_allclose(M2, M, rtol=0, atol=0)
    np.testing.assert_allclose(h, expected_bias, rtol=rtol, atol=c_size + g_size)
    np.testing.assert_allclose(dyn.bias(q, dq), h, rtol=0, atol=0)
    energy = dyn.energy(q, dq)
    np.testing.assert_allclose(energy["kinetic"], ref.kinetic, rtol=rtol, atol=c_size)
    np.testing.assert_allclose(energy["gravity"], ref.potential, rtol=rtol, atol=g_size)
    np.testing.assert_allclose(tip_position(q, arm), ref.tip, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tip_rotation(q, arm), ref.tip_rotation, rtol=0, atol=1e-14)


# ---- the reference itself --------------------------------------------------------------


@pytest.mark.parametrize("theta", [0.0, 1e-30, 1e-10, 0.3, 2.0, 6.0])
def test_reference_functions_are_the_closed_forms(theta: float) -> None:
    """The reference's s and c equal sin θ/θ and (1 − cos θ)/θ² (their limits at 0)."""
    with mpmath.workdps(100):
        t = mpmath.mpf(theta)
        exact_s = mpmath.sinc(t)
        exact_c = (1 - mpmath.cos(t)) / t**2 if theta else mpmath.mpf(1) / 2
    with mpmath.workdps(60):
        s, c = sinc_and_versine(mpmath.mpf(theta) ** 2)
    assert abs(s - exact_s) < mpmath.mpf(10) ** -55
    assert abs(c - exact_c) < mpmath.mpf(10) ** -55


def test_reference_straight_segment_is_the_hand_value() -> None:
    """A straight segment: the chord midpoint moves by (L/4) ḃ and (L/2) ė, its frame
    turns at ḃ/2, so M = diag(m L²/16 + I/4, m L²/16 + I/4, m L²/4); V = m g L (1 + e)/2."""
    length, mass, inertia, axial = 0.1, 0.02, 3e-6, 1e-6
    segment = SegmentParameters(length, mass, inertia, axial, elongation=True)
    ref = spatial_reference([0.0] * 3, [0.0] * 3, [segment], (0.0, 0.0, -9.81))
    bend = mass * length**2 / 16 + inertia / 4
    np.testing.assert_allclose(
        ref.mass_matrix, np.diag([bend, bend, mass * length**2 / 4]), rtol=1e-15, atol=1e-22
    )
    np.testing.assert_allclose(ref.gravity, [0.0, 0.0, mass * 9.81 * length / 2], rtol=1e-15)
    np.testing.assert_allclose(ref.potential, mass * 9.81 * length / 2, rtol=1e-15)
    np.testing.assert_allclose(ref.tip, [0.0, 0.0, length], rtol=1e-15)


# ---- the prototype against the reference -----------------------------------------------


@pytest.mark.parametrize("elongation", ELONGATION)
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_dynamics_match_lagrangian_at_random_states(
    rng: np.random.Generator, n: int, elongation: str
) -> None:
    arm = random_arm(rng, n, elongation)
    dyn = CurvatureDynamics(arm)
    for _ in range(2 if n < 4 else 1):
        assert_matches_reference(dyn, *random_state(rng, arm))


@pytest.mark.parametrize("elongation", ["none", "mixed"])
def test_dynamics_exact_near_straight_and_across_the_series_switches(
    rng: np.random.Generator, elongation: str
) -> None:
    arm = random_arm(rng, 2, elongation)
    dyn = CurvatureDynamics(arm)
    for theta in SPECIAL_THETA:
        q, dq = random_state(rng, arm, theta_max=1.0)
        # Both segments at the special angle, in random directions; then the first only.
        for segment in range(2):
            start = sum(s.n_coordinates for s in arm.segments[:segment])
            q[start : start + 2] = bending(theta, rng.uniform(-math.pi, math.pi))
        assert_matches_reference(dyn, q, dq)
        q[0:2] = bending(theta, rng.uniform(-math.pi, math.pi))
        q[arm.segments[0].n_coordinates :] = random_state(rng, arm)[0][
            arm.segments[0].n_coordinates :
        ]
        assert_matches_reference(dyn, q, dq)


@pytest.mark.parametrize("theta", [3.0, 4.5, 5.5, 6.0, 6.2, 6.25, 6.28])
def test_dynamics_match_lagrangian_at_large_bending(rng: np.random.Generator, theta: float) -> None:
    """Up to just below 2π, where the Y-Z-X angles are singular. The worst direction is
    φ = ±45°, ±135° (|bx by| = θ²/2, cos²β = 1 − sin⁴(θ/4) ≈ (2π − θ)²/8 smallest), where
    the pull-back amplifies round-off: the usual tolerances hold to θ = 6.2; beyond, M and h
    are checked to 1e-9 of their natural sizes (at 6.28 the error is ~2e-10 of them,
    docs/model.md)."""
    tolerances = {"rtol": 0.0, "atol_fraction": 1e-9} if theta > 6.2 else {}
    arm = random_arm(rng, 2, "mixed")
    dyn = CurvatureDynamics(arm)
    for phi in (math.pi / 4, -3 * math.pi / 4, 0.0):
        q, dq = random_state(rng, arm)
        q[0:2] = bending(theta, phi)
        assert_matches_reference(dyn, q, dq, **tolerances)


def test_the_inertias_matter(rng: np.random.Generator) -> None:
    """The comparisons see the rotational inertias: removing them changes M."""
    arm = random_arm(rng, 2, "all")
    bare = SoftArm(
        segments=tuple(
            spatial_segment(
                s.length,
                s.mass,
                s.stiffness,
                s.damping,
                elongation=True,
                axial_stiffness=s.axial_stiffness,
            )
            for s in arm.segments
        ),
        gravity=arm.gravity,
    )
    q, _ = random_state(rng, arm)
    diff = CurvatureDynamics(arm).mass_matrix(q) - CurvatureDynamics(bare).mass_matrix(q)
    assert np.abs(diff).max() > 1e-7


# ---- structural properties -------------------------------------------------------------


@pytest.mark.parametrize("elongation", ELONGATION)
def test_mass_matrix_symmetric_positive_definite(rng: np.random.Generator, elongation: str) -> None:
    arm = random_arm(rng, 4, elongation)
    dyn = CurvatureDynamics(arm)
    for _ in range(10):
        M = dyn.mass_matrix(random_state(rng, arm, theta_max=6.2)[0])
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0.0


def test_forward_inverts_inverse_and_the_tip_force(rng: np.random.Generator) -> None:
    arm = random_arm(rng, 3, "mixed")
    dyn = CurvatureDynamics(arm)
    q, dq = random_state(rng, arm)
    tau = rng.uniform(-0.05, 0.05, dyn.n)
    ddq = dyn.forward(q, dq, tau)
    np.testing.assert_allclose(dyn.inverse(q, dq, ddq), tau, rtol=1e-9, atol=1e-14)
    force = np.array([0.1, -0.2, 0.3])
    with_force = dyn.forward(q, dq, tau, f_ext=force)
    np.testing.assert_allclose(
        dyn.inverse(q, dq, with_force), tau + dyn.external_torque(q, force), rtol=1e-9, atol=1e-14
    )


def test_rigid_mass_matrix_is_singular(rng: np.random.Generator) -> None:
    """Seven massless links per segment: B has rank well below 8n (why CRBA, not ABA)."""
    import pinocchio as pin

    dyn = CurvatureDynamics(random_arm(rng, 2, "none", inertia=False))
    q, _ = random_state(rng, dyn.arm)
    B = pin.crba(dyn.model, dyn.data, dyn.joint_positions(q))
    assert np.linalg.matrix_rank(B, tol=1e-12 * np.abs(B).max()) <= 3 * dyn.arm.n_segments


# ---- errors ----------------------------------------------------------------------------


def test_states_outside_the_valid_range_are_refused(rng: np.random.Generator) -> None:
    arm = random_arm(rng, 2, "mixed")
    dyn = CurvatureDynamics(arm)
    q, dq = random_state(rng, arm)
    bad = q.copy()
    bad[arm.segments[0].n_coordinates : arm.segments[0].n_coordinates + 2] = bending(6.3, 1.0)
    message = r"bending angle \|b\| of segment 2 must be < 2π"
    with pytest.raises(InvalidParameterError, match=message):
        dyn.mass_matrix(bad)
    bad = q.copy()
    bad[2] = -1.0  # segment 1 elongates ("mixed")
    with pytest.raises(InvalidParameterError, match=r"elongation e of segment 1 must be > −1"):
        dyn.forward(bad, dq, np.zeros(dyn.n))
    with pytest.raises(ShapeError, match=rf"q must have shape \({dyn.n},\), got \(2,\)"):
        dyn.bias([0.0, 0.0], dq)
    with pytest.raises(ShapeError, match=rf"dq must have shape \({dyn.n},\)"):
        dyn.bias(q, dq[:-1])
    with pytest.raises(SoftMPCTypeError, match="arm must be a SoftArm, got str"):
        CurvatureDynamics("arm")  # type: ignore[arg-type]
    with pytest.raises(ShapeError, match=r"f_ext must have shape \(3,\), got \(2,\)"):
        dyn.forward(q, dq, np.zeros(dyn.n), f_ext=[1.0, 0.0])
