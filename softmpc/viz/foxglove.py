"""The Foxglove viewer: a run streamed to Foxglove over its WebSocket protocol, from 127.0.0.1.

:class:`FoxgloveViewer` runs Foxglove's WebSocket server (the ``foxglove-sdk`` package,
its server in Rust threads of this process) on 127.0.0.1 (another address only when
asked, ``allow_remote``) and streams a run on the same topics, with the same ROS 2
message types and ``ros2msg`` schemas, as softmpc's MCAP files
(:mod:`softmpc.io.run_topics`): :meth:`FoxgloveViewer.play` streams a simulated run,
or an MCAP file's or ROS 2 bag's own messages. Messages
go out at their recorded times scaled by ``speed``; the server announces the run's time
(Foxglove's ``time`` capability), so Foxglove's clock is the run's. The server stops on
:meth:`FoxgloveViewer.close` (a ``with`` block closes it, also on an exception or Ctrl-C)
and with the process.

Foxglove connects to ``ws://127.0.0.1:PORT`` (Open connection → Foxglove WebSocket); the
layout ``docs/foxglove/softmpc_layout.json`` shows the topics (docs/logging.md).
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from softmpc._validation import positive
from softmpc.errors import MissingDependencyError, SoftMPCError
from softmpc.io import ros_messages as ros
from softmpc.io.mcap_log import RecordingReader
from softmpc.io.run_topics import RunRecording, messages, recording_from_result, topic_types
from softmpc.viz.server import LOOPBACK, STOP_TIMEOUT, check_host, check_port, ctrl_c_raises

try:
    import foxglove
    from foxglove.websocket import Capability, ChannelView, Client, ServerListener
except ImportError as exc:
    raise MissingDependencyError(
        "the Foxglove viewer needs the foxglove-sdk package: pip install 'softmpc[ros]'"
    ) from exc

__all__ = ["BACKLOG", "DEFAULT_PORT", "FoxgloveViewer"]

DEFAULT_PORT = 8765
"""Foxglove's default WebSocket port (the app offers ws://localhost:8765)."""

BACKLOG = 8192
"""Messages the server holds for a client that reads slower than they come (the oldest
are dropped beyond it): about 0.7 s of a 1 kHz run's topics."""

Encoded = tuple[str, int, bytes]  # a message ready to send: (topic, time [ns], CDR bytes)


class _Listener(ServerListener):
    """Counts the subscriptions of the server's clients."""

    def __init__(self) -> None:
        self.count = 0

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.count += 1

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.count -= 1


