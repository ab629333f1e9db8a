"""The command line's MCAP and Foxglove options through main([...]): --mcap on run, control
and reproduce, fit from MCAP files and bags, view of a recording and --foxglove."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("rosbags")

from cli_helpers import error_line

import softmpc
from softmpc.cli import main
from softmpc.io.mcap_log import read_recording, read_result, save_mcap
from softmpc.sim.result import SimulationResult

ARM = softmpc.PAPER_ARM


# ---- softmpc run --mcap -------------------------------------------------------------------


def test_run_writes_the_run_it_saves(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--scenario", "sine", "--controller", "pid", "--t-final", "0.05",
            "--out", str(tmp_path / "out"), "--mcap", str(tmp_path / "run.mcap")]  # fmt: skip
    assert main(argv) == 0
    assert f"wrote {tmp_path / 'run.mcap'}" in capsys.readouterr().out
    saved = SimulationResult.load_npz(tmp_path / "out" / "sine_pid.npz")
    back = read_result(tmp_path / "run.mcap")
    for name in ("q", "dq", "q_ref", "tau", "tip", "tip_ref", "controller_time"):
        np.testing.assert_array_equal(getattr(back, name), getattr(saved, name), err_msg=name)
    settings = read_recording(tmp_path / "run.mcap").settings
    assert (settings["scenario"], settings["controller"]) == ("sine", "pid")
    # an existing file is refused before simulating, and kept
    before = (tmp_path / "run.mcap").read_bytes()
    assert main(["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "0.05",
                 "--mcap", str(tmp_path / "run.mcap")]) == 2  # fmt: skip
    assert "run.mcap exists already" in error_line(capsys)
    assert (tmp_path / "run.mcap").read_bytes() == before


# ---- softmpc control --mcap ---------------------------------------------------------------


@pytest.mark.wall_clock
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
@pytest.mark.parametrize("with_log", [True, False], ids=["log", "no-log"])
def test_control_writes_its_log_as_mcap_after_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], with_log: bool
) -> None:
    from softmpc.ident.data import load_records
    from softmpc.model.plant import Plant
    from softmpc.realtime.simulated import SimulatedDevice

    plant = Plant(softmpc.CurvatureDynamics(ARM))
    log = tmp_path / "run.csv"
    extra = ["--log", str(log)] if with_log else []
    with SimulatedDevice(plant, rate=500.0, measure_dq=True, q0=[0.1, 0.1]) as device:
        code = main(["control", "--device", f"udp://127.0.0.1:{device.port}", "--rate", "500",
                     "--t-final", "0.3", "--mcap", str(tmp_path / "run.mcap"), *extra])  # fmt: skip
    assert code == 0
    out = capsys.readouterr().out
    assert f"wrote {tmp_path / 'run.mcap'}" in out
    recording = read_recording(tmp_path / "run.mcap")
    assert recording.settings["source"] == "control"
    assert recording.settings["summary"]["periods"] == 150
    assert recording.dq is not None  # the device measured q̇
    if with_log:
        (from_csv,) = load_records(log, ARM)
        (from_mcap,) = load_records(tmp_path / "run.mcap", ARM)
        np.testing.assert_array_equal(from_mcap.q, from_csv.q)
        np.testing.assert_array_equal(from_mcap.u, from_csv.u)
        np.testing.assert_allclose(from_mcap.t, from_csv.t, rtol=0, atol=0.5e-9)
    else:  # the log it was made from is gone, and was never announced
        assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"]
        assert "run.csv" not in out


def test_control_refuses_an_existing_mcap_and_leaves_nothing_when_the_run_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "run.mcap").write_bytes(b"keep")
    device = ["control", "--device", "udp://127.0.0.1:9", "--t-final", "0.1"]  # nobody there
    assert main([*device, "--mcap", str(tmp_path / "run.mcap")]) == 2
    assert "run.mcap exists already" in error_line(capsys)
    assert main([*device, "--mcap", str(tmp_path / "new.mcap")]) == 2
    assert "no measurement from the device" in error_line(capsys)
    # no MCAP file, and the log it would have been made from is gone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"]
    assert (tmp_path / "run.mcap").read_bytes() == b"keep"


# ---- softmpc reproduce --mcap -------------------------------------------------------------


@pytest.mark.timeout(300)
def test_reproduce_writes_each_run_as_mcap(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["reproduce", "--out", str(tmp_path / "results"), "--t-final", "0.05",
            "--no-replay", "--no-extended", "--no-actuation", "--no-nmpc",
            "--mcap", str(tmp_path / "mcap")]  # fmt: skip
    assert main(argv) == 0
    assert f"wrote 4 MCAP files to {tmp_path / 'mcap'}/" in capsys.readouterr().out
    names = sorted(p.name for p in (tmp_path / "mcap").iterdir())
    assert names == ["ramp_mpc.mcap", "ramp_pid.mcap", "sine_mpc.mcap", "sine_pid.mcap"]
    saved = SimulationResult.load_npz(tmp_path / "results" / "runs" / "ramp_mpc.npz")
    back = read_result(tmp_path / "mcap" / "ramp_mpc.mcap")
    np.testing.assert_array_equal(back.q, saved.q)
    np.testing.assert_array_equal(back.objective, saved.objective)
    assert read_recording(tmp_path / "mcap" / "ramp_mpc.mcap").settings["run"] == "ramp_mpc"
    assert main([*argv[:2], str(tmp_path / "other"), *argv[3:]]) == 2
    assert f"--mcap {tmp_path / 'mcap'} exists already" in error_line(capsys)
    assert not (tmp_path / "other").exists()


# ---- softmpc fit FILE.mcap|BAG_DIR --------------------------------------------------------


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Excited data of a stiffer arm as a CSV file and as the bag a ROS 2 bench records."""
    from ros_bags import write_bag

    from softmpc.ident.data import load_records
    from softmpc.ident.excite import excite

    folder = tmp_path_factory.mktemp("bench")
    excite(ARM.scaled(stiffness=1.25), "steps", t_final=1.0, seed=4).save_csv(folder / "d.csv")
    (record,) = load_records(folder / "d.csv", ARM)
    write_bag(folder / "bag", record)
    write_bag(folder / "two", record, joint_topics=("/a/joint_states", "/b/joint_states"))
    return folder


