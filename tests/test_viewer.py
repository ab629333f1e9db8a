"""The meshcat viewer: the self-contained HTML replay and the live viewer on 127.0.0.1.

The browser test (headless Chromium) is in test_viewer_browser.py.
"""

from __future__ import annotations

import _thread
import asyncio
import base64
import json
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
import types
import urllib.request
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import pytest
import umsgpack

import softmpc
from softmpc.errors import (
    InvalidParameterError,
    MissingDependencyError,
    ShapeError,
    SoftMPCError,
    SoftMPCTypeError,
)
from softmpc.model.arm import Segment, SoftArm
from softmpc.model.kinematics import segment_frames, tip_position
from softmpc.viz import viewer

ARM = softmpc.PAPER_ARM
MAX_REPLAY_BYTES = 5 * 1024 * 1024


# --- helpers ---------------------------------------------------------------------------


def make_result(
    arm: SoftArm = ARM, duration: float = 3.0, dt: float = 1e-3, *, rise: float = 1.0
) -> Any:
    """A result-like object from a kinematic trajectory: a ramp reference, a lagging arm.

    It is a softmpc.SimulationResult (all fields consistent with the trajectory), built
    from arrays instead of a simulation: these tests are about drawing, not dynamics.
    (Where softmpc.sim.loop is not there, a namespace with the same fields stands in.)
    """
    try:
        from softmpc.sim.result import SimulationResult as result_type
    except ImportError:
        result_type = types.SimpleNamespace
    t = np.arange(round(duration / dt) + 1) * dt
    target = np.linspace(0.35, 0.45, arm.n_segments)
    q_ref = np.minimum(t / rise, 1.0)[:, None] * target
    q = q_ref * (1.0 - np.exp(-5.0 * t))[:, None]
    dq = np.gradient(q, t, axis=0)
    tip = np.array([tip_position(qk, arm) for qk in q])
    tip_ref = np.array([tip_position(qk, arm) for qk in q_ref])
    return result_type(
        t=t,
        q=q,
        dq=dq,
        q_ref=q_ref,
        tau=np.zeros_like(q),
        tip=tip,
        tip_ref=tip_ref,
        objective=None,
        controller_time=np.zeros(t.shape[0] - 1),
        control_dt=dt,
        physics_dt=dt,
    )


def embedded_commands(html: str) -> list[dict[str, Any]]:
    """The meshcat commands a replay page feeds its viewer, decoded."""
    match = re.search(
        r'<script type="application/json" id="softmpc-commands">(.*?)</script>', html, re.S
    )
    assert match is not None, "the replay has no embedded command list"
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(match.group(1))]


def animation_of(commands: list[dict[str, Any]]) -> dict[str, Any]:
    found = [c for c in commands if c["type"] == "set_animation"]
    assert len(found) == 1, f"expected one set_animation command, got {len(found)}"
    return found[0]


