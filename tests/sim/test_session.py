"""PlantSession: one plant's sampled-data step (the command check, the delay line, a robot's
effort limits, the integrator's advance), and simulate as a loop over it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import softmpc
from softmpc.controllers import PID
from softmpc.errors import ControllerError, InvalidParameterError, ShapeError
from softmpc.model.actuators import PressureLag, ValveChamber
from softmpc.model.arm import PAPER_ARM
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.realtime.fixed_step import FixedStep
from softmpc.references import paper_ramp
from softmpc.sim.session import PlantSession
from softmpc.studies.hybrid import panda_finger

DT = 1e-3


def lag_plant(delay: float) -> Plant:
    """The paper's arm with a pressure chamber per segment, its commands delayed."""
    return Plant(CurvatureDynamics(PAPER_ARM), PressureLag(delay=delay))


def commands(k: int) -> np.ndarray:
    """A pressure command [Pa] that changes every period (period k)."""
    return np.array([40e3 + 5e3 * k, 60e3 - 3e3 * k])


def rest(plant: Plant) -> np.ndarray:
    return plant.initial_state(np.zeros(plant.n), np.zeros(plant.n))


def test_the_delay_line_applies_each_command_whole_periods_later() -> None:
    """A 3-period delay: period k holds the command issued in period k - 3 (zero commands
    before), and the states are those of the undelayed plant fed the shifted commands."""
    delayed = PlantSession(lag_plant(3 * DT), "exprb43", DT)
    shifted_run = PlantSession(lag_plant(0.0), "exprb43", DT)
    unshifted_run = PlantSession(lag_plant(0.0), "exprb43", DT)
    for session in (delayed, shifted_run, unshifted_run):
        session.reset(rest(session.plant))
    for k in range(8):
        x = delayed.step(commands(k), k * DT)
        shifted = commands(k - 3) if k >= 3 else np.zeros(2)
        np.testing.assert_array_equal(delayed.applied, shifted)
        np.testing.assert_allclose(x, shifted_run.step(shifted, k * DT), rtol=1e-13, atol=1e-12)
        unshifted_run.step(commands(k), k * DT)
    assert delayed.periods == 8
    # the delay matters: the chambers of the prompt plant are well ahead (by kPa)
    assert np.abs(unshifted_run.x[4:] - delayed.x[4:]).min() > 1e3


def test_reset_starts_a_fresh_run_with_zero_commands_in_the_line() -> None:
    """After reset the delay line holds zeros again and the run repeats exactly (a fresh
    integrator: nothing adapted in the first run carries over)."""
    session = PlantSession(lag_plant(2 * DT), "exprb43", DT)
    x0 = lag_plant(0.0).initial_state(np.array([0.2, -0.1]), np.zeros(2))
    first = []
    session.reset(x0)
    for k in range(6):
        first.append(session.step(commands(k), k * DT).copy())
    made = session.integrator
    session.reset(x0)
    assert session.periods == 0
    assert session.integrator is not made
    np.testing.assert_array_equal(session.applied, np.zeros(2))
    for k in range(6):
        np.testing.assert_array_equal(session.step(commands(k), k * DT), first[k])
        if k < 2:
            np.testing.assert_array_equal(session.applied, np.zeros(2))


def test_a_bad_command_names_the_step_and_time_and_leaves_the_state() -> None:
    valve = Plant(CurvatureDynamics(PAPER_ARM), ValveChamber())
    session = PlantSession(valve, None, DT)
    session.reset(rest(valve))
    session.step(np.array([0.5, -0.5]), 0.0)
    x = session.step(np.array([0.5, -0.5]), DT).copy()
    with pytest.raises(
        ControllerError,
        match=r"controller: valve command u\[1\] must be in \[-1, 1\], got -1.5 at step 2 "
        r"\(t = 0.002 s\)",
    ):
        session.step(np.array([0.5, -1.5]), 2 * DT)
    np.testing.assert_array_equal(session.x, x)
    assert session.periods == 2


def test_a_robot_s_rigid_torques_are_clipped_at_their_effort_limits() -> None:
    """Torques beyond the Panda's effort limits are applied clipped (on every path), the
    soft arm's commands as they are."""
    robot = panda_finger()
    plant = Plant(robot)
    limit = robot.effort_limits()
    session = PlantSession(plant, None, DT)
    clipped = PlantSession(plant, None, DT)
    x0 = plant.initial_state(np.zeros(plant.n), np.zeros(plant.n))
    session.reset(x0)
    clipped.reset(x0)
    u = np.concatenate((2.0 * limit * (-1.0) ** np.arange(limit.size), [0.01, -0.02]))
    x = session.step(u, 0.0)
    expected = np.concatenate((np.clip(u[: limit.size], -limit, limit), u[limit.size :]))
    np.testing.assert_array_equal(session.applied, expected)
    assert np.abs(session.applied[: limit.size]).max() == limit.max()
    np.testing.assert_allclose(x, clipped.step(expected, 0.0), rtol=0.0, atol=1e-14)


