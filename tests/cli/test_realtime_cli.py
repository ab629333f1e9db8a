"""``softmpc control`` and ``softmpc device-sim`` through main(): refusals, exit codes, log.

The device is a SimulatedDevice thread on 127.0.0.1 that each test stops.
"""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest
from processes import stop_process

import softmpc
from softmpc.cli.app import main
from softmpc.cli.control import WATCHDOG_EXIT
from softmpc.errors import InvalidParameterError
from softmpc.ident.data import load_records
from softmpc.model.plant import Plant
from softmpc.realtime import SimulatedDevice


def test_control_refuses_a_non_loopback_device(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["control", "--device", "udp://192.0.2.1:9000", "--t-final", "0.1"]) == 2
    assert "loopback" in capsys.readouterr().err


def test_device_sim_refuses_a_non_loopback_host(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["device-sim", "--port", "0", "--host", "192.0.2.1", "--duration", "0.1"]) == 2
    assert "--allow-remote" in capsys.readouterr().err


def test_control_with_no_device_listening_is_one_line_exit_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # a port in the dynamic range nobody serves: the connection times out (1 s)
    assert main(["control", "--device", "udp://127.0.0.1:9", "--t-final", "0.1"]) == 2
    assert "no measurement from the device" in capsys.readouterr().err


@pytest.mark.wall_clock
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_control_runs_and_writes_a_log_fit_reads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plant = Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
    log = tmp_path / "run.csv"
    with SimulatedDevice(plant, rate=500.0, measure_dq=True, q0=[0.1, 0.1]) as device:
        code = main(["control", "--device", f"udp://127.0.0.1:{device.port}", "--rate", "500",
                     "--t-final", "0.6", "--log", str(log)])  # fmt: skip
    assert code == 0
    assert '"periods": 300' in capsys.readouterr().out
    records = load_records(log, softmpc.PAPER_ARM)
    # Device time stamps, up to the last sample: 300 periods of 2 ms, and the phase lock may
    # have moved the loop's reads later by a few periods' worth to meet the device's samples
    # (a CI run measured 0.608 s), so the device's clock can end a little past 0.6 s.
    assert 0.58 <= records[-1].t[-1] <= 0.6 + 10 * 2e-3
    assert records[0].dq is not None  # the device measured q̇: the log carries it
    text = log.read_text(encoding="utf-8")
    assert text.startswith("# device:")
    assert '"late": ' in text.splitlines()[-2]  # the summary line carries the late count


