"""Tests of the fixed-step Dormand-Prince 5 step and the Radau reference integrator."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc.errors import InvalidParameterError
from softmpc.integrators import (
    dormand_prince5_step,
    dp5_stability_function,
    dp5_stable_step,
    reference_solution,
)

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
