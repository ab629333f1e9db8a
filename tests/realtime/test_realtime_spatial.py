"""`softmpc device-sim` and `softmpc control` on a spatial arm, end to end: the device in its
own process on 127.0.0.1, the loop on the circle scenario, a log named per coordinate that
`softmpc fit` reads back.

The arm is the spatial twin of the paper's arm (its segments with spatial = true, gravity
along −z): its loop under the paper's MPC is the planar arm's on each bending axis, and
the device steps it within its 1 ms period, which the trunk's stiff elongations do not
allow on this machine (docs/hardware.md, "A spatial arm").
"""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from processes import stop_process

import softmpc
from softmpc.cli.app import main
from softmpc.errors import DataError
from softmpc.ident.data import load_records
from softmpc.io.arm_file import arm_to_toml
from softmpc.io.run_topics import recording_from_columns
from softmpc.model.segments import arm_coordinate_names
from softmpc.realtime.log import log_columns

RATE = 1000
"""The loop's and the device's rate [Hz]."""

T_FINAL = 1.5
"""The run's length [s] (the circle's ramp onto the path takes its first 0.5 s)."""


def _twin() -> softmpc.SoftArm:
    """The paper's arm with spatial segments (bx, by per segment, no elongation)."""
    planar = softmpc.PAPER_ARM
    gx, gy, _ = planar.gravity
    segments = tuple(
        softmpc.Segment(s.length, s.mass, s.stiffness, s.damping, spatial=True)
        for s in planar.segments
    )
    return softmpc.SoftArm(segments, gravity=(gx, 0.0, gy))


