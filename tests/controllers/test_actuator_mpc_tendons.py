"""ActuatorMPC and NonlinearMPC commanding tendons' tensions: the model, the box, the loops."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc import ActuatorMPC, NonlinearMPC, Plant, simulate
from softmpc.io.arm_file import load_arm
from softmpc.model.actuators.tendons import Tendons
from softmpc.references import constant, paper_ramp

DT = 1e-3
FINGER = load_arm(Path(__file__).parents[2] / "models" / "tendon_finger.toml")


def _plant(friction: float = 0.1, tau: float = 0.0) -> Plant:
    tendons = Tendons(FINGER.actuator.offsets, friction=friction, tension_max=20.0, tau=tau)
    return Plant(softmpc.CurvatureDynamics(FINGER), tendons)


def test_the_linear_model_is_the_plants_jacobian_at_frozen_friction() -> None:
    """x = (q, q̇, T) of a lagged, frictional tendon set: A and B are the plant's central
    differences over those entries with σ held (eq. (T3) at σ₀), c its rates."""
    plant = _plant(friction=0.3, tau=0.02)
    mpc = ActuatorMPC(plant, dt=DT)
    q, dq = np.array([0.4, -0.25]), np.array([0.6, -0.3])
    T, sigma = np.array([3.0, 0.5, 6.0, 1.0]), np.array([0.7, -0.4, 1.0, -1.0])
    mpc.friction_estimate = sigma
    model = mpc.linear_model(q, dq, T)
    u0 = np.array([4.0, 1.0, 5.0, 2.0])
    x0 = np.concatenate((q, dq, T, sigma))
    size = 8  # (q, q̇, T); σ's rows and columns are not the model's
    np.testing.assert_allclose(
        model.B @ u0 + model.c, plant.derivative(x0, u0)[:size], rtol=1e-10, atol=1e-9
    )
    for j in range(size):
        step = 1e-6 * max(1.0, abs(x0[j]))
        dx = np.zeros(x0.size)
        dx[j] = step
        column = (plant.derivative(x0 + dx, u0) - plant.derivative(x0 - dx, u0))[:size] / (2 * step)
        np.testing.assert_allclose(
            model.A[:, j], column, rtol=1e-5, atol=1e-6 * np.abs(column).max()
        )
    for j in range(4):
        du = np.zeros(4)
        du[j] = 1e-4
        column = (plant.derivative(x0, u0 + du) - plant.derivative(x0, u0 - du))[:size] / 2e-4
        np.testing.assert_allclose(model.B[:, j], column, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("tau", [0.0, 0.02])
@pytest.mark.parametrize("friction", [0.0, 0.1, 0.3])
def test_the_ramp_through_tendons_tracks_with_tensions_in_their_box(friction, tau) -> None:
    """The paper's ramp through the tendon finger's two antagonistic pairs: RMS within
    0.01 rad (0.0059 without a lag, 0.0081 with 20 ms, at every μ), the hold without bias,
    every command within [0, 20] N, the antagonists slack at the hold."""
    plant = _plant(friction, tau)
    res = simulate(plant, ActuatorMPC(plant, dt=DT), paper_ramp, 3.0)
    rms = float(np.sqrt(np.mean((res.q - res.q_ref) ** 2)))
    assert rms <= 0.01, f"μ = {friction}, tau = {tau} s: RMS {rms:.4f} rad"
    assert res.u is not None
    assert res.u.min() >= 0.0
    assert res.u.max() <= 20.0
    np.testing.assert_allclose(res.q[-1], res.q_ref[-1], atol=1e-4)
    # the ramp bends both segments towards +q: the −q tendons (1 and 3) hold no tension
    assert res.u[-1, [0, 3]].max() < 1e-3 * res.u[-1].max()


class _Blind:
    """The controller called without the actuator's state: it estimates T and σ itself."""

    def __init__(self, inner: ActuatorMPC) -> None:
        self.inner, self.dt = inner, inner.dt
        self.sigma: list[np.ndarray] = []
        self.tension: list[np.ndarray] = []

    def reset(self) -> None:
        self.inner.reset()
        self.sigma.clear()
        self.tension.clear()

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        self.sigma.append(self.inner.friction_estimate.copy())
        self.tension.append(self.inner.pressure_estimate.copy())
        return self.inner(t, q, dq, reference)  # type: ignore[arg-type]


def test_without_the_actuators_state_the_estimates_follow_the_plant() -> None:
    """Blind, the controller's lag model gives the plant's tensions (to 1e-6 N) and its
    Dahl steps from the measured q̇ (held over each period) the plant's friction states to
    0.1, 5 % of their range [−1, 1] (0.057 measured: σ turns within a period where the
    pull-in speed changes sign)."""
    plant = _plant(friction=0.3, tau=0.02)
    blind = _Blind(ActuatorMPC(plant, dt=DT))
    res = simulate(plant, blind, paper_ramp, 1.0, integrator="dp5", physics_dt=DT / 8)
    assert res.z is not None
    np.testing.assert_allclose(np.array(blind.tension), res.z[:-1, :4], rtol=1e-6, atol=1e-6)
    error = np.abs(np.array(blind.sigma) - res.z[:-1, 4:])
    assert error.max() < 0.1, error.max()
    assert np.ptp(res.z[:, 4:]) > 1.0  # σ swept through most of its range


def test_the_nonlinear_mpc_commands_tensions_within_their_box() -> None:
    """NonlinearMPC on the tendon finger (μ = 0.1): its box is [0, tension_max] (a cable
    cannot push), and it settles a bend both ways."""
    plant = _plant(friction=0.1)
    controller = NonlinearMPC(plant, dt=DT)
    low, high = controller.settings.constraints.command_box(plant)
    np.testing.assert_array_equal(low, 0.0)
    np.testing.assert_array_equal(high, 20.0)
    target = np.array([0.3, -0.2])
    res = simulate(plant, controller, constant(target), 0.4)
    assert res.u is not None
    assert res.u.min() >= 0.0
    assert res.u.max() <= 20.0
    np.testing.assert_allclose(res.q[-1], target, atol=0.01)


def test_actuator_mpc_refuses_other_actuators_by_name() -> None:
    from softmpc.errors import InvalidParameterError, SoftMPCTypeError
    from softmpc.model.actuators import ValveChamber

    with pytest.raises(SoftMPCTypeError, match=r"PressureLag chambers .* or Tendons"):
        ActuatorMPC(Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM), ValveChamber()))
    with pytest.raises(InvalidParameterError, match=r"rate_weight must be >= 0 \[1/N²\]"):
        ActuatorMPC(_plant(), rate_weight=-1.0)
