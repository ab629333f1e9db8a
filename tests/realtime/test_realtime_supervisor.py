"""The supervisor, the delay a controller's linearised loop tolerates, the fallbacks, and
the runner's echo check and safe-command confirmation, against in-memory devices."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.controllers import plant_controller
from softmpc.errors import DeviceError, InvalidParameterError
from softmpc.model.plant import Plant
from softmpc.realtime import (
    ControlOptions,
    DelayPredictor,
    Measurement,
    RampToSafe,
    StaticHold,
    SupervisorLimits,
    control,
    fallback_for,
    loop_tolerance,
)
from softmpc.realtime.supervisor import MAX_GRACE, LinkState, Supervisor
from softmpc.realtime.timeline import HISTORY, CommandTimeline

pytestmark = pytest.mark.filterwarnings(
    "ignore:.*overruns in .* periods:softmpc.errors.SoftMPCWarning"
)

DT = 1e-3


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))


def _at_rest(t: float) -> np.ndarray:
    return np.zeros(2)


@pytest.mark.parametrize(
    ("rate", "radius"), [(1000.0, (0.875, 1.171, 1.280)), (500.0, (0.919, 1.708, 1.672))]
)
def test_the_paper_mpc_tolerates_no_period_of_delay(plant: Plant, rate: float, radius) -> None:
    """The linearised loop at rest at q = 0: docs/hardware.md's spectral radii (0, 1 and 2
    periods of delay), so the MPC tolerates none."""
    tolerance = loop_tolerance(
        plant_controller("mpc", plant, dt=1 / rate), plant, 1 / rate, _at_rest
    )
    np.testing.assert_allclose(tolerance.radius[:3], radius, atol=1.5e-3)
    assert tolerance.delay == 0
    assert tolerance.doubling_periods(1) == pytest.approx(np.log(2) / np.log(radius[1]), rel=0.01)


def test_the_fallbacks_tolerate_every_delay(plant: Plant) -> None:
    hold = loop_tolerance(StaticHold(plant), plant, DT, softmpc.paper_ramp)
    assert hold.delay == len(hold.radius) - 1  # every delay checked is stable
    # with no feedback the loop is the arm's own: its slowest mode at 1 kHz
    np.testing.assert_allclose(hold.radius, hold.radius[0], rtol=1e-9)
    limits = SupervisorLimits.for_loop(hold, predictor=False)
    assert limits.grace == MAX_GRACE


def test_the_static_hold_holds_the_reference_at_rest(plant: Plant) -> None:
    q_d = np.array([0.3, -0.2])
    tau = StaticHold(plant)(0.0, np.ones(2), np.ones(2), lambda t: q_d)  # q, q̇ not used
    np.testing.assert_allclose(plant.dynamics.forward(q_d, np.zeros(2), tau), 0.0, atol=1e-9)


def test_the_ramp_to_safe_goes_from_the_held_command_to_the_safe_one() -> None:
    ramp = RampToSafe([-1.0, -1.0], duration=0.2)
    ramp.engage(1.0, np.array([1.0, 0.0]))
    np.testing.assert_allclose(ramp(1.1, None, None, None), [0.0, -0.5], atol=1e-12)  # type: ignore[arg-type]
    np.testing.assert_allclose(ramp(2.0, None, None, None), [-1.0, -1.0])  # type: ignore[arg-type]


def test_fallback_for_picks_the_hold_or_the_ramp(plant: Plant) -> None:
    from pathlib import Path

    from softmpc.io.arm_file import load_arm

    models = Path(__file__).resolve().parents[2] / "models"
    assert isinstance(fallback_for(plant), StaticHold)
    finger = Plant(softmpc.CurvatureDynamics(load_arm(models / "pneumatic_finger.toml")))
    assert isinstance(fallback_for(finger), StaticHold)  # through the inverse static map
    valve = Plant(softmpc.CurvatureDynamics(load_arm(models / "valve_finger.toml")))
    assert isinstance(fallback_for(valve), RampToSafe)


def test_limits_for_the_mpc_with_and_without_a_predictor(plant: Plant) -> None:
    tolerance = loop_tolerance(plant_controller("mpc", plant, dt=DT), plant, DT, softmpc.paper_ramp)
    with_predictor = SupervisorLimits.for_loop(tolerance, predictor=True)
    # a perturbation doubles in ln 2 / ln 1.171 = 4.4 periods under one period of delay
    assert (with_predictor.grace, with_predictor.missed, with_predictor.timing) == (4, 4, 0)
    assert with_predictor.delay == 10
    assert SupervisorLimits.for_loop(tolerance, predictor=False).delay == 0
    with pytest.raises(InvalidParameterError, match=r"grace must be an integer >= 0, got -1"):
        SupervisorLimits(missed=1, delay=1, grace=-1)


def test_the_supervisor_switches_after_grace_faulty_periods_and_back_after_recovery() -> None:
    supervisor = Supervisor(SupervisorLimits(missed=4, delay=2, grace=3, recovery=0.005), DT)
    healthy = LinkState(fresh=True, since_sample=0, delay=0)
    faulty = LinkState(fresh=True, since_sample=0, delay=3)
    assert [supervisor.update(faulty) for _ in range(3)] == [None] * 3
    switched = supervisor.update(faulty)
    assert (
        switched
        == "to the fallback: a delay of 3 periods (tolerated 2), 4 periods in a row (tolerated 3)"
    )
    assert supervisor.active
    assert [supervisor.update(healthy) for _ in range(4)] == [None] * 4
    assert supervisor.update(faulty) is None  # the healthy count starts again
    assert [supervisor.update(healthy) for _ in range(4)] == [None] * 4
    assert supervisor.update(healthy) == "back to the controller after 5 healthy periods"
    assert not supervisor.active
    # missed samples switch at once, without the grace
    assert supervisor.update(LinkState(fresh=False, since_sample=5, delay=0)) == (
        "to the fallback: no sample for 5 periods (tolerated 4)"
    )


def test_a_late_sample_or_a_timing_error_is_a_fault() -> None:
    supervisor = Supervisor(SupervisorLimits(missed=9, delay=9, grace=0, timing=0), DT)
    assert "sent a sample late" in str(supervisor.fault(LinkState(True, 0, 0, device_late=True)))
    assert "1.5 periods late" in str(supervisor.fault(LinkState(True, 0, 0, lateness=1.5)))
    assert "+1 periods from when the predictor said" in str(
        supervisor.fault(LinkState(True, 0, 0, timing_error=1))
    )
    assert supervisor.fault(LinkState(True, 0, 0, lateness=0.9, timing_error=0)) is None


# ---- the timeline's echo check and timing error ------------------------------------------


def test_an_echo_of_a_command_never_sent_is_an_alarm() -> None:
    """Issue 32: the runner checks the device's echo (a command it never sent is an alarm)."""
    timeline = CommandTimeline()
    for k in range(1, 4):
        timeline.written(k, np.array([float(k)]))
    timeline.fresh(2, np.array([2.0]), 5)
    with pytest.raises(DeviceError, match="applied command 9, which this runner never sent"):
        timeline.fresh(9, np.array([2.0]), 6)
    with pytest.raises(
        DeviceError, match=r"applied \[7.0\] as command 3, which this runner sent as \[3.0\]"
    ):
        timeline.fresh(3, np.array([7.0]), 6)