class FoxgloveViewer:
    """Foxglove's WebSocket server streaming softmpc's topics (module docstring).

    Use it as a context manager, which stops the server on leaving::

        with FoxgloveViewer(arm) as viewer:
            print(viewer.url)           # ws://127.0.0.1:8765, open it in Foxglove
            viewer.play(result, loop=True)

    Args:
        model: the arm (or :class:`~softmpc.model.hybrid.HybridRobot`) the runs are of: it
            names the joints and is drawn in the scene.
        port: the TCP port, 0 for a free one (default :data:`DEFAULT_PORT`).
        host: the address to listen on (default 127.0.0.1).
        allow_remote: allow a ``host`` that is not a loopback address.

    Attributes:
        url: ``ws://HOST:PORT``, what Foxglove connects to.
        port: the port listened on.

    Raises:
        InvalidParameterError: a bad port, or a non-loopback host without ``allow_remote``.
        SoftMPCError: the server did not start (e.g. the port is taken).
    """

    def __init__(
        self,
        model: Any,
        *,
        port: int = DEFAULT_PORT,
        host: str = LOOPBACK,
        allow_remote: bool = False,
    ) -> None:
        self.model = model
        check_port(port, allow_zero=True)
        check_host(host, allow_remote=allow_remote)
        self._context = foxglove.Context()
        self._listener = _Listener()
        self._channels: dict[str, Any] = {}
        self._stop = threading.Event()
        try:
            self._server: Any = foxglove.start_server(
                name="softmpc",
                host=host,
                port=int(port),
                capabilities=[Capability.Time],
                server_listener=self._listener,
                context=self._context,
                message_backlog_size=BACKLOG,
            )
        except Exception as exc:  # the SDK raises its own errors (e.g. the port in use)
            raise SoftMPCError(
                f"the Foxglove server did not start on {host}:{port}: {exc}"
            ) from exc
        self._host = host
        self.port: int = int(self._server.port)
        self.url = f"ws://{host}:{self.port}"

    def __enter__(self) -> FoxgloveViewer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def subscriptions(self) -> int:
        """How many channel subscriptions the clients hold now."""
        return self._listener.count

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has stopped the server."""
        return self._server is None

    def _open(self, channels: dict[str, tuple[str, str]]) -> None:
        """Open a channel per topic: topic -> (message type, its ros2msg definition)."""
        if self.closed:
            raise SoftMPCError("the FoxgloveViewer is closed")
        for topic, (kind, text) in channels.items():
            if topic not in self._channels:
                schema = foxglove.Schema(name=kind, encoding="ros2msg", data=text.encode())
                self._channels[topic] = foxglove.Channel(
                    topic, schema=schema, message_encoding="cdr", context=self._context
                )

    def _recording(self, run: Any) -> RunRecording:
        return run if isinstance(run, RunRecording) else recording_from_result(run, self.model)

    def advertise(self, run: Any) -> None:
        """Announce the topics of ``run`` (as :meth:`play` takes it) to clients.

        Call it before clients connect: a client connected while a topic is announced may
        miss it (foxglove-sdk answers a subscription that crosses the announcement with
        "unknown channel"). :meth:`play` announces what is not announced yet.

        Raises:
            DataError: a recording that cannot be read.
        """
        if isinstance(run, (str, os.PathLike)):
            with RecordingReader(run) as reader:
                self._open(reader.channels())
            return
        kinds = topic_types(self._recording(run))
        self._open({topic: (kind, ros.definition(kind)) for topic, kind in kinds.items()})

    def wait_for_client(self, timeout: float | None = None, subscriptions: int = 1) -> bool:
        """Wait until the clients hold ``subscriptions`` subscriptions (one: a client has
        subscribed to a topic); False if ``timeout`` [s] passed first.

        Ctrl-C raises KeyboardInterrupt out of it; :meth:`stop` ends the wait.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        with ctrl_c_raises():
            while self._listener.count < subscriptions and not self._stop.is_set():
                left = 0.05 if deadline is None else min(0.05, deadline - time.monotonic())
                if left <= 0:
                    return False
                self._stop.wait(left)
        return self._listener.count >= subscriptions

    def play(
        self,
        run: Any,
        *,
        speed: float = 1.0,
        loop: bool = False,
        wait: bool | int = True,
    ) -> int:
        """Stream a run at its recorded times.

        Returns when the run has played once (``loop=False``), or when :meth:`stop` is
        called from another thread; Ctrl-C raises KeyboardInterrupt out of it.

        Args:
            run: a :class:`~softmpc.sim.result.SimulationResult` or
                :class:`~softmpc.io.run_topics.RunRecording` of this viewer's model, or the
                path of an MCAP file or ROS 2 bag folder, whose own messages are sent as
                recorded (each topic with its type and definition, at its log times).
            speed: playback speed, 1 for real time.
            loop: start over at the end, until :meth:`stop` or Ctrl-C.
            wait: first wait for a client to subscribe to a topic (so nothing is sent to
                nobody); a number k: for k subscriptions (e.g. every topic); False: not.

        Returns:
            The number of messages sent.

        Raises:
            DataError: a recording that cannot be read.
        """
        if isinstance(run, (str, os.PathLike)):
            with RecordingReader(run) as reader:
                self._open(reader.channels())
                return self._stream(reader.raw, speed, loop, wait)
        recording = self._recording(run)
        kinds = topic_types(recording)
        self._open({topic: (kind, ros.definition(kind)) for topic, kind in kinds.items()})

        def encoded() -> Iterator[Encoded]:
            for topic, ns, message in messages(recording, self.model):
                yield topic, ns, ros.encode(message, kinds[topic])

        return self._stream(encoded, speed, loop, wait)

    def _stream(
        self, encoded: Callable[[], Iterator[Encoded]], speed: float, loop: bool, wait: bool | int
    ) -> int:
        """Send ``encoded()``'s messages at their times / ``speed``, once or in a loop."""
        rate = positive(speed, "speed")
        self._stop.clear()
        if wait is not False and not self.wait_for_client(subscriptions=int(wait)):
            return 0
        sent = 0
        with ctrl_c_raises():
            while not self._stop.is_set():
                start, first = time.monotonic(), None
                for topic, ns, data in encoded():
                    first = ns if first is None else first
                    due = start + (ns - first) / 1e9 / rate
                    if due > time.monotonic() and self._stop.wait(due - time.monotonic()):
                        return sent
                    self._server.broadcast_time(ns)
                    self._channels[topic].log(data, log_time=ns)
                    sent += 1
                if not loop:
                    break
        return sent

    def stop(self) -> None:
        """Make a running play or wait return (safe from another thread)."""
        self._stop.set()

    def close(self) -> None:
        """Stop the server; idempotent."""
        self._stop.set()
        if self._server is not None:
            server, self._server = self._server, None
            for channel in self._channels.values():
                channel.close()
            self._channels.clear()
            server.stop()
            _wait_closed(self._host, self.port)


def _wait_closed(host: str, port: int, timeout: float = STOP_TIMEOUT) -> None:
    """Return once nothing listens on ``port`` any more: the SDK's stop returns while its
    server is still shutting down in its own threads."""
    probe_host = LOOPBACK if host in ("0.0.0.0", "::", "") else host
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket(socket.AF_INET6 if ":" in probe_host else socket.AF_INET) as probe:
            probe.settimeout(0.5)
            if probe.connect_ex((probe_host, port)) != 0:
                return
        time.sleep(0.02)
    raise SoftMPCError(f"the Foxglove server on {host}:{port} did not stop in {timeout} s")
