"""The live viewer: a meshcat server on 127.0.0.1 that a browser watches while Python plays.

:class:`LiveViewer` starts its own meshcat server process, meshcat's ZMQ/WebSocket bridge
with its web page, websocket and zmq command socket all bound to 127.0.0.1 only, sends it
the scene (:class:`~softmpc.viz.scene.ArmScene`) and poses over zmq, and ends it on
:meth:`LiveViewer.close` (a ``with`` block does that, also on an exception or Ctrl-C); the
server also ends by itself once its parent process is gone. meshcat 0.3.2's own launcher
listens on every interface and leaves its process behind, so it is not used.

A played run through pressure chambers colours each segment with its gauge pressure, as
the replay does (:func:`~softmpc.viz.scene.pressure_color`), by meshcat ``color``
properties sent when a piece's colour changes. A played run among obstacles
(``result.contacts``) shows the obstacles and the contact forces as arrows
(:mod:`softmpc.viz.environment`), as the replay does, the slab of a plane sized from the
viewer's framing of the arm's workspace.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from pathlib import Path
from typing import Any

import meshcat.visualizer
import numpy as np
import numpy.typing as npt
import zmq

from softmpc._validation import as_vector, positive
from softmpc.errors import (
    SoftMPCError,
)
from softmpc.model.actuators import Actuator
from softmpc.model.arm import SoftArm
from softmpc.model.hybrid import HybridRobot
from softmpc.viz._commands import pack
from softmpc.viz.environment import ContactDrawing, stretched
from softmpc.viz.robot_scene import robot_scene
from softmpc.viz.scene import ArmScene, pressure_color
from softmpc.viz.server import LOOPBACK, check_port, ctrl_c_raises, read_announced, stop_process
from softmpc.viz.trajectory import ReplayTrajectory

__all__ = ["LIVE_FPS", "LOOPBACK", "LiveViewer"]

LIVE_FPS = 30.0
"""Frames per second the live viewer sends while playing (each frame is ~60 commands)."""

_SERVER_START_TIMEOUT = 30.0  # [s]
_REQUEST_TIMEOUT = 10.0  # [s] for one command to the server
_PARENT_POLL = 0.5  # [s] the server checks this often that its parent still lives
# The folder that holds this softmpc package: the server runs there (see LiveViewer).
_PACKAGE_PARENT = Path(__file__).resolve().parents[2]


def _serve() -> None:
    """Entry point of the server process: meshcat's ZMQ/WebSocket bridge on 127.0.0.1.

    Arguments (sys.argv): the web port (0 picks a free one) and the parent's pid. Prints
    ``zmq_url=...`` and ``web_url=...`` once listening; stops when the parent is gone.
    """
    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    import umsgpack
    from meshcat.servers.zmqserver import ZMQWebSocketBridge, find_node

    port, parent = int(sys.argv[1]), int(sys.argv[2])
    bound: list[int] = []

    class LoopbackBridge(ZMQWebSocketBridge):
        def make_app(self) -> Any:
            app = super().make_app()

            def listen(port: int, **kwargs: Any) -> Any:
                # meshcat's bridge calls app.listen(port), which binds every interface.
                sockets = tornado.netutil.bind_sockets(port, address=LOOPBACK)
                server = tornado.httpserver.HTTPServer(app, **kwargs)
                server.add_sockets(sockets)
                bound.append(sockets[0].getsockname()[1])
                return server

            app.listen = listen
            return app

        def handle_zmq(self, frames: list[bytes]) -> None:
            super().handle_zmq(frames)
            if frames[0] == b"set_property" and len(frames) == 3:
                # meshcat's bridge keeps every property ever set, to replay them to each
                # browser that connects: keep the last value of each, or a looping play
                # (colours, the ghost's visibility) would grow the server without bound.
                path = [part for part in frames[1].decode("utf-8").split("/") if part]
                node = find_node(self.tree, path)
                latest = {umsgpack.unpackb(data)["property"]: data for data in node.properties}
                node.properties = list(latest.values())

    bridge = LoopbackBridge(zmq_url=f"tcp://{LOOPBACK}:*", host=LOOPBACK, port=port)
    bridge.zmq_url = bridge.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
    bridge.fileserver_port = bound[0]
    bridge.web_url = f"http://{LOOPBACK}:{bound[0]}/static/"
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)

    def orphaned() -> None:
        if os.getppid() != parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(orphaned, _PARENT_POLL * 1000.0).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


class _Connection:
    """A meshcat window that sends each command to the server over zmq (REQ/REP)."""

    def __init__(self, zmq_url: str, timeout: float) -> None:
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.REQ)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))
        self._socket.setsockopt(zmq.SNDTIMEO, int(timeout * 1000))
        self._socket.connect(zmq_url)
        self._timeout = timeout

    def send(self, command: Any) -> None:
        data = command.lower()
        try:
            self._socket.send_multipart(
                [data["type"].encode("utf-8"), data["path"].encode("utf-8"), pack(command)]
            )
            self._socket.recv()
        except zmq.Again as exc:
            raise SoftMPCError(
                f"the meshcat server did not answer within {self._timeout} s"
            ) from exc

    def close(self) -> None:
        self._socket.close(linger=0)
        self._context.term()


class LiveViewer:
    """A meshcat viewer in the browser, served from 127.0.0.1 by a process this object owns.

    Use it as a context manager, which ends the server on leaving (also on an exception or
    Ctrl-C)::

        with LiveViewer(arm) as viewer:
            print(viewer.url)          # open it in a browser on this machine
            viewer.play(result, loop=True)

    Args:
        arm: the arm to draw; all sizes come from it. Or a
            :class:`~softmpc.model.hybrid.HybridRobot`: the robot with its own meshes and
            the arm carried by its mount (:class:`~softmpc.viz.robot_scene.RobotScene`;
            ``show_rigid`` does not apply); poses then take q = (q_rigid, q_soft).
        port: the web port on 127.0.0.1, or None for a free one.
        show_reference: draw the reference as a translucent ghost.
        show_trace: draw the whole tip path of a played result.
        show_rigid: also draw the rigid RPPR equivalent (Pinocchio's MeshcatVisualizer).

    Attributes:
        url: the viewer's web address, ``http://127.0.0.1:PORT/static/``.
        process: the server process (None once closed).

    Raises:
        SoftMPCError: the server did not start.
    """

    def __init__(
        self,
        arm: SoftArm | HybridRobot,
        *,
        port: int | None = None,
        show_reference: bool = True,
        show_trace: bool = True,
        show_rigid: bool = False,
    ) -> None:
        self._scene: Any = (
            ArmScene(
                arm, show_reference=show_reference, show_trace=show_trace, show_rigid=show_rigid
            )
            if isinstance(arm, SoftArm)
            else robot_scene(arm, show_reference=show_reference, show_trace=show_trace)
        )
        web_port = 0 if port is None else check_port(port)
        self._stop = threading.Event()
        self._connection: _Connection | None = None
        self._colors: dict[str, list[float]] = {}  # the last colour sent to each piece
        self._drawing: ContactDrawing | None = None  # the obstacles of the run played last
        self._shown: dict[str, bool] = {}  # whether each force arrow is visible
        log = tempfile.TemporaryFile()
        self.process: subprocess.Popen[bytes] | None = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "from softmpc.viz.live import _serve; _serve()",
                str(web_port),
                str(os.getpid()),
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            bufsize=0,  # unbuffered: select() below must see every line still unread
            stderr=log,
            start_new_session=True,  # Ctrl-C reaches this process, which then ends the server
            # `python -c` puts its working folder first on sys.path: run it in the folder
            # that holds this very softmpc package, so the server imports it (and not, say,
            # the unbuilt softmpc/ of a clone the user happens to be in).
            cwd=_PACKAGE_PARENT,
        )
        self._finalizer = weakref.finalize(self, stop_process, self.process, log)
        try:
            urls = read_announced(
                self.process, log, ("zmq_url", "web_url"), _SERVER_START_TIMEOUT, "meshcat server"
            )
            self.url: str = urls["web_url"]
            self._connection = _Connection(urls["zmq_url"], _REQUEST_TIMEOUT)
            self._vis = meshcat.Visualizer(window=self._connection)
            self._scene.draw(self._vis)
            self._scene.frame(self._vis, self._scene.workspace_points())
            self.show(self._scene.rest())
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has ended the server."""
        return self.process is None

    def _require_open(self) -> Any:
        if self.closed:
            raise SoftMPCError("the LiveViewer is closed")
        return self._vis

    def show(self, q: npt.ArrayLike, q_ref: npt.ArrayLike | None = None) -> None:
        """Draw the arm at bending angles q, and the reference ghost at q_ref if given.

        Args:
            q: bending angles, shape (n,), [rad].
            q_ref: reference bending angles, shape (n,), [rad], or None to hide the ghost.
        """
        self._require_open()
        n = self._scene.n
        qv = as_vector(q, "q", n)
        qr = None if q_ref is None else as_vector(q_ref, "q_ref", n)
        self._draw(qv, qr, np.zeros(self._scene.arm.n_segments))

    def _draw(self, q: np.ndarray, q_ref: np.ndarray | None, load: np.ndarray) -> None:
        """Pose the arm (and ghost) and colour its segments by ``load`` (pressure/full scale)."""
        vis = self._require_open()
        for path, pose in self._scene.poses(q, q_ref):
            vis[path].set_transform(pose)
        self._scene.set_visible_reference(vis, q_ref is not None)
        for path, rgb in self._scene.piece_colors(load):
            color = _screen_color(rgb)
            if self._colors.get(path, _REST_COLOR) != color:  # sent only when it changes
                vis[path].set_property("color", color)
                self._colors[path] = color

    def play(
        self,
        result: Any,
        speed: float = 1.0,
        loop: bool = False,
        actuator: Actuator | None = None,
    ) -> None:
        """Play ``result`` at ``speed`` times real time, :data:`LIVE_FPS` frames a second.

        Returns when the motion has played once (``loop=False``), or when :meth:`stop` is
        called from another thread. Ctrl-C raises KeyboardInterrupt out of it, also in a
        process that started with SIGINT ignored (as a shell's background job does); the
        previous SIGINT handler is back when it returns.

        Args:
            result: a SimulationResult or any object with ``t``, ``q`` (and ``q_ref``).
            speed: playback speed, 1 for real time.
            loop: start over at the end, until stopped.
            actuator: the actuator the run was driven through (None: the arm's own); for
                pressure chambers each segment's colour follows its gauge pressure, as in
                :func:`~softmpc.viz.replay.replay_html`.
        """
        vis = self._require_open()
        rate = positive(speed, "speed")
        trajectory = self._scene.trajectory(result, actuator)
        self._scene.draw_traces(vis, trajectory.q, trajectory.q_ref)
        self._draw_environment(vis, trajectory)
        self._stop.clear()
        with ctrl_c_raises():
            while True:
                self._play_once(trajectory, rate)
                if not loop or self._stop.is_set():
                    return

    def _draw_environment(self, vis: Any, trajectory: ReplayTrajectory) -> None:
        """Replace the obstacles and force arrows by those of ``trajectory`` (if any)."""
        if self._drawing is not None:
            self._drawing.delete(vis)
            self._drawing, self._shown = None, {}
        if trajectory.contacts is not None:
            self._drawing = self._scene.draw_environment(
                vis, trajectory.contacts, self._scene.workspace_points()
            )

    def _draw_arrows(self, force: np.ndarray, point: np.ndarray, active: np.ndarray) -> None:
        """Pose the force arrows at one sample (force, point (k, 3), active (k,))."""
        vis = self._require_open()
        if self._drawing is None:
            return
        for path, pose, length, shown in self._drawing.arrows(force, point, active):
            if shown or self._shown.get(path, False):
                vis[path].set_transform(stretched(pose, length))
            if self._shown.get(path, False) != shown:  # sent only when it changes
                vis[path].set_property("visible", shown)
                self._shown[path] = shown

    def _play_once(self, trajectory: ReplayTrajectory, rate: float) -> None:
        """Show, about LIVE_FPS times a second, the sample due at the current time."""
        t, q, q_ref = trajectory.t - trajectory.t[0], trajectory.q, trajectory.q_ref
        load = trajectory.load
        if load is None:
            load = np.zeros((q.shape[0], self._scene.arm.n_segments))
        contacts = trajectory.contacts

        def draw(k: int) -> None:
            self._draw(q[k], None if q_ref is None else q_ref[k], load[k])
            if contacts is not None:
                self._draw_arrows(contacts.force[k], contacts.point[k], contacts.active[k])
                if contacts.objects is not None and self._drawing is not None:
                    for path, pose in self._drawing.object_poses(contacts.objects[k]):
                        self._vis[path].set_transform(pose)

        start = time.monotonic()
        while not self._stop.is_set():
            frame_start = time.monotonic()
            elapsed = (frame_start - start) * rate
            if elapsed >= t[-1]:
                break
            draw(int(np.searchsorted(t, elapsed, side="right")) - 1)
            self._stop.wait(max(0.0, frame_start + 1.0 / LIVE_FPS - time.monotonic()))
        if not self._stop.is_set():
            draw(-1)

    def stop(self) -> None:
        """Make a running :meth:`play` return (safe to call from another thread)."""
        self._stop.set()

    def close(self) -> None:
        """End the server process and wait for it; idempotent."""
        self._stop.set()
        if self._connection is not None:
            self._connection.close()
            self._connection = None
        if self.process is not None:
            self.process = None
            self._finalizer()


def _screen_color(rgb: np.ndarray) -> list[float]:
    """(r, g, b) in whole steps of 1/255 (what a screen shows), as meshcat's (r, g, b, a)."""
    return [*(np.round(rgb * 255.0) / 255.0).tolist(), 1.0]


_REST_COLOR = _screen_color(pressure_color(0.0))  # every piece's colour as drawn
