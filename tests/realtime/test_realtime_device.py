"""UdpDevice and SimulatedDevice on 127.0.0.1: what the link accepts, drops and counts.

Every socket binds 127.0.0.1; every device thread is stopped by its test (``with``).
"""

from __future__ import annotations

import re
import socket
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

import softmpc
from softmpc.errors import DeviceError, InvalidParameterError, SoftMPCTypeError
from softmpc.model.plant import Plant
from softmpc.realtime import Faults, SimulatedDevice, UdpDevice, parse_address
from softmpc.realtime.protocol import FLAG_APPLIED, Kind, decode, encode

NAN2 = [np.nan] * 2
"""The applied-command block (u_applied for n_u = 2) of a device without echo."""


@pytest.fixture
def plant() -> Plant:
    return Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))


def test_parse_address_refuses_non_loopback_without_allow_remote() -> None:
    assert parse_address("udp://127.0.0.1:9000") == ("127.0.0.1", 9000)
    assert parse_address("udp://localhost:9000") == ("localhost", 9000)
    with pytest.raises(InvalidParameterError, match=r"loopback .*--allow-remote.*'10.0.0.2'"):
        parse_address("udp://10.0.0.2:9000")
    assert parse_address("udp://10.0.0.2:9000", allow_remote=True) == ("10.0.0.2", 9000)
    with pytest.raises(InvalidParameterError, match=r"udp://HOST:PORT, got 'tcp://"):
        parse_address("tcp://127.0.0.1:9000")
    with pytest.raises(InvalidParameterError, match="udp://HOST:PORT"):
        parse_address("udp://127.0.0.1")


def test_no_device_on_the_port_is_a_clear_error() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # a port nobody answers on (bound, never read)
        with pytest.raises(DeviceError, match=rf"no measurement .*127.0.0.1:{port} within 0.2 s"):
            UdpDevice("127.0.0.1", port, n=2, n_u=2, connect_timeout=0.2)


