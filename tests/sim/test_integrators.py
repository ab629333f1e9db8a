"""The integrators' NumPy step functions: DP5, exprb43 (with its φ matrices) and Radau.

The compiled core's φ matrices are checked here too, against the same exact values; its
whole periods are compared with these steps in tests/sim/test_integrator_backends.py.
"""

from __future__ import annotations

import functools

import mpmath
import numpy as np
import pytest

from softmpc import PAPER_ARM, CurvatureDynamics, Segment, SoftArm
from softmpc.errors import InvalidParameterError
from softmpc.model.backends import backend_status
from softmpc.model.plant import Plant
from softmpc.sim.integrators.dp5 import (
    dormand_prince5_step,
    dp5_stability_function,
    dp5_stable_step,
)
from softmpc.sim.integrators.exprb43 import (
    exponential_rosenbrock4_step,
    finite_difference_jacobian,
    phi_functions,
)
from softmpc.sim.integrators.radau import reference_solution

OMEGA = 2.0 * np.pi  # [rad/s], a 1 Hz oscillator


def oscillator(t: float, x: np.ndarray) -> np.ndarray:
    """x'' = -ω² x as a first-order system."""
    return np.array([x[1], -(OMEGA**2) * x[0]])


def exact(t: float) -> np.ndarray:
    """Solution from x(0) = 1, x'(0) = 0."""
    return np.array([np.cos(OMEGA * t), -OMEGA * np.sin(OMEGA * t)])


def integrate(h: float, t_final: float) -> np.ndarray:
    steps = round(t_final / h)
    x = np.array([1.0, 0.0])
    for k in range(steps):
        x = dormand_prince5_step(oscillator, k * h, x, h)
    return x


def test_fifth_order_convergence_on_linear_oscillator() -> None:
    t_final = 1.0
    steps = np.array([1 / 80, 1 / 160, 1 / 320, 1 / 640])  # ωh 0.08 .. 0.01: asymptotic
    errors = np.array([np.linalg.norm(integrate(h, t_final) - exact(t_final)) for h in steps])
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 4.7 < slope < 5.3, f"observed order {slope:.3f}, errors {errors}"


def test_step_is_exact_for_polynomials_up_to_degree_five() -> None:
    # x' = 6 t^5 has x(t) = t^6, which a fifth-order method does not integrate exactly,
    # but x' = 5 t^4 (x = t^5) it must.
    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.array([5.0 * t**4])

    x1 = dormand_prince5_step(f, 0.3, np.array([0.3**5]), 0.7)
    np.testing.assert_allclose(x1, [1.0], rtol=1e-14)


def test_stability_function_matches_one_step_of_linear_ode() -> None:
    for lam, h in [(-2.0 + 3.0j, 0.3), (-7.5, 0.1), (0.5j, 1.7)]:
        x1 = dormand_prince5_step(lambda t, x, lam=lam: lam * x, 0.0, np.array([1.0 + 0j]), h)
        np.testing.assert_allclose(x1[0], dp5_stability_function(lam * h), rtol=1e-13)


def test_stable_step_on_the_real_axis() -> None:
    # DP5's stability interval on the negative real axis is [-3.3066, 0].
    h = dp5_stable_step([-1000.0])
    np.testing.assert_allclose(h * 1000.0, 3.3066, atol=1e-4)
    np.testing.assert_allclose(abs(dp5_stability_function(-1000.0 * h)), 1.0, atol=1e-9)
    # The smallest limit over several eigenvalues wins; zero and growing modes bound nothing.
    np.testing.assert_allclose(dp5_stable_step([-10.0, -1000.0, 0.0, 5.0]), h, rtol=1e-12)
    assert dp5_stable_step([0.0, 1.0]) == float("inf")


def test_stable_step_separates_growth_from_decay() -> None:
    lam = -40.0 + 300.0j
    h = dp5_stable_step([lam])
    assert abs(dp5_stability_function(0.99 * h * lam)) <= 1.0
    assert abs(dp5_stability_function(1.01 * h * lam)) > 1.0


def test_reference_solution_matches_exact_oscillator() -> None:
    x = reference_solution(oscillator, 0.0, 0.8, [1.0, 0.0])
    np.testing.assert_allclose(x, exact(0.8), rtol=0.0, atol=1e-9)


def test_reference_solution_rejects_empty_interval() -> None:
    with pytest.raises(InvalidParameterError, match=r"t1 must be > t0 = 1.0 s, got 1.0 s"):
        reference_solution(oscillator, 1.0, 1.0, [1.0, 0.0])


