"""ComputedTorque: τ = M(q)(q̈_d + K_p e + K_d ė + K_i ∫e) + h(q, q̇), optionally saturated."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.controllers.computed_torque import ComputedTorque
from softmpc.errors import ControllerError, InvalidParameterError, ShapeError, SoftMPCTypeError

DT = 1e-3


@pytest.fixture(scope="module")
def dyn() -> softmpc.CurvatureDynamics:
    return softmpc.CurvatureDynamics(softmpc.PAPER_ARM)


class Quadratic:
    """q_d(t) = a + b t + c t², with its exact derivatives."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.a, self.b, self.c = (rng.uniform(-0.5, 0.5, 2) for _ in range(3))

    def __call__(self, t: float) -> np.ndarray:
        return self.a + self.b * t + self.c * t**2

    def velocity(self, t: float) -> np.ndarray:
        return self.b + 2.0 * self.c * t

    def acceleration(self, t: float) -> np.ndarray:
        return 2.0 * self.c


def test_one_step_linearises_the_error(dyn, rng):
    """With the model as plant: q̈ = q̈_d + K_p e + K_d ė exactly, i.e. ë + K_d ė + K_p e = 0."""
    kp, kd = np.array([400.0, 900.0]), np.array([40.0, 60.0])
    ct = ComputedTorque(dyn, kp=kp, kd=kd, dt=DT)
    for _ in range(5):
        q, dq = rng.uniform(-0.6, 0.6, 2), rng.uniform(-2.0, 2.0, 2)
        reference = Quadratic(rng)
        t = rng.uniform(0.0, 1.0)
        tau = ct(t, q, dq, reference)
        ddq = dyn.forward(q, dq, tau)
        e, de = reference(t) - q, reference.velocity(t) - dq
        expected = reference.acceleration(t) + kp * e + kd * de
        np.testing.assert_allclose(ddq, expected, rtol=1e-8, atol=1e-8 * np.abs(expected).max())


def test_finite_differences_of_the_reference(dyn, rng):
    """Central differences are exact for a quadratic q_d (no velocity/acceleration given)."""
    ct = ComputedTorque(dyn, kp=100.0, kd=20.0, dt=DT)
    full = Quadratic(rng)
    values_only = lambda t: full(t)  # noqa: E731  (a reference without derivatives)
    for t in (0.0, 0.3, 1.7):
        q_d, dq_d, ddq_d = ct.reference_derivatives(t, values_only)
        np.testing.assert_allclose(q_d, full(t), rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(dq_d, full.velocity(t), rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(ddq_d, full.acceleration(t), rtol=1e-6, atol=1e-6)


def test_closed_loop_error_follows_the_linear_solution():
    """Perfect model, constant reference: e(t) = (e₀ + ω e₀ t) exp(−ω t) (K_p = ω², K_d = 2ω).

    The law cancels h only at the sampling instants and holds τ in between, so the
    continuous error dynamics hold only if the plant's own terms change little within a
    period. Over a hold, q̈ drifts by about Δt/2 (M⁻¹K q̇ + M⁻¹D q̈): against K_d ė that is
    ω_K² Δt / (2 K_d) with ω_K ≈ 290 rad/s (the light mode), and M⁻¹D Δt / 2 relative.
    The paper's arm has M⁻¹D ≈ 7500 1/s; with 1 % of its damping (75 1/s), ω = 200 rad/s
    and Δt = 0.1 ms both are ≈ 1 %; the sampled loop matches the solution to 1 % of e₀
    (measured: 0.3 %).
    """
    arm = softmpc.PAPER_ARM.scaled(damping=0.01)
    model = softmpc.CurvatureDynamics(arm)
    omega, dt = 200.0, 1e-4
    ct = ComputedTorque(model, kp=omega**2, kd=2.0 * omega, dt=dt)
    q_d = np.array([0.35, 0.45])
    e0 = np.array([0.1, -0.05])
    res = softmpc.simulate(
        model, ct, softmpc.constant(q_d), 0.03, control_dt=dt, q0=q_d - e0, physics_dt=dt
    )
    expected = np.outer((1.0 + omega * res.t) * np.exp(-omega * res.t), e0)
    np.testing.assert_allclose(q_d - res.q, expected, rtol=0.0, atol=0.01 * np.abs(e0).max())


def test_saturation_and_anti_windup(dyn):
    """Limited: τ clipped; the integral holds where τ is beyond a limit and e pushes on."""
    limit = 0.01
    q, dq = np.zeros(2), np.zeros(2)
    target = softmpc.constant((0.5, 0.5))
    limited = ComputedTorque(dyn, kp=1e4, kd=200.0, ki=1e3, tau_min=-limit, tau_max=limit)
    free = ComputedTorque(dyn, kp=1e4, kd=200.0, ki=1e3)
    for k in range(10):
        unclipped = free(k * DT, q, dq, target)
        tau = limited(k * DT, q, dq, target)
        np.testing.assert_allclose(tau, np.clip(unclipped, -limit, limit), rtol=0, atol=0)
    np.testing.assert_allclose(free.integral, 10 * DT * np.array([0.5, 0.5]))
    pushing = ((unclipped > limit) & (target(0.0) > 0)) | ((unclipped < -limit) & (target(0.0) < 0))
    assert pushing.any()
    np.testing.assert_array_equal(limited.integral[pushing], 0.0)  # never integrated
    limited.reset()
    np.testing.assert_array_equal(limited.integral, np.zeros(2))


def test_validation(dyn):
    with pytest.raises(InvalidParameterError, match=r"kp must be > 0 \[1/s²\]"):
        ComputedTorque(dyn, kp=0.0, kd=1.0)
    with pytest.raises(InvalidParameterError, match=r"kd must be >= 0 \[1/s\], got \[-1.0, -1.0\]"):
        ComputedTorque(dyn, kp=1.0, kd=-1.0)
    with pytest.raises(ShapeError, match=r"ki must be a scalar or have shape \(2,\), got \(3,\)"):
        ComputedTorque(dyn, kp=1.0, kd=1.0, ki=(1.0, 2.0, 3.0))
    with pytest.raises(InvalidParameterError, match="give both tau_min and tau_max or neither"):
        ComputedTorque(dyn, kp=1.0, kd=1.0, tau_min=-0.1)
    with pytest.raises(SoftMPCTypeError, match="dyn must be a CurvatureDynamics"):
        ComputedTorque(object(), kp=1.0, kd=1.0)  # type: ignore[arg-type]
    with pytest.raises(ControllerError, match=r"reference\(t\) must have shape \(2,\)"):
        ComputedTorque(dyn, kp=1.0, kd=1.0)(0.0, np.zeros(2), np.zeros(2), lambda t: np.ones(3))
