"""The wire protocol: round trips, and every malformed packet refused with a clear message."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from softmpc.errors import ProtocolError
from softmpc.realtime.protocol import (
    FLAG_DQ,
    HEADER,
    MAX_COUNT,
    Kind,
    decode,
    encode,
    newer,
    packet_size,
)


def test_header_is_24_bytes_with_the_documented_offsets() -> None:
    """The byte layout of docs/hardware.md, read back by hand (not through the module)."""
    data = encode(Kind.MEASUREMENT, 0x01020304, 1.5, [2.0, -3.0], flags=FLAG_DQ)
    assert HEADER.size == 24
    assert len(data) == 24 + 16
    assert data[0:4] == b"SMPC"
    assert data[4] == 2  # version
    assert data[5] == 1  # kind: measurement
    assert int.from_bytes(data[6:8], "little") == 2  # count
    assert int.from_bytes(data[8:12], "little") == 0x01020304  # sequence
    assert int.from_bytes(data[12:16], "little") == FLAG_DQ
    assert struct.unpack("<d", data[16:24])[0] == 1.5
    assert struct.unpack("<2d", data[24:40]) == (2.0, -3.0)


@pytest.mark.parametrize("kind", list(Kind))
def test_round_trip(kind: Kind, rng: np.random.Generator) -> None:
    for count in (0, 1, 7, MAX_COUNT):
        values = rng.normal(size=count) * 10.0 ** rng.integers(-300, 300, size=count)
        sequence = int(rng.integers(0, 2**32))
        packet = decode(encode(kind, sequence, 12.25, values, flags=3))
        assert packet.kind == kind
        assert packet.sequence == sequence
        assert packet.timestamp == 12.25
        assert packet.flags == 3
        np.testing.assert_array_equal(packet.values, values)  # bit-exact float64


def test_sequence_wraps_at_2_to_the_32() -> None:
    assert decode(encode(Kind.COMMAND, 2**32 + 5, 0.0, [1.0])).sequence == 5


def test_nan_payload_survives_but_nan_timestamp_is_refused() -> None:
    packet = decode(encode(Kind.MEASUREMENT, 1, 0.0, [np.nan, 1.0]))
    assert np.isnan(packet.values[0])
    with pytest.raises(ProtocolError, match="timestamp must be finite"):
        encode(Kind.COMMAND, 1, float("nan"), [1.0])
    raw = bytearray(encode(Kind.COMMAND, 1, 0.0, [1.0]))
    raw[16:24] = struct.pack("<d", float("inf"))
    with pytest.raises(ProtocolError, match="timestamp must be finite"):
        decode(bytes(raw))


def _good() -> bytearray:
    return bytearray(encode(Kind.MEASUREMENT, 9, 1.0, [1.0, 2.0, 3.0]))


def test_bad_magic_refused() -> None:
    raw = _good()
    raw[0:4] = b"XMPC"
    with pytest.raises(ProtocolError, match=r"magic must be b'SMPC', got b'XMPC'"):
        decode(bytes(raw))


def test_wrong_version_refused() -> None:
    raw = _good()
    raw[4] = 1  # version 1 measurements had no applied command: refused, not misread
    with pytest.raises(ProtocolError, match="version must be 2, got 1"):
        decode(bytes(raw))


def test_unknown_kind_refused() -> None:
    raw = _good()
    raw[5] = 77
    with pytest.raises(ProtocolError, match=r"kind must be one of .*got 77"):
        decode(bytes(raw))


def test_unexpected_kind_and_count_refused() -> None:
    data = bytes(_good())
    with pytest.raises(ProtocolError, match="kind must be COMMAND, got MEASUREMENT"):
        decode(data, Kind.COMMAND)
    with pytest.raises(ProtocolError, match="must carry 4 values, got 3"):
        decode(data, Kind.MEASUREMENT, 4)


@pytest.mark.parametrize("cut", [0, 1, 23, 24, 25, 47])
def test_truncated_packet_refused(cut: int) -> None:
    with pytest.raises(ProtocolError, match=r"packet (must have at least 24 bytes|size must be)"):
        decode(bytes(_good()[:cut]))


def test_extra_bytes_refused() -> None:
    with pytest.raises(ProtocolError, match=f"size must be {packet_size(3)} bytes"):
        decode(bytes(_good()) + b"\x00")


def test_too_long_payload_refused() -> None:
    with pytest.raises(ProtocolError, match=f"at most {MAX_COUNT} values, got {MAX_COUNT + 1}"):
        encode(Kind.COMMAND, 0, 0.0, np.zeros(MAX_COUNT + 1))
    assert packet_size(MAX_COUNT) <= 1472  # one UDP datagram in a 1500-byte MTU


def test_random_bytes_never_crash(rng: np.random.Generator) -> None:
    """Garbage of any length is refused with ProtocolError, never another exception."""
    for size in rng.integers(0, 200, size=300):
        data = rng.integers(0, 256, size=int(size), dtype=np.uint8).tobytes()
        try:
            decode(data)
        except ProtocolError:
            pass


def test_newer_orders_sequence_numbers_with_wrap_around() -> None:
    assert newer(1, None)
    assert newer(6, 5)
    assert not newer(5, 5)  # replayed
    assert not newer(4, 5)  # reordered
    assert newer(2, 2**32 - 1)  # wrapped
    assert not newer(2**32 - 1, 2)
