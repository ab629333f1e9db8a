"""PressureLag: its closed forms (the lag's step response), limits, validation, a closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from actuator_helpers import Hold

from softmpc.errors import InvalidParameterError, NonFiniteError, ShapeError, SoftMPCTypeError
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import PAPER_ARM
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.references import constant
from softmpc.sim.loop import simulate


class PressureP:
    """Pressure = feedforward of the stiffness + a P term, in pressure units."""

    def __init__(self, gain: float) -> None:
        self.gain = gain

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        q_d = np.asarray(reference(t))  # type: ignore[operator]
        tau = PAPER_ARM.stiffness * q_d + 0.2 * (q_d - q) - 0.005 * dq
        return np.asarray(tau / self.gain)


@pytest.fixture(scope="module")
def dynamics() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


def test_step_response_is_the_first_order_lag(dynamics: CurvatureDynamics) -> None:
    lag = PressureLag(tau_up=[0.02, 0.04], tau_down=0.05)
    res = simulate(Plant(dynamics, lag), Hold([50e3, 80e3]), constant([0.0, 0.0]), 0.2)
    assert res.z is not None
    expected = np.array([50e3, 80e3]) * (1.0 - np.exp(-res.t[:, None] / np.array([0.02, 0.04])))
    np.testing.assert_allclose(res.z, expected, rtol=1e-6, atol=1e-6)


def test_a_delayed_command_arrives_whole_periods_later(dynamics: CurvatureDynamics) -> None:
    delay = 0.007
    lag = PressureLag(tau_up=0.02, tau_down=0.05, delay=delay)
    res = simulate(Plant(dynamics, lag), Hold([50e3, 80e3]), constant([0.0, 0.0]), 0.2)
    assert res.z is not None
    late = np.maximum(res.t - delay, 0.0)[:, None]
    expected = np.array([50e3, 80e3]) * (1.0 - np.exp(-late / 0.02))
    np.testing.assert_allclose(res.z, expected, rtol=1e-6, atol=1e-6)
    assert np.all(res.z[: round(delay / 1e-3) + 1] == 0.0)  # nothing before the delay


def test_a_delay_that_is_not_whole_periods_is_refused(dynamics: CurvatureDynamics) -> None:
    plant = Plant(dynamics, PressureLag(delay=0.0025))
    with pytest.raises(InvalidParameterError, match=r"delay must be a whole number of control"):
        simulate(plant, Hold([1e3, 1e3]), constant([0.0, 0.0]), 0.01)


def test_without_a_lag_the_pressure_is_the_clipped_command(dynamics: CurvatureDynamics) -> None:
    source = PressureLag(tau_up=0.0, tau_down=0.0, p_max=100e3)
    plant = Plant(dynamics, source)
    assert plant.n_z == 0
    res = simulate(plant, Hold([50e3, 300e3]), constant([0.0, 0.0]), 0.05)
    assert res.z is None
    np.testing.assert_allclose(res.tau, np.tile([0.05, 0.1], (res.t.size, 1)), rtol=1e-12)


def test_deflation_uses_its_own_time_constant(dynamics: CurvatureDynamics) -> None:
    lag = PressureLag(tau_up=0.02, tau_down=[0.05, 0.08]).for_segments(2)
    p0 = np.array([100e3, 60e3])
    z = np.array(p0)
    dz = lag.state_derivative(np.zeros(2), np.zeros(2), z, np.zeros(2))
    np.testing.assert_allclose(dz, -p0 / np.array([0.05, 0.08]), rtol=1e-15)
    dz_up = lag.state_derivative(np.zeros(2), np.zeros(2), z, np.array([150e3, 150e3]))
    np.testing.assert_allclose(dz_up, (150e3 - p0) / 0.02, rtol=1e-15)


def test_commands_are_clipped_to_the_valve_limits(dynamics: CurvatureDynamics) -> None:
    lag = PressureLag(p_min=-20e3, p_max=120e3, tau_up=0.01, tau_down=0.01)
    res = simulate(Plant(dynamics, lag), Hold([500e3, -90e3]), constant([0.0, 0.0]), 0.2)
    assert res.z is not None
    assert res.u is not None
    np.testing.assert_allclose(res.u[0], [500e3, -90e3], rtol=0.0)  # the command as given
    np.testing.assert_allclose(res.z[-1], [120e3, -20e3], rtol=1e-6)
    assert np.all(res.z[:, 0] <= 120e3 * (1.0 + 1e-12))
    assert np.all(res.z[:, 1] >= -20e3 * (1.0 + 1e-12))


def test_torque_is_gain_times_pressure_affine_in_q() -> None:
    lag = PressureLag(gain=[1e-6, 2e-6], gain_q=[1e-7, 0.0]).for_segments(2)
    q, z = np.array([0.5, -1.0]), np.array([30e3, 10e3])
    np.testing.assert_allclose(
        lag.torque(q, z, np.zeros(2)), [(1e-6 + 0.5e-7) * 30e3, 2e-6 * 10e3], rtol=1e-15
    )


def test_antagonistic_torque_is_the_pressure_difference() -> None:
    lag = PressureLag(gain=1e-6, gain_q=2e-7, p_max=[100e3, 150e3], antagonistic=True)
    sized = lag.for_segments(2)
    assert (sized.n_states, sized.n_inputs, sized.chambers) == (4, 4, 2)
    q = np.array([0.2, -0.3])
    z = np.array([40e3, 10e3, 15e3, 30e3])  # positive chambers, then negative chambers
    expected = (1e-6 + 2e-7 * q) * np.array([40e3 - 15e3, 10e3 - 30e3])
    np.testing.assert_allclose(sized.torque(q, z, np.zeros(4)), expected, rtol=1e-15)
    clipped = sized.command(np.array([1e6, 1e6, 1e6, 1e6]))
    np.testing.assert_allclose(clipped, [100e3, 150e3, 100e3, 150e3], rtol=0.0)


def test_antagonistic_plant_runs(dynamics: CurvatureDynamics) -> None:
    lag = PressureLag(antagonistic=True, tau_up=0.02, tau_down=0.02)
    res = simulate(Plant(dynamics, lag), Hold([0.0, 60e3, 60e3, 0.0]), constant([0, 0]), 0.1)
    assert res.z is not None
    assert res.z.shape == (101, 4)
    np.testing.assert_allclose(res.tau[-1], 1e-6 * (res.z[-1, :2] - res.z[-1, 2:]), rtol=1e-12)
    assert res.tau[-1, 0] < 0.0 < res.tau[-1, 1]


def test_closed_loop_records_commands_pressures_and_torques(dynamics: CurvatureDynamics) -> None:
    lag = PressureLag(gain=1e-6, p_max=150e3, tau_up=0.02, tau_down=0.04)
    target = [0.3, 0.2]
    res = simulate(Plant(dynamics, lag), PressureP(1e-6), constant(target), 2.0)
    assert res.u is not None
    assert res.z is not None
    assert res.u.shape == (2001, 2)
    assert res.z.shape == (2001, 2)
    assert res.tau.shape == (2001, 2)
    np.testing.assert_allclose(res.tau, 1e-6 * res.z, rtol=1e-12)
    assert np.all(res.z >= 0.0)
    assert np.all(res.z <= 150e3)
    np.testing.assert_allclose(res.q[-1], target, atol=0.03)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"tau_up": -0.01}, InvalidParameterError, r"tau_up must be >= 0 \[s\], got -0.01"),
        ({"tau_down": 0.0}, InvalidParameterError, r"all > 0 \[s\] \(a lag\) or all 0"),
        ({"tau_up": [0.02, -1.0]}, InvalidParameterError, r"tau_up must be >= 0 \[s\], got \[0.02"),
        ({"delay": -1e-3}, InvalidParameterError, r"delay must be >= 0 \[s\], got -0.001"),
        ({"p_min": 2e5}, InvalidParameterError, r"p_min must be < p_max \[Pa\], got p_min = 200"),
        ({"p_max": [1e5, 0.0]}, InvalidParameterError, r"p_min must be < p_max"),
        ({"gain": float("nan")}, NonFiniteError, r"gain must be finite, got nan"),
        ({"p_max": [1e5, float("inf")]}, NonFiniteError, r"p_max must be finite"),
        ({"gain": "1e-6 N.m/Pa"}, SoftMPCTypeError, r"gain must be a real number in SI units"),
        ({"gain": []}, ShapeError, r"gain must hold at least one values, got 0"),
        ({"antagonistic": 1}, SoftMPCTypeError, r"antagonistic must be a bool, got int 1"),
    ],
)
def test_invalid_parameters_are_refused(kwargs: dict[str, object], error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        PressureLag(**kwargs)  # type: ignore[arg-type]


def test_per_segment_lengths_must_match_the_arm(dynamics: CurvatureDynamics) -> None:
    with pytest.raises(ShapeError, match=r"tau_up must hold 2 \(one per segment\) values, got 3"):
        Plant(dynamics, PressureLag(tau_up=[0.02, 0.03, 0.04]))
    with pytest.raises(InvalidParameterError, match=r"n must be an integer >= 1 \(segments\)"):
        PressureLag().for_segments(0)
