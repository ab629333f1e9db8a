"""ValveChamber: ISO 6358 flow into a polytropic chamber, against closed forms and invariants."""

from __future__ import annotations

import numpy as np
import pytest
from actuator_helpers import Hold
from scipy.integrate import solve_ivp

from softmpc.errors import ControllerError, InvalidParameterError, NonFiniteError
from softmpc.model.actuators import ValveChamber
from softmpc.model.actuators.valve_chamber import GAS_CONSTANT, ISO_DENSITY
from softmpc.model.arm import PAPER_ARM
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.references import constant
from softmpc.sim.integrators.dp5 import dormand_prince5_step
from softmpc.sim.loop import simulate

ATM = 101325.0


@pytest.fixture(scope="module")
def dynamics() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


def test_choked_filling_of_a_fixed_volume_rises_linearly(dynamics: CurvatureDynamics) -> None:
    valve = ValveChamber(conductance=1e-9, critical_ratio=0.4, supply_pressure=250e3, volume=1e-4)
    res = simulate(Plant(dynamics, valve), Hold([1.0, 1.0]), constant([0.0, 0.0]), 0.2)
    assert res.z is not None
    supply = 250e3 + ATM
    rate = GAS_CONSTANT * 293.15 * 1e-9 * ISO_DENSITY * supply / 1e-4  # [Pa/s]
    choked = res.z[:, 0] + ATM <= 0.4 * supply
    assert choked.sum() > 100  # about 0.11 s of choked flow
    np.testing.assert_allclose(res.z[choked], rate * res.t[choked, None] * [1, 1], rtol=1e-2)
    np.testing.assert_allclose(res.z[choked], rate * res.t[choked, None] * [1, 1], rtol=1e-9)
    assert np.all(np.diff(res.z[~choked, 0]) < rate * 1e-3)  # slower once subsonic


def test_pressure_stays_between_atmosphere_and_supply(dynamics: CurvatureDynamics) -> None:
    plant = Plant(dynamics, ValveChamber(supply_pressure=200e3))
    filled = simulate(plant, Hold([1.0, 0.5]), constant([0.0, 0.0]), 0.3)
    assert filled.z is not None
    # At the supply the flow's φ has a square-root point; the integrator's error there is
    # below 0.1 Pa (the flow reverses above the supply, so it cannot build up).
    assert np.all(filled.z <= 200e3 + 0.1)
    np.testing.assert_allclose(filled.z[-1], [200e3, 200e3], rtol=1e-6)
    vented = simulate(
        plant, Hold([-1.0, -0.3]), constant([0.0, 0.0]), 0.3, q0=filled.q[-1], dq0=filled.dq[-1]
    )
    assert vented.z is not None
    assert np.all(vented.z >= -0.1)  # vented to the atmosphere, never below it


def test_closed_valve_follows_the_polytrope_and_never_reaches_vacuum(
    dynamics: CurvatureDynamics,
) -> None:
    # A closed chamber whose volume grows 4-fold as the arm bends: p V^n stays constant.
    valve = ValveChamber(volume=8e-6, volume_slope=1.2e-6, polytropic_index=1.4)
    res = simulate(Plant(dynamics, valve), Hold([0.0, 0.0]), constant([0, 0]), 0.5, q0=[-6.0, 6.0])
    assert res.z is not None
    volume = 8e-6 + 1.2e-6 * res.q
    invariant = (res.z + ATM) * volume**1.4
    np.testing.assert_allclose(invariant, invariant[0] * np.ones_like(invariant), rtol=1e-6)
    assert np.all(res.z + ATM > 0.0)


