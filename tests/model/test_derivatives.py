"""Analytical derivatives: forward_derivatives, Plant.derivative_jacobians, point Jacobians.

References: the SymPy Lagrangian of tests/support/lagrangian.py (its q̈ and Jacobians at 50 digits,
no code shared with softmpc), central finite differences of ``forward`` and of
``Plant.derivative``, and the other backend.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from lagrangian import pcc_forward_jacobians
from model_cases import SPECIAL_Q, random_arm

from softmpc import PAPER_ARM, CurvatureDynamics, Segment, SoftArm
from softmpc.errors import NonFiniteError, ShapeError
from softmpc.model.actuators import IdealTorque, PressureLag, ValveChamber
from softmpc.model.actuators.base import actuator_jacobians
from softmpc.model.backends import backend_status
from softmpc.model.half_sinc import SERIES_THRESHOLD, half_sinc_third
from softmpc.model.kinematics import (
    arc_points,
    point_jacobians,
    point_positions,
    tip_jacobian,
    tip_position,
)
from softmpc.model.plant import Plant

RTOL = 1e-7
"""Relative tolerance against the Lagrangian and against finite differences (the issue's
1e-7); the observed agreement with the Lagrangian is ~1e-13, with the differences ~1e-10."""

ATOL_FRACTION = 1e-7
"""Entries may be exactly 0 (or ~1e-12 at q = 1e-12): each matrix is compared with an
absolute tolerance of ATOL_FRACTION times its largest entry."""

BACKEND_RTOL = 1e-10
"""Compiled against NumPy: the same arithmetic in another order (observed ~1e-14)."""

compiled = pytest.mark.skipif(not backend_status()[0], reason="the compiled core is not built")


def assert_close(actual: np.ndarray, expected: np.ndarray, rtol: float = RTOL) -> None:
    scale = float(np.abs(expected).max()) if expected.size else 0.0
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * scale)


def central(fn: Callable[[np.ndarray], np.ndarray], x: np.ndarray, step: float) -> np.ndarray:
    """Fourth-order central differences (truncation ~step⁴), one column per entry of x."""
    columns = []
    for e in np.eye(x.shape[0]):
        h = step * e
        columns.append(
            (8.0 * (fn(x + h) - fn(x - h)) - (fn(x + 2 * h) - fn(x - 2 * h))) / (12.0 * step)
        )
    return np.array(columns).T


def lagrangian(
    arm: SoftArm, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
) -> tuple[np.ndarray, ...]:
    return pcc_forward_jacobians(
        q, dq, tau, arm.lengths, arm.masses, arm.inertias, arm.gravity, arm.stiffness, arm.damping
    )


def random_state(
    rng: np.random.Generator, n: int, q: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    qv = rng.uniform(-1.5, 1.5, n) if q is None else q
    return qv, rng.uniform(-3.0, 3.0, n), rng.uniform(-0.05, 0.05, n)


# ---- the mapping's third derivative ------------------------------------------------------


@pytest.mark.parametrize("q", [0.0, 1e-12, -1e-8, 0.1, 0.2499, 0.2501, 1.0, -3.0, 6.0])
def test_half_sinc_third_matches_mpmath(q: float) -> None:
    import mpmath

    with mpmath.workdps(40):
        exact = float(mpmath.diff(lambda t: mpmath.sinc(t / 2) / 2, mpmath.mpf(q), 3))
    # The closed form cancels like q⁻⁴ above the threshold (~1e-11 relative there).
    np.testing.assert_allclose(half_sinc_third(q), exact, rtol=1e-10, atol=1e-30)


def test_half_sinc_third_is_continuous_at_the_threshold() -> None:
    below = half_sinc_third(np.nextafter(SERIES_THRESHOLD, 0.0))
    above = half_sinc_third(SERIES_THRESHOLD)
    np.testing.assert_allclose(below, above, rtol=1e-10)
    np.testing.assert_allclose(half_sinc_third(-0.3), -half_sinc_third(0.3), rtol=1e-15)


# ---- forward_derivatives against the Lagrangian ------------------------------------------


def assert_matches_lagrangian(
    dyn: CurvatureDynamics, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
) -> None:
    expected = lagrangian(dyn.arm, q, dq, tau)
    for got, ref in zip(dyn.forward_derivatives(q, dq, tau), expected, strict=True):
        assert_close(got, ref)


@pytest.mark.parametrize("backend", ["numpy", pytest.param("compiled", marks=compiled)])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_derivatives_match_lagrangian_at_random_states(
    rng: np.random.Generator, n: int, backend: str
) -> None:
    for _ in range(2):
        dyn = CurvatureDynamics(random_arm(rng, n, inertia=True), backend=backend)
        assert_matches_lagrangian(dyn, *random_state(rng, n))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_derivatives_exact_near_zero_and_across_series_threshold(
    rng: np.random.Generator, n: int
) -> None:
    dyn = CurvatureDynamics(random_arm(rng, n))
    # Three segments: the values that matter most (the reference costs ~0.1 s a call there).
    special = SPECIAL_Q if n < 3 else [0.0, 1e-12, -1e-8, *SPECIAL_Q[7:10]]
    for value in special:
        # Every segment at the special value, then the first one only.
        assert_matches_lagrangian(dyn, *random_state(rng, n, np.full(n, value)))
        q = rng.uniform(-1.0, 1.0, n)
        q[0] = value
        assert_matches_lagrangian(dyn, *random_state(rng, n, q))


def test_paper_arm_derivatives_match_lagrangian(rng: np.random.Generator) -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    for q in ([0.35, 0.45], [0.0, 0.0], [1e-12, -1e-8]):
        assert_matches_lagrangian(dyn, *random_state(rng, 2, np.asarray(q)))


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize("n", [4, 5, 6])
def test_long_arms_match_lagrangian(rng: np.random.Generator, n: int) -> None:
    """4-6 segments: one random state and one at q = 0 (the reference derives in ~1 min)."""
    dyn = CurvatureDynamics(random_arm(rng, n))
    assert_matches_lagrangian(dyn, *random_state(rng, n))
    assert_matches_lagrangian(dyn, *random_state(rng, n, np.zeros(n)))


# ---- forward_derivatives against finite differences of forward ---------------------------


def assert_matches_differences(
    dyn: CurvatureDynamics, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
) -> None:
    ddq, d_q, d_dq, d_tau = dyn.forward_derivatives(q, dq, tau)
    assert_close(ddq, dyn.forward(q, dq, tau), rtol=1e-12)
    assert_close(d_q, central(lambda v: dyn.forward(v, dq, tau), q, 1e-3))
    assert_close(d_dq, central(lambda v: dyn.forward(q, v, tau), dq, 1e-2))
    assert_close(d_tau, central(lambda v: dyn.forward(q, dq, v), tau, 1e-3))
    assert_close(d_tau, np.linalg.inv(dyn.mass_matrix(q)), rtol=1e-10)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_derivatives_match_finite_differences(rng: np.random.Generator, n: int) -> None:
    dyn = CurvatureDynamics(random_arm(rng, n, inertia=True))
    for q0 in (
        None,
        np.zeros(n),
        np.full(n, 1e-12),
        np.full(n, -1e-8),
        np.full(n, SERIES_THRESHOLD),
    ):
        assert_matches_differences(dyn, *random_state(rng, n, q0))


@compiled
@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_compiled_derivatives_match_numpy(rng: np.random.Generator, n: int) -> None:
    arm = random_arm(rng, n, inertia=True)
    fast, ref = CurvatureDynamics(arm, backend="compiled"), CurvatureDynamics(arm, backend="numpy")
    for q0 in (None, np.zeros(n), np.full(n, 1e-12), np.full(n, SERIES_THRESHOLD * (1 + 1e-9))):
        state = random_state(rng, n, q0)
        for got, expected in zip(
            fast.forward_derivatives(*state), ref.forward_derivatives(*state), strict=True
        ):
            assert_close(got, expected, rtol=BACKEND_RTOL)


@pytest.mark.parametrize("backend", ["numpy", pytest.param("compiled", marks=compiled)])
@pytest.mark.parametrize("which", [0, 1, 2])
def test_non_finite_state_gives_non_finite_derivatives(backend: str, which: int) -> None:
    """As forward: the backend is unchecked, NaN in gives NaN out (the integrators report)."""
    dyn = CurvatureDynamics(PAPER_ARM, backend=backend)
    state = [np.array([0.1, 0.2]), np.array([0.3, -0.1]), np.array([0.01, 0.0])]
    state[which] = np.array([np.nan, 0.2])
    for out in dyn.backend.forward_derivatives(*state):
        assert np.isnan(out).all()


@pytest.mark.parametrize("backend", ["numpy", pytest.param("compiled", marks=compiled)])
def test_derivatives_reject_bad_input(backend: str) -> None:
    dyn = CurvatureDynamics(PAPER_ARM, backend=backend)
    with pytest.raises(ShapeError, match="dq"):
        dyn.forward_derivatives([0.1, 0.2], [0.0], [0.0, 0.0])
    with pytest.raises(ShapeError, match="tau"):
        dyn.forward_derivatives([0.1, 0.2], [0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(NonFiniteError, match="q must be finite"):
        dyn.forward_derivatives([math.nan, 0.2], [0.0, 0.0], [0.0, 0.0])


# ---- Plant.derivative_jacobians ----------------------------------------------------------


def _plant_cases() -> list[tuple[str, object]]:
    return [
        ("ideal", IdealTorque()),
        ("lag", PressureLag(gain_q=3e-7)),
        ("antagonistic", PressureLag(gain_q=-2e-7, antagonistic=True, tau_up=0.02)),
        ("instantaneous", PressureLag(gain_q=1e-7, tau_up=0.0, tau_down=0.0)),
        ("valve", ValveChamber(volume_slope=1e-6, polytropic_index=1.3)),
    ]


def _command(rng: np.random.Generator, plant: Plant) -> np.ndarray:
    actuator = plant.actuator
    if isinstance(actuator, ValveChamber):
        return rng.choice([-1.0, 1.0], plant.n_u) * rng.uniform(0.2, 0.9, plant.n_u)
    if isinstance(actuator, PressureLag):
        return rng.uniform(10e3, 140e3, plant.n_u)
    return rng.uniform(-0.05, 0.05, plant.n_u)


def _plant_fd(plant: Plant, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of Plant.derivative with steps scaled to each entry."""

    def jac(fn: Callable[[np.ndarray], np.ndarray], v: np.ndarray) -> np.ndarray:
        cols = []
        for i in range(v.shape[0]):
            h = 1e-5 * max(abs(float(v[i])), 1.0)
            up, down = v.copy(), v.copy()
            up[i] += h
            down[i] -= h
            cols.append((fn(up) - fn(down)) / (2.0 * h))
        return np.array(cols).T

    return jac(lambda v: plant.derivative(v, u), x), jac(lambda v: plant.derivative(x, v), u)


