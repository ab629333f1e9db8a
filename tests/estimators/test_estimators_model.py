"""The adapted plant, the adaptable parameters and the discretised period of the estimators."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError, SolverError
from softmpc.estimators import AdaptedModel, adaptation, parse_adapt
from softmpc.estimators.transition import Transition, rate_scale
from softmpc.model.actuators import PressureLag
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

ACTUATORS = {
    "ideal": None,
    "lag": PressureLag(gain=(1e-6, 8e-7), gain_q=2e-7),
    "antagonistic": PressureLag(gain=1e-6, antagonistic=True),
    "source": PressureLag(gain=1e-6, tau_up=0.0, tau_down=0.0),
}


def _plant(actuator: PressureLag | None) -> Plant:
    return Plant(CurvatureDynamics(dataclasses.replace(softmpc.PAPER_ARM, actuator=actuator)))


def _point(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    x = np.concatenate(([0.3, 0.45, 0.5, -0.2], np.linspace(3e4, 5e4, plant.n_z)))
    u = np.full(plant.n_u, 0.03) if plant.ideal_torque else np.linspace(4e4, 6e4, plant.n_u)
    return x, u


def _central(function, v: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    columns = []
    for j in range(v.shape[0]):
        h = 1e-6 * max(abs(v[j]), 1.0)
        up, down = v.copy(), v.copy()
        up[j] += h
        down[j] -= h
        columns.append((function(up) - function(down)) / (2 * h))
    return np.column_stack(columns)


@pytest.mark.parametrize("kind", list(ACTUATORS))
def test_the_adapted_plant_is_the_plant_rebuilt_on_the_adapted_arm(kind: str) -> None:
    """f, A and B at adapted values equal those of a Plant built on the adapted arm (to
    round-off): the stiffness, damping and gain enter linearly, the offset adds to u."""
    plant = _plant(ACTUATORS[kind])
    names = ["stiffness", "damping:shared"] + ([] if plant.ideal_torque else ["gain", "offset"])
    a = adaptation(plant, names)
    values = a.initial * np.linspace(1.1, 1.4, a.size)
    offsets = [i for i, label in enumerate(a.labels) if label.startswith("offset")]
    values[offsets] = 2e3
    model = AdaptedModel(plant, a, values)
    x, u = _point(plant)
    rebuilt = Plant(CurvatureDynamics(model.arm))
    f, A, B, _ = model.jacobians(x, u)
    f_ref, A_ref, B_ref = rebuilt.derivative_jacobians(x, u + model.offset)
    np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-12 * np.abs(f_ref).max())
    np.testing.assert_allclose(A, A_ref, rtol=1e-11, atol=1e-12 * np.abs(A_ref).max())
    np.testing.assert_allclose(B, B_ref, rtol=1e-11, atol=1e-12 * np.abs(B_ref).max())
    np.testing.assert_allclose(model.derivative(x, u), f, rtol=1e-13, atol=1e-13 * np.abs(f).max())


@pytest.mark.parametrize("kind", list(ACTUATORS))
def test_the_adapted_jacobians_match_central_differences(kind: str) -> None:
    plant = _plant(ACTUATORS[kind])
    names = ["stiffness", "damping"] + ([] if plant.ideal_torque else ["gain", "offset:shared"])
    a = adaptation(plant, names)
    values = a.initial * 1.2
    values[[i for i, label in enumerate(a.labels) if label.startswith("offset")]] = 1e3
    model = AdaptedModel(plant, a, values)
    x, u = _point(plant)
    _, A, B, F = model.jacobians(x, u)
    A_fd = _central(lambda v: model.derivative(v, u), x)
    B_fd = _central(lambda v: model.derivative(x, v), u)
    F_fd = _central(lambda v: model.with_values(v).derivative(x, u), values)
    for exact, numeric in ((A, A_fd), (B, B_fd), (F, F_fd)):
        np.testing.assert_allclose(exact, numeric, rtol=1e-6, atol=1e-7 * np.abs(exact).max())


def test_at_the_models_own_values_the_jacobians_are_the_plants() -> None:
    plant = _plant(ACTUATORS["lag"])
    model = AdaptedModel(plant, adaptation(plant, ["stiffness", "gain"]))
    x, u = _point(plant)
    f, A, B, _ = model.jacobians(x, u)
    f_ref, A_ref, B_ref = plant.derivative_jacobians(x, u)
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=0)
    np.testing.assert_allclose(A, A_ref, rtol=1e-15, atol=0)
    np.testing.assert_allclose(B, B_ref, rtol=1e-15, atol=0)


def test_the_adapted_model_is_what_a_controller_holds() -> None:
    """mass_matrix_and_bias at adapted K and D is CurvatureDynamics' of the adapted arm."""
    plant = _plant(None)
    a = adaptation(plant, "stiffness,damping")
    model = AdaptedModel(plant, a, a.initial * np.array([1.2, 0.8, 1.5, 0.5]))
    q, dq = np.array([0.2, -0.4]), np.array([1.0, -2.0])
    M, h = model.mass_matrix_and_bias(q, dq)
    M_ref, h_ref = CurvatureDynamics(model.arm).mass_matrix_and_bias(q, dq)
    np.testing.assert_allclose(M, M_ref, rtol=1e-13)
    np.testing.assert_allclose(h, h_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(model.arm.stiffness, [0.068 * 1.2, 0.07 * 0.8], rtol=1e-14)
    moved = model.with_values(a.initial)
    np.testing.assert_allclose(moved.arm.stiffness, [0.068, 0.07], rtol=1e-14)
    np.testing.assert_allclose(model.arm.stiffness, [0.068 * 1.2, 0.07 * 0.8], rtol=1e-14)
    with pytest.raises(ValueError, match="read-only"):
        model.values[0] = 1.0


def test_adaptable_names_labels_and_bounds() -> None:
    assert parse_adapt("stiffness, gain") == ("stiffness", "gain")
    assert parse_adapt(None) == ()
    plant = _plant(ACTUATORS["lag"])
    a = adaptation(plant, ("stiffness", "gain:shared", "offset"))
    assert a.labels == ("stiffness1", "stiffness2", "gain:shared", "offset1", "offset2")
    np.testing.assert_allclose(a.initial, [0.068, 0.07, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(a.lower[:3], a.initial[:3] / 10)
    np.testing.assert_allclose(a.upper[:3], a.initial[:3] * 10)
    assert np.isinf(a.lower[3:]).all()
    assert a.units[:3] == ("N·m/rad", "N·m/rad", "1")


@pytest.mark.parametrize(
    ("names", "actuator", "message"),
    [
        ("stifness", None, r"'stifness' is not an adaptable parameter; did you mean 'stiffness'"),
        ("mass", None, r"'mass' is not an adaptable parameter"),
        ("gain", None, r"parameter 'gain' belongs to a PressureLag actuator"),
        ("", None, r"adapt must name at least one parameter"),
        ("stiffness,stiffness", None, r"parameter 'stiffness' is given twice"),
    ],
)
def test_adaptation_refuses_what_the_plant_cannot_adapt(
    names: str, actuator: PressureLag | None, message: str
) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        adaptation(_plant(actuator), names)


def test_one_period_matches_the_simulated_plant() -> None:
    """Along the paper's ramp under its MPC, each one-period prediction of the local
    linearisation is within 1e-7 rad of the simulation once the first step's transient
    (q̇ up to 64 rad/s) has passed, within 1e-3 rad during it; an explicit Euler step
    (the arm's fast mode is ~0.25 ms, the period 1 ms) is off by 2e-2 rad there."""
    plant = _plant(None)
    model = AdaptedModel(plant)
    scale = np.ones(4)
    scale[2:] = rate_scale(model, np.zeros(4))
    transition = Transition(4, scale, 1e-3)
    run = softmpc.simulate(plant, softmpc.AnalyticMPC(plant.dynamics), softmpc.paper_ramp)
    error, euler, sensitivity = [], [], []
    for k in range(0, run.t.shape[0] - 1, 5):
        x, u = np.concatenate((run.q[k], run.dq[k])), run.tau[k]
        step, phi = transition.step(model, x / scale, u)
        error.append(np.abs(step[:2] - run.q[k + 1]).max())
        euler.append(np.abs((x + 1e-3 * plant.derivative(x, u))[:2] - run.q[k + 1]).max())
        delta = np.array([1e-6, -1e-6, 1e-5, 0.0])
        moved, _ = transition.step(model, (x + delta) / scale, u)
        change = phi @ (delta / scale)
        sensitivity.append(np.abs((moved - step) - change).max() / np.abs(change).max())
    error_a, euler_a = np.array(error), np.array(euler)
    assert error_a[10:].max() <= 1e-7  # from 50 ms on
    assert error_a.max() <= 1e-3
    assert euler_a.max() >= 100 * error_a.max()
    # Φ is the period's sensitivity: a nearby state's step moves by Φ δ, to within the
    # derivative of the Jacobian itself (left out; it scales with the rate of change)
    assert max(sensitivity[10:]) <= 1e-3
    assert max(sensitivity) <= 5e-2


@pytest.mark.parametrize("dt", [1e-4, 2e-3, 2e-2])
def test_the_period_is_the_exponential_of_its_block_to_round_off(dt: float) -> None:
    """(s_{k+1}, Φ) of a period are the blocks of expm([[J Δt, (f, 0) Δt], [0, 0]]) taken by
    mpmath at 30 digits, to 1e-13 of the exponential's size, adapting the stiffness of a lag
    plant: at Δt = 0.1 ms (the block's Frobenius norm 0.37: no squaring), 2 ms (7.5: one)
    and 20 ms (75: four)."""
    import mpmath

    plant = _plant(ACTUATORS["lag"])
    model = AdaptedModel(plant, adaptation(plant, ("stiffness",)))
    model = model.with_values(model.values * np.array([1.1, 0.9]))
    x, u = _point(plant)
    nx, p = x.shape[0], model.values.shape[0]
    scale = np.concatenate((np.ones(2), np.full(2, 300.0), np.full(plant.n_z, 1e5), [0.07] * p))
    s = np.concatenate((x, model.values)) / scale
    step, phi = Transition(nx, scale, dt).step(model, s, u)
    f, A, _, F = model.jacobians(x, u)
    m = nx + p
    block = np.zeros((m + 1, m + 1))
    block[:nx, :nx] = A * scale[None, :nx] / scale[:nx, None] * dt
    block[:nx, nx:m] = F * scale[None, nx:] / scale[:nx, None] * dt
    block[:nx, m] = f * dt / scale[:nx]
    with mpmath.workdps(30):
        exact = np.array(mpmath.expm(mpmath.matrix(block.tolist())).tolist(), dtype=float)
    size = np.abs(exact).max()
    np.testing.assert_allclose(phi, exact[:m, :m], rtol=0, atol=1e-13 * size)
    np.testing.assert_allclose(step - s, exact[:m, m], rtol=0, atol=1e-13 * size)


def test_a_period_from_a_state_whose_block_is_not_finite_is_a_solver_error() -> None:
    """q̇ of 1e200 rad/s: the block's norm overflows; the period says the estimate diverged
    instead of returning NaN."""
    plant = _plant(None)
    model = AdaptedModel(plant)
    scale = np.ones(4)
    s = np.array([0.1, 0.2, 1e200, 0.0])
    with pytest.raises(SolverError, match=r"not finite at q = \[0\.1, 0\.2\] rad.*diverged"):
        Transition(4, scale, 1e-3).step(model, s, np.zeros(2))