def test_mass_is_conserved_to_round_off_in_a_fixed_volume() -> None:
    valve = ValveChamber(volume=[8e-6, 5e-6], conductance=[1e-9, 2e-9]).for_segments(2)
    q = np.zeros(2)

    def command(t: float) -> np.ndarray:
        return np.array([1.0, 0.7]) if t < 0.05 else np.array([-0.4, -1.0])

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        z, u = x[:2], command(t)
        return np.concatenate((valve.state_derivative(q, q, z, u), valve.mass_flow(z, u)))

    x = np.concatenate((np.zeros(2), valve.chamber_mass(q, np.zeros(2))))
    # Mass and pressure are linear in each other at a fixed volume, an invariant every step
    # of a Runge-Kutta method keeps whatever its size: 2000 steps of 50 µs over 0.1 s.
    h = 5e-5
    for k in range(2000):
        x = dormand_prince5_step(rhs, k * h, x, h)
    assert x[0] > 1e3  # filled, then partly vented (the second chamber vented fully)
    np.testing.assert_allclose(valve.chamber_mass(q, x[:2]), x[2:], rtol=1e-13)


def test_mass_is_conserved_in_a_moving_isothermal_chamber() -> None:
    valve = ValveChamber(volume=8e-6, volume_slope=1e-6).for_segments(1)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        q, dq = np.array([0.8 * np.sin(30 * t)]), np.array([24 * np.cos(30 * t)])
        u = np.array([np.sin(50 * t)])
        return np.concatenate((valve.state_derivative(q, dq, x[:1], u), valve.mass_flow(x[:1], u)))

    x0 = np.concatenate((np.zeros(1), valve.chamber_mass(np.zeros(1), np.zeros(1))))
    sol = solve_ivp(rhs, (0.0, 0.5), x0, method="DOP853", rtol=1e-12, atol=1e-14, max_step=1e-3)
    q_end = np.array([0.8 * np.sin(30 * 0.5)])
    np.testing.assert_allclose(valve.chamber_mass(q_end, sol.y[:1, -1]), sol.y[1:, -1], rtol=1e-9)


def test_torque_is_gain_times_gauge_pressure() -> None:
    valve = ValveChamber(gain=[1e-6, 2e-6]).for_segments(2)
    z = np.array([30e3, 10e3])
    np.testing.assert_allclose(valve.torque(np.zeros(2), z, np.zeros(2)), [0.03, 0.02], rtol=1e-15)


def test_a_command_outside_the_valve_range_is_refused(dynamics: CurvatureDynamics) -> None:
    with pytest.raises(ControllerError, match=r"u\[1\] must be in \[-1, 1\], got -1.5 at step 0"):
        simulate(Plant(dynamics, ValveChamber()), Hold([0.5, -1.5]), constant([0, 0]), 0.01)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"supply_pressure": -50e3}, InvalidParameterError, r"supply_pressure must be > 0"),
        ({"volume": 0.0}, InvalidParameterError, r"volume must be > 0 \[m³\], got 0.0"),
        (
            {"volume": 8e-6, "volume_slope": 2e-6},
            InvalidParameterError,
            r"volume \+ volume_slope · q must stay > 0 \[m³\] for \|q\| <= 2π rad",
        ),
        ({"critical_ratio": 1.0}, InvalidParameterError, r"critical_ratio must be < 1"),
        ({"critical_ratio": -0.1}, InvalidParameterError, r"critical_ratio must be >= 0"),
        ({"polytropic_index": 1.6}, InvalidParameterError, r"polytropic_index must be <= 1.4"),
        ({"polytropic_index": 0.9}, InvalidParameterError, r"polytropic_index must be >= 1"),
        ({"conductance": 0.0}, InvalidParameterError, r"conductance must be > 0"),
        ({"temperature": -1.0}, InvalidParameterError, r"temperature must be > 0 \[K\]"),
        ({"atmosphere": 0.0}, InvalidParameterError, r"atmosphere must be > 0 \[Pa\]"),
        ({"gain": float("nan")}, NonFiniteError, r"gain must be finite, got nan"),
    ],
)
def test_invalid_parameters_are_refused(kwargs: dict[str, object], error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        ValveChamber(**kwargs)  # type: ignore[arg-type]
