"""The Foxglove viewer (softmpc.viz.foxglove): a WebSocket client on 127.0.0.1 subscribes and
decodes what it streams; the server ends with its viewer, on Ctrl-C and at the end."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

import softmpc
from softmpc.errors import InvalidParameterError
from softmpc.io import ros_messages as ros
from softmpc.io import run_topics as topics
from softmpc.io.mcap_log import save_mcap
from softmpc.sim.result import SimulationResult
from softmpc.viz.foxglove import FoxgloveViewer
from softmpc.viz.foxglove_client import collect
from softmpc.viz.foxglove_layout import SHIPPED, layout_json

ARM = softmpc.PAPER_ARM
PACKAGE_PARENT = Path(softmpc.__file__).resolve().parents[1]
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run() -> SimulationResult:
    dyn = softmpc.CurvatureDynamics(ARM)
    return softmpc.simulate(dyn, softmpc.PID(dt=1e-3), softmpc.paper_ramp, 0.1)


def _refused(port: int) -> bool:
    with socket.socket() as probe:
        probe.settimeout(2.0)
        return probe.connect_ex(("127.0.0.1", port)) != 0


def _played(play: Callable[[], object]) -> threading.Thread:
    thread = threading.Thread(target=play, daemon=True)
    thread.start()
    return thread


def test_a_client_receives_every_topic_and_decodes_it(run: SimulationResult) -> None:
    recording = topics.recording_from_result(run, ARM)
    expected = topics.topic_types(recording)
    total = sum(1 for _ in topics.messages(recording, ARM))
    with FoxgloveViewer(ARM, port=0) as viewer:
        assert viewer.url == f"ws://127.0.0.1:{viewer.port}"
        viewer.advertise(run)  # before the client connects
        thread = _played(lambda: viewer.play(run, wait=len(expected)))  # misses nothing
        stream = collect(viewer.url, total, linger=0.5)  # the last time announcement too
        thread.join(timeout=30)
        assert not thread.is_alive()
    assert stream.server["name"] == "softmpc"
    assert {t: c["schemaName"] for t, c in stream.topics().items()} == expected
    for topic, channel in stream.topics().items():
        assert channel["schema"] == ros.definition(expected[topic])
    assert len(stream.messages) == total
    joints = stream.decoded(topics.JOINT_STATES)
    assert [stamp for stamp, _ in joints] == [ros.nanoseconds(t) for t in run.t]
    positions = np.array([m.position for _, m in joints])
    np.testing.assert_array_equal(positions, run.q)
    assert list(joints[0][1].name) == ["segment1", "segment2"]
    tips = np.array([[m.point.x, m.point.y] for _, m in stream.decoded(topics.TIP)])
    np.testing.assert_array_equal(tips, run.tip)
    scene = stream.decoded(topics.SCENE)
    assert {m.ns for m in scene[-1][1].markers} == {"arm", "boundaries", "reference"}
    # the server's clock follows the run: the last time it announced is the last sample's
    assert stream.times[-1] == ros.nanoseconds(run.t[-1])
    assert _refused(viewer.port)


def test_a_recording_is_streamed_as_it_was_recorded(run: SimulationResult, tmp_path: Path) -> None:
    save_mcap(run, tmp_path / "run.mcap", ARM)
    with FoxgloveViewer(ARM, port=0) as viewer:
        recording = topics.recording_from_result(run, ARM)
        count = sum(1 for _ in topics.messages(recording, ARM))
        channels = len(topics.topic_types(recording))
        viewer.advertise(tmp_path / "run.mcap")
        thread = _played(lambda: viewer.play(tmp_path / "run.mcap", wait=channels))
        stream = collect(viewer.url, count)
        thread.join(timeout=30)
    np.testing.assert_array_equal(
        np.array([m.position for _, m in stream.decoded(topics.JOINT_STATES)]), run.q
    )
    assert len(stream.messages) == count


def test_stop_ends_a_looping_play_and_close_ends_the_server(run: SimulationResult) -> None:
    viewer = FoxgloveViewer(ARM, port=0)
    viewer.advertise(run)
    done: list[int] = []
    thread = _played(lambda: done.append(viewer.play(run, loop=True)))
    stream = collect(viewer.url, 400)
    assert len(stream.messages) == 400
    viewer.stop()
    thread.join(timeout=10)
    assert not thread.is_alive()
    assert done[0] >= 400
    viewer.close()
    viewer.close()  # idempotent
    assert viewer.closed
    assert _refused(viewer.port)


def test_the_server_listens_on_loopback_only_unless_asked() -> None:
    with pytest.raises(InvalidParameterError, match=r"loopback address \(127.0.0.1\) unless"):
        FoxgloveViewer(ARM, port=0, host="0.0.0.0")
    with pytest.raises(InvalidParameterError, match=r"port must be in \[0, 65535\]"):
        FoxgloveViewer(ARM, port=70000)


def test_no_client_means_nothing_is_sent(run: SimulationResult) -> None:
    with FoxgloveViewer(ARM, port=0) as viewer:
        assert not viewer.wait_for_client(timeout=0.2)
        threading.Timer(0.2, viewer.stop).start()
        assert viewer.play(run) == 0


SCRIPT = """
import sys
import softmpc
from softmpc.viz.foxglove import FoxgloveViewer
from softmpc.viz.foxglove_client import collect
from softmpc.viz.foxglove_layout import SHIPPED, layout_json
arm = softmpc.PAPER_ARM
dyn = softmpc.CurvatureDynamics(arm)
run = softmpc.simulate(dyn, softmpc.PID(dt=1e-3), softmpc.paper_ramp, 0.1)
with FoxgloveViewer(arm, port=0) as viewer:
    viewer.advertise(run)
    print(viewer.port, flush=True)
    try:
        viewer.play(run, loop=True)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        sys.exit(130)
