"""PressurePID: the paper's PID in pressure units, anti-windup on the pressure box."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc import PAPER_ARM, PID, CurvatureDynamics, InverseActuator, Plant, PressureLag, simulate
from softmpc.controllers import PressurePID
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators import ValveChamber
from softmpc.references import constant, paper_ramp, ramp


@pytest.fixture(scope="module")
def dyn() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


def test_the_default_gains_are_table_ii_over_the_gain(dyn: CurvatureDynamics) -> None:
    pid = PressurePID(Plant(dyn, PressureLag(gain=[1e-6, 2e-6]))).pid
    np.testing.assert_allclose(pid.kp, [4e6, 2e6], rtol=1e-15)
    np.testing.assert_allclose(pid.ki, [1e6, 0.5e6], rtol=1e-15)
    np.testing.assert_allclose(pid.kd, [0.0, 0.0], atol=0.0)


def test_an_ideal_pressure_source_gives_the_torque_pid(dyn: CurvatureDynamics) -> None:
    """With no lag and a box it never reaches, p = τ_PID / g exactly: the same closed loop."""
    source = PressureLag(gain=1e-6, p_min=-1e7, p_max=1e7, tau_up=0.0, tau_down=0.0)
    plant = Plant(dyn, source)
    pressure = simulate(plant, PressurePID(plant), paper_ramp, 1.0)
    torque = simulate(dyn, PID(), paper_ramp, 1.0)
    # the two plants run on different integrator paths: equal to round-off (τ reaches 0.4 N·m)
    np.testing.assert_allclose(pressure.tau, torque.tau, rtol=0.0, atol=1e-10)
    np.testing.assert_allclose(pressure.q, torque.q, rtol=0.0, atol=1e-10)


def test_the_integral_does_not_wind_up_on_the_box(dyn: CurvatureDynamics) -> None:
    """A target out of reach for 1 s, then a reachable one: the anti-windup integral holds,
    so the tip segment settles (to about 1 mrad) while the torque PID through the inverse map
    still unwinds its integral 2 s later. (The base segment swings on the lower limit, 0 Pa,
    in both loops: the paper's gains are slow for a lagging one-sided chamber.)"""
    lag = PressureLag(gain=1e-6, p_max=30e3, tau_up=0.02, tau_down=0.02)
    plant = Plant(dyn, lag)
    reference = ramp((0.8, 0.8), (0.1, 0.1), 1.0, 1.01)
    guarded = simulate(plant, PressurePID(plant), reference, 3.0)
    unguarded = simulate(plant, InverseActuator(PID(), plant), reference, 3.0)
    after = guarded.t > 1.5
    error_guarded = np.abs(guarded.q - guarded.q_ref)[after, 1].mean()
    error_unguarded = np.abs(unguarded.q - unguarded.q_ref)[after, 1].mean()
    assert error_guarded < 0.005
    assert error_unguarded > 5.0 * error_guarded
    assert guarded.u is not None
    assert guarded.u.max() <= 30e3


def test_antagonistic_chambers_share_the_net_pressure_by_sign(dyn: CurvatureDynamics) -> None:
    lag = PressureLag(antagonistic=True, p_min=5e3, p_max=100e3)
    controller = PressurePID(Plant(dyn, lag), ki=0.0)
    u = controller(0.0, np.array([0.0, 0.0]), np.zeros(2), constant([0.01, -0.02]))
    np.testing.assert_allclose(u, [5e3 + 4e4, 5e3, 5e3, 5e3 + 8e4], rtol=1e-12)


def test_bad_plants_are_refused(dyn: CurvatureDynamics) -> None:
    with pytest.raises(SoftMPCTypeError, match="PressurePID needs a plant with PressureLag"):
        PressurePID(Plant(dyn, ValveChamber()))
    with pytest.raises(InvalidParameterError, match=r"scales Table II's gains by 1/gain"):
        PressurePID(Plant(dyn, PressureLag(gain=[1e-6, 0.0])))
    explicit = PressurePID(Plant(dyn, PressureLag(gain=[1e-6, 0.0])), kp=1e6, ki=0.0, kd=0.0)
    np.testing.assert_allclose(explicit.pid.kp, [1e6], rtol=0.0)