# ---- exponential Rosenbrock (exprb43) ---------------------------------------------------


# The φ matrices are checked against mpmath: the top block row of exp([[hA, I, 0, 0, 0],
# [0, 0, I, 0, 0], ..., 0]) is [e^{hA}, φ1(hA), φ2(hA), φ3(hA), φ4(hA)] (Sidje, Expokit),
# here at 50 digits (against 80 digits it agrees to 1e-51 for every matrix below).
U = float(np.finfo(float).eps)
"""Unit round-off of float64 [-] (2.2e-16)."""

SPREAD = np.diag([-8000.0, -23.6, -0.01, 0.0])  # the plant's spread, and φ_k(0) = 1/k!
COMPLEX = np.array([[0.0, 1.0], [-4e4, -60.0]])  # complex pair
DEFECTIVE = np.array([[-5.0, 1.0, 0.0], [0.0, -5.0, 0.0], [0.0, 0.0, -1.0]])  # Jordan block


def plant_jacobian(arm: SoftArm, x: np.ndarray) -> np.ndarray:
    """∂ẋ/∂x of the ideal-torque plant at x under its holding torque, as exprb43 forms it."""
    plant = Plant(CurvatureDynamics(arm, backend="numpy"))
    n = plant.n
    tau = plant.dynamics.bias(x[:n], np.zeros(n))

    def f(t: float, y: np.ndarray) -> np.ndarray:
        return plant.derivative(y, tau)

    A = finite_difference_jacobian(f, 0.0, x, f(0.0, x))
    A[:n] = np.eye(n, 2 * n, n)
    return A


