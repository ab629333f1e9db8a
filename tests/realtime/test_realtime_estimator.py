"""State estimators: q̇ from noisy sampled q, the Kalman filter against the baseline."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.model.plant import Plant
from softmpc.realtime import FiniteDifference, KalmanEstimator

DT = 2e-3


def test_finite_difference_of_a_ramp_converges_to_its_slope() -> None:
    est = FiniteDifference(2, DT, cutoff=20.0)
    slope = np.array([0.5, -1.5])
    for k in range(400):
        q_hat, dq_hat = est.update(slope * k * DT)
    np.testing.assert_allclose(dq_hat, slope, rtol=1e-9)
    np.testing.assert_allclose(q_hat, slope * 399 * DT, rtol=0)  # q passed through


def test_finite_difference_bridges_a_missed_sample() -> None:
    est = FiniteDifference(1, DT, cutoff=1e6)  # alpha ~ 1: the plain difference
    est.update([0.0])
    est.update([DT])
    q_pred, _ = est.predict()
    np.testing.assert_allclose(q_pred, [2 * DT], rtol=1e-3)
    _, dq = est.update([3 * DT])  # two periods since the last sample
    np.testing.assert_allclose(dq, [1.0], rtol=1e-3)


def test_kinematic_kalman_on_a_noisy_ramp_beats_the_baseline(rng: np.random.Generator) -> None:
    sigma, slope = 1e-3, 0.8
    kalman = KalmanEstimator.kinematic(1, DT, noise=sigma, acceleration=5.0)
    baseline = FiniteDifference(1, DT, cutoff=10.0)
    errors_k, errors_f = [], []
    for k in range(1000):
        q = np.array([slope * k * DT + rng.normal(0.0, sigma)])
        _, dq_k = kalman.update(q)
        _, dq_f = baseline.update(q)
        if k > 300:
            errors_k.append(dq_k[0] - slope)
            errors_f.append(dq_f[0] - slope)
    rms_k, rms_f = np.sqrt(np.mean(np.square(errors_k))), np.sqrt(np.mean(np.square(errors_f)))
    assert rms_k < 0.1 * slope
    assert rms_k < rms_f


def test_linearised_kalman_on_the_arm_tracks_the_simulated_rate(rng: np.random.Generator) -> None:
    """Open loop near rest (small torques): the filter on the linearised dynamics gives
    q̇ closer to the simulated one than the finite difference does, from σ = 1e-3 rad."""
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    plant = Plant(dyn)
    hold = dyn.bias(np.zeros(2), np.zeros(2))  # holds the arm straight

    class Wiggle:
        def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, ref: object) -> np.ndarray:
            return hold + 2e-3 * np.array([np.sin(8 * t), np.cos(5 * t)])

        def reset(self) -> None:
            """Nothing to reset."""

    sim = softmpc.simulate(plant, Wiggle(), lambda t: np.zeros(2), t_final=2.0, control_dt=DT)
    sigma = 1e-3
    kalman = KalmanEstimator.linearised(dyn, DT, noise=sigma, acceleration=20.0)
    baseline = FiniteDifference(2, DT, cutoff=10.0)
    err_k, err_f = [], []
    for k in range(sim.t.shape[0]):
        q = sim.q[k] + rng.normal(0.0, sigma, 2)
        tau = sim.tau[k - 1] if k else None  # held over the period before sample k
        _, dq_k = kalman.update(q, tau)
        _, dq_f = baseline.update(q)
        if k > 250:
            err_k.append(dq_k - sim.dq[k])
            err_f.append(dq_f - sim.dq[k])
    rms_k = np.sqrt(np.mean(np.square(err_k)))
    rms_f = np.sqrt(np.mean(np.square(err_f)))
    assert rms_k < 0.5 * rms_f
    assert rms_k < 0.2 * np.sqrt(np.mean(np.square(sim.dq[250:]))) + 0.05


@pytest.mark.parametrize("name", ["dt", "noise"])
def test_bad_settings_refused(name: str) -> None:
    from softmpc.errors import InvalidParameterError

    kwargs = {"dt": DT, "noise": 1e-3}
    kwargs[name] = -1.0
    with pytest.raises(InvalidParameterError, match=name):
        KalmanEstimator.kinematic(2, kwargs["dt"], noise=kwargs["noise"])


def test_the_kalman_filter_matches_the_textbook_equations_once_steady(
    rng: np.random.Generator,
) -> None:
    """After convergence the filter keeps its gain (the steady-state filter): its estimates
    equal the full predict/update equations, written out here, to 1e-9, also across a
    period without a sample (where it returns to the full equations)."""
    dt = 1e-3
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    kf = KalmanEstimator.linearised(dyn, dt, noise=1e-3, acceleration=20.0)
    A, B, Q, R, H = kf.A, kf.B, kf.Q, kf.R, kf.H
    x_eq, tau_eq = kf.x_eq, kf.tau_eq
    x, P = None, None
    for k in range(1500):
        q = 0.01 * np.sin(np.array([3.0, 5.0]) * k * dt) + rng.normal(0.0, 1e-3, 2)
        tau = tau_eq + 1e-3 * np.array([np.cos(k * dt), 1.0])
        if k == 900:  # a missed sample
            kf.predict(tau)
            x = x_eq + A @ (x - x_eq) + B @ (tau - tau_eq)
            P = A @ P @ A.T + Q
            continue
        got = kf.update(q, tau)
        if x is None:
            x = np.concatenate((q, np.zeros(2)))
            P = np.diag(np.concatenate((np.diag(R), np.ones(2))))
        else:
            x = x_eq + A @ (x - x_eq) + B @ (tau - tau_eq)
            P = A @ P @ A.T + Q
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            x = x + K @ (q - H @ x)
            P = (np.eye(4) - K @ H) @ P
        np.testing.assert_allclose(np.concatenate(got), x, rtol=0, atol=1e-9)
    assert kf._steady is not None  # it did reach the steady state
