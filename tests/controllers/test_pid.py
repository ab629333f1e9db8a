"""Tests of the discrete PID of Table II."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc import PID
from softmpc.errors import ControllerError, InvalidParameterError, NonFiniteError, ShapeError
from softmpc.references import constant


def test_defaults_are_table_ii() -> None:
    pid = PID()
    np.testing.assert_allclose(pid.kp, [4.0])
    np.testing.assert_allclose(pid.ki, [1.0])
    np.testing.assert_allclose(pid.kd, [0.0])
    assert pid.dt == 1e-3
    assert pid.tau_min is None
    assert pid.tau_max is None
    assert pid.last_objective is None


def test_first_steps_against_hand_computation() -> None:
    dt = 0.01
    kp, ki, kd = np.array([2.0, 3.0]), 5.0, 0.5
    pid = PID(kp=kp, ki=ki, kd=kd, dt=dt)
    reference = constant([0.4, -0.2])
    states = [np.array([0.0, 0.0]), np.array([0.1, -0.05]), np.array([0.25, -0.1])]
    errors = [np.array([0.4, -0.2]), np.array([0.3, -0.15]), np.array([0.15, -0.1])]
    # I_k = I_{k-1} + e_k dt; d_k = (e_k - e_{k-1}) / dt, d_0 = 0.
    integrals = [errors[0] * dt, (errors[0] + errors[1]) * dt, sum(errors) * dt]
    derivatives = [np.zeros(2), (errors[1] - errors[0]) / dt, (errors[2] - errors[1]) / dt]
    for k, q in enumerate(states):
        tau = pid(k * dt, q, np.zeros(2), reference)
        expected = kp * errors[k] + ki * integrals[k] + kd * derivatives[k]
        np.testing.assert_allclose(tau, expected, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(pid.integral, integrals[k], rtol=1e-14)
    # Hand numbers for the third step, segment 1: 2*0.15 + 5*0.0085 + 0.5*(-15) = -7.1575.
    np.testing.assert_allclose(tau[0], 2 * 0.15 + 5 * 0.0085 + 0.5 * (-15.0), rtol=1e-13)


def test_reset_clears_integral_and_derivative_memory() -> None:
    pid = PID(kp=1.0, ki=1.0, kd=1.0, dt=0.1)
    reference = constant([1.0])
    first = pid(0.0, np.zeros(1), np.zeros(1), reference)
    pid(0.1, np.array([0.5]), np.zeros(1), reference)
    pid.reset()
    assert pid.integral is None
    np.testing.assert_allclose(pid(0.2, np.zeros(1), np.zeros(1), reference), first, rtol=1e-15)


def test_output_limit_with_anti_windup() -> None:
    dt = 0.01
    limited = PID(kp=1.0, ki=10.0, kd=0.0, dt=dt, tau_max=0.5, tau_min=-0.5)
    free = PID(kp=1.0, ki=10.0, kd=0.0, dt=dt)
    reference = constant([1.0])
    q = np.zeros(1)
    for k in range(50):  # error 1 for 0.5 s: P alone (1 N·m) saturates the output
        tau = limited(k * dt, q, np.zeros(1), reference)
        np.testing.assert_allclose(tau, [0.5], rtol=1e-15)
        free(k * dt, q, np.zeros(1), reference)
    # The integral did not wind up while saturated ...
    np.testing.assert_allclose(limited.integral, [0.0], atol=1e-15)
    np.testing.assert_allclose(free.integral, [0.5], rtol=1e-12)
    # ... so when the error reverses the output follows at once: -0.1 + 10 * (-0.1 dt).
    q_past = np.array([1.1])
    tau = limited(0.5, q_past, np.zeros(1), reference)
    np.testing.assert_allclose(tau, [-0.1 - 10.0 * 0.1 * dt], rtol=1e-12)
    # The unlimited PID still pushes up with its wound-up integral: -0.1 + 10 * 0.499.
    np.testing.assert_allclose(
        free(0.5, q_past, np.zeros(1), reference), [-0.1 + 10.0 * 0.499], rtol=1e-12
    )


def test_integral_keeps_running_when_error_pulls_out_of_saturation() -> None:
    pid = PID(kp=0.0, ki=1.0, kd=0.0, dt=1.0, tau_min=-0.5)
    reference = constant([-1.0])
    # ki I = -1 is below tau_min and e < 0 pushes further: frozen at 0, output clipped.
    np.testing.assert_allclose(pid(0.0, np.zeros(1), np.zeros(1), reference), [-0.0])
    np.testing.assert_allclose(pid.integral, [0.0])
    # A positive error is integrated even though the output was saturated.
    np.testing.assert_allclose(pid(1.0, np.array([-1.3]), np.zeros(1), reference), [0.3])


def test_per_segment_limits() -> None:
    pid = PID(kp=10.0, ki=0.0, tau_min=[-1.0, -0.1], tau_max=[1.0, 0.1])
    tau = pid(0.0, np.zeros(2), np.zeros(2), constant([1.0, -1.0]))
    np.testing.assert_allclose(tau, [1.0, -0.1])


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"kp": -1.0}, InvalidParameterError, r"kp must be >= 0, got \[-1.0\]"),
        ({"ki": [1.0, -0.5]}, InvalidParameterError, r"ki must be >= 0, got \[1.0, -0.5\]"),
        ({"kd": float("nan")}, NonFiniteError, r"kd must be finite"),
        ({"dt": 0.0}, InvalidParameterError, r"dt must be > 0 \[s\], got 0.0"),
        (
            {"tau_min": 1.0, "tau_max": 1.0},
            InvalidParameterError,
            r"tau_min must be < tau_max, got tau_min = \[1.0\] and tau_max = \[1.0\]",
        ),
        ({"tau_min": [0.0, 0.0, 0.0], "tau_max": [1.0, 2.0]}, ShapeError, r"matching shapes"),
    ],
)
def test_invalid_parameters(kwargs: dict[str, object], error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        PID(**kwargs)  # type: ignore[arg-type]


def test_gain_length_must_match_the_arm() -> None:
    pid = PID(kp=[1.0, 2.0, 3.0])
    with pytest.raises(ShapeError, match=r"kp must be a scalar or have shape \(2,\).*got \(3,\)"):
        pid(0.0, np.zeros(2), np.zeros(2), constant([0.0, 0.0]))


def test_non_finite_reference_is_a_controller_error() -> None:
    with pytest.raises(ControllerError, match=r"reference\(t\) must be finite.*t = 0.5 s"):
        PID()(0.5, np.zeros(2), np.zeros(2), lambda t: np.array([np.nan, 0.0]))
