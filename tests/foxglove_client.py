"""A minimal client of Foxglove's WebSocket protocol, for the tests: connect, subscribe to
every advertised channel, collect the messages and decode them by the advertised schemas."""

from __future__ import annotations

import asyncio
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

import websockets
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

SUBPROTOCOL = "foxglove.sdk.v1"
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
        assert channel["encoding"] == "cdr"
        assert channel["schemaEncoding"] == "ros2msg"
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(channel["schema"], channel["schemaName"]))
        return [
            (stamp, store.deserialize_cdr(payload, channel["schemaName"]))
            for cid, stamp, payload in self.messages
            if cid == channel["id"]
        ]


async def _collect(url: str, count: int, timeout: float) -> Stream:
    stream = Stream()
    deadline = time.monotonic() + timeout
    async with websockets.connect(
        url, subprotocols=[SUBPROTOCOL], open_timeout=timeout, close_timeout=1.0
    ) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        while len(stream.messages) < count:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                frame = await asyncio.wait_for(ws.recv(), left)
            except TimeoutError:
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


def collect(url: str, count: int, timeout: float = 20.0) -> Stream:
    """Connect to ``url``, subscribe to every channel, return after ``count`` messages (or
    ``timeout`` seconds)."""
    return asyncio.run(_collect(url, count, timeout))