@pytest.mark.parametrize("backend", ["numpy", pytest.param("compiled", marks=compiled)])
@pytest.mark.parametrize(("name", "actuator"), _plant_cases())
def test_plant_jacobians_match_finite_differences(
    rng: np.random.Generator, backend: str, name: str, actuator: object
) -> None:
    for n in (1, 2, 3):
        plant = Plant(CurvatureDynamics(random_arm(rng, n), backend=backend), actuator)  # type: ignore[arg-type]
        z = rng.uniform(10e3, 90e3, plant.n_z)
        for q0 in (rng.uniform(-1.0, 1.0, n), np.zeros(n)):
            x = np.concatenate((q0, rng.uniform(-2.0, 2.0, n), z))
            u = _command(rng, plant)
            f, A, B = plant.derivative_jacobians(x, u)
            A_fd, B_fd = _plant_fd(plant, x, u)
            assert f.shape == (plant.n * 2 + plant.n_z,)
            assert A.shape == (f.size, f.size)
            assert B.shape == (f.size, plant.n_u)
            assert_close(f, plant.derivative(x, u), rtol=1e-12)
            # Step 1e-5 relative: truncation ~1e-10 of the state's scale, well inside RTOL
            # except for the valve's sqrt of φ, smooth away from p = the other side.
            assert_close(A, A_fd, rtol=1e-6)
            assert_close(B, B_fd, rtol=1e-6)


