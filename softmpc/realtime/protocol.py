"""The wire protocol between the real-time runner and a device: fixed-size binary packets.

Every packet is a 32-byte header followed by ``count`` little-endian float64 values
(docs/hardware.md gives the byte layout and the matching C struct):

=========  ======  ===========================================================
offset     type    field
=========  ======  ===========================================================
0          char4   magic ``b"SMPC"``
4          uint8   version (:data:`VERSION`)
5          uint8   kind (:class:`Kind`: hello, measurement, command, bye)
6          uint16  count: number of float64 values in the payload
8          uint32  sequence number (per sender and session, +1 per packet, wraps at 2³²)
12         uint32  flags (measurement: bit 0 q̇ valid, bit 1 pressures valid, bit 2 applied
                   valid, bit 3 sent late)
16         uint32  session: the client's session number (never 0), on every packet
20         uint32  echo (measurement): the sequence number of the command held over the
                   sample interval that ended at this sample (0: one from before the
                   session); 0 in other kinds
24         float64 time stamp [s] on the sender's clock
32         float64 payload, ``count`` values
=========  ======  ===========================================================

The payload of a measurement is (q, q̇, z, u_applied) (n + n + n_z + n_u values; q̇ is
NaN unless flag bit 0 is set, z unless bit 1, u_applied unless bit 2): u_applied is the
command the device held over the sample interval that ended at this sample, the echo its
packet's sequence number. A command's payload is the command u (n_u values); a hello's
and a bye's nothing. A client opens a session with a hello carrying a session number of
its own choosing, and the device then takes commands only of that session, from that
address, each newer than the last packet of the session and at most :data:`MAX_JUMP`
ahead of it; a bye ends the session. No pickle, nothing executable: :func:`decode` reads
numbers with :mod:`struct` and refuses anything else.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from softmpc.errors import ProtocolError

__all__ = [
    "FLAG_APPLIED",
    "FLAG_DQ",
    "FLAG_LATE",
    "FLAG_Z",
    "HEADER",
    "MAGIC",
    "MAX_COUNT",
    "MAX_JUMP",
    "VERSION",
    "Kind",
    "Packet",
    "decode",
    "encode",
    "measurement_count",
    "newer",
    "packet_size",
    "within_jump",
]

MAGIC = b"SMPC"
"""The first four bytes of every packet."""

VERSION = 3
"""The protocol version this module speaks; a packet of another version is refused.

