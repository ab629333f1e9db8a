"""The live viewer (softmpc.viz.live): a meshcat server on 127.0.0.1 owned by LiveViewer.

Every test checks that no process it started is left running (viz_helpers); the browser
test of the live page (headless Chromium) is in test_viewer_browser.py.
"""

from __future__ import annotations

import _thread
import asyncio
import contextlib
import dataclasses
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
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import pytest
import umsgpack
from viz_helpers import (  # noqa: F401 - no_leftover_processes is a fixture
    ARM,
    BOX_FORCE,
    BOX_PAIR,
    BOX_POINT,
    OBJECT_START,
    make_contact_result,
    make_object_result,
    make_result,
    no_leftover_processes,
    object_pose,
)

import softmpc
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCError, SoftMPCTypeError
from softmpc.model.actuators import PressureLag
from softmpc.model.kinematics import tip_position
from softmpc.viz.environment import FORCE_SCALE
from softmpc.viz.live import LiveViewer
from softmpc.viz.scene import PIECES_PER_SEGMENT


@pytest.fixture
def live() -> Any:
    with LiveViewer(ARM) as v:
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


def test_live_server_runs_beside_the_package_it_imports(live: Any) -> None:
    # `python -c` puts its working folder first on sys.path: the folder holding the softmpc
    # package in use, so the server imports that same package.
    cwd = Path(psutil.Process(live.process.pid).cwd())
    assert cwd == Path(softmpc.__file__).resolve().parents[1]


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
        # Wait for the close handshake, so the socket is closed before the loop ends (a
        # socket left to the garbage collector is a ResourceWarning, an error here).
        with contextlib.suppress(asyncio.TimeoutError):
            while await asyncio.wait_for(connection.read_message(), timeout=1.0) is not None:
                pass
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
    assert f"/softmpc/arm/piece{n * PIECES_PER_SEGMENT - 1:03d}" in objects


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


def colour_messages(messages: list[dict[str, Any]]) -> dict[str, list[list[float]]]:
    """The ``color`` properties a browser receives, by path, in order."""
    found: dict[str, list[list[float]]] = {}
    for m in messages:
        if m["type"] == "set_property" and m["property"] == "color":
            found.setdefault(m["path"], []).append(m["value"])
    return found


def test_live_play_colours_the_segments_by_their_pressure() -> None:
    result = make_result(duration=0.3)
    z = np.zeros((result.t.shape[0], ARM.n_segments))
    z[:, 0] = np.minimum(150e3 * result.t / 0.2, 150e3)  # at p_max for the last 0.1 s
    arm = dataclasses.replace(ARM, actuator=PressureLag(p_max=150e3))
    pressurised = dataclasses.replace(result, z=z)
    red = [*(np.array([0xC8, 0x10, 0x2E]) / 255.0), 1.0]  # scene.PRESSURE_COLOR, opaque
    orange = [*(np.array([0xFF, 0x7A, 0x00]) / 255.0), 1.0]  # scene.ARM_COLOR
    base, tip = "/softmpc/arm/piece000", f"/softmpc/arm/piece{2 * PIECES_PER_SEGMENT - 1:03d}"
    with LiveViewer(arm) as live:
        assert colour_messages(asyncio.run(scene_messages(live.url))) == {}  # drawn at rest
        live.play(pressurised)
        live.play(pressurised, speed=2.0)  # the server keeps each property's last value only
        colours = colour_messages(asyncio.run(scene_messages(live.url)))
        assert set(colours) == {f"/softmpc/arm/piece{j:03d}" for j in range(PIECES_PER_SEGMENT)}
        assert all(len(values) == 1 for values in colours.values())
        np.testing.assert_allclose(colours[base][0], red, atol=1e-6)  # the last frame's
        assert tip not in colours  # never pressurised: never sent
        live.show([0.1, 0.1])  # a pose without a run: the rest colour again
        colours = colour_messages(asyncio.run(scene_messages(live.url)))
        np.testing.assert_allclose(colours[base][0], orange, atol=1e-6)