@pytest.mark.wall_clock
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_control_exits_3_when_the_watchdog_stops_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plant = Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
    with SimulatedDevice(
        plant, rate=500.0, measure_dq=True, q0=[0.1, 0.1], blackout=(0.1, 1.0)
    ) as device:
        code = main(["control", "--device", f"udp://127.0.0.1:{device.port}", "--rate", "500",
                     "--t-final", "0.6", "--watchdog", "5"])  # fmt: skip
    assert code == WATCHDOG_EXIT
    assert "watchdog: no valid measurement for 5 periods" in capsys.readouterr().err


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.mark.wall_clock
@pytest.mark.timeout(60)
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_control_mpc_ramp_from_straight_at_1khz_ends_as_in_simulation(tmp_path: Path) -> None:
    """`softmpc device-sim` in its own process, `softmpc control --controller mpc
    --scenario ramp` from the straight pose at 1 kHz: the run completes (the predictor and
    the phase lock take the device's delay out of the loop) and its final tip error, from
    the device's last noise-free sample, is within 2x the simulation's."""
    import subprocess
    import sys

    from softmpc.controllers import plant_controller

    port = _free_port()
    # `python -m` puts its working folder first on sys.path: the folder holding the softmpc
    # package this test imports (the installed one, with its compiled core, in CI; the
    # checkout in development), so the device serves the same package, at the same speed.
    beside = Path(softmpc.__file__).resolve().parents[1]
    device = subprocess.Popen(
        [sys.executable, "-m", "softmpc", "device-sim", "--port", str(port), "--duration", "8"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=beside,
    )  # fmt: skip
    try:
        assert device.stdout is not None
        assert device.stdout.readline().startswith("serving")
        log = tmp_path / "ramp.csv"
        code = main(["control", "--device", f"udp://127.0.0.1:{port}", "--controller", "mpc",
                     "--scenario", "ramp", "--t-final", "3", "--rate", "1000",
                     "--sensor-noise", "1e-4", "--log", str(log)])  # fmt: skip
    finally:
        device.terminate()
        device.wait(10)
        if device.stdout is not None:
            device.stdout.close()
    assert code == 0
    arm = softmpc.PAPER_ARM
    plant = Plant(softmpc.CurvatureDynamics(arm))
    sim = softmpc.simulate(plant, plant_controller("mpc", plant, dt=1e-3), softmpc.paper_ramp,
                           3.0, control_dt=1e-3)  # fmt: skip
    last = load_records(log, arm)[-1]

    def tip(q: np.ndarray, t: float) -> float:
        target = softmpc.tip_position(np.asarray(softmpc.paper_ramp(t)), arm)
        return float(np.linalg.norm(softmpc.tip_position(q, arm) - target))

    assert last.t[-1] > 2.95
    assert tip(last.q[-1], last.t[-1]) <= 2 * tip(sim.q[-1], sim.t[-1])


# ---- issue 32: everyday mistakes are one line and exit 2, never "internal error" ---------


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "internal error" not in err
    assert "Traceback" not in err
    return err.splitlines()[-1]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["device-sim", "--port", "99999"], "expected a port in 0-65535, got '99999'"),
        (["device-sim", "--port", "-3"], "expected a port in 0-65535, got '-3'"),
        (["device-sim", "--port", "http"], "--port: expected a port in 0-65535, got 'http'"),
        (["device-sim", "--port", "0", "--seed", "-1"], "--seed: expected an integer >= 0"),
        (["device-sim", "--port", "0", "--stall", "0.03"], "--stall: expected DURATION@TIME"),
        (["device-sim", "--port", "0", "--jitter", "-1"], "--jitter: expected a finite number"),
        (["device-sim", "--port", "0", "--noise", "nan"], "--noise: expected a finite number >= 0"),
        (["device-sim", "--port", "0", "--host", "10.255.255.1", "--allow-remote"],
         "cannot serve on udp://10.255.255.1:0: Cannot assign requested address"),
        (["control", "--device", "udp://127.0.0.1:abc"], "udp://HOST:PORT, got 'udp://127.0.0.1:abc'"),
        (["control", "--device", "udp://127.0.0.1:70000"], "Port out of range 0-65535"),
        (["control", "--device", "udp://[::1"], "Invalid IPv6 URL"),
        (["control", "--device", "127.0.0.1:5000"], "udp://HOST:PORT, got '127.0.0.1:5000'"),
        (["control", "--device", "udp://127.0.0.1:5", "--delay", "-1"], "expected an integer >= 0"),
    ],
)  # fmt: skip
def test_everyday_mistakes_are_one_line_and_exit_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert message in _one_line(capsys)


def test_device_sim_on_a_port_in_use_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        assert main(["device-sim", "--port", str(port)]) == 2
    assert f"cannot serve on udp://127.0.0.1:{port}: Address already in use" in _one_line(capsys)


