"""CurvatureDynamics (Pinocchio CRBA/RNEA pulled back through J) against a hand Lagrangian.

The reference (tests/support/lagrangian.py) is derived with sympy directly from the arc geometry in
curvature coordinates and evaluated at 50 digits from power series, so it shares nothing
with softmpc's code path (RPPR chain, URDF, Pinocchio, the half_sinc series).
"""

from __future__ import annotations

import mpmath
import numpy as np
import pinocchio as pin
import pytest
from lagrangian import SERIES_FUNCTIONS, pcc_reference
from model_cases import (
    ATOL_FRACTION,
    RTOL,
    SPECIAL_Q,
    assert_matches_reference,
    random_arm,
    reference,
    scales,
)

from softmpc import PAPER_ARM, CurvatureDynamics, Segment, SoftArm
from softmpc.model.half_sinc import SERIES_THRESHOLD

# ---- the reference itself --------------------------------------------------------------


@pytest.mark.parametrize("x", [0.7, -1.9, 2.9, 1e-3])
def test_reference_series_equal_closed_forms(x: float) -> None:
    """The reference's power series reproduce the closed forms (and their derivatives)."""
    closed = {
        "SinHalfOverQ": lambda t: mpmath.sin(t / 2) / t,
        "OneMinusCosOverQ": lambda t: (1 - mpmath.cos(t)) / t,
        "SinOverQ": lambda t: mpmath.sin(t) / t,
    }
    with mpmath.workdps(60):
        for name, f in closed.items():
            for k in range(3):
                exact = mpmath.diff(f, mpmath.mpf(x), k)
                with mpmath.workdps(50):
                    series = SERIES_FUNCTIONS[name](k, x)
                assert abs(series - exact) <= mpmath.mpf(10) ** -40 * (1 + abs(exact)), (name, k)


def test_reference_series_limits_at_zero() -> None:
    """At q = 0 the series give the exact limits of the 0/0 forms."""
    f = SERIES_FUNCTIONS
    assert f["SinHalfOverQ"](0, 0) == mpmath.mpf(1) / 2
    assert f["SinHalfOverQ"](2, 0) == -mpmath.mpf(1) / 24
    assert f["OneMinusCosOverQ"](1, 0) == mpmath.mpf(1) / 2
    assert f["SinOverQ"](0, 0) == 1


def test_reference_is_the_known_pendulum_limit() -> None:
    """Straight single segment: the hand value of M at q = 0 is m L²/16.

    At q = 0, the chord midpoint is at L/2 along +y and moves with d/dq of
    L sin(q/2)/q (sin(q/2), cos(q/2)) = (L/4, 0): M = m L²/16.
    """
    ref = pcc_reference([0.0], [0.0], [0.1], [0.02], [0.0], (0.0, -9.81, 0.0))
    np.testing.assert_allclose(ref.mass_matrix, [[0.02 * 0.1**2 / 16]], rtol=1e-15)
    np.testing.assert_allclose(ref.gravity, [0.0], atol=1e-30)
    np.testing.assert_allclose(ref.potential, 0.02 * 9.81 * 0.05, rtol=1e-15)


# ---- Pinocchio against the reference ---------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3])
def test_dynamics_match_lagrangian_at_random_states(rng: np.random.Generator, n: int) -> None:
    for _ in range(3):
        arm = random_arm(rng, n)
        dyn = CurvatureDynamics(arm)
        for _ in range(3):
            q = rng.uniform(-1.5, 1.5, n)
            dq = rng.uniform(-3.0, 3.0, n)
            assert_matches_reference(dyn, q, dq)


