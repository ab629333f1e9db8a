"""Property tests (hypothesis) of the model over wide ranges of states and arms.

Bending angles from ±1e-14 to ±2π (sign × 10^u with u uniform in [-14, log10 2π], plus
exact 0, the series threshold and ±2π), rates up to ±100 rad/s, 1 to 6 segments with
lengths 1-30 cm, masses 1-200 g, stiffness 1e-4-10 N·m/rad, damping 1e-5-1 N·m·s/rad
(log-uniform) and gravity of any in-plane direction. Checked: the mapping against its
series at 50 digits, M(q) symmetric positive definite, and M, C q̇, g and h against the
hand-derived Lagrangian of tests/support/lagrangian.py (n <= 3, where deriving it takes seconds;
for n = 4-6 the Euler-Lagrange identities g = ∂V/∂q and C q̇ = Ṁq̇ − ½∂(q̇ᵀMq̇)/∂q are
checked by central differences of the model's own energy instead).

Hypothesis runs derandomized without a database, so CI sees the same examples each time.
"""

from __future__ import annotations

import math
import re

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lagrangian import SERIES_FUNCTIONS
from model_cases import ATOL_FRACTION, RTOL, reference, scales

from softmpc import PAPER_ARM, CurvatureDynamics, Segment, SoftArm
from softmpc.errors import NonFiniteError, ShapeError
from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.model.mapping import CurvatureMapping

TWO_PI = 2.0 * math.pi

