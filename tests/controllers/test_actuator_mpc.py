"""ActuatorMPC: its objective against a brute-force minimisation, its model, closed loops."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from softmpc import PAPER_ARM, ActuatorMPC, CurvatureDynamics, Plant, PressureLag, simulate
from softmpc.controllers import CONTROLLERS
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators import ValveChamber
from softmpc.references import constant, paper_ramp

DT = 1e-3


@pytest.fixture(scope="module")
def dyn() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


def _brute_force_objective(
    mpc: ActuatorMPC, q: np.ndarray, dq: np.ndarray, p: np.ndarray, t: float, reference: object
) -> tuple[Callable[[np.ndarray], float], np.ndarray]:
    """J(U) by integrating the linearised model with solve_ivp, independently of the QP.

    The model is linear, so the predicted angles are affine in the plan: they are integrated
    once for the zero plan and once per plan entry (a unit of 1 kPa), checked against the
    direct integration of a plan spanning the box, and J(U) is evaluated from those columns.
    Returns J (of the plan in kPa) and the reference over the horizon.
    """
    model = mpc.linear_model(q, dq, p)
    n, n_u, N = mpc.n, mpc.actuator.n_inputs, mpc.horizon
    pending = [u.copy() for u in mpc._pending]
    last = mpc._last.copy()
    times = mpc.prediction_times(t)
    q_ref = np.concatenate([reference(float(tj)) for tj in times])  # type: ignore[operator]

    def rollout(plan: np.ndarray) -> np.ndarray:
        x = model.x0.copy()
        held = [(DT, u) for u in pending] + [(DT, plan[0])]
        held += [(mpc.step, plan[j]) for j in range(1, N)]
        angles = []
        for k, (duration, u) in enumerate(held):
            sol = solve_ivp(
                lambda _t, xv, u=u: model.A @ (xv - model.x0) + model.B @ u + model.c,
                (0.0, duration),
                x,
                method="DOP853",
                rtol=1e-12,
                atol=1e-12,
            )
            x = sol.y[:, -1]
            if k >= len(pending):
                angles.append(x[:n])
        return np.concatenate(angles)

    free = rollout(np.zeros((N, n_u)))
    columns = np.column_stack(
        [rollout(1e3 * unit.reshape(N, n_u)) - free for unit in np.eye(N * n_u)]
    )  # ∂ angles / ∂ plan [rad/kPa]
    spanning = np.linspace(0.0, 150.0, N * n_u)  # [kPa]
    np.testing.assert_allclose(
        free + columns @ spanning, rollout(1e3 * spanning.reshape(N, n_u)), rtol=0.0, atol=1e-10
    )  # [rad]

    def objective(plan_kpa: np.ndarray) -> float:
        plan = plan_kpa.reshape(N, n_u) * 1e3
        error = free + columns @ plan_kpa - q_ref
        steps = np.diff(np.vstack((last, plan)), axis=0)
        return float(
            mpc.tracking_weight * error @ error
            + mpc.rate_weight * np.sum(steps**2)
            + mpc.effort_weight * np.sum(plan**2)
        )

    return objective, q_ref


@pytest.mark.parametrize(
    ("target", "delay"),
    [((0.2, 0.25), 0.0), ((0.2, 0.25), 0.002), ((1.5, 1.5), 0.0)],
    ids=["interior", "delayed", "at-the-limit"],
)
def test_the_plan_minimises_the_objective_like_a_brute_force_search(
    dyn: CurvatureDynamics, target: tuple[float, float], delay: float
) -> None:
    plant = Plant(dyn, PressureLag(tau_up=0.02, tau_down=0.04, p_max=150e3, delay=delay))
    mpc = ActuatorMPC(plant, dt=DT, horizon=3, step=2e-3)
    reference = constant(target)
    q, dq = np.array([0.05, 0.08]), np.array([0.3, -0.2])
    z = np.array([20e3, 35e3])
    for k in range(2):  # fill the delay line and the last command
        mpc(k * DT, q, dq, reference, z=z)
    t = 2 * DT
    objective, _ = _brute_force_objective(mpc, q, dq, z, t, reference)
    pending_before = [u.copy() for u in mpc._pending]
    mpc_last = mpc._last.copy()
    command = mpc(t, q, dq, reference, z=z)
    plan = mpc.last_plan
    assert plan is not None
    np.testing.assert_allclose(command, plan[0], rtol=0.0, atol=0.0)
    # the brute force starts from the controller's own state before this step
    mpc._pending.clear()
    mpc._pending.extend(pending_before)
    mpc._last = mpc_last
    bounds = [(0.0, 150.0)] * plan.size
    best = min(
        (
            minimize(
                objective,
                np.full(plan.size, start),
                method="L-BFGS-B",
                bounds=bounds,
                options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 2000},
            )
            for start in (0.0, 40.0, 150.0)
        ),
        key=lambda r: r.fun,
    )
    assert mpc.last_objective is not None
    np.testing.assert_allclose(mpc.last_objective, best.fun, rtol=1e-6)
    assert objective(plan.ravel() / 1e3) <= best.fun * (1.0 + 1e-9)
    np.testing.assert_allclose(plan.ravel() / 1e3, best.x, atol=0.05)  # kPa
    if target[0] > 1.0:
        assert np.any(plan == 150e3)  # the box is active: the answer sits on it


def test_the_linear_model_is_the_plants_jacobian(dyn: CurvatureDynamics) -> None:
    lag = PressureLag(tau_up=0.02, tau_down=0.04, gain_q=2e-7)
    plant = Plant(dyn, lag)
    mpc = ActuatorMPC(plant, dt=DT)
    q, dq, p = np.array([0.3, -0.2]), np.array([0.5, 0.1]), np.array([30e3, 10e3])
    mpc._last = np.array([60e3, 0.0])  # inflating chamber 0, deflating chamber 1
    model = mpc.linear_model(q, dq, p)
    x0 = np.concatenate((q, dq, p))
    u0 = mpc._last
    np.testing.assert_allclose(
        model.A @ np.zeros(6) + model.B @ u0 + model.c,
        plant.derivative(x0, u0),
        rtol=1e-10,
        atol=1e-9,
    )
    for j in range(6):
        step = 1e-6 * max(1.0, abs(x0[j]))
        dx = np.zeros(6)
        dx[j] = step
        column = (plant.derivative(x0 + dx, u0) - plant.derivative(x0 - dx, u0)) / (2 * step)
        np.testing.assert_allclose(
            model.A[:, j], column, rtol=1e-5, atol=1e-6 * np.abs(column).max()
        )


def test_the_prediction_follows_the_plant_over_the_horizon(dyn: CurvatureDynamics) -> None:
    plant = Plant(dyn, PressureLag(tau_up=0.02, tau_down=0.02))
    mpc = ActuatorMPC(plant, dt=DT, horizon=4, step=DT)
    q, dq, p = np.array([0.1, 0.1]), np.zeros(2), np.array([12e3, 10e3])
    S, f = mpc.condensed(mpc.linear_model(q, dq, p))
    plan = np.array([20e3, 15e3] * 4)
    predicted = (S @ plan + f).reshape(4, 2)
    from softmpc.sim.integrators import integrator_class

    stepper = integrator_class("dp5")(plant, DT, DT / 8, np.concatenate((q, dq, p)))
    x = np.concatenate((q, dq, p))
    for j in range(4):
        x = stepper.advance(x, plan[2 * j : 2 * j + 2], j * DT, None)
        motion = np.abs(x[:2] - q).max()  # the linearisation's error is second order in it
        np.testing.assert_allclose(predicted[j], x[:2], rtol=0.0, atol=2e-3 * motion)


def test_ramp_through_lagging_chambers_meets_the_target(dyn: CurvatureDynamics) -> None:
    for lag in (0.02, 0.05):
        plant = Plant(dyn, PressureLag(gain=1e-6, p_max=150e3, tau_up=lag, tau_down=lag))
        res = simulate(plant, ActuatorMPC(plant, dt=DT), paper_ramp, 3.0)
        rms = float(np.sqrt(np.mean((res.q - res.q_ref) ** 2)))
        assert rms <= 0.015, f"T = {lag} s: RMS {rms:.4f} rad"
        assert res.u is not None
        assert res.z is not None
        assert res.u.min() >= 0.0
        assert res.u.max() <= 150e3
        assert res.z.min() >= -1e-9
        assert res.z.max() <= 150e3
        np.testing.assert_allclose(res.q[-1], res.q_ref[-1], atol=1e-4)  # no bias at the hold


class _Blind:
    """The controller called without the pressures: it must estimate them itself."""

    def __init__(self, inner: ActuatorMPC) -> None:
        self.inner, self.dt = inner, inner.dt
        self.estimates: list[np.ndarray] = []

    def reset(self) -> None:
        self.inner.reset()
        self.estimates.clear()

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        self.estimates.append(self.inner.pressure_estimate.copy())
        return self.inner(t, q, dq, reference)  # type: ignore[arg-type]


def test_without_pressure_sensors_the_estimate_is_the_plants_pressure(
    dyn: CurvatureDynamics,
) -> None:
    plant = Plant(dyn, PressureLag(tau_up=0.02, tau_down=0.04, delay=0.003))
    blind = _Blind(ActuatorMPC(plant, dt=DT))
    res = simulate(plant, blind, paper_ramp, 0.6, integrator="dp5", physics_dt=DT / 8)
    assert res.z is not None
    np.testing.assert_allclose(np.array(blind.estimates), res.z[:-1], rtol=1e-6, atol=1e-3)


def test_an_instantaneous_and_an_antagonistic_actuator_stay_in_their_box(
    dyn: CurvatureDynamics,
) -> None:
    for lag in (PressureLag(tau_up=0.0, tau_down=0.0), PressureLag(antagonistic=True)):
        plant = Plant(dyn, lag)
        res = simulate(plant, ActuatorMPC(plant, dt=DT), constant([0.3, -0.2]), 0.6)
        assert res.u is not None
        assert res.u.min() >= 0.0
        assert res.u.max() <= 150e3
        assert abs(res.q[-1, 0] - 0.3) < 0.02
        if lag.antagonistic:  # only antagonistic chambers can bend a segment back
            assert abs(res.q[-1, 1] + 0.2) < 0.02


def test_bad_settings_are_refused(dyn: CurvatureDynamics) -> None:
    plant = Plant(dyn, PressureLag())
    with pytest.raises(SoftMPCTypeError, match="ActuatorMPC needs a plant with PressureLag"):
        ActuatorMPC(Plant(dyn, ValveChamber()))
    with pytest.raises(SoftMPCTypeError, match="got IdealTorque"):
        ActuatorMPC(dyn)
    with pytest.raises(InvalidParameterError, match=r"step must be a whole number of control"):
        ActuatorMPC(plant, step=2.5e-3)
    with pytest.raises(InvalidParameterError, match=r"rate_weight must be >= 0 \[1/Pa²\]"):
        ActuatorMPC(plant, rate_weight=-1.0)
    with pytest.raises(InvalidParameterError, match=r"rate_weight \+ effort_weight must be > 0"):
        ActuatorMPC(plant, rate_weight=0.0, effort_weight=0.0)
    with pytest.raises(InvalidParameterError, match=r"delay must be a whole number"):
        ActuatorMPC(Plant(dyn, PressureLag(delay=0.0015)))
    with pytest.raises(InvalidParameterError, match="torque limits do not apply"):
        CONTROLLERS.build("actuator-mpc", plant, dt=DT, tau_min=0.0, tau_max=0.1)
    assert isinstance(CONTROLLERS.build("actuator-mpc", plant, dt=DT), ActuatorMPC)