def test_a_device_that_applies_none_of_the_commands_is_an_alarm() -> None:
    timeline = CommandTimeline()
    for k in range(1, HISTORY + 1):
        timeline.written(k, np.zeros(1))
    with pytest.raises(DeviceError, match=f"older than the last {HISTORY}.*applied none of them"):
        timeline.fresh(0, np.zeros(1), 1)


def test_the_timing_error_is_when_the_device_applied_a_command_against_the_prediction() -> None:
    timeline = CommandTimeline()
    timeline.fresh(0, np.zeros(1), 0)
    timeline.written(1, np.array([1.0]))  # predicted over the interval ending at sample 1
    timeline.fresh(0, np.zeros(1), 1)  # it missed the boundary: the old one again
    timeline.written(2, np.array([2.0]))  # predicted at 1 + 1 pending + 1 = 3
    timeline.fresh(1, np.array([1.0]), 2)
    assert timeline.timing_error == 1  # command 1 acted at 2, one period late
    timeline.fresh(2, np.array([2.0]), 3)
    assert timeline.timing_error == 0


# ---- the runner with the supervisor ------------------------------------------------------


class StallingDevice:
    """An echoing in-memory device: the plant held at rest, a sample per read except in
    ``[stall_from, stall_to)``, each echoing the command written in the period before."""

    def __init__(self, stall_from: int, stall_to: int) -> None:
        self.k, self.stall = 0, range(stall_from, stall_to)
        self.written: list[tuple[int, np.ndarray]] = []
        self.held: tuple[int, np.ndarray] = (0, np.zeros(2))

    def read(self) -> Measurement | None:
        self.k += 1
        if self.written:
            self.held = self.written[-1]
        if self.k - 1 in self.stall:
            return None
        return Measurement((self.k - 1) * DT, np.zeros(2), np.zeros(2), sequence=self.k,
                           applied=self.held[1], applied_sequence=self.held[0])  # fmt: skip

    def write(self, command: np.ndarray) -> int:
        self.written.append((len(self.written) + 1, np.array(command, float)))
        return len(self.written)

    def close(self) -> None:
        """Nothing to close."""