def test_paper_arm_matches_lagrangian(rng: np.random.Generator) -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    for q in ([0.35, 0.45], [0.0, 0.0], *rng.uniform(-2.5, 2.5, (4, 2))):
        assert_matches_reference(dyn, np.asarray(q), rng.uniform(-5.0, 5.0, 2))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_dynamics_exact_near_zero_and_across_series_threshold(
    rng: np.random.Generator, n: int
) -> None:
    arm = random_arm(rng, n)
    dyn = CurvatureDynamics(arm)
    for value in SPECIAL_Q:
        dq = rng.uniform(-3.0, 3.0, n)
        # Every segment at the special value, and the first one only (the others random).
        assert_matches_reference(dyn, np.full(n, value), dq)
        q = rng.uniform(-1.0, 1.0, n)
        q[0] = value
        assert_matches_reference(dyn, q, dq)


def test_dynamics_with_rotational_inertia_match_lagrangian(rng: np.random.Generator) -> None:
    arm = random_arm(rng, 3, inertia=True)
    assert float(arm.inertias.min()) > 0.0
    dyn = CurvatureDynamics(arm)
    for q in (np.zeros(3), np.full(3, 1e-8), *rng.uniform(-1.5, 1.5, (3, 3))):
        assert_matches_reference(dyn, q, rng.uniform(-3.0, 3.0, 3))
    # The inertia matters: the same arm without it has a different M.
    no_inertia = SoftArm(
        segments=tuple(Segment(s.length, s.mass, s.stiffness, s.damping) for s in arm.segments),
        gravity=arm.gravity,
    )
    q = np.array([0.3, -0.2, 0.5])
    diff = CurvatureDynamics(arm).mass_matrix(q) - CurvatureDynamics(no_inertia).mass_matrix(q)
    assert np.min(np.abs(np.diag(diff))) > 1e-7


# ---- structural properties -------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_mass_matrix_symmetric_positive_definite(rng: np.random.Generator, n: int) -> None:
    dyn = CurvatureDynamics(random_arm(rng, n, inertia=n == 5))
    for _ in range(10):
        M = dyn.mass_matrix(rng.uniform(-2.5, 2.5, n))
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0.0


@pytest.mark.parametrize("n", [1, 2, 3])
def test_rigid_mass_matrix_is_singular(rng: np.random.Generator, n: int) -> None:
    """The rigid B has rank 2n < 4n (point masses): why M = JᵀBJ and not ABA (docs/model.md)."""
    dyn = CurvatureDynamics(random_arm(rng, n))
    q = rng.uniform(-1.5, 1.5, n)
    B = pin.crba(dyn.model, dyn.data, dyn.joint_positions(q))
    assert np.linalg.matrix_rank(B, tol=1e-12 * np.abs(B).max()) == 2 * n
    assert np.linalg.eigvalsh(dyn.mass_matrix(q)).min() > 0.0


@pytest.mark.parametrize("n", [1, 2, 3])
def test_mdot_minus_two_c_is_skew(rng: np.random.Generator, n: int) -> None:
    dyn = CurvatureDynamics(random_arm(rng, n))
    h = 1e-5  # central difference: truncation ~h² and round-off ~eps/h, both < 1e-9 relative
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, n)
        q[0] = rng.choice([0.0, 1e-9, SERIES_THRESHOLD, q[0]])
        dq = rng.uniform(-3.0, 3.0, n)
        m_dot = (dyn.mass_matrix(q + h * dq) - dyn.mass_matrix(q - h * dq)) / (2 * h)
        C = dyn.coriolis_matrix(q, dq)
        S = m_dot - 2.0 * C
        scale = np.abs(m_dot).max() + np.abs(C).max()
        np.testing.assert_allclose(S + S.T, np.zeros((n, n)), rtol=0, atol=1e-8 * scale)
        # coriolis() is RNEA minus gravity: it inherits the round-off of g's size.
        _, c_scale, g_scale = scales(dyn.arm, dq)
        np.testing.assert_allclose(
            C @ dq, dyn.coriolis(q, dq), rtol=RTOL, atol=ATOL_FRACTION * (c_scale + g_scale)
        )


