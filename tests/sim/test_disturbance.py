"""Tip forces as disturbances: J_tipᵀ f in eq. (2), in the dynamics and in simulate()."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.errors import ControllerError, InvalidParameterError, ShapeError
from softmpc.sim.disturbances import ContactForce
from softmpc.studies.extended import contact_force

DT = 1e-3


@pytest.fixture(scope="module")
def dyn() -> softmpc.CurvatureDynamics:
    return softmpc.CurvatureDynamics(softmpc.PAPER_ARM)


def finite_difference_jacobian(q: np.ndarray, arm: softmpc.SoftArm, h: float = 1e-6) -> np.ndarray:
    """d tip_position / dq by central differences, shape (2, n), [m/rad]."""
    columns = []
    for k in range(q.shape[0]):
        step = np.zeros_like(q)
        step[k] = h
        plus = softmpc.tip_position(q + step, arm)
        minus = softmpc.tip_position(q - step, arm)
        columns.append((plus - minus) / (2.0 * h))
    return np.column_stack(columns)


@pytest.mark.parametrize("arm", [softmpc.PAPER_ARM, softmpc.PAPER_ARM.scaled(mass=1.2)])
def test_force_response_is_the_inverse_mass_times_the_jacobian_transpose(arm, rng):
    """q̈(f) − q̈(0) = M⁻¹ J_tipᵀ f, J_tip from finite differences of tip_position."""
    model = softmpc.CurvatureDynamics(arm)
    for _ in range(5):
        q, dq = rng.uniform(-0.8, 0.8, 2), rng.uniform(-2.0, 2.0, 2)
        tau, force = rng.uniform(-0.05, 0.05, 2), rng.uniform(-0.5, 0.5, 2)
        response = model.forward(q, dq, tau, f_ext=force) - model.forward(q, dq, tau)
        jac = finite_difference_jacobian(q, arm)
        expected = np.linalg.solve(model.mass_matrix(q), jac.T @ force)
        np.testing.assert_allclose(response, expected, rtol=1e-6, atol=1e-9)


def test_force_at_the_straight_pose(dyn):
    """At q = 0 a sideways force only bends: J_tipᵀ (f_x, 0) is (L₁ + L₂, L₂/2 …) f_x > 0."""
    jac = finite_difference_jacobian(np.zeros(2), softmpc.PAPER_ARM)
    torque = dyn.external_torque(np.zeros(2), (1.0, 0.0))
    np.testing.assert_allclose(torque, jac.T @ np.array([1.0, 0.0]), rtol=1e-8)
    assert np.all(torque > 0.0)  # +x pushes towards positive bending
    np.testing.assert_allclose(dyn.external_torque(np.zeros(2), (0.0, 1.0)), 0.0, atol=1e-12)


class ConstantTorque:
    """A controller holding τ = tau0 + J_tipᵀ(q) f: the force moved into the input."""

    def __init__(self, model, tau0, force=None):
        self.model, self.tau0, self.force = model, np.asarray(tau0), force

    def __call__(self, t, q, dq, reference):
        if self.force is None:
            return self.tau0.copy()
        return self.tau0 + self.model.external_torque(q, self.force)

    def reset(self):
        pass


def test_simulate_applies_the_force_as_a_generalized_torque(dyn):
    """A constant f_ext in simulate() equals adding J_tipᵀ f to τ (exactly, over a period
    where J_tip is frozen at the sample: so compare one control period from rest)."""
    force = np.array([-0.1, 0.05])
    tau0 = np.array([0.02, 0.01])
    reference = softmpc.constant((0.0, 0.0))
    q0 = np.array([0.3, 0.4])
    with_force = softmpc.simulate(
        dyn,
        ConstantTorque(dyn, tau0),
        reference,
        1e-5,
        control_dt=1e-5,
        physics_dt=1e-6,
        integrator="dp5",
        q0=q0,
        f_ext=force,
    )
    as_torque = softmpc.simulate(
        dyn,
        ConstantTorque(dyn, tau0, force),
        reference,
        1e-5,
        control_dt=1e-5,
        physics_dt=1e-6,
        integrator="dp5",
        q0=q0,
    )
    without = softmpc.simulate(
        dyn,
        ConstantTorque(dyn, tau0),
        reference,
        1e-5,
        control_dt=1e-5,
        physics_dt=1e-6,
        integrator="dp5",
        q0=q0,
    )
    # Within 10 µs J_tip changes by O(|dq| dt) ~ 1e-9 relative: the runs agree to that.
    np.testing.assert_allclose(with_force.dq[-1], as_torque.dq[-1], rtol=1e-6, atol=1e-12)
    assert np.abs(with_force.dq[-1] - without.dq[-1]).max() > 1e-3


def test_simulate_takes_a_function_of_time(dyn):
    """A callable f_ext is evaluated during the run: zero before the contact, on after."""
    late = ContactForce(force=(-0.1, 0.0), t_on=0.01, rise=0.001)
    tau0 = dyn.bias(np.zeros(2), np.zeros(2))
    reference = softmpc.constant((0.0, 0.0))
    run = softmpc.simulate(dyn, ConstantTorque(dyn, tau0), reference, 0.02, f_ext=late)
    free = softmpc.simulate(dyn, ConstantTorque(dyn, tau0), reference, 0.02)
    before = run.t <= 0.01
    np.testing.assert_allclose(run.q[before], free.q[before], rtol=0.0, atol=1e-15)
    assert run.q[-1, 0] < free.q[-1, 0] - 1e-4  # pushed along −x: less bending
    with pytest.raises(ControllerError, match=r"f_ext\(t\) must return a finite force of shape"):
        softmpc.simulate(dyn, ConstantTorque(dyn, tau0), reference, 0.002, f_ext=lambda t: [1.0])


def test_contact_force_profile():
    np.testing.assert_array_equal(contact_force(0.0), [0.0, 0.0])
    np.testing.assert_array_equal(contact_force(2.0), [0.0, 0.0])
    np.testing.assert_allclose(contact_force(2.05), [-0.05, 0.0], rtol=1e-12)  # half way
    np.testing.assert_array_equal(contact_force(2.1), [-0.1, 0.0])
    np.testing.assert_array_equal(contact_force(3.0), [-0.1, 0.0])
    ramp = np.array([contact_force(t)[0] for t in np.linspace(2.0, 2.1, 101)])
    assert np.all(np.diff(ramp) <= 0.0)  # monotone build-up
    custom = ContactForce(force=(0.0, 0.2), t_on=1.0, rise=0.5)
    np.testing.assert_allclose(custom(1.25), [0.0, 0.1], rtol=1e-12)
    with pytest.raises(ShapeError, match=r"force must have shape \(2,\)"):
        ContactForce(force=(1.0, 2.0, 3.0), t_on=0.0, rise=0.1)
    with pytest.raises(InvalidParameterError, match=r"rise must be > 0 \[s\]"):
        ContactForce(force=(0.0, 0.1), t_on=0.0, rise=0.0)


def test_integral_mpc_rejects_a_constant_force_that_the_analytic_mpc_does_not(dyn):
    """Hold at the ramp's target from rest there, 0.2 N along −x from t = 0, for 0.2 s.

    K_i = 20 1/s here (time constant 50 ms, four of them in the run) to keep the run short.
    """
    q_d = softmpc.paper_ramp(3.0)
    reference = softmpc.constant(q_d)
    force = (-0.2, 0.0)
    errors = {}
    for name, controller in (
        ("analytic", softmpc.AnalyticMPC(dyn, dt=DT)),
        ("integral", softmpc.IntegralMPC(dyn, dt=DT, ki=20.0)),
    ):
        res = softmpc.simulate(
            dyn, controller, reference, 0.2, q0=q_d, f_ext=force, physics_dt=2.5e-4
        )
        errors[name] = np.abs(res.q[-1] - q_d).max()
    assert errors["analytic"] > 1e-4  # the force bends the arm off the reference
    assert errors["integral"] < 0.1 * errors["analytic"]
