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
    MAX_JUMP,
    Kind,
    decode,
    encode,
    newer,
    packet_size,
    within_jump,
)


def test_header_is_32_bytes_with_the_documented_offsets() -> None:
    """The byte layout of docs/hardware.md, read back by hand (not through the module)."""
    data = encode(
        Kind.MEASUREMENT, 0x01020304, 1.5, [2.0, -3.0], flags=FLAG_DQ, session=0xA1B2C3D4,
        echo=0x0BADCAFE,
    )  # fmt: skip
    assert HEADER.size == 32
    assert len(data) == 32 + 16
    assert data[0:4] == b"SMPC"
    assert data[4] == 3  # version
    assert data[5] == 1  # kind: measurement
    assert int.from_bytes(data[6:8], "little") == 2  # count
    assert int.from_bytes(data[8:12], "little") == 0x01020304  # sequence
    assert int.from_bytes(data[12:16], "little") == FLAG_DQ
    assert int.from_bytes(data[16:20], "little") == 0xA1B2C3D4  # session
    assert int.from_bytes(data[20:24], "little") == 0x0BADCAFE  # echo
    assert struct.unpack("<d", data[24:32])[0] == 1.5
    assert struct.unpack("<2d", data[32:48]) == (2.0, -3.0)
    assert [k.value for k in Kind] == [0, 1, 2, 3]  # hello, measurement, command, bye


@pytest.mark.parametrize("kind", list(Kind))
def test_round_trip(kind: Kind, rng: np.random.Generator) -> None:
    for count in (0, 1, 7, MAX_COUNT):
        values = rng.normal(size=count) * 10.0 ** rng.integers(-300, 300, size=count)
        sequence = int(rng.integers(0, 2**32))
        packet = decode(encode(kind, sequence, 12.25, values, flags=3, session=7, echo=sequence))
        assert packet.kind == kind
        assert packet.sequence == sequence
        assert (packet.session, packet.echo) == (7, sequence)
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
    raw[24:32] = struct.pack("<d", float("inf"))
    with pytest.raises(ProtocolError, match="timestamp must be finite"):
        decode(bytes(raw))


def _good() -> bytearray:
    return bytearray(encode(Kind.MEASUREMENT, 9, 1.0, [1.0, 2.0, 3.0]))


def test_bad_magic_refused() -> None:
    raw = _good()
    raw[0:4] = b"XMPC"
    with pytest.raises(ProtocolError, match=r"magic must be b'SMPC', got b'XMPC'"):
        decode(bytes(raw))


@pytest.mark.parametrize("version", [1, 2, 4])
def test_wrong_version_refused(version: int) -> None:
    raw = _good()
    raw[4] = version  # version 2 had no session, 1 no applied command: refused, not misread
    with pytest.raises(ProtocolError, match=f"version must be 3, got {version} \\(both ends"):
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


@pytest.mark.parametrize("cut", [0, 1, 31, 32, 33, 55])
def test_truncated_packet_refused(cut: int) -> None:
    with pytest.raises(ProtocolError, match=r"packet (must have at least 32 bytes|size must be)"):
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


def test_flags_session_and_echo_must_be_unsigned_32_bit() -> None:
    for name in ("flags", "session", "echo"):
        with pytest.raises(ProtocolError, match=f"{name} must be an integer in \\[0, 2\\*\\*32\\)"):
            encode(Kind.HELLO, 1, 0.0, **{name: 2**32})  # type: ignore[arg-type]


def test_within_jump_bounds_how_far_ahead_a_command_may_be() -> None:
    assert within_jump(6, 5)
    assert within_jump(5 + MAX_JUMP, 5)
    assert not within_jump(6 + MAX_JUMP, 5)
    assert not within_jump(5, 5)
    assert not within_jump(4, 5)
    assert within_jump(3, 2**32 - 2)  # wrapped


def test_newer_orders_sequence_numbers_with_wrap_around() -> None:
    assert newer(1, None)
    assert newer(6, 5)
    assert not newer(5, 5)  # replayed
    assert not newer(4, 5)  # reordered
    assert newer(2, 2**32 - 1)  # wrapped
    assert not newer(2**32 - 1, 2)