def columns(log: Path, name: str) -> np.ndarray:
    """The column ``name`` of a run's CSV log."""
    rows = [line.split(",") for line in log.read_text(encoding="utf-8").splitlines()
            if line and not line.startswith("#")]  # fmt: skip
    return np.array([float(row[rows[0].index(name)]) for row in rows[1:]])


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _device(port: int, arm_file: Path) -> subprocess.Popen[str]:
    # the folder holding the softmpc package this test imports, first on the device's path
    beside = Path(softmpc.__file__).resolve().parents[1]
    device = subprocess.Popen(
        [sys.executable, "-m", "softmpc", "device-sim", "--arm", str(arm_file), "--port",
         str(port), "--rate", str(RATE)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=beside,
    )  # fmt: skip
    assert device.stdout is not None
    assert device.stdout.readline().startswith("serving")
    return device


@pytest.mark.wall_clock
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
@pytest.mark.timeout(120)
def test_control_runs_a_spatial_arm_against_device_sim(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The loop completes (exit 0), the log has a column per coordinate (q_bx1, ..., tau_by2),
    the fit's reader takes it, the logged reference is the circle and the arm follows it
    within 10 mrad after the ramp on every coordinate; the device's plant never stopped."""
    arm = _twin()
    arm_file = tmp_path / "twin.toml"
    arm_file.write_text(arm_to_toml(arm), encoding="utf-8")
    log = tmp_path / "run.csv"
    port = _free_port()
    device = _device(port, arm_file)
    try:
        code = main(["control", "--arm", str(arm_file), "--device", f"udp://127.0.0.1:{port}",
                     "--controller", "mpc", "--scenario", "circle", "--t-final", str(T_FINAL),
                     "--rate", str(RATE), "--log", str(log)])  # fmt: skip
    finally:
        _, device_err = stop_process(device)
    err = capsys.readouterr().err
    assert device.returncode is not None
    assert code == 0, err
    assert "plant stopped" not in device_err

    lines = log.read_text(encoding="utf-8").splitlines()
    header = next(line for line in lines if not line.startswith("#")).split(",")
    names = ["bx1", "by1", "bx2", "by2"]
    assert header[: 1 + 2 * len(names)] == [
        "t",
        *(f"q_{c}" for c in names),
        *(f"q_ref_{c}" for c in names),
    ]
    assert {f"tau_{c}" for c in names} | {f"dq_est_{c}" for c in names} <= set(header)
    assert "q1" not in header

    (record,) = load_records(log, arm)
    assert record.q.shape[1] == 4
    assert record.u.shape[1] == 4
    assert record.t[-1] > T_FINAL - 0.05
    # the logged reference is the circle (each segment's bending vector 0.4 rad long after
    # the ramp, turning through both axes), the arm on it
    after = record.t > 0.55
    q_ref = np.column_stack([columns(log, f"q_ref_{c}") for c in names])[after]
    np.testing.assert_allclose(np.hypot(q_ref[:, 0::2], q_ref[:, 1::2]), 0.4, atol=1e-5)
    assert np.ptp(q_ref, axis=0).min() > 0.3
    # measured: 1.6-3.4 mrad (q is the sample's, q_ref the reference at the command's time,
    # a period or more later; the simulated loop: 0.26 mrad); a spell on the fallback's
    # hold leaves the circle by 50 mrad and more
    error = np.abs(record.q[after] - q_ref).max()
    assert error < 1e-2, f"|q - q_ref| up to {error:.2e} rad after the ramp"

    # the log of the spatial arm is not the planar arm's: its columns are named
    with pytest.raises(DataError, match=r"missing column\(s\) q1, q2, tau1, tau2"):
        load_records(log, softmpc.PAPER_ARM)


def test_log_columns_of_the_chambered_trunk() -> None:
    """The trunk's log: a column per coordinate for q, q_ref and the estimate, named as
    the simulation's CSV names them, and one per chamber for the pressure command."""
    trunk = softmpc.load_arm(Path(__file__).resolve().parents[2] / "models/spatial_trunk.toml")
    names = arm_coordinate_names(trunk)
    assert names == ["bx1", "by1", "e1", "bx2", "by2", "e2", "bx3", "by3", "e3"]
    header = log_columns(n=9, n_u=9, torque_input=False, measured_dq=False, coordinates=names)
    assert header[1:10] == [f"q_{c}" for c in names]
    assert header[10:19] == [f"q_ref_{c}" for c in names]
    assert header[19:28] == [f"u{j}" for j in range(1, 10)]
    assert header[28:37] == [f"q_est_{c}" for c in names]
    assert header[-5:] == ["t_period", "t_wall", "latency", "jitter", "delay"]


def test_control_refuses_a_planar_scenario_on_a_spatial_arm(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arm_file = tmp_path / "twin.toml"
    arm_file.write_text(arm_to_toml(_twin()), encoding="utf-8")
    code = main(["control", "--arm", str(arm_file), "--device", "udp://127.0.0.1:9",
                 "--scenario", "ramp", "--t-final", "0.1"])  # fmt: skip
    assert code == 2
    assert (
        "the ramp scenario is for planar arms, got a spatial arm; its scenarios are "
        "['circle', 'figure8']" in capsys.readouterr().err
    )


def test_the_recording_of_a_spatial_log_and_of_a_planar_one() -> None:
    """The recording `--mcap` and `--foxglove` make of a log: a spatial arm's named columns
    are its coordinates; a planar log given to a spatial arm is refused, naming them."""
    arm = _twin()
    names = arm_coordinate_names(arm)
    header = log_columns(n=4, n_u=4, torque_input=True, measured_dq=True, coordinates=names)
    table = 1e-3 * np.arange(3 * len(header), dtype=float).reshape(3, len(header))
    recording = recording_from_columns(header, table, arm)
    np.testing.assert_array_equal(recording.q, table[:, 1:5])
    np.testing.assert_array_equal(recording.dq, table[:, 5:9])
    np.testing.assert_array_equal(recording.q_ref, table[:, 9:13])
    planar = log_columns(n=4, n_u=4, torque_input=True, measured_dq=False)
    with pytest.raises(DataError, match=r"the log has no columns q_bx1\.\.q_by2 for the arm's 4"):
        recording_from_columns(planar, np.zeros((3, len(planar))), arm)