def test_as_given_holds_the_command_without_delay_line() -> None:
    """The simulated device's session: the command acts in the period it is given."""
    session = PlantSession(lag_plant(3 * DT), "exprb43", DT, as_given=True)
    prompt = PlantSession(lag_plant(0.0), "exprb43", DT)
    session.reset(rest(session.plant))
    prompt.reset(rest(prompt.plant))
    for k in range(4):
        x = session.step(commands(k), k * DT)
        np.testing.assert_array_equal(session.applied, commands(k))
        np.testing.assert_allclose(x, prompt.step(commands(k), k * DT), rtol=1e-13, atol=1e-12)


def test_a_built_period_integrator_is_kept_and_switched() -> None:
    plant = Plant(CurvatureDynamics(PAPER_ARM))
    fixed = FixedStep(plant, DT, 4)
    session = PlantSession(plant, fixed, DT)
    assert session.name == "FixedStep"
    session.reset(rest(plant))
    u = np.array([0.01, -0.01])
    x = session.step(u, 0.0)
    np.testing.assert_array_equal(x, fixed.advance(rest(plant), u, 0.0))
    session.reset(rest(plant))
    assert session.integrator is fixed
    stiffer = Plant(CurvatureDynamics(PAPER_ARM.scaled(stiffness=2.0)))
    other = FixedStep(stiffer, DT, 4)
    session.switch(other)
    assert session.plant is stiffer
    np.testing.assert_array_equal(session.step(u, 0.0), other.advance(rest(plant), u, 0.0))
    with pytest.raises(InvalidParameterError, match="physics_dt must be None with a built"):
        PlantSession(plant, fixed, DT, physics_dt=1e-4)


def test_bad_arguments_are_refused() -> None:
    plant = Plant(CurvatureDynamics(PAPER_ARM))
    with pytest.raises(InvalidParameterError, match=r"integrator must be one of .* got 'rk4'"):
        PlantSession(plant, "rk4", DT)
    with pytest.raises(InvalidParameterError, match=r"integrator must be one of .* got 5"):
        PlantSession(plant, 5, DT)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="control_dt must be > 0"):
        PlantSession(plant, None, 0.0)
    session = PlantSession(plant, "dp5", DT, physics_dt=3e-4)
    with pytest.raises(InvalidParameterError, match="physics_dt must divide control_dt"):
        session.reset(rest(plant))
    session = PlantSession(plant, None, DT)
    with pytest.raises(InvalidParameterError, match=r"not been reset: call reset\(x0\)"):
        session.step(np.zeros(2), 0.0)
    with pytest.raises(ShapeError, match=r"x0 must have shape \(4,\), got \(3,\)"):
        session.reset(np.zeros(3))
    odd = PlantSession(lag_plant(1.5 * DT), None, DT)
    with pytest.raises(InvalidParameterError, match=r"delay must be a whole number .* 1\.5"):
        odd.reset(rest(odd.plant))


def test_simulate_is_a_loop_over_the_session() -> None:
    """simulate's states and torques are the session's, stepped by hand with the same
    controller (PID on the paper's ramp, 30 periods)."""
    plant = Plant(CurvatureDynamics(PAPER_ARM))
    result = softmpc.simulate(plant, PID(dt=DT), paper_ramp, t_final=30 * DT, control_dt=DT)
    session = PlantSession(plant, None, DT)
    x = session.reset(rest(plant))
    controller = PID(dt=DT)
    controller.reset()
    for k in range(30):
        np.testing.assert_array_equal(result.q[k], x[:2])
        u = controller(k * DT, x[:2].copy(), x[2:].copy(), paper_ramp)
        x = session.step(u, k * DT)
        np.testing.assert_array_equal(result.tau[k], session.applied)
    np.testing.assert_array_equal(result.q[-1], x[:2])
    assert result.integrator == session.name == "exprb43"


def test_the_delay_in_simulate_is_the_session_s() -> None:
    """simulate on a delayed plant records the issued command u and the torque of the one
    applied: a command issued at period k acts from period k + 2 (chambers without a lag,
    so the torque is the applied command's, g u)."""
    prompt = PressureLag(tau_up=0.0, tau_down=0.0)
    plant = Plant(CurvatureDynamics(PAPER_ARM), dataclasses.replace(prompt, delay=2 * DT))

    class Steps:
        def reset(self) -> None:
            pass

        def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object):
            return commands(round(t / DT))

    result = softmpc.simulate(plant, Steps(), paper_ramp, t_final=6 * DT, control_dt=DT)
    assert result.u is not None
    np.testing.assert_array_equal(result.u[:6], np.array([commands(k) for k in range(6)]))
    for k in range(6):
        applied = commands(k - 2) if k >= 2 else np.zeros(2)
        np.testing.assert_allclose(result.tau[k], 1e-6 * applied, rtol=1e-15, atol=0.0)
