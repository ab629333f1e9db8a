"""The delay-compensating predictor, the command timeline, and the log as fit data.

The closed loops here run against a lockstep device: an in-memory plant advanced one
period per read with the command written ``delay`` periods before, so the loop's physics
does not depend on the machine's load (the runner still keeps its wall-clock periods).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.controllers import plant_controller
from softmpc.errors import SimulationDiverged
from softmpc.ident.data import load_records
from softmpc.ident.excite import excitation
from softmpc.model.plant import Plant
from softmpc.realtime import KalmanEstimator, Measurement, RunLog, control
from softmpc.realtime.predictor import DelayPredictor
from softmpc.realtime.timeline import MAX_DELAY, CommandTimeline
from softmpc.sim.integrators import integrator_class

ARM = softmpc.PAPER_ARM
RATE = 1000.0
DT = 1.0 / RATE

pytestmark = pytest.mark.filterwarnings(
    "ignore:.*overruns in .* periods:softmpc.errors.SoftMPCWarning"
)


@pytest.fixture
def plant() -> Plant:
    return Plant(softmpc.CurvatureDynamics(ARM))


class LockstepDevice:
    """The plant advanced one period per read; a command acts ``delay`` periods after the
    period it was written in (0: over the next interval, as in ``simulate``)."""

    def __init__(
        self, plant: Plant, delay: int, q0: np.ndarray, echo: bool = False,
        noise: float = 0.0, measure_dq: bool = True, seed: int = 0, dt: float = DT,
    ) -> None:  # fmt: skip
        self.plant, self.delay, self.echo, self.noise = plant, delay, echo, noise
        self.dt = dt
        self.measure_dq = measure_dq
        self.rng = np.random.default_rng(seed)
        self.states: list[np.ndarray] = []
        self.held_log: list[np.ndarray] = []
        """The command held over each interval [t_{k-1}, t_k], k = 1, 2, ..."""
        self.x = plant.initial_state(q0, np.zeros(plant.n))
        self.stepper = integrator_class("exprb43")(plant, dt, None, self.x)
        self.queue: list[tuple[int, np.ndarray]] = [(0, np.zeros(plant.n_u))] * delay
        self.held, self.held_sequence = np.zeros(plant.n_u), 0
        self.k = 0
        self.written = 0
        self.broken = False

    def read(self) -> Measurement | None:
        if self.broken:
            return None
        if self.k > 0:  # the interval [t_{k-1}, t_k] with the command due for it
            if len(self.queue) > self.delay:
                self.held_sequence, self.held = self.queue.pop(0)
            self.held_log.append(self.held.copy())
            try:
                self.x = self.stepper.advance(self.x, self.held, (self.k - 1) * self.dt, None)
            except SimulationDiverged:
                self.broken = True
                return None
        n = self.plant.n
        self.states.append(self.x.copy())
        m = Measurement(
            timestamp=self.k * self.dt, q=self.x[:n] + self.rng.normal(0.0, self.noise, n),
            dq=self.x[n : 2 * n].copy() if self.measure_dq else None,
            z=self.x[2 * n :].copy() if self.plant.n_z else None,
            sequence=self.k + 1,
            applied=self.held.copy() if self.echo else None,
            applied_sequence=self.held_sequence if self.echo else None,
        )  # fmt: skip
        self.k += 1
        return m

    def write(self, command: np.ndarray) -> int:
        self.written += 1
        self.queue.append((self.written, np.array(command, float)))
        return self.written

    def close(self) -> None:
        """Nothing to close."""


class _EndState:
    """``on_period``: the device's state after each period (the last: the run's end)."""

    def __init__(self, device: LockstepDevice) -> None:
        self.device = device
        self.x = device.x

    def __call__(self, k: int) -> None:
        self.x = self.device.x.copy()


def _tip_error(q: np.ndarray, q_ref: np.ndarray) -> float:
    return float(np.linalg.norm(softmpc.tip_position(q, ARM) - softmpc.tip_position(q_ref, ARM)))


def test_the_predictor_restores_the_simulated_loop_under_one_period_of_delay(
    plant: Plant,
) -> None:
    """The paper's MPC from the straight pose at 1 kHz: with one period of delay it
    diverges; with the predictor (delay taken as one period, no echo) it ends the ramp's
    first second as the simulation does (tip error within 2x; the same to 1 %, measured)."""
    t_final = 1.0
    q0 = np.zeros(2)
    sim = softmpc.simulate(plant, plant_controller("mpc", plant, dt=DT), softmpc.paper_ramp,
                           t_final, control_dt=DT)  # fmt: skip
    delayed = LockstepDevice(plant, delay=1, q0=q0)
    result = control(delayed, plant_controller("mpc", plant, dt=DT), softmpc.paper_ramp, n=2,
                     n_u=2, t_final=t_final, rate=RATE, watchdog_periods=5)  # fmt: skip
    assert delayed.broken  # the plant diverged under the delayed MPC ...
    assert result.stopped_by is not None
    assert "watchdog" in result.stopped_by
    device = LockstepDevice(plant, delay=1, q0=q0)
    result = control(device, plant_controller("mpc", plant, dt=DT), softmpc.paper_ramp, n=2,
                     n_u=2, t_final=t_final, rate=RATE, delay_periods=1,
                     predictor=DelayPredictor(plant, DT))  # fmt: skip
    assert result.stopped_by is None  # ... and holds with the predictor
    # the device measures q̇: no estimator ran, and the summary has no estimator time
    assert result.statistics.estimator_time.shape == (0,)
    assert not any(name.startswith("estimator") for name in result.statistics.summary())
    final = device.x[:2]  # at t_final - Δt: the last command is never applied
    assert _tip_error(final, sim.q_ref[-2]) <= 2 * _tip_error(sim.q[-2], sim.q_ref[-2])
    np.testing.assert_allclose(final, sim.q[-2], atol=1e-6)


def test_with_the_echo_the_predictor_measures_the_delay(plant: Plant) -> None:
    """A two-period delay the runner is not told about: the device's echo gives it."""
    device = LockstepDevice(plant, delay=2, q0=np.zeros(2), echo=True)
    end = _EndState(device)  # after the run the runner reads on, for the safe command's echo
    result = control(device, plant_controller("mpc", plant, dt=DT), softmpc.paper_ramp, n=2,
                     n_u=2, t_final=0.5, rate=RATE, delay_periods=0,
                     predictor=DelayPredictor(plant, DT), on_period=end)  # fmt: skip
    assert result.stopped_by is None
    assert result.safe_confirmed
    sim = softmpc.simulate(plant, plant_controller("mpc", plant, dt=DT), softmpc.paper_ramp,
                           0.5, control_dt=DT)  # fmt: skip
    assert _tip_error(end.x[:2], sim.q_ref[-2]) <= 2 * _tip_error(sim.q[-2], sim.q_ref[-2])
    delay = result.statistics.delay
    assert np.median(delay[10:]) == 2  # the two periods, counted from the echo


