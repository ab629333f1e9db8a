"""PressureLoop and equivalent_lag: a pressure loop around a valve, and the lag it approximates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from actuator_helpers import Hold

from softmpc import PAPER_ARM, CurvatureDynamics, Plant, PressureLag, ValveChamber, constant
from softmpc import simulate as run
from softmpc.controllers.pressure_loop import PressureLoop, equivalent_lag
from softmpc.errors import InvalidParameterError, SoftMPCTypeError


class Steps:
    """Pressure commands [Pa]: ``before`` until ``t_step`` [s], then ``after``."""

    def __init__(self, before: float, after: float, t_step: float) -> None:
        self.before, self.after, self.t_step = before, after, t_step

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.full(2, self.before if t < self.t_step else self.after)


@pytest.fixture(scope="module")
def dyn() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


def _valve_plant(dyn: CurvatureDynamics, **valve: float) -> Plant:
    return Plant(dyn, ValveChamber(gain=1e-6, volume_slope=0.0, **valve))  # fixed volume


def test_the_loop_holds_a_set_point(dyn: CurvatureDynamics) -> None:
    """A fixed volume filled to 60 kPa: within 1 Pa after 0.2 s, every opening in [-1, 1]."""
    plant = _valve_plant(dyn)
    res = run(plant, PressureLoop(Hold([60e3, 60e3]), plant), constant([0.0, 0.0]), 0.3)
    assert res.z is not None
    assert res.u is not None
    np.testing.assert_allclose(res.z[res.t >= 0.2], 60e3, atol=1.0)
    assert np.all(np.abs(res.u) <= 1.0)
    assert res.u[0].min() == 1.0  # 60 kPa away: the valve opens fully first


def test_the_opening_is_clipped_and_so_is_the_set_point(dyn: CurvatureDynamics) -> None:
    plant = _valve_plant(dyn)
    loop = PressureLoop(Hold([1e9, -1e9]), plant, gain=50.0, p_max=150e3)
    u = loop(0.0, np.zeros(2), np.zeros(2), constant([0.0, 0.0]), z=np.array([10e3, 10e3]))
    np.testing.assert_array_equal(u, [1.0, -1.0])
    np.testing.assert_array_equal(loop.last_pressure_command, [150e3, 0.0])
    small = loop.opening(np.array([10e3 + 100.0, 10e3]), np.array([10e3, 10e3]))
    np.testing.assert_allclose(small, [50.0 * 100.0 / 100e3, 0.0], rtol=1e-12)


def _flow_per_opening(upstream: float, downstream: float, conductance: float) -> float:
    """ISO 6358 by hand [kg/s]: C ρ₀ p_up φ(p_down / p_up), b = 0.4, T = T₀."""
    ratio, b = downstream / upstream, 0.4
    phi = 1.0 if ratio <= b else math.sqrt(1.0 - ((ratio - b) / (1.0 - b)) ** 2)
    return conductance * 1.185 * upstream * phi


def test_the_equivalent_lag_is_the_linearised_loop() -> None:
    """T = V p_s / (n R T k W(p_m)) at p_m = p_max / 2, W by hand from ISO 6358."""
    valve = ValveChamber(gain=2e-6, conductance=1e-9, supply_pressure=250e3, volume=8e-6)
    lag = equivalent_lag(valve, gain=4.0, pressure_scale=50e3, p_max=150e3)
    atmosphere, middle = 101325.0, 75e3 + 101325.0
    rate = 287.0 * 293.15 / 8e-6  # n R T / V [Pa/kg]
    fill = _flow_per_opening(250e3 + atmosphere, middle, 1e-9)
    vent = _flow_per_opening(middle, atmosphere, 1e-9)
    assert isinstance(lag, PressureLag)
    np.testing.assert_allclose(lag.tau_up, 50e3 / (4.0 * rate * fill), rtol=1e-12)
    np.testing.assert_allclose(lag.tau_down, 50e3 / (4.0 * rate * vent), rtol=1e-12)
    gain, _, p_min, p_max = lag.static_map_parameters()
    np.testing.assert_array_equal([gain, p_min, p_max], [2e-6, 0.0, 150e3])
    assert equivalent_lag(valve).p_max == 250e3  # the supply's without a chosen max
    assert equivalent_lag(valve, p_max=1e6).p_max == 250e3


@pytest.mark.parametrize(("before", "after", "which"), [(65e3, 85e3, 0), (85e3, 65e3, 1)])
def test_a_small_step_follows_the_equivalent_lag(
    dyn: CurvatureDynamics, before: float, after: float, which: int
) -> None:
    """A 20 kPa step about the middle (the valve not saturated): the time to 63 % is the
    equivalent lag's T_up (filling) or T_down (venting) within 20 % (measured 0.89 and
    0.93 of it: the 1 ms loop samples a 5-10 ms lag)."""
    plant = _valve_plant(dyn)
    loop = PressureLoop(Steps(before, after, 0.2), plant, p_max=150e3)
    res = run(plant, loop, constant([0.0, 0.0]), 0.4, integrator="dp5")
    assert res.z is not None
    lag = equivalent_lag(plant.actuator, p_max=150e3)  # type: ignore[arg-type]
    expected = float(lag.time_constants()[which][0])
    after_step = res.t >= 0.2
    t, p = res.t[after_step] - 0.2, res.z[after_step, 0]
    progress = (p - p[0]) / (after - p[0])
    t63 = float(np.interp(1.0 - math.exp(-1.0), progress, t))
    assert 0.8 * expected <= t63 <= 1.2 * expected, (t63, expected)


class Observer:
    """Pressure commands [Pa] that record the pressures z they are given."""

    uses_actuator_state = True

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def reset(self) -> None:
        self.seen.clear()

    def __call__(
        self, t: float, q: np.ndarray, dq: np.ndarray, reference: object, z: np.ndarray
    ) -> np.ndarray:
        self.seen.append(z.copy())
        return np.full(2, 30e3)


def test_the_measured_pressures_reach_an_inner_controller_that_wants_them(
    dyn: CurvatureDynamics,
) -> None:
    plant = _valve_plant(dyn)
    inner = Observer()
    res = run(plant, PressureLoop(inner, plant), constant([0.0, 0.0]), 0.01)
    assert res.z is not None
    np.testing.assert_array_equal(np.array(inner.seen), res.z[:-1])


def test_bad_loops_are_refused(dyn: CurvatureDynamics) -> None:
    with pytest.raises(SoftMPCTypeError, match="actuator is a ValveChamber, got PressureLag"):
        PressureLoop(Hold([0.0, 0.0]), Plant(dyn, PressureLag()))
    plant = _valve_plant(dyn)
    with pytest.raises(InvalidParameterError, match=r"gain must be > 0, got -1\.0"):
        PressureLoop(Hold([0.0, 0.0]), plant, gain=-1.0)
    with pytest.raises(InvalidParameterError, match=r"p_max must be > 0 \[Pa\], got \[0.0\]"):
        PressureLoop(Hold([0.0, 0.0]), plant, p_max=[0.0])
    with pytest.raises(InvalidParameterError, match="measured chamber pressures z"):
        PressureLoop(Hold([0.0, 0.0]), plant)(0.0, np.zeros(2), np.zeros(2), constant([0, 0]))
