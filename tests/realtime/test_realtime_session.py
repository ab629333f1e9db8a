"""The device's side of the protocol (CommandInbox) and the client's (UdpDevice.accept):
sessions, refusals by reason, and hostile packets, hand-made and from Hypothesis.

No socket is needed: both take a datagram's bytes directly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from softmpc.realtime import UdpDevice
from softmpc.realtime.protocol import MAX_JUMP, VERSION, Kind, encode
from softmpc.realtime.session import SESSION_IDLE, CommandInbox

CLIENT = ("127.0.0.1", 40001)
OTHER = ("127.0.0.1", 40002)
LIMIT = 10.0


def _inbox() -> CommandInbox:
    return CommandInbox(np.full(2, -LIMIT), np.full(2, LIMIT), np.zeros(2))


def _hello(inbox: CommandInbox, session: int = 7, sequence: int = 1, sender=CLIENT, now=0.0):
    inbox.handle(encode(Kind.HELLO, sequence, 0.0, session=session), sender, now)


def _command(inbox, values, sequence, session=7, sender=CLIENT, now=0.0) -> None:
    inbox.handle(encode(Kind.COMMAND, sequence, 0.0, values, session=session), sender, now)


def test_a_hello_opens_a_session_and_its_commands_are_taken() -> None:
    inbox = _inbox()
    _command(inbox, [1.0, 2.0], 2)  # no session yet: not anyone's command
    assert inbox.refused.foreign == 1
    _hello(inbox)
    assert (inbox.client, inbox.session, inbox.sessions, inbox.hellos) == (CLIENT, 7, 1, 1)
    _command(inbox, [1.0, 2.0], 2)
    np.testing.assert_array_equal(inbox.command, [1.0, 2.0])
    assert (inbox.sequence, inbox.commands) == (2, 1)


def test_a_second_client_after_a_bye_starts_from_its_own_first_command() -> None:
    """Issue 32: the last command's sequence number is per session, so a second `softmpc
    control` (whose sequence starts again at 1) is not refused until it catches up."""
    inbox = _inbox()
    _hello(inbox, session=7)
    for k in range(2, 500):
        _command(inbox, [0.5, 0.5], k)
    inbox.handle(encode(Kind.BYE, 500, 0.0, session=7), CLIENT, 0.1)
    assert inbox.client is None
    _hello(inbox, session=99, sender=OTHER, now=0.1)
    assert inbox.sequence == 0  # what it holds is not the new session's
    np.testing.assert_array_equal(inbox.command, [0.5, 0.5])  # held across: the arm's state
    _command(inbox, [-1.0, 1.0], 2, session=99, sender=OTHER, now=0.1)
    np.testing.assert_array_equal(inbox.command, [-1.0, 1.0])
    assert inbox.refused.total == 0


def test_another_session_is_refused_while_one_is_active_and_takes_over_when_idle() -> None:
    inbox = _inbox()
    _hello(inbox, session=7, now=0.0)
    _command(inbox, [1.0, 1.0], 2, now=0.5)
    _hello(inbox, session=8, sender=OTHER, now=0.5 + SESSION_IDLE / 2)
    assert inbox.refused.busy == 1
    assert inbox.session == 7
    _command(inbox, [2.0, 2.0], 2, session=8, sender=OTHER, now=0.6)  # not its session
    assert inbox.refused.foreign == 1
    _hello(inbox, session=8, sender=OTHER, now=0.5 + 1.5 * SESSION_IDLE)  # 7 went silent
    assert (inbox.session, inbox.client) == (8, OTHER)


def test_a_command_far_ahead_is_refused_and_locks_nothing_out() -> None:
    """Issue 32: one packet with a sequence number far ahead must not lock out the genuine
    ones that follow it."""
    inbox = _inbox()
    _hello(inbox)
    _command(inbox, [1.0, 1.0], 2)
    _command(inbox, [9.0, 9.0], 2 + MAX_JUMP + 1)
    assert inbox.refused.jump == 1
    _command(inbox, [1.5, 1.5], 3)
    np.testing.assert_array_equal(inbox.command, [1.5, 1.5])
    _command(inbox, [1.5, 1.5], 3)  # replayed
    _command(inbox, [1.2, 1.2], 2)  # older
    assert inbox.refused.old == 2


@pytest.mark.parametrize("values", [[1e300, 0.0], [np.nan, 0.0], [0.0, -np.inf], [0.0, -10.5]])
def test_commands_outside_the_range_are_refused_and_counted(values: list[float]) -> None:
    """Issue 32: a finite but absurd command (1e300) is refused like NaN, counted, and the
    device keeps the command it held."""
    inbox = _inbox()
    _hello(inbox)
    _command(inbox, [0.1, 0.2], 2)
    _command(inbox, values, 3)
    assert inbox.refused.range == 1
    np.testing.assert_array_equal(inbox.command, [0.1, 0.2])


def test_packets_of_another_version_are_counted_apart() -> None:
    inbox = _inbox()
    old = bytearray(encode(Kind.HELLO, 1, 0.0, session=7))
    old[4] = VERSION - 1
    inbox.handle(bytes(old), CLIENT, 0.0)
    assert (inbox.refused.version, inbox.refused.versions_seen) == (1, {VERSION - 1})
    assert inbox.client is None


def test_a_hello_of_session_zero_a_measurement_and_a_wrong_count_are_refused() -> None:
    inbox = _inbox()
    _hello(inbox, session=0)
    assert inbox.refused.malformed == 1
    _hello(inbox)
    inbox.handle(encode(Kind.MEASUREMENT, 2, 0.0, np.zeros(5), session=7), CLIENT, 0.0)
    _command(inbox, [1.0, 2.0, 3.0], 3)
    assert (inbox.refused.kind, inbox.refused.count) == (1, 1)


# ---- Hypothesis: whatever arrives, nothing crashes and every refusal is counted ----------


def _fields(kind: int, size: int) -> st.SearchStrategy[dict]:
    """Header fields and a payload, mostly well-formed ones of ``kind`` with ``size`` values
    (so that valid packets come too), otherwise anything."""
    return st.fixed_dictionaries(
        {
            "magic": st.sampled_from([b"SMPC", b"SMPC", b"SMPC", b"SMPD", b"\x00\x00\x00\x00"]),
            "version": st.sampled_from([VERSION, VERSION, VERSION, VERSION - 1, 0, 255]),
            "kind": st.one_of(st.sampled_from([0, 1, 2, 3, kind, kind, kind]), st.integers(0, 255)),
            "sequence": st.one_of(st.integers(0, 40), st.integers(0, 2**32 - 1)),
            "flags": st.integers(0, 2**32 - 1),
            "session": st.sampled_from([0, 7, 7, 7, 8, 2**32 - 1]),
            "echo": st.integers(0, 2**32 - 1),
            "timestamp": st.one_of(
                st.floats(0.0, 10.0), st.floats(allow_nan=True, allow_infinity=True)
            ),
            "values": st.one_of(
                st.lists(st.floats(-2 * LIMIT, 2 * LIMIT), min_size=size, max_size=size),
                st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=12),
            ),
            "cut": st.one_of(st.just(0), st.just(0), st.integers(-40, 0)),
        }
    )


def _packet(fields: dict) -> bytes:
    """A packet built field by field, possibly malformed (bad magic, version, kind, length)."""
    import struct

    head = struct.pack(
        "<4sBBHIIIId", fields["magic"], fields["version"], fields["kind"], len(fields["values"]),
        fields["sequence"], fields["flags"], fields["session"], fields["echo"],
        fields["timestamp"],
    )  # fmt: skip
    data = head + struct.pack(f"<{len(fields['values'])}d", *fields["values"])
    return data[: len(data) + fields["cut"]] if fields["cut"] else data


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(_fields(2, 2).map(_packet), st.binary(max_size=200)), max_size=30))
def test_any_datagrams_against_the_device_never_crash_and_are_all_accounted(data: list) -> None:
    """Every datagram is taken (a hello, a command, a bye) or refused and counted, and the
    command held is always finite and within the range."""
    inbox = _inbox()
    _hello(inbox)
    taken_before = inbox.commands
    for datagram in data:
        refused = inbox.refused.as_dict()
        before = (inbox.refused.total, inbox.commands, inbox.sessions, inbox.hellos, inbox.client)
        inbox.handle(datagram, CLIENT, 0.0)
        after = (inbox.refused.total, inbox.commands, inbox.sessions, inbox.hellos, inbox.client)
        assert after != before  # taken (a hello, command or bye) or refused and counted
        grown = [k for k, v in inbox.refused.as_dict().items() if v != refused.get(k, 0)]
        event(f"device: refused {grown[0]}" if grown else "device: taken")
        assert np.isfinite(inbox.command).all()
        assert np.all(np.abs(inbox.command) <= LIMIT)
    assert inbox.commands >= taken_before


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(_fields(1, 6).map(_packet), st.binary(max_size=200)), max_size=30))
def test_any_datagrams_against_the_client_never_crash_and_are_all_accounted(data: list) -> None:
    """UdpDevice.accept: a datagram is a valid measurement of its session or dropped and
    counted under one reason; an accepted one has a finite q and a finite time stamp."""
    link = UdpDevice("127.0.0.1", 9, n=2, n_u=2, connect_timeout=0, session=7)
    with link:
        counters = link.counters
        for datagram in data:
            before = _dropped(counters) + counters.received
            counts = dataclasses.asdict(counters)
            sample = link.accept(datagram)
            assert _dropped(counters) + counters.received == before + 1
            grown = [k for k, v in dataclasses.asdict(counters).items() if v != counts[k]]
            event(f"client: {grown[0]}")
            if sample is not None:
                assert np.isfinite(sample.q).all()
                assert math.isfinite(sample.timestamp)


def _dropped(counters) -> int:
    return (
        counters.malformed + counters.version + counters.foreign + counters.wrong_count
        + counters.old
    )  # fmt: skip


def test_the_hypothesis_strategies_reach_every_reason() -> None:
    """The strategies above are not vacuous: packets of each refusal reason, and valid ones,
    come out of them (checked on hand-made instances of each)."""
    inbox = _inbox()
    _hello(inbox)
    base = {"magic": b"SMPC", "version": VERSION, "kind": 2, "sequence": 2, "flags": 0,
            "session": 7, "echo": 0, "timestamp": 0.0, "values": [1.0, 1.0], "cut": 0}  # fmt: skip
    cases = {
        "malformed": {"magic": b"SMPD"},
        "version": {"version": VERSION - 1},
        "foreign": {"session": 8},
        "count": {"values": [1.0]},
        "range": {"values": [1e300, 0.0]},
        "kind": {"kind": 1},
    }
    for reason, change in cases.items():
        inbox.handle(_packet({**base, **change}), CLIENT, 0.0)
        assert getattr(inbox.refused, reason) == 1, reason
    inbox.handle(_packet(base), CLIENT, 0.0)
    assert inbox.commands == 1