def lagged(A: np.ndarray) -> np.ndarray:
    """A with two pressure-lag states (T = 30 and 50 ms) acting on q̈ through a gain: the
    trailing rows zero but for their decay, A = [[A₁, A₁₂], [0, D]]."""
    n2 = A.shape[0]
    coupling = np.zeros((n2, 2))
    coupling[n2 // 2 :] = [[3e-4, -1e-4], [-2e-4, 5e-4]]
    decay = np.diag([-1.0 / 0.03, -1.0 / 0.05])
    return np.block([[A, coupling], [np.zeros((2, n2)), decay]])


def light_arm() -> SoftArm:
    """The paper's arm with 1/100 of its masses: a fast mode at λ ≈ -8e5 1/s."""
    segments = tuple(
        Segment(length=s.length, mass=s.mass / 100, stiffness=s.stiffness, damping=s.damping)
        for s in PAPER_ARM.segments
    )
    return SoftArm(segments=segments, gravity=PAPER_ARM.gravity)


def phi_matrices() -> dict[str, np.ndarray]:
    rotation = np.linalg.qr(np.random.default_rng(7).standard_normal((4, 4)))[0]
    return {
        "spread": SPREAD,
        "complex pair": COMPLEX,
        "defective": DEFECTIVE,
        # ||hA|| = 0.015 at h = 1 ms: where SciPy's expm uses its lowest Padé degree (3).
        "defective, small": 2.5 * DEFECTIVE,
        "paper plant at q = 0": plant_jacobian(PAPER_ARM, np.zeros(4)),
        "paper plant moving": plant_jacobian(PAPER_ARM, np.array([0.8, -1.2, 3.0, -5.0])),
        # chambers that decay on their own (the core decomposes the mechanics' block only)
        "lagged paper plant": lagged(plant_jacobian(PAPER_ARM, np.array([0.8, -1.2, 3.0, -5.0]))),
        "stiff, normal (-1e6, -3e5)": rotation @ np.diag([-1e6, -3e5, -20.0, -1.0]) @ rotation.T,
        "stiff plant (light arm, -8e5)": plant_jacobian(light_arm(), np.zeros(4)),
        "stiff, non-normal (|λ| = 1e6)": np.array([[0.0, 1.0], [-1e12, -6e5]]),
    }


THREE_SEGMENTS = SoftArm(segments=(*PAPER_ARM.segments, PAPER_ARM.segments[1]))

PHI_MATRICES = phi_matrices()
PHI_STEPS = (1e-3, 1.25e-4)  # [s]: the control period and DP5's default step


@functools.cache
def exact_phi(name: str, h: float) -> tuple[np.ndarray, ...]:
    """φ1(hA/2), φ1(hA), φ3(hA), φ4(hA) of PHI_MATRICES[name] from mpmath at 50 digits."""
    A = PHI_MATRICES[name]
    d = A.shape[0]
    with mpmath.workdps(50):

        def top_row(t: object) -> list[np.ndarray]:
            big = mpmath.zeros(5 * d, 5 * d)
            for i in range(d):
                for j in range(d):
                    big[i, j] = mpmath.mpf(float(A[i, j])) * t
            for k in range(4):
                for i in range(d):
                    big[d * k + i, d * (k + 1) + i] = 1
            E = mpmath.expm(big)
            return [
                np.array([[float(E[i, d * k + j]) for j in range(d)] for i in range(d)])
                for k in range(5)
            ]

        half, full = top_row(mpmath.mpf(h) / 2), top_row(mpmath.mpf(h))
    return half[1], full[1], full[3], full[4]


def rounding_bound(A: np.ndarray, h: float) -> float:
    """64 u max(1, ||hA||₁): the relative accuracy of φ_k(hA) that rounding allows.

    A perturbation of hA of relative size u moves exp(hA), and with it the φ_k, by up to
    ||hA|| u relative (the condition number of exp at a normal matrix, Van Loan 1977); 64
    leaves room for the dimension of the augmented matrix and the method's own constants.
    """
    return 64.0 * U * max(1.0, float(np.linalg.norm(h * A, 1)))


TRUNCATION = (0.0, 0.0, 1e-11, 1e-9)
"""The plain route's extra relative error of (φ1(hA/2), φ1(hA), φ3, φ4) [-].

phi_functions takes SciPy's expm of t·[[A, I, …]], whose top block row is [e^{tA}, t φ1,
t² φ2, t³ φ3, t⁴ φ4], and divides by t^k. expm picks its Padé degree m for the whole
matrix; its truncation error, of the order of X^{2m+1} (m!)²/((2m)!(2m+1)!), falls on the
small blocks t³φ3 and t⁴φ4 relative to their own size as 6 c_m ||tA||^{2m-2} and 24 c_m
||tA||^{2m-3}. With degree 3, used up to ||tA|| = θ₃ = 0.015, that is at most 3e-12 for φ3
and 8e-10 for φ4 (the "defective, small" matrix comes close); larger ||tA|| get a
higher degree and round-off only. It does not matter to exprb43: φ3 and φ4 multiply the
remainders D(U) (its order-3 and order-4 corrections, the latter its error estimate, at
most TOLERANCE = 1e-8 rad for an accepted substep), so 1e-9 of them moves q by ~1e-17 rad,
while φ1, which multiplies f (the whole increment), keeps round-off accuracy.
"""


def compiled_phi_functions(
    A: np.ndarray, h: float, augmented: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """The compiled core's φ matrices and whether it took the augmented route (its module
    function exposes what advance_exprb43 computes)."""
    if not backend_status()[0]:
        pytest.skip("the compiled core is not built")
    from softmpc.model import _dynamics_core

    return _dynamics_core.phi_functions(A, h, augmented)


def assert_phi_close(
    actual: tuple[np.ndarray, ...], desired: tuple[np.ndarray, ...], rtol: tuple[float, ...]
) -> None:
    """Each φ matrix equal to its ``rtol`` relative to the 1-norm of the exact one."""
    labels = ("φ1(hA/2)", "φ1(hA)", "φ3(hA)", "φ4(hA)")
    for label, a, d, tol in zip(labels, actual, desired, rtol, strict=True):
        error = float(np.linalg.norm(a - d, 1) / np.linalg.norm(d, 1))
        assert error <= tol, f"{label}: relative error {error:.2e} > {tol:.2e}"


@pytest.mark.parametrize("name", list(PHI_MATRICES))
@pytest.mark.parametrize("h", PHI_STEPS)
def test_phi_functions_match_mpmath(name: str, h: float) -> None:
    """The plain expm route: φ1 to round-off, φ3 and φ4 to round-off plus TRUNCATION."""
    A = PHI_MATRICES[name]
    bound = rounding_bound(A, h)
    assert_phi_close(
        phi_functions(A, h), exact_phi(name, h), tuple(bound + extra for extra in TRUNCATION)
    )


@pytest.mark.parametrize("name", list(PHI_MATRICES))
@pytest.mark.parametrize("h", PHI_STEPS)
@pytest.mark.parametrize("augmented", [False, True], ids=["default route", "augmented"])
def test_compiled_phi_functions_match_mpmath(name: str, h: float, augmented: bool) -> None:
    """The core's routes (an eigendecomposition while its eigenvectors are well conditioned,
    else a Taylor exponential of the augmented matrix) keep every block to round-off."""
    A = PHI_MATRICES[name]
    *phis, used = compiled_phi_functions(A, h, augmented)
    if augmented or name.startswith("defective"):
        assert used  # a Jordan block has no eigenvector basis
    elif name in ("spread", "complex pair") or "plant" in name:
        assert not used
    assert_phi_close(tuple(phis), exact_phi(name, h), (rounding_bound(A, h),) * 4)


@pytest.mark.parametrize("arm", [PAPER_ARM, THREE_SEGMENTS], ids=["paper", "three"])
def test_compiled_and_numpy_phi_functions_agree_on_plant_jacobians(
    arm: SoftArm, rng: np.random.Generator
) -> None:
    """Both within their bounds of the exact φ, hence within the sum of the bounds of each
    other, at random states of the plant, on both of the core's routes."""
    n = arm.n_segments
    for _ in range(3):
        x = np.concatenate((rng.uniform(-1.5, 1.5, n), rng.uniform(-10.0, 10.0, n)))
        A = plant_jacobian(arm, x)
        for h in PHI_STEPS:
            desired = phi_functions(A, h)
            bound = 2.0 * rounding_bound(A, h)
            for augmented in (False, True):
                *phis, _ = compiled_phi_functions(A, h, augmented)
                assert_phi_close(tuple(phis), desired, tuple(bound + e for e in TRUNCATION))


def test_phi_functions_of_a_scalar_are_the_closed_forms() -> None:
    z = -3.7  # h λ with h = 1
    half_phi1, phi1, phi3, phi4 = phi_functions(np.array([[z]]), 1.0)
    e = np.exp(z)
    np.testing.assert_allclose(phi1[0, 0], (e - 1.0) / z, rtol=1e-14)
    np.testing.assert_allclose(half_phi1[0, 0], (np.exp(z / 2) - 1.0) / (z / 2), rtol=1e-14)
    np.testing.assert_allclose(phi3[0, 0], (e - 1.0 - z - z**2 / 2) / z**3, rtol=1e-12)
    np.testing.assert_allclose(phi4[0, 0], (e - 1.0 - z - z**2 / 2 - z**3 / 6) / z**4, rtol=1e-12)


def test_exprb43_is_exact_for_stiff_linear_odes() -> None:
    """x' = A x + b with hλ down to -80: one step equals the matrix-exponential solution."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-1.6e5, -8.0e4]])  # eigenvalues about -80000 and -2
    b = np.array([0.0, 3.0])

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return A @ x + b

    x0 = np.array([0.1, -2.0])
    h = 1e-3
    x1, error = exponential_rosenbrock4_step(f, 0.0, x0, h, lambda t, x, fx: A)
    steady = np.linalg.solve(A, -b)
    exact_x1 = steady + expm(h * A) @ (x0 - steady)
    np.testing.assert_allclose(x1, exact_x1, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(error, 0.0, atol=1e-12)  # the remainders D(U) vanish (to rounding)


def logistic(t: float, x: np.ndarray) -> np.ndarray:
    return x * (1.0 - x)


def logistic_jacobian(t: float, x: np.ndarray, fx: np.ndarray) -> np.ndarray:
    return np.array([[1.0 - 2.0 * x[0]]])


def test_exprb43_converges_with_order_four() -> None:
    x0, t_final = 0.1, 1.0
    exact_end = 1.0 / (1.0 + (1.0 / x0 - 1.0) * np.exp(-t_final))
    errors = []
    for steps in (4, 8, 16, 32):
        x, h = np.array([x0]), t_final / steps
        for k in range(steps):
            x, _ = exponential_rosenbrock4_step(logistic, k * h, x, h, logistic_jacobian)
        errors.append(abs(float(x[0]) - exact_end))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 4.0, atol=0.3)


def test_exprb43_error_estimate_tracks_the_local_error() -> None:
    x0 = np.array([0.1])
    for h in (0.2, 0.1):
        x1, estimate = exponential_rosenbrock4_step(logistic, 0.0, x0, h, logistic_jacobian)
        exact_x1 = 1.0 / (1.0 + (1.0 / x0[0] - 1.0) * np.exp(-h))
        # The embedded solution is of order 3: the estimate bounds the order-4 error.
        assert abs(float(x1[0]) - exact_x1) < abs(float(estimate[0]))
        assert abs(float(estimate[0])) < 1e-3 * h


def test_finite_difference_jacobian_of_a_known_field() -> None:
    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.array([x[0] * x[1], np.sin(x[0]) + t])

    x = np.array([0.3, -2.0])
    expected = np.array([[x[1], x[0]], [np.cos(x[0]), 0.0]])
    np.testing.assert_allclose(
        finite_difference_jacobian(f, 0.5, x, f(0.5, x)), expected, atol=1e-7
    )