class Constant:
    def __init__(self, value: float) -> None:
        self.value = value

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.full(2, self.value)

    def reset(self) -> None:
        """Nothing to reset."""


def test_a_stall_hands_the_command_to_the_fallback_and_back(plant: Plant) -> None:
    device = StallingDevice(100, 110)
    # the scripted samples' time stamps are not the wall clock: lateness is not judged here
    limits = SupervisorLimits(missed=4, delay=10, grace=4, recovery=0.05, late=1e6)
    options = ControlOptions(n=2, n_u=2, t_final=0.3, rate=1 / DT, supervisor=limits)
    result = control(device, Constant(0.5), _at_rest, options, fallback=Constant(-0.25))
    assert result.stopped_by is None
    assert result.statistics.switches == 1
    switched = np.flatnonzero(result.fallback)
    assert switched[0] == 100 + 4  # the fifth period without a sample (100 is the first)
    assert switched[-1] - switched[0] + 1 == result.statistics.fallback_periods
    np.testing.assert_array_equal(result.u[result.fallback], -0.25)
    np.testing.assert_array_equal(result.u[~result.fallback], 0.5)
    assert (
        result.events[0]
        == "supervisor at t = 0.104 s: to the fallback: no sample for 5 periods (tolerated 4)"
    )
    assert result.events[1].startswith("supervisor at t = 0.159 s: back to the controller after 50")
    assert result.safe_confirmed  # the device echoed the safe command at the end
    assert result.events[-1] == "the device confirmed the safe command [0.0, 0.0]"


def test_without_a_supervisor_the_controller_commands_through_the_stall() -> None:
    result = control(StallingDevice(100, 110), Constant(0.5), _at_rest, n=2, n_u=2, t_final=0.3,
                     rate=1 / DT)  # fmt: skip
    assert not result.fallback.any()
    assert result.statistics.switches == 0


def test_an_echo_alarm_stops_the_run_with_the_safe_command() -> None:
    class Hostile(StallingDevice):
        def read(self) -> Measurement | None:
            m = super().read()
            if self.k == 50 and m is not None:  # someone else's command, as if applied
                return Measurement(m.timestamp, m.q, m.dq, m.sequence, np.array([8.0, 8.0]),
                                   applied_sequence=10**6)  # fmt: skip
            return m

    device = Hostile(10**9, 10**9)
    result = control(device, Constant(0.5), _at_rest, n=2, n_u=2, t_final=0.3, rate=1 / DT)
    assert result.stopped_by is not None
    assert result.stopped_by.startswith("echo alarm: the device applied command 1000000, which")
    assert result.stopped_by.endswith("sent the safe command [0.0, 0.0]")
    np.testing.assert_array_equal(device.written[-1][1], [0.0, 0.0])
    assert len(result.t) == 49