PROPERTY = settings(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def log_uniform(low: float, high: float) -> st.SearchStrategy[float]:
    """Values spread evenly over the decades between low and high (> 0)."""
    return st.floats(math.log10(low), math.log10(high)).map(lambda u: 10.0**u)


def bending_angles() -> st.SearchStrategy[float]:
    """Angles of every magnitude from 1e-14 to 2π rad, either sign, and the edge values."""
    magnitude = st.floats(-14.0, math.log10(TWO_PI)).map(lambda u: 10.0**u)
    signed = st.tuples(st.sampled_from((-1.0, 1.0)), magnitude).map(lambda t: t[0] * t[1])
    edges = st.sampled_from(
        (0.0, SERIES_THRESHOLD, -SERIES_THRESHOLD, TWO_PI, -TWO_PI, 1e-14, -1e-14)
    )
    return st.one_of(signed, edges)


velocities = st.floats(-100.0, 100.0)


@st.composite
def arms(draw: st.DrawFn, min_n: int = 1, max_n: int = 6) -> SoftArm:
    """A random arm of min_n..max_n segments with physical parameters over wide ranges."""
    n = draw(st.integers(min_n, max_n))
    segments = tuple(
        Segment(
            length=draw(log_uniform(0.01, 0.30)),
            mass=draw(log_uniform(0.001, 0.200)),
            stiffness=draw(log_uniform(1e-4, 10.0)),
            damping=draw(log_uniform(1e-5, 1.0)),
            inertia=draw(st.one_of(st.just(0.0), log_uniform(1e-9, 1e-5))),
        )
        for _ in range(n)
    )
    angle = draw(st.floats(0.0, TWO_PI))
    gravity = (9.81 * math.sin(angle), -9.81 * math.cos(angle), 0.0)
    return SoftArm(segments=segments, gravity=gravity)


@st.composite
def states(
    draw: st.DrawFn, min_n: int = 1, max_n: int = 6
) -> tuple[SoftArm, np.ndarray, np.ndarray]:
    """An arm and a state (q, q̇) of matching size."""
    arm = draw(arms(min_n, max_n))
    n = arm.n_segments
    q = np.array(draw(st.lists(bending_angles(), min_size=n, max_size=n)))
    dq = np.array(draw(st.lists(velocities, min_size=n, max_size=n)))
    return arm, q, dq


def _half_sinc_reference(q: float) -> tuple[float, float, float]:
    """s, s', s'' of s(q) = sin(q/2)/q from the reference's power series at 50 digits."""
    f = SERIES_FUNCTIONS["SinHalfOverQ"]
    with mpmath.workdps(50):
        return float(f(0, q)), float(f(1, q)), float(f(2, q))


# ---- the mapping -----------------------------------------------------------------------


@settings(PROPERTY, max_examples=150)
@given(states())
def test_mapping_finite_and_equal_to_its_series(
    state: tuple[SoftArm, np.ndarray, np.ndarray],
) -> None:
    """ξ = m(q), the entries of J and J̇q̇ are finite and equal the 50-digit series (eq. (4))."""
    arm, q, dq = state
    mapping = CurvatureMapping(arm.lengths)
    xi = mapping.joint_positions(q)
    jac = mapping.jacobian(q)
    acc = mapping.velocity_product(q, dq)
    for value in (xi, jac, acc):
        assert np.isfinite(value).all()
    ref = np.array([_half_sinc_reference(float(v)) for v in q])  # (n, 3): s, s', s''
    L = arm.lengths
    rows = 4 * np.arange(arm.n_segments)
    # The closed forms lose ~3 digits to cancellation just above the series threshold
    # (1/q² terms of size 16 summing to -1/24), so 1e-11 relative; the absolute floor is
    # 1e-16 of the natural size (L, L/q², L q̇²) for entries that are exactly 0 or tiny.
    np.testing.assert_allclose(xi[rows], q / 2.0, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(xi[rows + 3], q / 2.0, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(xi[rows + 1], L * ref[:, 0], rtol=1e-11, atol=1e-16 * L.max())
    np.testing.assert_allclose(xi[rows + 2], xi[rows + 1], rtol=0.0, atol=0.0)
    cols = np.arange(arm.n_segments)
    np.testing.assert_allclose(jac[rows, cols], 0.5, rtol=0.0, atol=0.0)
    np.testing.assert_allclose(jac[rows + 1, cols], L * ref[:, 1], rtol=1e-11, atol=1e-16 * L.max())
    # J is block diagonal: every other entry is exactly zero.
    assert np.count_nonzero(jac) <= 4 * arm.n_segments
    np.testing.assert_allclose(
        acc[rows + 1],
        L * ref[:, 2] * dq**2,
        rtol=1e-11,
        atol=1e-16 * L.max() * (float(np.max(dq**2)) + 1.0),
    )
    np.testing.assert_allclose(acc[rows], 0.0, rtol=0.0, atol=0.0)


# ---- the mass matrix and the bias --------------------------------------------------------


@settings(PROPERTY, max_examples=100)
@given(states())
def test_mass_matrix_symmetric_positive_definite_and_bias_finite(
    state: tuple[SoftArm, np.ndarray, np.ndarray],
) -> None:
    arm, q, dq = state
    dyn = CurvatureDynamics(arm)
    M, h = dyn.mass_matrix_and_bias(q, dq)
    assert np.isfinite(M).all()
    assert np.isfinite(h).all()
    np.testing.assert_allclose(M, M.T, rtol=0.0, atol=1e-15 * np.abs(M).max())
    factor = np.linalg.cholesky(M)  # raises LinAlgError unless M is positive definite
    np.testing.assert_allclose(factor @ factor.T, M, rtol=1e-12, atol=1e-15 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0.0
    # The pieces of h (eq. (2)) are finite too, and sum to h.
    c, g = dyn.coriolis(q, dq), dyn.gravity(q)
    _, c_scale, g_scale = scales(arm, dq)
    elastic_damping = arm.damping * dq + arm.stiffness * q
    np.testing.assert_allclose(
        c + g + elastic_damping,
        h,
        rtol=1e-12,
        atol=1e-14 * (c_scale + g_scale + np.abs(elastic_damping).max()),
    )


@settings(PROPERTY, max_examples=40)
@given(states(max_n=3))
def test_dynamics_match_hand_derived_lagrangian(
    state: tuple[SoftArm, np.ndarray, np.ndarray],
) -> None:
    """M, C q̇, g and h equal the sympy Lagrangian from the arc geometry (n = 1..3)."""
    arm, q, dq = state
    dyn = CurvatureDynamics(arm)
    ref = reference(arm, q, dq)
    m_scale, c_scale, g_scale = scales(arm, dq)
    M, h = dyn.mass_matrix_and_bias(q, dq)
    np.testing.assert_allclose(M, ref.mass_matrix, rtol=RTOL, atol=ATOL_FRACTION * m_scale)
    np.testing.assert_allclose(
        dyn.coriolis(q, dq), ref.coriolis, rtol=RTOL, atol=ATOL_FRACTION * (c_scale + g_scale)
    )
    np.testing.assert_allclose(dyn.gravity(q), ref.gravity, rtol=RTOL, atol=ATOL_FRACTION * g_scale)
    # K q and D q̇ are single products; where they nearly cancel C q̇ + g, h is small and
    # only an absolute floor of their size makes sense.
    elastic_damping = arm.damping * dq + arm.stiffness * q
    expected = ref.coriolis + ref.gravity + elastic_damping
    floor = ATOL_FRACTION * (c_scale + g_scale) + 1e-15 * np.abs(elastic_damping).max()
    np.testing.assert_allclose(h, expected, rtol=RTOL, atol=floor)
    np.testing.assert_allclose(dyn.bias(q, dq), h, rtol=0.0, atol=0.0)


@settings(PROPERTY, max_examples=30)
@given(states(min_n=4, max_n=6))
def test_euler_lagrange_identities_for_long_arms(
    state: tuple[SoftArm, np.ndarray, np.ndarray],
) -> None:
    """n = 4..6: g = ∂V/∂q and C q̇ = Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q, by central differences.

    V is Pinocchio's potential energy of the point masses (dyn.energy), a code path
    independent of RNEA's gravity torque. Step 1e-6 rad: truncation ~1e-12 and round-off
    ~1e-10 of the natural sizes, so 1e-7 of them is a safe bound.
    """
    arm, q, dq = state
    dyn = CurvatureDynamics(arm)
    n, step = arm.n_segments, 1e-6
    _, c_scale, g_scale = scales(arm, dq)
    eye = np.eye(n) * step
    dV = np.array(
        [
            (dyn.energy(q + e, dq)["gravity"] - dyn.energy(q - e, dq)["gravity"]) / (2 * step)
            for e in eye
        ]
    )
    np.testing.assert_allclose(dyn.gravity(q), dV, rtol=0.0, atol=1e-7 * g_scale)
    m_dot = (dyn.mass_matrix(q + step * dq) - dyn.mass_matrix(q - step * dq)) / (2 * step)
    dT = np.array(
        [
            (dq @ dyn.mass_matrix(q + e) @ dq - dq @ dyn.mass_matrix(q - e) @ dq) / (4 * step)
            for e in eye
        ]
    )
    np.testing.assert_allclose(
        dyn.coriolis(q, dq), m_dot @ dq - dT, rtol=0.0, atol=1e-7 * (c_scale + g_scale)
    )


def test_reference_series_cover_two_pi() -> None:
    """The reference's series are valid up to 2π: they equal the closed forms there."""
    with mpmath.workdps(80):
        for x in (TWO_PI, -TWO_PI, 5.0):
            xm = mpmath.mpf(x)
            for k in range(3):
                exact = mpmath.diff(lambda t: mpmath.sin(t / 2) / t, xm, k)
                with mpmath.workdps(50):
                    series = SERIES_FUNCTIONS["SinHalfOverQ"](k, x)
                assert abs(series - exact) <= mpmath.mpf(10) ** -45 * (1 + abs(exact))


# ---- validation over arbitrary bad input ---------------------------------------------------

_PAPER_DYNAMICS = CurvatureDynamics(PAPER_ARM)


@settings(PROPERTY, max_examples=60)
@given(st.lists(st.integers(0, 4), min_size=0, max_size=3).filter(lambda s: s != [2]))
def test_any_wrong_shape_is_a_shape_error_naming_both_shapes(shape: list[int]) -> None:
    bad = np.zeros(tuple(shape))
    for method, args in (
        ("mass_matrix", (bad,)),
        ("bias", (bad, np.zeros(2))),
        ("forward", (np.zeros(2), np.zeros(2), bad)),
    ):
        name = {"mass_matrix": "q", "bias": "q", "forward": "tau"}[method]
        expected = re.escape(f"{name} must have shape (2,), got {tuple(shape)}")
        with pytest.raises(ShapeError, match=f"^{expected}$"):
            getattr(_PAPER_DYNAMICS, method)(*args)


@settings(PROPERTY, max_examples=60)
@given(
    st.integers(0, 1),
    st.sampled_from((math.nan, math.inf, -math.inf)),
    st.sampled_from(("q", "dq", "tau")),
)
def test_any_non_finite_entry_is_refused(index: int, value: float, which: str) -> None:
    args = {"q": np.array([0.1, 0.2]), "dq": np.zeros(2), "tau": np.zeros(2)}
    args[which][index] = value
    with pytest.raises(NonFiniteError, match=f"^{which} must be finite, got "):
        _PAPER_DYNAMICS.forward(args["q"], args["dq"], args["tau"])