def test_live_play_draws_the_obstacles_and_the_force_arrows(live: Any) -> None:
    # Ends at 0.6 s, while the box pair touches (0.5-0.7 s): its arrow is shown last.
    live.play(make_contact_result(duration=0.6), speed=3.0)
    messages = asyncio.run(scene_messages(live.url))
    objects = {m["path"] for m in messages if m["type"] == "set_object"}
    assert {f"/softmpc/environment/obstacle{j}" for j in range(4)} <= objects
    assert {f"/softmpc/contact/force{p:02d}/head" for p in range(8)} <= objects
    transforms = {m["path"]: m["matrix"] for m in messages if m["type"] == "set_transform"}
    visible = {
        m["path"]: m["value"]
        for m in messages
        if m["type"] == "set_property" and m["property"] == "visible"
    }
    box = f"/softmpc/contact/force{BOX_PAIR:02d}"
    node = np.array(transforms[box]).reshape(4, 4).T
    np.testing.assert_allclose(node[:3, 3], BOX_POINT, atol=1e-7)  # the head at the point
    # +y along the force, stretched to the stated scale: 0.3 N.
    np.testing.assert_allclose(node[:3, 1], FORCE_SCALE * BOX_FORCE, atol=1e-7)
    assert visible[box] is True
    others = [f"/softmpc/contact/force{p:02d}" for p in range(8) if p != BOX_PAIR]
    assert not any(visible[p] for p in others)  # never touching: never shown
    # A free-space run played next: the obstacles and the arrows are gone.
    live.play(make_result(duration=0.2), speed=2.0)
    paths = {m["path"] for m in asyncio.run(scene_messages(live.url))}
    assert not any(p.startswith(("/softmpc/environment", "/softmpc/contact")) for p in paths)
    assert "/softmpc/arm/piece000" in paths


def test_live_play_moves_a_free_object(live: Any) -> None:
    result = make_object_result(duration=0.3)
    live.play(result, speed=3.0)
    messages = asyncio.run(scene_messages(live.url))
    transforms = {m["path"]: m["matrix"] for m in messages if m["type"] == "set_transform"}
    box = np.array(transforms["/softmpc/environment/obstacle4"]).reshape(4, 4).T
    x, y, theta = object_pose(result.t[-1:])[0]  # where the last sample left it
    np.testing.assert_allclose(box[:3, 3], [x, y, OBJECT_START[2]], atol=1e-7)
    turn = 0.4 + theta  # its start's own turn about z, and θ
    np.testing.assert_allclose(box[:2, 0], [math.cos(turn), math.sin(turn)], atol=1e-6)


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
    draw = live._draw  # every frame play shows goes through it

    def counting_draw(*args: Any, **kwargs: Any) -> None:
        draw(*args, **kwargs)
        frames.release()

    monkeypatch.setattr(live, "_draw", counting_draw)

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
        with LiveViewer(ARM) as v:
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
        with LiveViewer(ARM) as v:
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


def test_live_command_started_with_sigint_ignored_ends_on_ctrl_c(tmp_path: Path) -> None:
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
        command,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        # `python -m` puts its working folder first on sys.path: not a clone's softmpc/.
        cwd=tmp_path,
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
        with LiveViewer(ARM) as v:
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
    with LiveViewer(ARM, port=port, show_reference=False, show_rigid=True) as v:
        assert v.url == f"http://127.0.0.1:{port}/static/"
        with pytest.raises(ShapeError, match=r"q must have shape \(2,\), got \(3,\)"):
            v.show([0.0, 0.1, 0.2])
        with pytest.raises(InvalidParameterError, match="speed must be > 0"):
            v.play(make_result(duration=0.1), speed=0.0)
        v.show([0.2, 0.3])
    with pytest.raises(InvalidParameterError, match=r"port must be in \[1, 65535\], got 70000"):
        LiveViewer(ARM, port=70000)
    with pytest.raises(SoftMPCTypeError, match="port must be an integer"):
        LiveViewer(ARM, port="7000")
