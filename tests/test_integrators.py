"""Tests of the fixed-step Dormand-Prince 5 step and the Radau reference integrator."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc.errors import InvalidParameterError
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


def augmented_phi(matrix: np.ndarray, h: float) -> tuple[np.ndarray, ...]:
    """φ1(hA/2), φ1(hA), φ3(hA), φ4(hA) from SciPy's expm of the augmented matrix."""
    from scipy.linalg import expm

    d = matrix.shape[0]
    big = np.zeros((5 * d, 5 * d))
    big[:d, :d] = h * matrix
    for k in range(4):
        big[d * k : d * (k + 1), d * (k + 1) : d * (k + 2)] = np.eye(d)
    full, half = expm(big), expm(big / 2.0)
    return (
        2.0 * half[:d, d : 2 * d],
        full[:d, d : 2 * d],
        full[:d, 3 * d : 4 * d],
        full[:d, 4 * d :],
    )


@pytest.mark.parametrize(
    "matrix",
    [
        np.diag([-8000.0, -23.6, -0.01, 0.0]),  # the plant's spread, and φ_k(0) = 1/k!
        np.array([[0.0, 1.0], [-4e4, -60.0]]),  # complex pair
        np.array([[-5.0, 1.0, 0.0], [0.0, -5.0, 0.0], [0.0, 0.0, -1.0]]),  # defective
    ],
)
def test_phi_functions_match_scipy_expm(matrix: np.ndarray) -> None:
    h = 1e-3
    for actual, desired in zip(phi_functions(matrix, h), augmented_phi(matrix, h), strict=True):
        np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14 * np.abs(desired).max())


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
