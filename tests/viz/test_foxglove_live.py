"""The live control loop's rows streamed to Foxglove (softmpc.viz.foxglove_live): a client
receives what the log's listener is given; the server process ends with its stream."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

import softmpc
from softmpc.realtime.log import RunLog
from softmpc.viz.foxglove_client import Stream, collect
from softmpc.viz.foxglove_live import LiveStream

ARM = softmpc.PAPER_ARM


def _refused(port: int) -> bool:
    with socket.socket() as probe:
        probe.settimeout(2.0)
        return probe.connect_ex(("127.0.0.1", port)) != 0


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_the_rows_a_log_writes_reach_a_client(tmp_path: Path) -> None:
    stream = LiveStream(ARM, n_u=2, torque_input=True, port=0)
    port = int(stream.url.rsplit(":", 1)[1])
    received: list[Stream] = []
    client = threading.Thread(target=lambda: received.append(collect(stream.url, 60)))
    client.start()
    time.sleep(1.0)  # the client connects and subscribes
    log = RunLog(tmp_path / "run.csv", n=2, n_u=2, torque_input=True, measured_dq=False,
                 listener=stream)  # fmt: skip
    sent = {}
    for k in range(80):
        t = 0.005 * k
        values = [t, 0.1 + t, 0.2 - t, 0.05, 0.06, *([0.0] * 4), k * 0.005, t, 2e-4, 1e-5, 0.0]
        command = [0.01 * k, -0.01 * k]
        log.sample(values, np.array(command))
        sent[round(t, 9)] = (values, command)
        time.sleep(0.01)
    log.finish({"periods": 80}, None)
    client.join(timeout=30)
    stream.close()
    stream.close()  # idempotent
    assert stream.dropped == 0
    (got,) = received
    topics = got.topics()
    assert {"/joint_states", "/softmpc/estimate", "/softmpc/timing/latency"} <= set(topics)
    joints = got.decoded("/joint_states")
    assert joints, "no JointState came"
    for stamp, message in joints:
        values, command = sent[round(stamp / 1e9, 9)]  # a row the log was given, at its time
        np.testing.assert_array_equal(message.position, values[1:3])
        np.testing.assert_array_equal(message.effort, command)  # the torque input
    assert _refused(port)


def test_the_server_ends_when_the_stream_closes() -> None:
    port = _free_port()
    with LiveStream(ARM, n_u=2, torque_input=True, port=port) as stream:
        assert stream.url == f"ws://127.0.0.1:{port}"
        assert not _refused(port)
    assert _refused(port)


CLIENT = """
import json, socket, sys, time
from softmpc.viz.foxglove_client import collect
port = int(sys.argv[1])
deadline = time.monotonic() + 30.0
while time.monotonic() < deadline:  # as soon as the server listens
    with socket.socket() as probe:
        if probe.connect_ex(("127.0.0.1", port)) == 0:
            break
    time.sleep(0.05)
stream = collect(f"ws://127.0.0.1:{port}", 40, timeout=20)
print(json.dumps([stamp for stamp, _ in stream.decoded("/joint_states")]))
"""


@pytest.mark.wall_clock
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_control_foxglove_streams_the_loop(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The client in a process of its own, so that only the loop and the simulated device
    share this process's interpreter."""
    import json
    import subprocess
    import sys

    from softmpc.cli import main
    from softmpc.io.mcap_log import read_recording
    from softmpc.model.plant import Plant
    from softmpc.realtime.simulated import SimulatedDevice

    port = _free_port()
    plant = Plant(softmpc.CurvatureDynamics(ARM))
    client = subprocess.Popen(
        [sys.executable, "-c", CLIENT, str(port)], stdout=subprocess.PIPE, text=True,
        cwd=Path(softmpc.__file__).resolve().parents[1],  # the softmpc this test imports
    )  # fmt: skip
    try:
        with SimulatedDevice(plant, rate=200.0, measure_dq=True, q0=[0.1, 0.1]) as device:
            argv = ["control", "--device", f"udp://127.0.0.1:{device.port}", "--rate", "200",
                    "--t-final", "1.5", "--watchdog", "100", "--foxglove",
                    "--foxglove-port", str(port), "--mcap", str(tmp_path / "run.mcap")]  # fmt: skip
            assert main(argv) == 0
        out, _ = client.communicate(timeout=30)
    finally:
        if client.poll() is None:
            client.kill()
            client.communicate()
    assert f"foxglove: ws://127.0.0.1:{port}" in capsys.readouterr().out
    stamps = json.loads(out)
    assert stamps  # how many depends on when the client came in (20 rows a second)
    recorded = set(np.round(read_recording(tmp_path / "run.mcap").t, 9))
    assert all(round(stamp / 1e9, 9) in recorded for stamp in stamps)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"]
    assert _refused(port)


def test_control_refuses_a_foxglove_port_without_foxglove(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from softmpc.cli import main

    argv = ["control", "--device", "udp://127.0.0.1:9", "--foxglove-port", "9000"]
    assert main(argv) == 2
    assert "--foxglove-port needs --foxglove" in capsys.readouterr().err