"""


def test_ctrl_c_stops_the_play_and_the_server() -> None:
    process = subprocess.Popen(
        [sys.executable, "-c", SCRIPT],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=PACKAGE_PARENT,  # `python -c` imports the softmpc this test imports
    )
    try:
        assert process.stdout is not None
        port = int(process.stdout.readline())
        stream = collect(f"ws://127.0.0.1:{port}", 100)
        assert len(stream.messages) == 100
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, err
    assert out.strip() == "interrupted"
    assert _refused(port)


def test_the_shipped_layout_is_the_paper_arms_and_shows_its_topics(run: SimulationResult) -> None:
    text = (ROOT / SHIPPED).read_text(encoding="utf-8")
    assert text == layout_json(ARM), f"regenerate {SHIPPED} with softmpc.viz.foxglove_layout"
    document = json.loads(text)
    panels = document["configById"]
    assert sorted(k.split("!")[0] for k in panels) == ["3D", "Plot", "Plot", "Plot", "Plot"]
    kinds = topics.topic_types(topics.recording_from_result(run, ARM))
    kinds[topics.TIMING + "latency"] = kinds[topics.TIMING + "jitter"] = ros.SCALAR  # real time
    paths = [s["value"] for c in panels.values() for s in c.get("paths", [])]
    assert len(paths) == 4 + 2 + 4 + 3
    for path in paths:
        topic = max((t for t in kinds if path.startswith(t + ".")), key=len, default=None)
        assert topic is not None, f"{path} names no topic of a run"
    (scene,) = (c for k, c in panels.items() if k.startswith("3D"))
    assert kinds[next(iter(scene["topics"]))] == ros.MARKER_ARRAY
    leaves = []

    def walk(node: object) -> None:
        if isinstance(node, str):
            leaves.append(node)
        else:
            walk(node["first"])  # type: ignore[index]
            walk(node["second"])  # type: ignore[index]

    walk(document["layout"])
    assert sorted(leaves) == sorted(panels)