def test_a_device_that_ignores_every_command_is_reported_not_confirmed() -> None:
    """Issue 32: the runner must not say "sent the safe command" as if it were applied: a
    device that holds something else says so in its echo."""

    class Deaf(StallingDevice):
        def read(self) -> Measurement | None:
            self.k += 1
            return Measurement((self.k - 1) * DT, np.zeros(2), np.zeros(2), sequence=self.k,
                               applied=np.zeros(2), applied_sequence=0)  # fmt: skip

    result = control(Deaf(0, 0), Constant(0.5), _at_rest, n=2, n_u=2, t_final=0.1, rate=1 / DT,
                     confirm_time=0.01)  # fmt: skip
    assert result.safe_confirmed is False
    assert result.events[-1] == (
        "the safe command [0.0, 0.0] was NOT confirmed: no sample echoed it within 10 ms"
    )


def test_a_device_without_echo_cannot_confirm(plant: Plant) -> None:
    class Plain(StallingDevice):
        def read(self) -> Measurement | None:
            self.k += 1
            return Measurement((self.k - 1) * DT, np.zeros(2), np.zeros(2), sequence=self.k)

    result = control(Plain(0, 0), Constant(0.0), _at_rest, n=2, n_u=2, t_final=0.05,
                     rate=1 / DT, predictor=DelayPredictor(plant, DT))  # fmt: skip
    assert result.safe_confirmed is None
    assert result.events == []


def test_options_are_one_frozen_dataclass_and_refuse_bad_settings() -> None:
    options = ControlOptions(n=2, n_u=2, t_final=1.0, command_min=-1.0, command_max=[1.0, 2.0])
    np.testing.assert_array_equal(options.high, [1.0, 2.0])
    with pytest.raises(AttributeError):
        options.rate = 2.0  # type: ignore[misc]
    with pytest.raises(InvalidParameterError, match=r"command_min must be <= command_max"):
        ControlOptions(n=2, n_u=2, t_final=1.0, command_min=1.0, command_max=0.0)
    with pytest.raises(InvalidParameterError, match=r"command_max must be a number or 2 numbers"):
        ControlOptions(n=2, n_u=2, t_final=1.0, command_max=[1.0, 2.0, 3.0])
    with pytest.raises(InvalidParameterError, match=r"safe_command must be finite, got \[inf"):
        ControlOptions(n=2, n_u=2, t_final=1.0, safe_command=[np.inf, 0.0])
    with pytest.raises(InvalidParameterError, match="either as options or as keywords"):
        control(StallingDevice(0, 0), Constant(0.0), _at_rest, options, rate=500.0)


def test_a_loop_unstable_without_delay_is_taken_as_tolerating_none() -> None:
    """Its linearisation at rest is not the loop's operating point: the MPC's grace."""
    from softmpc.realtime import LoopTolerance
    from softmpc.realtime.supervisor import UNTRUSTED_GRACE

    untrusted = LoopTolerance((1.1, 1.2, 1.3))
    assert untrusted.delay is None
    limits = SupervisorLimits.for_loop(untrusted, predictor=True)
    assert (limits.grace, limits.missed, limits.timing) == (UNTRUSTED_GRACE, UNTRUSTED_GRACE, 0)


def test_an_actuated_arm_is_linearised_where_its_chambers_rest() -> None:
    """The pneumatic finger: the chambers at the pressure they settle to under the MPC's
    command at the ramp's start pose (a pressure lag settles to its command), not 0 Pa."""
    from pathlib import Path

    from softmpc.io.arm_file import load_arm
    from softmpc.realtime.tolerance import _actuator_at_rest

    arm = load_arm(Path(__file__).resolve().parents[2] / "models" / "pneumatic_finger.toml")
    finger = Plant(softmpc.CurvatureDynamics(arm))
    x = finger.initial_state(np.array([0.1, 0.1]), np.zeros(2))
    u = np.array([174.3, 5072.9])  # [Pa], the MPC's command there (through the inverse map)
    rest = _actuator_at_rest(finger, x, u)
    np.testing.assert_allclose(rest[4:], u, rtol=1e-9)
    np.testing.assert_allclose(finger.derivative(rest, u)[4:], 0.0, atol=1e-6)
    np.testing.assert_array_equal(rest[:4], x[:4])