def clips_by_path(animation: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {a["path"]: a["clip"] for a in animation["animations"]}


def track(clip: dict[str, Any], name: str) -> list[dict[str, Any]]:
    (found,) = [t for t in clip["tracks"] if t["name"] == name]
    return found["keys"]


class ReferenceCollector(HTMLParser):
    """Every attribute and every piece of style text of an HTML document."""

    def __init__(self) -> None:
        super().__init__()
        self.attributes: list[tuple[str, str, str]] = []
        self.styles: list[str] = []
        self.scripts_with_src = 0
        self._in_style = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            self.attributes.append((tag, name, value or ""))
            if name == "style":
                self.styles.append(value or "")
        if tag == "script" and any(name == "src" for name, _ in attrs):
            self.scripts_with_src += 1
        self._in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        self._in_style = False

    def handle_data(self, data: str) -> None:
        if self._in_style:
            self.styles.append(data)


def child_processes() -> set[int]:
    return {p.pid for p in psutil.Process().children(recursive=True)}


@pytest.fixture(autouse=True)
def no_leftover_processes():
    """Every viewer test ends every process it started (checked after the test)."""
    before = child_processes()
    yield
    deadline = time.monotonic() + 5.0
    while (left := child_processes() - before) and time.monotonic() < deadline:
        time.sleep(0.05)
    for pid in left:  # do not leak them into later tests, but fail this one
        try:
            psutil.Process(pid).kill()
        except psutil.NoSuchProcess:
            pass
    assert not left, f"processes left running after the test: {sorted(left)}"


@pytest.fixture(scope="module")
def result() -> Any:
    return make_result()


@pytest.fixture(scope="module")
def replay(result: Any) -> str:
    return viewer.replay_html(result, ARM)


# --- the replay: self-contained, animated, small ------------------------------------------


def test_replay_is_self_contained(replay: str) -> None:
    collector = ReferenceCollector()
    collector.feed(replay)
    collector.close()
    assert collector.scripts_with_src == 0
    external = re.compile(r"^\s*(https?:|//)", re.I)
    linking = {"src", "href", "action", "data", "poster", "srcset", "xlink:href"}
    assert [
        (tag, name, value)
        for tag, name, value in collector.attributes
        if name in linking and external.match(value)
    ] == []
    assert "<link" not in replay.lower()
    for style in collector.styles:
        assert not re.search(r"url\(\s*['\"]?\s*(https?:|//)", style, re.I), style
        assert "@import" not in style
    # The only absolute URLs anywhere (meshcat's bundle included) are XML namespace names,
    # which browsers never fetch.
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", replay))
    assert urls <= {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg"}, urls
    # meshcat's bundle is inlined.
    assert "MeshCat.Viewer" in replay
    assert "handle_command_bytearray" in replay


def test_replay_animation_has_every_frame_and_loops(replay: str, result: Any) -> None:
    fps = viewer.DEFAULT_FPS
    frames = math.ceil(3.0 * fps) + 1  # 91: both ends of [0, 3] s
    animation = animation_of(embedded_commands(replay))
    assert animation["options"]["play"] is True
    assert animation["options"]["repetitions"] == math.inf
    clips = clips_by_path(animation)
    n = ARM.n_segments
    moving = n * viewer.PIECES_PER_SEGMENT + n + 1  # arc pieces and boundaries, per chain
    assert sum(p.startswith("/softmpc/arm/") for p in clips) == moving
    assert sum(p.startswith("/softmpc/reference/") for p in clips) == moving
    assert len(clips) == 2 * moving
    for clip in clips.values():
        assert {t["name"] for t in clip["tracks"]} == {".position", ".quaternion"}
        keys = track(clip, ".position")
        assert [k["time"] for k in keys] == list(range(frames))
        # Real time: the last key is at 3 s.
        np.testing.assert_allclose(keys[-1]["time"] / clip["fps"], 3.0, rtol=1e-12)
    # The tip boundary follows the arm's tip, the reference tip the reference's.
    tip_keys = track(clips[f"/softmpc/arm/boundary{n}"], ".position")
    ref_keys = track(clips[f"/softmpc/reference/boundary{n}"], ".position")
    times = np.linspace(0.0, 3.0, frames)
    for k in (0, 30, frames - 1):
        q_k = [np.interp(times[k], result.t, result.q[:, i]) for i in range(n)]
        q_ref_k = [np.interp(times[k], result.t, result.q_ref[:, i]) for i in range(n)]
        np.testing.assert_allclose(tip_keys[k]["value"][:2], tip_position(q_k, ARM), atol=1e-7)
        np.testing.assert_allclose(ref_keys[k]["value"][:2], tip_position(q_ref_k, ARM), atol=1e-7)
    # The tip collar turns with the tip tangent: clockwise by the sum of the angles.
    quat = track(clips[f"/softmpc/arm/boundary{n}"], ".quaternion")[-1]["value"]
    total = float(np.sum(result.q[-1]))
    np.testing.assert_allclose(
        quat, [0.0, 0.0, -math.sin(total / 2), math.cos(total / 2)], atol=1e-6
    )


def test_replay_first_pose_is_set_before_playing(replay: str, result: Any) -> None:
    commands = embedded_commands(replay)
    transforms = {c["path"]: c["matrix"] for c in commands if c["type"] == "set_transform"}
    n = ARM.n_segments
    for i, frame in enumerate(segment_frames(result.q[0], ARM)):
        matrix = np.array(transforms[f"/softmpc/arm/boundary{i}"]).reshape(4, 4).T
        np.testing.assert_allclose(matrix[:2, 3], frame[:2, 2], atol=1e-7)
    assert f"/softmpc/arm/boundary{n}" in transforms
    # The set_animation command comes after every object it animates.
    order = [c["type"] for c in commands]
    assert order.index("set_animation") == len(order) - 1


def test_replay_size_within_5_mb_for_3_s(replay: str) -> None:
    size = len(replay.encode("utf-8"))  # 3 s at the default 30 fps: about 1.4 MB
    assert size < MAX_REPLAY_BYTES, f"{size} bytes"
    clip = next(iter(clips_by_path(animation_of(embedded_commands(replay))).values()))
    assert len(track(clip, ".position")) == math.ceil(3.0 * viewer.DEFAULT_FPS) + 1


def test_replay_geometry_comes_from_the_arm() -> None:
    arm = SoftArm(
        segments=(
            Segment(length=0.05, mass=0.01, stiffness=0.1, damping=0.001, radius=0.004),
            Segment(length=0.09, mass=0.02, stiffness=0.1, damping=0.001, radius=0.011),
            Segment(length=0.03, mass=0.01, stiffness=0.1, damping=0.001, radius=0.006),
        )
    )
    commands = embedded_commands(viewer.replay_html(make_result(arm, duration=0.2), arm))
    cylinders = {
        c["path"]: c["object"]["geometries"][0]
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith("/softmpc/arm/piece")
    }
    pieces = viewer.PIECES_PER_SEGMENT
    assert len(cylinders) == 3 * pieces
    for j, geometry in enumerate(cylinders[p] for p in sorted(cylinders)):
        seg = arm.segments[j // pieces]
        assert geometry["type"] == "CylinderGeometry"
        np.testing.assert_allclose(geometry["radiusTop"], seg.radius, rtol=1e-6)
        np.testing.assert_allclose(geometry["height"], seg.length / pieces, rtol=1e-6)
    assert all("/softmpc/arm/boundary" + str(i) in {c["path"] for c in commands} for i in range(4))
    material = next(
        c for c in commands if c["path"] == "/softmpc/arm/piece000" and c["type"] == "set_object"
    )["object"]["materials"][0]
    assert material["color"] == viewer.ARM_COLOR


def test_replay_arc_pieces_lie_on_the_arc(result: Any, replay: str) -> None:
    clips = clips_by_path(animation_of(embedded_commands(replay)))
    pieces = viewer.PIECES_PER_SEGMENT
    points = softmpc.model.kinematics.arc_points(result.q[-1], ARM, pieces)
    for j in range(ARM.n_segments * pieces):
        value = track(clips[f"/softmpc/arm/piece{j:03d}"], ".position")[-1]["value"]
        np.testing.assert_allclose(value[:2], 0.5 * (points[j] + points[j + 1]), atol=1e-7)
        np.testing.assert_allclose(value[2], 0.0, atol=1e-12)


def test_replay_trace_is_the_tip_path(replay: str, result: Any) -> None:
    commands = {c["path"]: c for c in embedded_commands(replay) if c["type"] == "set_object"}
    line = commands["/softmpc/trace/tip"]["object"]
    assert line["object"]["type"] == "Line"
    packed = line["geometries"][0]["data"]["attributes"]["position"]["array"]
    vertices = np.frombuffer(packed.data, dtype=np.float32).reshape(-1, 3)
    np.testing.assert_allclose(vertices[0, :2], result.tip[0], atol=1e-7)
    np.testing.assert_allclose(vertices[-1, :2], result.tip[-1], atol=1e-7)
    middle = vertices.shape[0] // 2
    nearest = np.min(np.linalg.norm(result.tip - vertices[middle, :2], axis=1))
    assert nearest < 1e-7
    assert "/softmpc/trace/reference" in commands


def test_replay_options_drop_what_they_say(result: Any) -> None:
    html = viewer.replay_html(result, ARM, show_reference=False, show_trace=False, fps=5.0)
    paths = {c["path"] for c in embedded_commands(html)}
    assert not any(p.startswith("/softmpc/reference") for p in paths)
    assert not any(p.startswith("/softmpc/trace") for p in paths)
    # A result without a reference: no ghost is animated.
    bare = types.SimpleNamespace(t=result.t, q=result.q)
    clips = clips_by_path(animation_of(embedded_commands(viewer.replay_html(bare, ARM, fps=5.0))))
    assert clips
    assert not any(p.startswith("/softmpc/reference") for p in clips)


def test_replay_rigid_equivalent_through_pinocchio(result: Any) -> None:
    html = viewer.replay_html(result, ARM, show_rigid=True, fps=10.0)
    commands = embedded_commands(html)
    clips = clips_by_path(animation_of(commands))
    q_end = result.q[-1]
    frames = segment_frames(q_end, ARM)[:, :2, 2]
    # The point-mass spheres of the URDF sit at the chord midpoints of the arcs.
    for i in range(ARM.n_segments):
        path = f"/softmpc/rigid/rppr/visuals/seg{i}_mass_0"
        value = track(clips[path], ".position")[-1]["value"]
        np.testing.assert_allclose(value[:2], 0.5 * (frames[i] + frames[i + 1]), atol=1e-6)
    spheres = [
        c
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith("/softmpc/rigid/rppr/visuals/seg")
    ]
    assert len(spheres) == 3 * ARM.n_segments  # two chord rods and a mass per segment


def test_replay_rejects_bad_results() -> None:
    good = make_result(duration=0.1)
    with pytest.raises(SoftMPCTypeError, match="result must have attribute 'q'"):
        viewer.replay_html(types.SimpleNamespace(t=good.t), ARM)
    with pytest.raises(ShapeError, match=r"result.q must have shape \(101, 2\), got \(101, 3\)"):
        viewer.replay_html(types.SimpleNamespace(t=good.t, q=np.zeros((101, 3))), ARM)
    with pytest.raises(ShapeError, match=r"result.q_ref must have shape \(101, 2\)"):
        viewer.replay_html(types.SimpleNamespace(t=good.t, q=good.q, q_ref=good.q[:-1]), ARM)
    t_bad = good.t.copy()
    t_bad[50] = t_bad[49]
    with pytest.raises(InvalidParameterError, match=r"strictly increasing, got t\[49\]"):
        viewer.replay_html(types.SimpleNamespace(t=t_bad, q=good.q), ARM)
    with pytest.raises(InvalidParameterError, match="at least 2 samples"):
        viewer.replay_html(types.SimpleNamespace(t=good.t[:1], q=good.q[:1]), ARM)
    with pytest.raises(InvalidParameterError, match=r"fps must be > 0 \[1/s\], got -1.0"):
        viewer.replay_html(good, ARM, fps=-1.0)
    with pytest.raises(SoftMPCTypeError, match="arm must be a SoftArm"):
        viewer.replay_html(good, "paper")


def test_missing_meshcat_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "meshcat", None)
    with pytest.raises(MissingDependencyError, match="pip install meshcat"):
        viewer.replay_html(make_result(duration=0.1), ARM)
    with pytest.raises(MissingDependencyError, match="pip install meshcat"):
        viewer.LiveViewer(ARM)


# --- atomic write ---------------------------------------------------------------------------


def test_write_replay_writes_the_page(tmp_path: Path, result: Any, replay: str) -> None:
    path = viewer.write_replay(result, ARM, tmp_path / "sub" / "replay.html")
    assert path == tmp_path / "sub" / "replay.html"
    written = path.read_text(encoding="utf-8")
    # Same page as replay_html, up to meshcat's random object uuids.
    uuid = re.compile(rb"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
    assert len(written) == len(replay)
    written_cmds = embedded_commands(written)
    replay_cmds = embedded_commands(replay)
    assert [c["type"] for c in written_cmds] == [c["type"] for c in replay_cmds]
    assert uuid.sub(b"", umsgpack.packb(written_cmds[-1])) == uuid.sub(
        b"", umsgpack.packb(replay_cmds[-1])
    )
    assert sorted(p.name for p in path.parent.iterdir()) == ["replay.html"]


def test_write_replay_replaces_only_when_complete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "replay.html"
    target.write_text("old replay", encoding="utf-8")
    real_replace = os.replace
    seen: list[str] = []

    def checking_replace(src: Any, dst: Any) -> None:
        # At the moment of the move the new page is complete and the old one untouched.
        seen.append(Path(dst).read_text(encoding="utf-8"))
        assert Path(src).read_text(encoding="utf-8").rstrip().endswith("</html>")
        real_replace(src, dst)

    monkeypatch.setattr(viewer.os, "replace", checking_replace)
    viewer.write_replay(make_result(duration=0.1), ARM, target, fps=10.0)
    assert seen == ["old replay"]
    assert target.read_text(encoding="utf-8").rstrip().endswith("</html>")


def test_write_replay_failure_midway_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "replay.html"
    target.write_text("old replay", encoding="utf-8")

    def disk_full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(viewer.os, "fsync", disk_full)
    with pytest.raises(InvalidParameterError, match=r"cannot write replay .*No space left"):
        viewer.write_replay(make_result(duration=0.1), ARM, target, fps=10.0)
    assert target.read_text(encoding="utf-8") == "old replay"
    assert [p.name for p in tmp_path.iterdir()] == ["replay.html"]  # no partial file left


def test_write_replay_bad_result_writes_nothing(tmp_path: Path) -> None:
    target = tmp_path / "replay.html"
    with pytest.raises(SoftMPCTypeError):
        viewer.write_replay(object(), ARM, target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


# --- the live viewer --------------------------------------------------------------------------


@pytest.fixture
def live() -> Any:
    with viewer.LiveViewer(ARM) as v:
        yield v
    assert v.closed


def listening_addresses(pid: int) -> list[tuple[str, int]]:
    return [
        (c.laddr.ip, c.laddr.port)
        for c in psutil.Process(pid).net_connections(kind="inet")
        if c.status == psutil.CONN_LISTEN
    ]


def test_live_server_listens_on_loopback_only(live: Any) -> None:
    addresses = listening_addresses(live.process.pid)
    assert len(addresses) == 2  # the web page/websocket and the zmq command socket
    assert {ip for ip, _ in addresses} == {"127.0.0.1"}
    port = int(re.fullmatch(r"http://127\.0\.0\.1:(\d+)/static/", live.url).group(1))
    assert port in {p for _, p in addresses}


def test_live_page_is_served(live: Any) -> None:
    with urllib.request.urlopen(live.url, timeout=10) as response:
        assert response.status == 200
        page = response.read().decode("utf-8")
    assert "MeshCat.Viewer" in page
    bundle_url = live.url + "main.min.js"
    with urllib.request.urlopen(bundle_url, timeout=10) as response:
        assert response.status == 200
        assert len(response.read()) > 100_000


async def scene_messages(url: str) -> list[dict[str, Any]]:
    """What a browser receives on connecting: the server's scene, as meshcat commands."""
    import tornado.websocket

    port = int(re.search(r":(\d+)/", url).group(1))
    connection = await tornado.websocket.websocket_connect(f"ws://127.0.0.1:{port}/")
    messages = []
    try:
        while True:
            try:
                message = await asyncio.wait_for(connection.read_message(), timeout=1.0)
            except asyncio.TimeoutError:
                break
            if message is None:
                break
            messages.append(umsgpack.unpackb(message))
    finally:
        connection.close()
    return messages


def test_live_show_reaches_a_browser(live: Any) -> None:
    q, q_ref = np.array([0.4, -0.2]), np.array([0.1, 0.3])
    live.show(q, q_ref)
    messages = asyncio.run(scene_messages(live.url))
    transforms = {m["path"]: m["matrix"] for m in messages if m["type"] == "set_transform"}
    n = ARM.n_segments
    tip = np.array(transforms[f"/softmpc/arm/boundary{n}"]).reshape(4, 4).T
    ghost_tip = np.array(transforms[f"/softmpc/reference/boundary{n}"]).reshape(4, 4).T
    np.testing.assert_allclose(tip[:2, 3], tip_position(q, ARM), atol=1e-7)
    np.testing.assert_allclose(ghost_tip[:2, 3], tip_position(q_ref, ARM), atol=1e-7)
    objects = {m["path"] for m in messages if m["type"] == "set_object"}
    assert f"/softmpc/arm/piece{n * viewer.PIECES_PER_SEGMENT - 1:03d}" in objects


def test_live_play_runs_in_real_time(live: Any) -> None:
    result = make_result(duration=0.6, dt=1e-3)
    start = time.monotonic()
    live.play(result)
    elapsed = time.monotonic() - start
    assert 0.6 <= elapsed < 0.6 + 1.5, elapsed
    start = time.monotonic()
    live.play(result, speed=3.0)
    elapsed = time.monotonic() - start
    assert 0.2 <= elapsed < 0.2 + 1.5, elapsed
    messages = asyncio.run(scene_messages(live.url))
    transforms = {m["path"]: m["matrix"] for m in messages if m["type"] == "set_transform"}
    tip = np.array(transforms[f"/softmpc/arm/boundary{ARM.n_segments}"]).reshape(4, 4).T
    np.testing.assert_allclose(tip[:2, 3], result.tip[-1], atol=1e-7)  # ends on the last sample
    assert "/softmpc/trace/tip" in {m["path"] for m in messages if m["type"] == "set_object"}


def test_live_loop_stops_on_request(live: Any) -> None:
    result = make_result(duration=0.2, dt=1e-2)
    timer = threading.Timer(0.7, live.stop)
    timer.start()
    start = time.monotonic()
    live.play(result, loop=True)
    timer.join()
    assert 0.7 <= time.monotonic() - start < 2.5  # looped past its 0.2 s, then stopped


def ctrl_c_while_playing(
    live: Any, monkeypatch: pytest.MonkeyPatch, press: Any = _thread.interrupt_main
) -> threading.Thread:
    """A thread that presses Ctrl-C (``press()``) once ``live.play`` has shown a few frames.

    If play has not ended 5 s after the press, the thread stops the viewer instead: a
    Ctrl-C that does not work then fails the test (no KeyboardInterrupt) and never hangs it.
    """
    frames = threading.Semaphore(0)
    show = live.show

    def counting_show(*args: Any, **kwargs: Any) -> None:
        show(*args, **kwargs)
        frames.release()

    monkeypatch.setattr(live, "show", counting_show)

    def press_ctrl_c() -> None:
        for _ in range(3):
            if not frames.acquire(timeout=30.0):
                break
        press()
        deadline = time.monotonic() + 5.0
        while not live.closed and time.monotonic() < deadline:
            time.sleep(0.05)
        live.stop()

    thread = threading.Thread(target=press_ctrl_c, daemon=True)
    thread.start()
    return thread


def test_live_ctrl_c_during_play_ends_the_server(monkeypatch: pytest.MonkeyPatch) -> None:
    result = make_result(duration=0.2, dt=1e-2)
    with pytest.raises(KeyboardInterrupt):  # noqa: PT012 - the with block is the subject
        with viewer.LiveViewer(ARM) as v:
            pid = v.process.pid
            presser = ctrl_c_while_playing(v, monkeypatch)
            v.play(result, loop=True)
    presser.join()
    assert v.closed
    assert not psutil.pid_exists(pid)


@pytest.fixture
def sigint_handler() -> Any:
    """Lets a test set SIGINT's handler; the suite's own handler is put back afterwards."""
    original = signal.getsignal(signal.SIGINT)
    yield
    signal.signal(signal.SIGINT, original)


def real_sigint() -> None:
    os.kill(os.getpid(), signal.SIGINT)


@pytest.mark.parametrize(
    ("disposition", "press"),
    [
        # A process started with SIGINT ignored, as a shell starts a background job: a
        # real SIGINT, as Ctrl-C sends it.
        pytest.param(signal.SIG_IGN, real_sigint, id="ignored"),
        # SIGINT left at the system default by earlier code. interrupt_main() stands in for
        # Ctrl-C: were play not to take the signal over, a real SIGINT would end pytest.
        pytest.param(signal.SIG_DFL, _thread.interrupt_main, id="default"),
    ],
)
def test_live_ctrl_c_ends_a_looping_play_whatever_sigint_was(
    monkeypatch: pytest.MonkeyPatch, sigint_handler: None, disposition: Any, press: Any
) -> None:
    signal.signal(signal.SIGINT, disposition)
    result = make_result(duration=0.2, dt=1e-2)
    with pytest.raises(KeyboardInterrupt):  # noqa: PT012 - the with block is the subject
        with viewer.LiveViewer(ARM) as v:
            pid = v.process.pid
            presser = ctrl_c_while_playing(v, monkeypatch, press)
            v.play(result, loop=True)
    presser.join()
    assert v.closed
    assert not psutil.pid_exists(pid)
    assert signal.getsignal(signal.SIGINT) == disposition  # play put the handler back


def test_live_play_keeps_a_handler_installed_from_python(live: Any, sigint_handler: None) -> None:
    def handler(signum: int, frame: Any) -> None:
        raise AssertionError("not called: no SIGINT here")

    signal.signal(signal.SIGINT, handler)
    live.play(make_result(duration=0.1, dt=1e-2))
    assert signal.getsignal(signal.SIGINT) is handler


def test_live_command_started_with_sigint_ignored_ends_on_ctrl_c() -> None:
    """``softmpc view --loop`` as a shell's background job: SIGINT ignored from the start.

    ``trap "" INT`` makes sh ignore SIGINT, and a signal ignored stays ignored across exec,
    so Python starts with it ignored, exactly as a job started with ``&`` does.
    """
    command = [
        "sh",
        "-c",
        'trap "" INT; exec "$0" "$@"',
        sys.executable,
        "-m",
        "softmpc",
        "view",
        "--scenario",
        "sine",
        "--controller",
        "pid",
        "--t-final",
        "0.2",
        "--loop",
    ]
    process = subprocess.Popen(
        command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        assert process.stdout is not None
        ready = select.select([process.stdout], [], [], 60.0)[0]
        line = process.stdout.readline().decode() if ready else ""
        assert line.startswith("viewer: http://127.0.0.1:"), line
        (server,) = psutil.Process(process.pid).children()
        time.sleep(0.5)  # well into the looping play
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, err.decode()
    assert "stopped" in err.decode()
    # The server (in a session of its own, so no longer this test's descendant once its
    # parent is gone) was ended by the command, not left to notice that it is orphaned.
    assert not psutil.pid_exists(server.pid)


def test_live_close_on_exception_and_twice() -> None:
    with pytest.raises(RuntimeError, match="boom"):  # noqa: PT012
        with viewer.LiveViewer(ARM) as v:
            pid = v.process.pid
            raise RuntimeError("boom")
    assert not psutil.pid_exists(pid)
    v.close()  # idempotent
    with pytest.raises(SoftMPCError, match="LiveViewer is closed"):
        v.show([0.0, 0.0])


def test_live_explicit_port_and_bad_input() -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with viewer.LiveViewer(ARM, port=port, show_reference=False, show_rigid=True) as v:
        assert v.url == f"http://127.0.0.1:{port}/static/"
        with pytest.raises(ShapeError, match=r"q must have shape \(2,\), got \(3,\)"):
            v.show([0.0, 0.1, 0.2])
        with pytest.raises(InvalidParameterError, match="speed must be > 0"):
            v.play(make_result(duration=0.1), speed=0.0)
        v.show([0.2, 0.3])
    with pytest.raises(InvalidParameterError, match=r"port must be in \[1, 65535\], got 70000"):
        viewer.LiveViewer(ARM, port=70000)
    with pytest.raises(SoftMPCTypeError, match="port must be an integer"):
        viewer.LiveViewer(ARM, port="7000")