def test_prediction_is_the_simulation_over_the_pending_commands(plant: Plant) -> None:
    x0 = plant.initial_state(np.array([0.2, -0.1]), np.array([0.5, 1.0]))
    commands = [np.array([0.01, -0.02]), np.array([0.03, 0.0]), np.array([-0.01, 0.01])]
    stepper = integrator_class("exprb43")(plant, DT, None, x0)
    x = x0
    for u in commands:
        x = stepper.advance(x, u, 0.0, None)
    # one exprb43 step a period, no error control: 1e-7 rad, 2e-4 rad/s here
    np.testing.assert_allclose(DelayPredictor(plant, DT).predict(x0, commands), x, rtol=1e-4)
    assert DelayPredictor(plant, DT).predict(x0, []) is x0


def test_timeline_without_echo_takes_the_latest_commands_as_pending() -> None:
    timeline = CommandTimeline(assumed_delay=1)
    for k in range(5):
        timeline.written(k + 1, np.array([float(k)]))
    timeline.fresh(None)
    assert [c[0] for c in timeline.pending] == [4.0]
    timeline.written(6, np.array([5.0]))  # a period without a sample: one more
    assert [c[0] for c in timeline.pending] == [4.0, 5.0]


def test_timeline_with_echo_counts_the_commands_after_the_echoed_one() -> None:
    timeline = CommandTimeline(assumed_delay=5)
    for k in range(10):
        timeline.written(2**32 - 3 + k, np.array([float(k)]))  # sequence numbers wrap
    timeline.fresh((2**32 - 3 + 7) % 2**32)
    assert [c[0] for c in timeline.pending] == [8.0, 9.0]
    timeline.fresh((2**32 - 3 + 9) % 2**32)  # after a stall: the last one was held
    assert timeline.pending == []
    for k in range(3 * MAX_DELAY):
        timeline.written(100 + k, np.zeros(1))
    assert len(timeline.pending) == MAX_DELAY