@pytest.fixture
def fake_device() -> Iterator[socket.socket]:
    """A raw UDP socket on 127.0.0.1 standing in for a device the test scripts by hand."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    yield sock
    sock.close()


def _settle() -> None:
    time.sleep(0.05)  # loopback delivery


def test_udp_device_drops_and_counts_bad_packets(fake_device: socket.socket) -> None:
    link = UdpDevice("127.0.0.1", fake_device.getsockname()[1], n=2, n_u=2, connect_timeout=0)
    with link:
        hello, client = fake_device.recvfrom(1024)
        assert decode(hello).kind == Kind.HELLO
        session = decode(hello).session
        assert session == link.session != 0

        def measurement(sequence: int, t: float, values: list[float], flags: int = 0) -> bytes:
            return encode(Kind.MEASUREMENT, sequence, t, values, flags, session=session)

        good = measurement(10, 0.5, [0.1, 0.2, 0.0, 0.0, *NAN2])
        fake_device.sendto(good, client)
        _settle()
        m = link.read()
        assert m is not None
        np.testing.assert_array_equal(m.q, [0.1, 0.2])
        assert m.dq is None  # flag bit 0 not set
        bad_magic = b"XXXX" + good[4:]
        wrong_version = good[:4] + bytes([2]) + good[5:]
        truncated = good[:-3]
        wrong_count = measurement(11, 0.6, [0.1, 0.2, 0.3])
        wrong_kind = encode(Kind.COMMAND, 12, 0.6, [0.1, 0.2, 0.3, 0.4], session=session)
        foreign = encode(Kind.MEASUREMENT, 13, 0.6, [0.1, 0.2, 0.0, 0.0, *NAN2],
                         session=session ^ 1)  # fmt: skip
        replayed = good  # sequence 10 again
        older = measurement(9, 0.4, [9.0, 9.0, 0.0, 0.0, *NAN2])
        for packet in (bad_magic, wrong_version, truncated, wrong_count, wrong_kind, foreign):
            fake_device.sendto(packet, client)
        fake_device.sendto(replayed, client)
        fake_device.sendto(older, client)
        _settle()
        assert link.read() is None  # nothing acted on
        counters = link.counters
        assert (counters.malformed, counters.version, counters.wrong_count) == (3, 1, 1)
        assert (counters.foreign, counters.old, counters.last_count) == (1, 2, 3)
        fake_device.sendto(measurement(14, 0.7, [0.3, 0.4, 1.0, 2.0, *NAN2], 1), client)
        _settle()
        m = link.read()
        assert m is not None
        np.testing.assert_array_equal(m.dq, [1.0, 2.0])
        assert link.counters.lost == 3  # 11, 12, 13 never came as measurements
        assert link.counters.received == 2
        sequence = link.write(np.array([1.5, -2.5]))
        command = decode(fake_device.recv(1024), Kind.COMMAND, 2)
        np.testing.assert_array_equal(command.values, [1.5, -2.5])
        assert command.sequence == sequence


def test_udp_device_reads_the_echo_and_keeps_every_sample(fake_device: socket.socket) -> None:
    """The applied command and its sequence number come with a measurement (flag bit 2);
    every valid sample of a read is kept, oldest first, the newest returned."""
    link = UdpDevice("127.0.0.1", fake_device.getsockname()[1], n=2, n_u=2, connect_timeout=0)
    with link:
        _, client = fake_device.recvfrom(1024)
        for k in range(3):
            payload = [0.1 * k, 0.0, np.nan, np.nan, 2.0 * k, -1.0]
            fake_device.sendto(encode(Kind.MEASUREMENT, k + 1, k * 1e-3, payload, FLAG_APPLIED,
                                      session=link.session, echo=40 + k), client)  # fmt: skip
        _settle()
        newest = link.read()
    assert newest is not None
    assert [m.sequence for m in link.samples] == [1, 2, 3]
    assert newest is link.samples[-1]
    np.testing.assert_array_equal(newest.applied, [4.0, -1.0])
    assert newest.applied_sequence == 42
    assert newest.dq is None
    assert link.counters.superseded == 2


@pytest.mark.wall_clock
def test_simulated_device_is_the_plant_in_wall_clock_time(plant: Plant) -> None:
    """With the command held at zero, each measurement is the simulated open-loop state at
    its time stamp; the noise knob adds Gaussian noise of the given σ."""
    rate, sigma = 500.0, 2e-3
    with (
        SimulatedDevice(plant, rate=rate, noise=sigma, measure_dq=True, seed=3) as device,
        UdpDevice("127.0.0.1", device.port, n=2, n_u=2) as link,
    ):
        link.write(np.zeros(2))  # the plant starts with the first command
        samples = []
        end = time.perf_counter() + 0.6
        while time.perf_counter() < end:
            m = link.read()
            if m is not None:
                samples.append(m)
            time.sleep(0.001)
    assert len(samples) > 100  # about 300 sent in 0.6 s
    reference = softmpc.simulate(
        plant, _Zero(), lambda t: np.zeros(2), t_final=0.8, control_dt=1.0 / rate
    )
    index = np.array([round(m.timestamp * rate) for m in samples])
    q = np.array([m.q for m in samples])
    dq = np.array([m.dq for m in samples])
    np.testing.assert_allclose(dq, reference.dq[index], atol=1e-6)  # dq: no noise
    error = q - reference.q[index]
    np.testing.assert_allclose(error.mean(axis=0), 0.0, atol=5 * sigma / np.sqrt(len(q)))
    np.testing.assert_allclose(error.std(axis=0), sigma, rtol=0.25)
    assert device.counters.late <= device.counters.periods // 10


class _Zero:
    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.zeros(2)

    def reset(self) -> None:
        """Nothing to reset."""


@pytest.mark.wall_clock
def test_simulated_device_loss_and_commands(plant: Plant) -> None:
    with (
        SimulatedDevice(plant, rate=500.0, loss=0.2, seed=1) as device,
        UdpDevice("127.0.0.1", device.port, n=2, n_u=2) as link,
    ):
        link.write(np.array([1e-3, 2e-3]))
        end = time.perf_counter() + 0.5
        while time.perf_counter() < end:
            link.read()
            time.sleep(0.002)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with raw:
            raw.sendto(b"garbage", ("127.0.0.1", device.port))
            raw.sendto(encode(Kind.COMMAND, 1, 0.0, [1.0, 2.0, 3.0]), ("127.0.0.1", device.port))
            time.sleep(0.05)
        np.testing.assert_array_equal(device.held, [1e-3, 2e-3])  # the bad ones not acted on
    counters = device.counters
    assert counters.commands == 1
    assert counters.refused.as_dict() == {"malformed": 1, "foreign": 1}
    total = counters.sent + counters.dropped
    assert 0.1 < counters.dropped / total < 0.3  # loss = 0.2 of about 250
    assert link.counters.lost > 0
    assert link.counters.lost <= counters.dropped


def test_simulated_device_refuses_bad_knobs(plant: Plant) -> None:
    with pytest.raises(InvalidParameterError, match=r"loss must be in \[0, 1\), got 1.5"):
        SimulatedDevice(plant, loss=1.5)
    with pytest.raises(InvalidParameterError, match="rate"):
        SimulatedDevice(plant, rate=0.0)


@pytest.mark.wall_clock
def test_simulated_device_latency_delays_every_measurement(plant: Plant) -> None:
    latency = 0.05
    with (
        SimulatedDevice(plant, rate=500.0, latency=latency) as device,
        UdpDevice("127.0.0.1", device.port, n=2, n_u=2) as link,
    ):
        link.read()
        link.write(np.zeros(2))  # the plant starts now: its first sample is 2 ms later
        sent = time.perf_counter()
        moving = None
        while moving is None and time.perf_counter() < sent + 1.0:
            m = link.read()
            if m is not None and m.timestamp > 0:
                moving = time.perf_counter() - sent
            time.sleep(5e-4)
    assert moving is not None
    assert latency <= moving <= latency + 0.1  # + a period and the link, loosely


def _wait_for(condition: Callable[[], bool], timeout: float = 2.0) -> bool:
    """Whether ``condition()`` came true within ``timeout`` [s] (polled every 5 ms)."""
    deadline = time.perf_counter() + timeout
    while True:
        if condition():
            return True
        if time.perf_counter() > deadline:
            return False
        time.sleep(0.005)


def test_a_second_client_is_served_from_its_first_command(plant: Plant) -> None:
    """Issue 32: after one client's session (ended by its bye), the next client's commands
    are taken from its first one, not refused until its sequence numbers catch up."""
    with SimulatedDevice(plant, rate=500.0, measure_dq=True) as device:
        with UdpDevice("127.0.0.1", device.port, n=2, n_u=2) as first:
            for _ in range(120):  # paced: a burst would overflow the socket's buffer
                first.write(np.array([0.01, 0.02]))
                time.sleep(0.001)
            assert _wait_for(lambda: device.inbox.commands == 120)
        with UdpDevice("127.0.0.1", device.port, n=2, n_u=2) as second:
            assert second.session != first.session
            sequence = second.write(np.array([-0.03, 0.04]))
            assert _wait_for(lambda: np.array_equal(device.held, [-0.03, 0.04]))

            def echoed() -> bool:
                second.read()
                return any(m.applied_sequence == sequence for m in second.samples)

            assert _wait_for(echoed)
    assert device.counters.sessions == 2
    assert device.counters.refused.total == 0


def test_hostile_packets_are_refused_and_the_device_keeps_serving(plant: Plant) -> None:
    """Issue 32: a command far ahead in sequence, an absurd one (1e300), one of another
    session and one of protocol version 2: each refused and counted, said in the device's
    events for the version; the genuine commands after them are taken."""
    with (
        SimulatedDevice(plant, rate=500.0, measure_dq=True) as device,
        UdpDevice("127.0.0.1", device.port, n=2, n_u=2) as link,
    ):
        link.write(np.array([0.01, 0.01]))
        assert _wait_for(lambda: device.inbox.commands == 1)
        own = link._sock  # the link's own address: only the packets' content is hostile
        ahead = encode(Kind.COMMAND, link._sequence + 5000, 0.0, [5.0, 5.0], session=link.session)
        absurd = encode(Kind.COMMAND, link._sequence + 1, 0.0, [1e300, 0.0], session=link.session)
        foreign = encode(
            Kind.COMMAND, link._sequence + 2, 0.0, [2.0, 2.0], session=link.session ^ 1
        )
        old_version = bytearray(encode(Kind.HELLO, 1, 0.0, session=3))
        old_version[4] = 2
        for packet in (ahead, absurd, foreign, bytes(old_version)):
            own.sendto(packet, ("127.0.0.1", device.port))
        link._sequence += 2  # the absurd and the foreign one used numbers of the session
        assert _wait_for(lambda: device.inbox.refused.total == 4)
        np.testing.assert_array_equal(device.held, [0.01, 0.01])
        link.write(np.array([0.02, -0.02]))  # genuine, one after the absurd one
        assert _wait_for(lambda: np.array_equal(device.held, [0.02, -0.02]))
        periods = device.counters.periods
        assert _wait_for(lambda: device.counters.periods > periods + 10)  # still serving
    assert device.counters.refused.as_dict() == {"version": 1, "foreign": 1, "jump": 1, "range": 1}
    assert any("refused packets of protocol version [2]" in e for e in device.events)
    assert device.error is None


@pytest.mark.wall_clock
def test_a_stalled_device_keeps_its_clock_and_flags_the_late_samples(plant: Plant) -> None:
    """--stall: the device freezes, then sends the missed periods' samples at once, late
    and flagged, on its clock: consecutive sequence numbers and time stamps a period apart."""
    rate = 500.0
    samples: list = []
    faults = Faults(stall=(0.05, 0.1))
    with (
        SimulatedDevice(plant, rate=rate, measure_dq=True, faults=faults) as device,
        UdpDevice("127.0.0.1", device.port, n=2, n_u=2) as link,
    ):
        link.write(np.zeros(2))
        end = time.perf_counter() + 0.5
        while time.perf_counter() < end:
            if link.read() is not None:
                samples.extend(link.samples)
            time.sleep(0.001)
    assert device.counters.stalls == 1
    late = [m for m in samples if m.late]
    assert 0.05 * rate - 3 <= len(late) <= 0.05 * rate + 3  # the 25 periods of the freeze
    assert device.counters.late == len(late)
    stamps = np.array([m.timestamp for m in samples if m.timestamp > 0])
    np.testing.assert_allclose(np.diff(stamps), 1 / rate, rtol=1e-9)  # nothing skipped
    assert np.all(np.diff([m.sequence for m in samples]) == 1)
    assert any(e.startswith("stalled for ") for e in device.events)
    assert any("fell behind by" in e and "sent" in e and "late" in e for e in device.events)


def test_device_knobs_and_addresses_are_refused_clearly(plant: Plant) -> None:
    with pytest.raises(InvalidParameterError, match=r"seed must be an integer >= 0, got -1"):
        SimulatedDevice(plant, seed=-1)
    with pytest.raises(
        InvalidParameterError, match=r"port must be an integer in \[0, 65535\], got 70000"
    ):
        SimulatedDevice(plant, port=70000)
    with pytest.raises(InvalidParameterError, match=r"jitter must be >= 0 \[s\], got -0.1"):
        SimulatedDevice(plant, jitter=-0.1)
    with pytest.raises(InvalidParameterError, match=r"stall must be \(duration, time\)"):
        SimulatedDevice(plant, stall=(0.1,))
    with pytest.raises(
        SoftMPCTypeError, match=r"knobs \['blackout', .*got faults=None and \['lossy'\]"
    ):
        SimulatedDevice(plant, lossy=0.1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        with pytest.raises(DeviceError, match=rf"cannot serve on udp://127.0.0.1:{port}: .*in use"):
            SimulatedDevice(plant, port=port)
    for url, why in [
        (
            "udp://127.0.0.1:abc",
            "udp://HOST:PORT, got 'udp://127.0.0.1:abc': Port could not be cast",
        ),
        ("udp://127.0.0.1:99999", "Port out of range"),
        ("udp://[::1", "Invalid IPv6 URL"),
        ("udp://[::1]:5000", "the link speaks IPv4"),
        ("udp://127.0.0.1:0", "udp://HOST:PORT, got 'udp://127.0.0.1:0'"),
        ("udp://127.0.0.1:5000/x", "udp://HOST:PORT, got 'udp://127.0.0.1:5000/x'"),
    ]:
        with pytest.raises(InvalidParameterError, match=re.escape(why)):
            parse_address(url)


@pytest.mark.wall_clock
def test_a_device_that_fell_behind_applies_the_commands_as_they_arrived(plant: Plant) -> None:
    """A device starved of the CPU (here: one period's integration made 40 ms slow) keeps
    its clock and integrates the periods it missed each with the command that had arrived
    by its boundary, as an on-time device would have held them: the late samples echo the
    commands written meanwhile, in order, not the one held when it fell behind."""
    rate = 500.0
    device = SimulatedDevice(plant, rate=rate, measure_dq=True)
    advance = device.stepper.advance
    slow = {"left": 1}

    def sometimes_slow(x, u, t0=0.0, force=None):
        if t0 >= 0.1 and slow["left"]:
            slow["left"] = 0
            time.sleep(0.04)
        return advance(x, u, t0, force)

    device.stepper.advance = sometimes_slow  # type: ignore[method-assign]
    samples: list = []
    with device, UdpDevice("127.0.0.1", device.port, n=2, n_u=2) as link:
        end = time.perf_counter() + 0.4
        k = 0
        while time.perf_counter() < end:
            k += 1
            link.write(np.array([1e-4 * k, 0.0]))
            if link.read() is not None:
                samples.extend(link.samples)
            time.sleep(1 / rate)
    late = [m for m in samples if m.late]
    assert len(late) >= 15  # about 20 periods of 2 ms in the 40 ms
    echoes = [m.applied_sequence for m in late]
    assert len(set(echoes)) >= len(late) // 2  # the commands as they came, not one held
    assert echoes == sorted(echoes)
