"""InverseActuator: a torque controller through a pressure actuator's inverse static map."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc import PAPER_ARM, PID, CurvatureDynamics, InverseActuator, Plant, constant, simulate
from softmpc.errors import SoftMPCTypeError
from softmpc.model.actuators import IdealTorque, PressureLag, ValveChamber


class Fixed:
    """τ = tau at every call."""

    last_objective = None

    def __init__(self, tau: list[float]) -> None:
        self.tau = np.asarray(tau, dtype=float)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return self.tau.copy()

    def reset(self) -> None:
        pass


@pytest.fixture
def dyn() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


def test_the_command_gives_the_torque_at_steady_state(dyn: CurvatureDynamics) -> None:
    lag = PressureLag(gain=1e-6, gain_q=2e-7, p_max=150e3)
    wrapped = InverseActuator(Fixed([0.02, 0.01]), Plant(dyn, lag))
    q = np.array([0.3, -0.2])
    p = wrapped(0.0, q, np.zeros(2), constant([0.0, 0.0]))
    np.testing.assert_allclose((1e-6 + 2e-7 * q) * p, [0.02, 0.01], rtol=1e-12)


def test_the_command_is_clipped_to_the_chamber_limits(dyn: CurvatureDynamics) -> None:
    lag = PressureLag(gain=1e-6, p_min=0.0, p_max=150e3)
    wrapped = InverseActuator(Fixed([1.0, -0.05]), Plant(dyn, lag))
    p = wrapped(0.0, np.zeros(2), np.zeros(2), constant([0.0, 0.0]))
    np.testing.assert_array_equal(p, [150e3, 0.0])  # 1e6 Pa asked: p_max; a pull: p_min


def test_antagonistic_chambers_split_the_torque_by_sign(dyn: CurvatureDynamics) -> None:
    lag = PressureLag(gain=1e-6, p_max=150e3, antagonistic=True)
    plant = Plant(dyn, lag)
    p = InverseActuator(Fixed([0.02, -0.01]), plant)(0.0, np.zeros(2), np.zeros(2), None)  # type: ignore[arg-type]
    np.testing.assert_allclose(p, [20e3, 0.0, 0.0, 10e3], rtol=1e-12)
    torque = plant.actuator.torque(np.zeros(2), p, p)
    np.testing.assert_allclose(torque, [0.02, -0.01], rtol=1e-12)


def test_as_the_lag_vanishes_the_loop_tends_to_the_ideal_torque(dyn: CurvatureDynamics) -> None:
    """PID through the inverse map: the end state converges to the ideal input's as T -> 0
    (error roughly proportional to T: 0.04 rad at T = 0.1 ms, 2.4e-3 rad at 10 µs)."""
    reference = constant([0.2, 0.3])
    ideal = simulate(dyn, PID(), reference, 0.5)
    errors = []
    for lag_time in (1e-4, 1e-5):
        lag = PressureLag(gain=1e-6, p_min=-1e6, p_max=1e6, tau_up=lag_time, tau_down=lag_time)
        plant = Plant(dyn, lag)
        run = simulate(plant, InverseActuator(PID(), plant), reference, 0.5)
        errors.append(np.abs(run.q[-1] - ideal.q[-1]).max())
        assert run.z is not None
        assert np.all(np.abs(run.z) <= 1e6)
    assert errors[1] < 5e-3
    assert errors[1] < errors[0] / 5.0


def test_the_ideal_torque_passes_through(dyn: CurvatureDynamics) -> None:
    wrapped = InverseActuator(Fixed([0.02, 0.01]), Plant(dyn, IdealTorque()))
    np.testing.assert_array_equal(wrapped(0.0, np.zeros(2), np.zeros(2), None), [0.02, 0.01])  # type: ignore[arg-type]


def test_a_valve_has_no_static_map(dyn: CurvatureDynamics) -> None:
    with pytest.raises(
        SoftMPCTypeError,
        match=r"InverseActuator needs an actuator with a static map from command to torque "
        r"\(IdealTorque, PressureLag or Tendons\), got ValveChamber",
    ):
        InverseActuator(Fixed([0.0, 0.0]), Plant(dyn, ValveChamber()))


def test_the_torque_limits_are_the_pressure_box_through_the_gain(dyn: CurvatureDynamics) -> None:
    one_sided = InverseActuator(Fixed([0.0, 0.0]), Plant(dyn, PressureLag(gain=[1e-6, 2e-6])))
    low, high = one_sided.torque_limits()
    np.testing.assert_allclose(low, [0.0, 0.0], atol=0.0)
    np.testing.assert_allclose(high, [0.15, 0.3], rtol=1e-15)
    both = PressureLag(gain=1e-6, p_min=5e3, p_max=100e3, antagonistic=True)
    low, high = InverseActuator(Fixed([0.0, 0.0]), Plant(dyn, both)).torque_limits()
    np.testing.assert_allclose(low, [-0.095, -0.095], rtol=1e-12)
    np.testing.assert_allclose(high, [0.095, 0.095], rtol=1e-12)
    with pytest.raises(SoftMPCTypeError, match="ideal torque input has no torque limits"):
        InverseActuator(Fixed([0.0, 0.0]), Plant(dyn)).torque_limits()