def _logged_run(
    tmp_path: Path, truth: Plant, model: Plant, *, echo: bool, t_final: float, seed: int = 1
) -> tuple[Path, LockstepDevice]:
    """The paper's MPC (on ``model``) with the Kalman filter and the predictor on the
    ``steps`` excitation against ``truth`` behind one period of delay, σ = 1e-3 rad, logged."""
    device = LockstepDevice(truth, delay=1, q0=np.zeros(2), echo=echo, noise=1e-3,
                            measure_dq=False, seed=seed)  # fmt: skip
    path = tmp_path / f"run_{echo}.csv"
    log = RunLog(path, n=2, n_u=2, torque_input=True, measured_dq=False)
    result = control(device, plant_controller("mpc", model, dt=DT), excitation("steps", 2, t_final),
                     n=2, n_u=2, t_final=t_final, rate=RATE, log=log,
                     estimator=KalmanEstimator.linearised(model.dynamics, DT, noise=1e-3),
                     predictor=DelayPredictor(model, DT))  # fmt: skip
    assert result.stopped_by is None
    return path, device


def test_the_log_holds_the_command_the_device_applied_after_each_sample(
    tmp_path: Path, plant: Plant
) -> None:
    """With the echo each row's command is the one held over [t_k, t_k+1] (what a fit
    replays); without it, the one written after reading the sample, a period early here."""
    path, device = _logged_run(tmp_path, plant, plant, echo=True, t_final=0.3)
    record = load_records(path, ARM)[0]
    held = np.array(device.held_log)  # held_log[k] over [t_k, t_k+1]
    index = np.round(record.t / DT).astype(int)
    np.testing.assert_array_equal(record.u, held[index])
    assert record.t.shape[0] == 299  # every sample but the last (its command never came)
    np.testing.assert_allclose(np.diff(record.t), DT, rtol=1e-9)
    path, device = _logged_run(tmp_path, plant, plant, echo=False, t_final=0.3)
    record = load_records(path, ARM)[0]
    held = np.array(device.held_log)
    index = np.round(record.t / DT).astype(int)[:-1]
    assert np.abs(record.u[:-1] - held[index]).max() > 1e-3  # biased: a period early
    np.testing.assert_array_equal(record.u[:-2], held[index[:-1] + 1])


TRUE_ARM = ARM.scaled(stiffness=1.2, damping=0.8, mass=1.1)
"""The arm behind the device: not the controller's nor the fit's starting model."""


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_fit_from_the_log_recovers_the_arm_behind_the_device(tmp_path: Path) -> None:
    """8 s at 1 kHz against an arm 20 % stiffer, 20 % less damped and 10 % heavier than the
    model, σ = 1e-3 rad: `softmpc fit` from the log recovers stiffness and damping within
    3 % and the masses within 10 % of the truth (measured: 0.3 %, 0.6 %, mass1 7 %)."""
    truth = Plant(softmpc.CurvatureDynamics(TRUE_ARM))
    model = Plant(softmpc.CurvatureDynamics(ARM))
    path, _ = _logged_run(tmp_path, truth, model, echo=True, t_final=8.0)
    fitted = softmpc.fit(path, ARM, ("stiffness", "damping", "mass"))
    for i, segment in enumerate(TRUE_ARM.segments):
        np.testing.assert_allclose(fitted.values[f"stiffness{i + 1}"], segment.stiffness, rtol=0.03)
        np.testing.assert_allclose(fitted.values[f"damping{i + 1}"], segment.damping, rtol=0.03)
        np.testing.assert_allclose(fitted.values[f"mass{i + 1}"], segment.mass, rtol=0.10)


FINGER = Path(__file__).resolve().parents[2] / "models" / "pneumatic_finger.toml"


@pytest.mark.parametrize(("name", "rate"), [("pressure-pid", 1000.0), ("actuator-mpc", 200.0)])
def test_pressure_commands_through_the_runner_track_as_in_simulation(
    name: str, rate: float
) -> None:
    """The pneumatic finger (pressure commands [Pa], chamber pressures measured) behind one
    period of delay: through the runner, with the predictor on the actuated plant, the ramp
    ends within 2x the simulation's tip error; every command within [p_min, p_max]."""
    from softmpc.io.arm_file import load_arm
    from softmpc.realtime import command_limits

    arm = load_arm(FINGER)
    plant = Plant(softmpc.CurvatureDynamics(arm))
    dt, t_final = 1.0 / rate, 2.0
    sim = softmpc.simulate(plant, plant_controller(name, plant, dt=dt), softmpc.paper_ramp,
                           t_final, control_dt=dt)  # fmt: skip
    device = LockstepDevice(plant, delay=1, q0=np.zeros(2), echo=True, dt=dt)
    end = _EndState(device)
    safe, low, high = command_limits(plant)
    result = control(device, plant_controller(name, plant, dt=dt), softmpc.paper_ramp, n=2,
                     n_u=plant.n_u, t_final=t_final, rate=rate, torque_input=False,
                     estimator=KalmanEstimator.kinematic(2, dt), safe_command=safe,
                     command_min=low, command_max=high,
                     predictor=DelayPredictor(plant, dt), on_period=end)  # fmt: skip
    assert result.stopped_by is None
    tip = np.linalg.norm(softmpc.tip_position(end.x[:2], arm)
                         - softmpc.tip_position(sim.q_ref[-2], arm))  # fmt: skip
    sim_tip = np.linalg.norm(softmpc.tip_position(sim.q[-2], arm)
                             - softmpc.tip_position(sim.q_ref[-2], arm))  # fmt: skip
    assert tip <= 2 * sim_tip + 1e-6
    assert np.all(result.u >= low)
    assert np.all(result.u <= high)
    assert np.ptp(result.u) > 1e3  # pressures [Pa] were commanded, not torques
    np.testing.assert_array_equal(device.queue[-1][1], safe)  # left vented at the end