def test_fit_reads_a_bag_as_its_csv(bench: Path, capsys: pytest.CaptureFixture[str]) -> None:
    common = ["--fit", "stiffness:shared", "--max-evaluations", "15"]
    assert main(["fit", str(bench / "d.csv"), *common, "--out", str(bench / "csv")]) == 0
    assert main(["fit", str(bench / "bag"), "--joint-topic", "/finger/joint_states",
                 "--input-topic", "/finger/effort_commands", *common,
                 "--out", str(bench / "bagfit")]) == 0  # fmt: skip
    capsys.readouterr()
    values = [
        json.loads((bench / name / "fit.json").read_text())["parameters"]["stiffness:shared"]
        for name in ("csv", "bagfit")
    ]
    np.testing.assert_allclose(values[1]["value"], values[0]["value"], rtol=1e-9)
    np.testing.assert_allclose(values[1]["value"], 1.25, rtol=0.03)
    assert json.loads((bench / "bagfit" / "fit.json").read_text())["data"] == ["bag"]


def test_fit_refuses_bad_recordings_in_one_line_and_writes_nothing(
    bench: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = ["--out", str(tmp_path / "fit")]
    cases = [
        (["fit", str(bench / "bag"), *out], "no input topic /softmpc/command (topics: /finger"),
        (["fit", str(bench / "two"), "--input-topic", "/finger/effort_commands", *out],
         "2 sensor_msgs/msg/JointState topics (/a/joint_states, /b/joint_states) and none"),
        (["fit", str(bench / "bag"), "--joint-topic", "/nope", *out], "no joint topic /nope"),
        (["fit", str(bench / "d.csv"), "--joint-topic", "/j", *out],
         "--joint-topic and --input-topic apply to MCAP files and ROS 2 bag folders"),
    ]  # fmt: skip
    run = tmp_path / "run.mcap"
    dyn = softmpc.CurvatureDynamics(ARM)
    save_mcap(softmpc.simulate(dyn, softmpc.PID(dt=1e-3), softmpc.paper_ramp, 0.1), run, ARM)
    data = run.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    cases.append((["fit", str(tmp_path / "cut.mcap"), *out], "cut.mcap: cannot read it as an"))
    for argv, message in cases:
        assert main(argv) == 2, argv
        assert message in error_line(capsys)
        assert not (tmp_path / "fit").exists()


# ---- softmpc view FILE.mcap, softmpc view --foxglove --------------------------------------


class _FakeViewer:
    """Stands in for LiveViewer: records what it was asked to play."""

    played: ClassVar[list[object]] = []

    def __init__(self, arm: object, **kwargs: object) -> None:
        self.url = "http://127.0.0.1:7000/static/"

    def __enter__(self) -> _FakeViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def play(self, result: object, speed: float = 1.0, loop: bool = False) -> None:
        type(self).played.append(result)


def test_view_plays_a_recording_with_the_arm_it_carries(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import softmpc.viz.live

    arm = ARM.scaled(stiffness=2.0)
    dyn = softmpc.CurvatureDynamics(arm)
    result = softmpc.simulate(dyn, softmpc.PID(dt=1e-3), softmpc.paper_ramp, 0.05)
    save_mcap(result, tmp_path / "run.mcap", arm)
    drawn: list[object] = []

    class Viewer(_FakeViewer):
        def __init__(self, model: object, **kwargs: object) -> None:
            drawn.append(model)
            super().__init__(model)

    monkeypatch.setattr(Viewer, "played", [])
    monkeypatch.setattr(softmpc.viz.live, "LiveViewer", Viewer)
    assert main(["view", str(tmp_path / "run.mcap")]) == 0
    assert "http://127.0.0.1:7000/static/" in capsys.readouterr().out
    assert drawn == [arm]  # the arm attached to the recording
    (motion,) = Viewer.played
    np.testing.assert_array_equal(motion.q, result.q)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(motion.q_ref, result.q_ref)  # type: ignore[attr-defined]


def test_view_refuses_options_it_cannot_use(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", "--port", "9000"]) == 2
    assert "--port, --host and --allow-remote need --foxglove" in error_line(capsys)
    assert main(["view", "--foxglove", "--port", "70000"]) == 2
    assert "argument --port: expected a port in 0-65535, got '70000'" in error_line(capsys)
    assert main(["view", "--joint-topic", "/j"]) == 2
    assert "--joint-topic applies to a recording" in error_line(capsys)
    assert main(["view", "--foxglove", "--host", "0.0.0.0"]) == 2
    assert "loopback address (127.0.0.1) unless remote clients" in error_line(capsys)
    assert main(["view", "missing.mcap"]) == 2
    assert "missing.mcap: no such file or bag folder" in error_line(capsys)


@pytest.mark.parametrize("recorded", [False, True], ids=["simulated", "recording"])
def test_view_foxglove_streams_until_ctrl_c(tmp_path: Path, recorded: bool) -> None:
    pytest.importorskip("foxglove")
    from softmpc.viz.foxglove_client import collect

    argv = ["view", "--foxglove", "--port", "0", "--t-final", "0.1", "--loop"]
    if recorded:
        dyn = softmpc.CurvatureDynamics(ARM)
        result = softmpc.simulate(dyn, softmpc.PID(dt=1e-3), softmpc.paper_ramp, 0.1)
        save_mcap(result, tmp_path / "run.mcap", ARM)
        argv = ["view", str(tmp_path / "run.mcap"), "--foxglove", "--port", "0", "--loop"]
    process = subprocess.Popen(
        [sys.executable, "-m", "softmpc", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=Path(softmpc.__file__).resolve().parents[1],  # this test's softmpc
    )
    try:
        assert process.stdout is not None
        line = process.stdout.readline()
        assert line.startswith("foxglove: ws://127.0.0.1:"), line
        url = line.split()[1]
        stream = collect(url, 200)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, err
    assert err.strip() == "stopped"
    joints = stream.decoded("/joint_states")
    assert len(joints) > 10
    assert list(joints[0][1].name) == ["segment1", "segment2"]
