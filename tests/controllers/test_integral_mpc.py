"""IntegralMPC: the paper's "MPC plus integrator" (integral action on the MPC's reference)."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.controllers.constrained_mpc import ConstrainedMPC
from softmpc.controllers.integral_mpc import IntegralMPC
from softmpc.errors import ControllerError, InvalidParameterError, ShapeError

DT = 1e-3
PHYSICS_DT = 2.5e-4  # 4 DP5 steps per period: ~60 % of the stable step at q = 0 (0.41 ms)


@pytest.fixture(scope="module")
def dyn() -> softmpc.CurvatureDynamics:
    return softmpc.CurvatureDynamics(softmpc.PAPER_ARM)


def test_zero_gain_is_the_analytic_law(dyn, rng):
    integral = IntegralMPC(dyn, dt=DT, ki=0.0)
    analytic = softmpc.AnalyticMPC(dyn, dt=DT)
    for k in range(4):
        q, dq = rng.uniform(-0.5, 0.5, 2), rng.uniform(-1.0, 1.0, 2)
        np.testing.assert_allclose(
            integral(k * DT, q, dq, softmpc.paper_ramp),
            analytic(k * DT, q, dq, softmpc.paper_ramp),
            rtol=1e-13,
            atol=1e-13,
        )
    np.testing.assert_array_equal(integral.reference_shift, np.zeros(2))


def test_integral_shifts_the_reference(dyn, rng):
    """w_k = K_i Δt Σ e_j, and τ_k is AnalyticMPC's for the reference q_d + w_k."""
    ki = np.array([10.0, 4.0])
    integral = IntegralMPC(dyn, dt=DT, ki=ki)
    analytic = softmpc.AnalyticMPC(dyn, dt=DT)
    shift = np.zeros(2)
    for k in range(5):
        t = 0.7 + k * DT
        q, dq = rng.uniform(-0.5, 0.5, 2), rng.uniform(-1.0, 1.0, 2)
        shift = shift + ki * DT * (softmpc.paper_ramp(t) - q)
        tau = integral(t, q, dq, softmpc.paper_ramp)
        expected = analytic(t, q, dq, lambda s, w=shift: softmpc.paper_ramp(s) + w)
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(integral.reference_shift, shift, rtol=1e-14, atol=1e-16)
        assert integral.last_objective == pytest.approx(analytic.last_objective, rel=1e-12)
    integral.reset()
    np.testing.assert_array_equal(integral.reference_shift, np.zeros(2))
    assert integral.last_objective is None


def test_anti_windup_with_limits(dyn):
    """Clamping: w holds while any τ_i(k−1) sat at a limit, and integrates otherwise."""
    limit, ki = 1.0, 10.0  # the 0.5 rad step asks for ~40 N·m
    limited = IntegralMPC(dyn, dt=DT, ki=ki, tau_min=-limit, tau_max=limit)
    q, dq = np.zeros(2), np.zeros(2)
    target = softmpc.constant((0.5, 0.5))
    error = np.array([0.5, 0.5])
    tau = limited(0.0, q, dq, target)  # no previous input: integrates
    np.testing.assert_allclose(limited.reference_shift, ki * DT * error)
    assert np.any(np.abs(tau) == limit)  # far from the target: saturated
    for k in range(1, 10):
        tau = limited(k * DT, q, dq, target)
        assert np.all(np.abs(tau) <= limit)
    np.testing.assert_allclose(limited.reference_shift, ki * DT * error)  # held since
    # Near the target the inputs are inside the limits and w integrates again.
    near = np.array([0.5, 0.5]) - 1e-4
    before = limited.reference_shift
    tau = limited(0.02, near, dq, target)  # previous τ was saturated: held once more
    np.testing.assert_allclose(limited.reference_shift, before)
    assert np.all(np.abs(tau) < limit)
    limited(0.021, near, dq, target)
    np.testing.assert_allclose(limited.reference_shift, before + ki * DT * 1e-4, rtol=1e-12)
    free = IntegralMPC(dyn, dt=DT, ki=ki)
    for k in range(10):
        free(k * DT, q, dq, target)
    np.testing.assert_allclose(free.reference_shift, 10 * ki * DT * error)


@pytest.mark.slow
def test_removes_the_mismatch_error_on_the_ramp(dyn):
    """Plant masses and stiffnesses 20 % above the model: IntegralMPC's final tip error is
    at most a fifth of AnalyticMPC's (the issue's requirement: ≥ 80 % removed)."""
    plant = softmpc.CurvatureDynamics(softmpc.PAPER_ARM.scaled(mass=1.2, stiffness=1.2))
    errors = {}
    for name, controller in (
        ("analytic", softmpc.AnalyticMPC(dyn, dt=DT)),
        ("integral", IntegralMPC(dyn, dt=DT)),
    ):
        res = softmpc.simulate(plant, controller, softmpc.paper_ramp, 3.0, physics_dt=PHYSICS_DT)
        errors[name] = np.linalg.norm(res.tip[-1] - res.tip_ref[-1])
    assert errors["analytic"] > 1e-5  # the mismatch does leave an error (~0.07 mm)
    assert errors["integral"] <= 0.2 * errors["analytic"]


def test_validation(dyn):
    with pytest.raises(InvalidParameterError, match=r"ki must be >= 0 \[1/s\], got \[-1.0, -1.0\]"):
        IntegralMPC(dyn, ki=-1.0)
    with pytest.raises(ShapeError, match=r"ki must be a scalar or have shape \(2,\), got \(3,\)"):
        IntegralMPC(dyn, ki=(1.0, 2.0, 3.0))
    with pytest.raises(InvalidParameterError, match="give both tau_min and tau_max or neither"):
        IntegralMPC(dyn, tau_max=0.1)
    with pytest.raises(InvalidParameterError, match="tau_min must be < tau_max"):
        IntegralMPC(dyn, tau_min=0.2, tau_max=0.1)
    with pytest.raises(ControllerError, match=r"reference\(t\) must have shape \(2,\)"):
        IntegralMPC(dyn)(0.0, np.zeros(2), np.zeros(2), lambda t: np.zeros(3))
    assert isinstance(IntegralMPC(dyn, tau_min=-0.1, tau_max=0.1).mpc, ConstrainedMPC)