def test_the_safe_command_vents_the_chambers() -> None:
    from softmpc.io.arm_file import load_arm
    from softmpc.realtime import command_limits

    finger = Plant(softmpc.CurvatureDynamics(load_arm(FINGER)))
    safe, low, high = command_limits(finger)
    np.testing.assert_array_equal(safe, [0.0, 0.0])  # zero gauge pressure
    np.testing.assert_array_equal(high, [150e3, 150e3])
    valve = Plant(softmpc.CurvatureDynamics(load_arm(FINGER.with_name("valve_finger.toml"))))
    safe, low, high = command_limits(valve)
    np.testing.assert_array_equal(safe, [-1.0, -1.0])  # open to the atmosphere
    np.testing.assert_array_equal(low, [-1.0, -1.0])
    torque = Plant(softmpc.CurvatureDynamics(ARM))
    np.testing.assert_array_equal(command_limits(torque)[0], [0.0, 0.0])


def test_an_adapting_ekf_in_the_runner_updates_the_mpc_and_fills_the_log(
    tmp_path: Path, plant: Plant
) -> None:
    """The runner feeds the EKF each sample with the command the device echoes, hands its
    adapted model to the MPC after each sample (update_model), and logs the estimate's
    columns: against a device 1.2 times stiffer than the model, from the ramp's first
    value, 1 mrad noise, the logged stiffness ends within 5 % of the truth."""
    from softmpc.estimators import ESTIMATORS

    truth = Plant(softmpc.CurvatureDynamics(ARM.scaled(stiffness=1.2)))
    device = LockstepDevice(truth, delay=0, q0=np.full(2, 0.1), echo=True, noise=1e-3,
                            measure_dq=False, seed=2)  # fmt: skip
    ekf = ESTIMATORS.build("ekf", plant, dt=DT, noise=1e-3, adapt="stiffness")
    mpc = plant_controller("mpc", plant, dt=DT)
    path = tmp_path / "run.csv"
    log = RunLog(path, n=2, n_u=2, torque_input=True, measured_dq=False,
                 estimates=list(ekf.estimate.columns()))  # fmt: skip
    result = control(device, mpc, softmpc.paper_ramp, n=2, n_u=2, t_final=1.0, rate=RATE,
                     estimator=ekf, log=log)  # fmt: skip
    assert result.stopped_by is None
    assert mpc.model is ekf.model  # the model of the last update
    # every sample's update is timed, and the summary has its p50/p99/max
    stats = result.statistics
    assert stats.estimator_time.shape == (stats.periods,)
    assert np.all(stats.estimator_time > 0.0)
    summary = stats.summary()
    np.testing.assert_allclose(
        [summary["estimator_ms_p50"], summary["estimator_ms_max"]],
        [np.median(stats.estimator_time) * 1e3, stats.estimator_time.max() * 1e3],
        rtol=1e-12,
    )
    header = next(line for line in path.read_text().splitlines() if not line.startswith("#"))
    names = header.split(",")
    assert names[names.index("dq_est2") + 1 : names.index("t_period")] == [
        "stiffness1", "stiffness2", "sd_q_est1", "sd_q_est2", "sd_dq_est1", "sd_dq_est2",
        "sd_stiffness1", "sd_stiffness2",
    ]  # fmt: skip
    rows = np.loadtxt(path, delimiter=",", comments="#", skiprows=1)
    final = rows[-1, [names.index("stiffness1"), names.index("stiffness2")]]
    np.testing.assert_allclose(final, 1.2 * ARM.stiffness, rtol=0.05)