Version 2 added the applied command to the measurement; version 3 the session (hello,
bye, a session number on every packet), the echo as a header field and the late flag."""

HEADER = struct.Struct("<4sBBHIIIId")
"""The header: magic, version, kind, count, sequence, flags, session, echo, time stamp
(32 bytes)."""

MAX_COUNT = 180
"""Most float64 values a packet may carry (keeps a packet under 1500-byte Ethernet MTU)."""

MAX_JUMP = 1000
"""The most a command's sequence number may be ahead of the last packet a device accepted
from the session: a packet further ahead is refused (one far-ahead packet must not lock
the genuine ones out)."""

FLAG_DQ = 1
"""Measurement flag bit: the q̇ block of the payload is measured (not NaN)."""

FLAG_Z = 2
"""Measurement flag bit: the pressure block z of the payload is measured."""

FLAG_APPLIED = 4
"""Measurement flag bit: the applied command (u_applied and the header's echo) is valid."""

FLAG_LATE = 8
"""Measurement flag bit: the device sent this sample after its period (it fell behind
its clock, kept it, and caught up)."""


class Kind(enum.IntEnum):
    """What a packet carries."""

    HELLO = 0
    """Client → device: open (or keep opening) the session: "send your measurements to
    me" (empty payload)."""
    MEASUREMENT = 1
    """Device → client: a sample (q, q̇, z, u_applied)."""
    COMMAND = 2
    """Client → device: the command u to hold from the next period boundary on."""
    BYE = 3
    """Client → device: the session is over (empty payload)."""


@dataclass(frozen=True)
class Packet:
    """One decoded packet.

    Attributes:
        kind: what it carries.
        sequence: the sender's sequence number (0 ≤ sequence < 2³²).
        timestamp: the sender's clock at sending [s].
        values: the payload, shape (count,).
        flags: the flag bits (:data:`FLAG_DQ`, :data:`FLAG_Z`, :data:`FLAG_APPLIED`,
            :data:`FLAG_LATE`).
        session: the client's session number.
        echo: a measurement's applied-command sequence number (0 otherwise).
    """

    kind: Kind
    sequence: int
    timestamp: float
    values: np.ndarray
    flags: int = 0
    session: int = 0
    echo: int = 0


def measurement_count(n: int, n_z: int, n_u: int) -> int:
    """The payload size of a measurement: q, q̇ (n each), z (n_z), u_applied (n_u)."""
    return 2 * n + n_z + n_u


def packet_size(count: int) -> int:
    """The size in bytes of a packet carrying ``count`` float64 values."""
    return HEADER.size + 8 * count


def _uint32(value: int, name: str) -> int:
    if not isinstance(value, int) or not 0 <= value < 2**32:
        raise ProtocolError(f"{name} must be an integer in [0, 2**32), got {value!r}")
    return value


def encode(
    kind: Kind,
    sequence: int,
    timestamp: float,
    values: npt.ArrayLike = (),
    flags: int = 0,
    *,
    session: int = 0,
    echo: int = 0,
) -> bytes:
    """A packet as bytes.

    Args:
        kind: what it carries.
        sequence: the sequence number, taken modulo 2³².
        timestamp: the sender's clock [s], finite.
        values: the payload, float64 values (at most :data:`MAX_COUNT`).
        flags: flag bits, 0 ≤ flags < 2³².
        session: the session number, 0 ≤ session < 2³².
        echo: a measurement's applied-command sequence number, 0 ≤ echo < 2³².

    Raises:
        ProtocolError: a payload too long, a non-finite time stamp, or flags, session or
            echo out of range.
    """
    payload = np.ascontiguousarray(values, dtype="<f8").reshape(-1)
    if payload.size > MAX_COUNT:
        raise ProtocolError(f"payload must have at most {MAX_COUNT} values, got {payload.size}")
    if not math.isfinite(timestamp):
        raise ProtocolError(f"timestamp must be finite, got {timestamp!r}")
    header = HEADER.pack(
        MAGIC,
        VERSION,
        int(kind),
        payload.size,
        sequence % 2**32,
        _uint32(flags, "flags"),
        _uint32(session, "session"),
        _uint32(echo, "echo"),
        float(timestamp),
    )
    return header + payload.tobytes()


def decode(data: bytes, kind: Kind | None = None, count: int | None = None) -> Packet:
    """Read a packet, refusing anything that is not exactly one well-formed packet.

    Args:
        data: the datagram's bytes.
        kind: the kind expected (None: any).
        count: the number of values expected (None: any the header announces).

    Returns:
        The packet.

    Raises:
        ProtocolError: too short, bad magic, another version, an unknown or unexpected
            kind, a size that is not the header's count, an unexpected count, or a
            non-finite time stamp (each message names what was expected and what came).
    """
    if len(data) < HEADER.size:
        raise ProtocolError(f"packet must have at least {HEADER.size} bytes, got {len(data)}")
    magic, version, raw_kind, n, sequence, flags, session, echo, timestamp = HEADER.unpack_from(
        data
    )
    if magic != MAGIC:
        raise ProtocolError(f"packet magic must be {MAGIC!r}, got {magic!r}")
    if version != VERSION:
        raise ProtocolError(
            f"packet version must be {VERSION}, got {version} (both ends must speak protocol "
            f"version {VERSION}, docs/hardware.md)"
        )
    try:
        got = Kind(raw_kind)
    except ValueError:
        raise ProtocolError(
            f"packet kind must be one of {[k.value for k in Kind]}, got {raw_kind}"
        ) from None
    if kind is not None and got != kind:
        raise ProtocolError(f"packet kind must be {kind.name}, got {got.name}")
    if len(data) != packet_size(n):
        raise ProtocolError(
            f"packet size must be {packet_size(n)} bytes for {n} values, got {len(data)}"
        )
    if count is not None and n != count:
        raise ProtocolError(f"packet must carry {count} values, got {n}")
    if not math.isfinite(timestamp):
        raise ProtocolError(f"packet timestamp must be finite, got {timestamp!r}")
    values = np.frombuffer(data, dtype="<f8", count=n, offset=HEADER.size).astype(float)
    return Packet(got, sequence, timestamp, values, flags, session, echo)


def newer(sequence: int, last: int | None) -> bool:
    """Whether ``sequence`` comes after ``last`` (serial-number arithmetic, wrapping at 2³²).

    A packet that is not newer than the last one accepted is old (reordered or replayed)
    and must be dropped.
    """
    if last is None:
        return True
    difference = (sequence - last) % 2**32
    return 0 < difference < 2**31


def within_jump(sequence: int, last: int) -> bool:
    """Whether ``sequence`` is newer than ``last`` by at most :data:`MAX_JUMP`."""
    return 0 < (sequence - last) % 2**32 <= MAX_JUMP