def test_coriolis_matrix_is_not_trivially_zero() -> None:
    """Guard for the skew test: C has entries of the size of Ṁ at a bent, moving state."""
    dyn = CurvatureDynamics(PAPER_ARM)
    C = dyn.coriolis_matrix([0.6, -0.4], [2.0, -1.0])
    assert np.abs(C).max() > 1e-6


def test_forward_inverts_inverse(rng: np.random.Generator) -> None:
    dyn = CurvatureDynamics(random_arm(rng, 3))
    for _ in range(5):
        q, dq, tau = rng.uniform(-1.5, 1.5, (3, 3))
        f = rng.uniform(-0.1, 0.1, 2)
        ddq = dyn.forward(q, dq, tau, f_ext=f)
        np.testing.assert_allclose(
            dyn.inverse(q, dq, ddq), tau + dyn.external_torque(q, f), rtol=1e-10, atol=1e-13
        )


# ---- energy ----------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3])
def test_energy_terms_match_lagrangian(rng: np.random.Generator, n: int) -> None:
    arm = random_arm(rng, n, inertia=n == 3)
    dyn = CurvatureDynamics(arm)
    for q in (np.zeros(n), *rng.uniform(-1.5, 1.5, (4, n))):
        dq = rng.uniform(-3.0, 3.0, n)
        energy = dyn.energy(q, dq)
        ref = reference(arm, q, dq)
        m_scale, _, g_scale = scales(arm, dq)
        np.testing.assert_allclose(
            energy["kinetic"], 0.5 * dq @ dyn.mass_matrix(q) @ dq, rtol=1e-14
        )
        np.testing.assert_allclose(
            energy["kinetic"], ref.kinetic, rtol=RTOL, atol=ATOL_FRACTION * m_scale * (dq @ dq)
        )
        np.testing.assert_allclose(
            energy["gravity"], ref.potential, rtol=RTOL, atol=ATOL_FRACTION * g_scale
        )
        np.testing.assert_allclose(energy["elastic"], 0.5 * q @ (arm.stiffness * q), rtol=1e-15)
        np.testing.assert_allclose(
            energy["total"],
            energy["kinetic"] + energy["gravity"] + energy["elastic"],
            rtol=1e-15,
        )


@pytest.mark.parametrize("n", [2, 3])
def test_vectorised_and_scalar_paths_match_lagrangian(rng: np.random.Generator, n: int) -> None:
    """Both evaluation paths (math per segment, NumPy over segments) against the reference."""
    arm = random_arm(rng, n)
    scalar, vectorised = CurvatureDynamics(arm), CurvatureDynamics(arm)
    vectorised.SCALAR_SEGMENTS = 0  # type: ignore[misc]  # force the NumPy path
    for q in (np.zeros(n), np.full(n, 1e-8), *rng.uniform(-1.5, 1.5, (2, n))):
        dq = rng.uniform(-3.0, 3.0, n)
        for dyn in (scalar, vectorised):
            assert_matches_reference(dyn, q, dq)


def test_paths_agree_for_eight_segments(rng: np.random.Generator) -> None:
    arm = random_arm(rng, 8)
    scalar, vectorised = CurvatureDynamics(arm), CurvatureDynamics(arm)
    scalar.SCALAR_SEGMENTS = 8  # type: ignore[misc]
    for q in (np.zeros(8), rng.uniform(-0.3, 0.3, 8), rng.uniform(-2.0, 2.0, 8)):
        dq, tau = rng.uniform(-3.0, 3.0, 8), rng.uniform(-0.1, 0.1, 8)
        M_s, h_s = scalar.mass_matrix_and_bias(q, dq)
        M_v, h_v = vectorised.mass_matrix_and_bias(q, dq)
        np.testing.assert_allclose(M_v, M_s, rtol=1e-13, atol=1e-15 * np.abs(M_s).max())
        np.testing.assert_allclose(h_v, h_s, rtol=1e-13, atol=1e-15 * np.abs(h_s).max())
        np.testing.assert_allclose(
            vectorised.forward(q, dq, tau), scalar.forward(q, dq, tau), rtol=1e-10
        )