def test_lag_branch_follows_the_state() -> None:
    """Inflating uses T_up, deflating T_down: ∂ṗ/∂p = −1/T of the branch of this state."""
    plant = Plant(CurvatureDynamics(PAPER_ARM), PressureLag(tau_up=0.02, tau_down=0.08))
    x = np.concatenate((np.zeros(4), [50e3, 50e3]))
    _, A, B = plant.derivative_jacobians(x, np.array([80e3, 20e3]))
    np.testing.assert_allclose(np.diag(A[4:, 4:]), [-1 / 0.02, -1 / 0.08], rtol=1e-15)
    np.testing.assert_allclose(np.diag(B[4:]), [1 / 0.02, 1 / 0.08], rtol=1e-15)
    # A saturated command moves nothing; a command on the bound still does (closed range).
    _, _, B_sat = plant.derivative_jacobians(x, np.array([200e3, 0.0]))
    np.testing.assert_allclose(np.diag(B_sat[4:]), [0.0, 1 / 0.08], rtol=1e-15)


class _NoJacobians:
    """A PressureLag seen only through the Actuator protocol (no ``jacobians``)."""

    def __init__(self, inner: PressureLag) -> None:
        self.inner = inner
        self.n_states, self.n_inputs = inner.n_states, inner.n_inputs

    def for_segments(self, n: int) -> _NoJacobians:
        return _NoJacobians(self.inner.for_segments(n))

    def initial_state(self) -> np.ndarray:
        return self.inner.initial_state()

    def state_derivative(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        return self.inner.state_derivative(q, dq, z, u)

    def torque(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.inner.torque(q, z, u)


def test_actuator_without_jacobians_is_differenced(rng: np.random.Generator) -> None:
    lag = PressureLag(gain_q=3e-7, antagonistic=True).for_segments(2)
    q, dq = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
    z, u = rng.uniform(10e3, 90e3, 4), rng.uniform(10e3, 140e3, 4)
    analytic = actuator_jacobians(lag, q, dq, z, u)
    differenced = actuator_jacobians(_NoJacobians(lag), q, dq, z, u)  # type: ignore[arg-type]
    for a, d in zip(analytic, differenced, strict=True):
        assert a.shape == d.shape
        assert_close(d, a, rtol=1e-6)
    plant = Plant(CurvatureDynamics(PAPER_ARM), _NoJacobians(lag))  # type: ignore[arg-type]
    reference = Plant(CurvatureDynamics(PAPER_ARM), lag)
    x = np.concatenate((q, dq, z))
    for a, d in zip(
        reference.derivative_jacobians(x, u), plant.derivative_jacobians(x, u), strict=True
    ):
        assert_close(d, a, rtol=1e-6)


# ---- points along the arc ----------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 4, 6])
def test_point_positions_are_the_segment_ends(rng: np.random.Generator, n: int) -> None:
    arm = random_arm(rng, n)
    q = rng.uniform(-2.0, 2.0, n)
    points = point_positions(q, arm)
    assert points.shape == (n, 2)
    np.testing.assert_allclose(points, arc_points(q, arm, 3)[3::3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(points[-1], tip_position(q, arm), rtol=0, atol=0)


@pytest.mark.parametrize("n", [1, 2, 4, 6])
def test_point_jacobians_match_finite_differences(rng: np.random.Generator, n: int) -> None:
    arm = random_arm(rng, n)
    for q in (rng.uniform(-2.0, 2.0, n), np.full(n, 1e-12), np.full(n, SERIES_THRESHOLD)):
        jac = point_jacobians(q, arm)
        assert jac.shape == (n, 2, n)
        expected = central(lambda v: point_positions(v, arm).reshape(-1), q, 1e-3)
        assert_close(jac.reshape(2 * n, n), expected, rtol=1e-9)
        np.testing.assert_array_equal(jac[-1], tip_jacobian(q, arm))


def test_point_jacobians_exact_at_zero() -> None:
    """Straight arm: bending segment k moves point i >= k along +x by L_k/2 + Σ_{k<j<=i} L_j."""
    lengths = [0.05, 0.07, 0.03]
    arm = SoftArm(
        tuple(Segment(length=L, mass=0.01, stiffness=0.05, damping=0.005) for L in lengths)
    )
    jac = point_jacobians(np.zeros(3), arm)
    expected = np.zeros((3, 2, 3))
    for i in range(3):
        for k in range(i + 1):
            expected[i, 0, k] = lengths[k] / 2 + sum(lengths[k + 1 : i + 1])
    np.testing.assert_allclose(jac, expected, rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(
        point_positions(np.zeros(3), arm)[:, 1], np.cumsum(lengths), rtol=1e-15
    )
    assert math.isclose(float(point_positions(np.zeros(3), arm)[0, 0]), 0.0, abs_tol=1e-18)
