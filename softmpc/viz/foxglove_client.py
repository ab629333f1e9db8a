"""A headless client of Foxglove's WebSocket protocol: what a stream carries, decoded.

:func:`collect` connects to a server (:class:`~softmpc.viz.foxglove.FoxgloveViewer`'s or any
other), subscribes to every channel it advertises and records the messages;
:meth:`Stream.decoded` decodes a topic's messages by the schema the server advertised (its
``ros2msg`` definition, through rosbags), as Foxglove would. The tests check the viewer
with it and ``scripts/tools/foxglove_figure.py`` draws docs/logging.md's figure from it.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from softmpc.errors import MissingDependencyError

try:
    import websockets
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from websockets.typing import Subprotocol
except ImportError as exc:
    raise MissingDependencyError(
        "the Foxglove client needs websockets and rosbags: pip install 'softmpc[ros]'"
    ) from exc

__all__ = ["SUBPROTOCOL", "Stream", "collect"]

SUBPROTOCOL = "foxglove.sdk.v1"
"""The WebSocket subprotocol of Foxglove's SDK servers."""
MESSAGE_DATA = 0x01  # server binary opcodes of the protocol
TIME = 0x02


@dataclass
class Stream:
    """What a client received: channels by id, then (channel id, log time, payload)."""

    server: dict[str, Any] = field(default_factory=dict)
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)
    times: list[int] = field(default_factory=list)

    def topics(self) -> dict[str, dict[str, Any]]:
        """Topic -> its advertised channel."""
        return {c["topic"]: c for c in self.channels.values()}

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        """(log time, message) of ``topic``, decoded by the schema the server advertised."""
        channel = self.topics()[topic]
        if (channel["encoding"], channel["schemaEncoding"]) != ("cdr", "ros2msg"):
            raise ValueError(
                f"{topic} is {channel['encoding']} with a {channel['schemaEncoding']} schema; "
                "this client decodes cdr with ros2msg schemas"
            )
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(channel["schema"], channel["schemaName"]))
        return [
            (stamp, store.deserialize_cdr(payload, channel["schemaName"]))
            for cid, stamp, payload in self.messages
            if cid == channel["id"]
        ]


async def _collect(url: str, count: int, timeout: float, linger: float) -> Stream:
    stream = Stream()
    deadline = time.monotonic() + timeout
    lingering = False
    async with websockets.connect(
        url,
        subprotocols=[Subprotocol(SUBPROTOCOL)],
        open_timeout=timeout,
        close_timeout=1.0,
    ) as ws:
        while True:
            if not lingering and len(stream.messages) >= count:
                lingering, deadline = True, min(deadline, time.monotonic() + linger)
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                frame = await asyncio.wait_for(ws.recv(), left)
            except (TimeoutError, websockets.ConnectionClosed):  # time is up, or the server left
                break
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "serverInfo":
                    stream.server = op
                elif op["op"] == "advertise":
                    fresh = [c for c in op["channels"] if c["id"] not in stream.channels]
                    stream.channels.update({c["id"]: c for c in fresh})
                    subscriptions = [{"id": c["id"], "channelId": c["id"]} for c in fresh]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
            elif frame[0] == MESSAGE_DATA:
                subscription, stamp = struct.unpack_from("<IQ", frame, 1)
                stream.messages.append((subscription, stamp, bytes(frame[13:])))
            elif frame[0] == TIME:
                stream.times.append(struct.unpack_from("<Q", frame, 1)[0])
    return stream


def collect(url: str, count: int, timeout: float = 20.0, linger: float = 0.0) -> Stream:
    """Connect to ``url``, subscribe to every channel, return after ``count`` messages and
    ``linger`` seconds more (or ``timeout`` seconds, or when the server closes the connection).

    The server's time announcements and its messages travel separately, so the announcement
    made just before the last message may arrive after it: ``linger`` [s] keeps reading for it.

    Raises:
        OSError: nothing listens at ``url``; websockets' errors for a failed handshake.
    """
    return asyncio.run(_collect(url, count, timeout, linger))