@pytest.mark.parametrize("where", ["folder", "/dev/null"])
def test_control_log_onto_a_folder_or_a_device_is_refused(
    where: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The log is replaced by its finished file: never a folder or a device (/dev/null)."""
    target = tmp_path if where == "folder" else Path(where)
    argv = ["control", "--device", "udp://127.0.0.1:5000", "--log", str(target), "--force"]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert f"--log {target} exists and is" in line
    assert line.endswith("expected a file")


@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_control_log_into_a_missing_folder_creates_it(tmp_path: Path) -> None:
    """As the other commands do with their outputs."""
    plant = Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
    log = tmp_path / "new" / "folder" / "run.csv"
    with SimulatedDevice(plant, rate=500.0, measure_dq=True) as device:
        code = main(["control", "--device", f"udp://127.0.0.1:{device.port}", "--rate", "500",
                     "--t-final", "0.05", "--log", str(log), "--watchdog", "50"])  # fmt: skip
    assert code in (0, WATCHDOG_EXIT)  # a loaded machine may starve the device thread
    assert log.read_text(encoding="utf-8").startswith("# device:")
    assert sorted(p.name for p in log.parent.iterdir()) == ["run.csv"]  # no partial file left


def test_a_device_serving_another_arm_is_named_as_such(capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 32: measurements arrive but are dropped for their size: say so, not "is
    device-sim running?"."""
    from softmpc.io.arm_file import load_arm

    arm = load_arm(Path(__file__).resolve().parents[2] / "models" / "three_segment_arm.toml")
    with SimulatedDevice(Plant(softmpc.CurvatureDynamics(arm))) as device:
        assert main(["control", "--device", f"udp://127.0.0.1:{device.port}"]) == 2
    line = _one_line(capsys)
    assert "measurements of 9 values came, expected 6: is the device serving the same arm?" in line


@pytest.mark.wall_clock
@pytest.mark.timeout(60)
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_two_controls_in_a_row_against_one_device_sim(tmp_path: Path) -> None:
    """docs/hardware.md's own example: a second `softmpc control` against the same
    `softmpc device-sim` has every command taken from its first (issue 32: before the
    sessions its first N commands were refused, N the first run's count)."""
    import json
    import subprocess
    import sys

    port = _free_port()
    beside = Path(softmpc.__file__).resolve().parents[1]
    device = subprocess.Popen(
        [sys.executable, "-m", "softmpc", "device-sim", "--port", str(port), "--rate", "500",
         "--measure-dq"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=beside,
    )  # fmt: skip
    try:
        assert device.stdout is not None
        assert device.stdout.readline().startswith("serving")
        codes = []
        for i in range(2):
            log = tmp_path / f"run{i}.csv"
            argv = ["control", "--device", f"udp://127.0.0.1:{port}", "--rate", "500",
                    "--t-final", "0.5", "--log", str(log)]  # fmt: skip
            codes.append(main(argv))
    finally:
        out, _ = stop_process(device)
    # The first run completes. The second, from where the first left the arm and on a
    # device whose clock kept running, may be handed to the fallback and stopped by the
    # watchdog (about one run in four here: the paper's MPC tolerates no delay at 500 Hz);
    # what this test holds is that the device takes its commands as a new session's.
    assert codes[0] == 0
    assert codes[1] in (0, WATCHDOG_EXIT)
    summary = json.loads(out.splitlines()[-1])["device"]
    assert summary["sessions"] == 2
    refused = summary["refused"]
    if codes[1] == WATCHDOG_EXIT:  # a diverging second run's last commands may be non-finite
        refused.pop("range", None)
    assert refused == {}  # none as foreign, busy, old or too far ahead: sessions
    # every command of both runs (and the safe ones): 250 periods of 2 ms each
    assert summary["commands"] >= 250 + (250 if codes[1] == 0 else 1)
    # the second run's first periods (its log's rows of t_period 1-3 periods): the device
    # held the MPC's commands at once (the rows carry its echo), not the zeros held before
    text = (tmp_path / "run1.csv").read_text(encoding="utf-8").splitlines()
    table = [line.split(",") for line in text if not line.startswith("#")]
    rows = np.array(table[1:], dtype=float)
    period = rows[:, table[0].index("t_period")]
    held = rows[:, [table[0].index("tau1"), table[0].index("tau2")]]
    early = (period > 0) & (period <= 3 * 2e-3)
    assert early.any()
    assert np.abs(held[early]).max() > 1e-3


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--estimator", "kalman", "--adapt", "stiffness"],
         "estimator 'kalman' cannot adapt parameters (asked for stiffness); the ones that can: "
         "ekf, mhe"),
        (["--estimator", "ekf", "--adapt", "stifness"],
         "adapt: 'stifness' is not an adaptable parameter; did you mean 'stiffness'?"),
        (["--estimator", "ekf", "--adapt", "stiffness", "--controller", "pid"],
         "--adapt needs a controller that holds a model (update_model: the MPCs, computed "
         "torque), got --controller pid"),
        (["--estimator", "ekfx"], "argument --estimator: invalid choice: 'ekfx'"),
    ],
)  # fmt: skip
def test_control_refuses_an_adaptation_it_cannot_run(
    extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Refused before the device is reached (none listens on port 5): one line, exit 2."""
    assert main(["control", "--device", "udp://127.0.0.1:5", *extra]) == 2
    assert message in _one_line(capsys)


def _log_table(path: Path) -> tuple[list[str], np.ndarray]:
    text = path.read_text(encoding="utf-8").splitlines()
    table = [line.split(",") for line in text if not line.startswith("#")]
    return table[0], np.array(table[1:], dtype=float)


@pytest.mark.wall_clock
@pytest.mark.timeout(120)
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_control_with_the_ekf_follows_the_device_sims_drifting_stiffness(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`softmpc device-sim --drift stiffness=1.2@0.5:1.5` (the paper arm's stiffness
    ramping to 1.2 times its value over [0.5, 1.5] s) against `softmpc control --estimator
    ekf --adapt stiffness` with the paper's MPC on the ramp, 1 mrad noise, 2 s at 500 Hz,
    the arm starting at the ramp's first value: the EKF, fed the samples and the commands
    the device echoes, ends within 5 % of the truth (the median of the last 0.2 s: a
    supervisor's hand-back, under load, moves it for a moment); the MPC was given its model
    after each sample, and the log has a column per adapted parameter."""
    import subprocess
    import sys

    beside = Path(softmpc.__file__).resolve().parents[1]
    device = subprocess.Popen(
        [sys.executable, "-m", "softmpc", "device-sim", "--port", "0", "--rate", "500",
         "--noise", "1e-3", "--seed", "3", "--q0", "0.1", "0.1",
         "--drift", "stiffness=1.2@0.5:1.5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, cwd=beside,
    )  # fmt: skip
    log = tmp_path / "run.csv"
    try:
        assert device.stdout is not None
        serving = device.stdout.readline()
        assert serving.startswith("serving"), serving
        url = serving.split()[-1]
        code = main(["control", "--device", url, "--rate", "500", "--t-final", "2.0",
                     "--estimator", "ekf", "--adapt", "stiffness", "--log", str(log)])  # fmt: skip
    finally:
        stop_process(device)
    assert code == 0, capsys.readouterr().err
    names, rows = _log_table(log)
    for name in ("stiffness1", "stiffness2", "sd_stiffness1", "sd_dq_est2", "q_est1"):
        assert name in names
    assert names.index("stiffness2") < names.index("t_period")
    assert '# adapt: ["stiffness1", "stiffness2"]' in log.read_text(encoding="utf-8")
    estimated = rows[:, [names.index("stiffness1"), names.index("stiffness2")]]
    rows, estimated = rows[np.isfinite(estimated[:, 0])], estimated[np.isfinite(estimated[:, 0])]
    assert rows[-1, 0] > 1.9  # the device's clock: the run went to its end
    events = [line for line in log.read_text(encoding="utf-8").splitlines() if "event" in line]
    end = np.median(estimated[rows[:, 0] >= rows[-1, 0] - 0.2], axis=0)  # the last 0.2 s
    np.testing.assert_allclose(
        end, 1.2 * softmpc.PAPER_ARM.stiffness, rtol=0.05, err_msg="\n".join(events)
    )


def test_the_device_sims_plant_drifts_through_its_levels() -> None:
    """The simulated device steps through the staircase of a drift (1.2 times the
    stiffness over [0.01, 0.02] s, two levels at 200 per second) as its time passes."""
    from softmpc.sim.drift import Drift, level_times

    drift = Drift.parse("stiffness=1.2@0.01:0.02")
    np.testing.assert_allclose(level_times([drift]), [0.015, 0.02])
    plant = Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
    device = SimulatedDevice(plant, rate=1000.0, drifts=[drift])
    try:
        stiffness = []
        for k in range(1, 31):
            device._period(k, 0.0, late=False)
            stiffness.append(device.stepper.plant.arm.stiffness[0] / softmpc.PAPER_ARM.stiffness[0])
    finally:
        device.stop()
    np.testing.assert_allclose(stiffness[14], 1.0)  # the period from t = 0.014 s
    np.testing.assert_allclose(stiffness[15], 1.1)  # from 0.015 s
    np.testing.assert_allclose(stiffness[-1], 1.2)
    with pytest.raises(InvalidParameterError, match="a gain drift needs an arm whose actuator"):
        SimulatedDevice(plant, drifts=[Drift.parse("gain=0.8@0:1")])
