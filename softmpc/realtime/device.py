"""Devices: what the real-time runner reads measurements from and writes commands to.

A :class:`Device` has ``read() -> Measurement | None`` (the newest valid measurement that
arrived since the last call, or None), ``write(command)`` and ``close()``. A device may
also say which command it held over each sample interval (:attr:`Measurement.applied`),
which is what makes a run's log unbiased fit data, and keep every valid sample of a read
(:attr:`UdpDevice.samples`), not only the newest.
:class:`UdpDevice` speaks the wire protocol of :mod:`softmpc.realtime.protocol` over UDP:
it opens a session of its own (a random session number in its hello), ends it with a bye
on :meth:`UdpDevice.close`, drops and counts by reason every packet it cannot use
(malformed, another protocol version, another session, a measurement of another size, an
old sequence number) and counts the measurements lost (gaps in the sequence).
"""

from __future__ import annotations

import secrets
import socket
import time
from dataclasses import dataclass
from typing import Protocol, runtime_checkable
from urllib.parse import urlparse

import numpy as np
import numpy.typing as npt

from softmpc._validation import is_loopback
from softmpc.errors import DeviceError, InvalidParameterError, ProtocolError
from softmpc.realtime.protocol import (
    FLAG_APPLIED,
    FLAG_DQ,
    FLAG_LATE,
    FLAG_Z,
    HEADER,
    MAGIC,
    VERSION,
    Kind,
    decode,
    encode,
    measurement_count,
    newer,
)

__all__ = [
    "Device",
    "LinkCounters",
    "Measurement",
    "UdpDevice",
    "check_port",
    "parse_address",
]

CONNECT_TIMEOUT = 2.0
"""How long :class:`UdpDevice` waits for its first measurement by default [s] (longer than
a device's session idle time, so a client after one that ended without its bye gets in)."""


@dataclass(frozen=True)
class Measurement:
    """One sample from a device.

    Attributes:
        timestamp: the device's clock at sampling [s].
        q: bending angles, shape (n,), [rad].
        dq: bending rates, shape (n,), [rad/s], or None when the device does not measure them.
        z: chamber pressures (the actuator state), shape (n_z,), [Pa], or None.
        sequence: the packet's sequence number.
        applied: the command the device held over the sample interval that ended at this
            sample, shape (n_u,), or None when the device does not say.
        applied_sequence: the sequence number of the command packet ``applied`` came from
            (0: none of this session's, e.g. the device's initial command), or None.
        late: the device sent it after its period (it fell behind and caught up).
    """

    timestamp: float
    q: np.ndarray
    dq: np.ndarray | None = None
    z: np.ndarray | None = None
    sequence: int = 0
    applied: np.ndarray | None = None
    applied_sequence: int | None = None
    late: bool = False


@runtime_checkable
class Device(Protocol):
    """What the runner needs from a device."""

    def read(self) -> Measurement | None:
        """The newest valid measurement since the last call, or None (never blocks long)."""
        ...

    def write(self, command: np.ndarray) -> int | None:
        """Send the command u to hold from now on; its sequence number if it has one."""
        ...

    def close(self) -> None:
        """Release the link (idempotent)."""
        ...


@dataclass
class LinkCounters:
    """What a link dropped and lost, counted since it opened.

    Attributes:
        received: valid measurements accepted.
        malformed: packets refused by the protocol (bad magic, kind, size, non-finite q).
        version: packets of another protocol version.
        foreign: measurements of another session (another client's).
        wrong_count: measurements of another size than the arm's.
        last_count: the size of the last of those.
        old: packets dropped for an old sequence number (reordered or replayed).
        lost: measurements never received (gaps in the sequence numbers).
        superseded: valid measurements overtaken by a newer one in the same read.
        late: valid measurements the device flagged as sent late.
        errors: socket errors (the device went away).
        last_version: the protocol version of the last packet of another version.
        last_error: the last socket error's text.
    """

    received: int = 0
    malformed: int = 0
    version: int = 0
    foreign: int = 0
    wrong_count: int = 0
    last_count: int = 0
    old: int = 0
    lost: int = 0
    superseded: int = 0
    late: int = 0
    errors: int = 0
    last_version: int = 0
    last_error: str = ""

    def summary(self) -> dict[str, int]:
        """The counts the runner reports."""
        names = ("received", "malformed", "version", "foreign", "wrong_count", "old", "lost",
                 "superseded")  # fmt: skip
        return {name: int(getattr(self, name)) for name in names}

    def why_dropped(self, expected: int) -> str | None:
        """Why measurements that came were not used, in words (None: nothing came).

        Args:
            expected: the number of values a measurement must carry.
        """
        if self.wrong_count:
            return (
                f"{self.wrong_count} measurements of {self.last_count} values came, expected "
                f"{expected}: is the device serving the same arm?"
            )
        if self.version:
            return (
                f"{self.version} packets of protocol version {self.last_version} came, this "
                f"client speaks version {VERSION}: update the device"
            )
        if self.foreign:
            return (
                f"{self.foreign} measurements of another session came: another client holds "
                f"the device"
            )
        if self.malformed:
            return f"{self.malformed} malformed packets came"
        return None


def check_port(port: object, name: str = "port") -> int:
    """``port`` as an int in [0, 65535].

    Raises:
        InvalidParameterError: not an integer in that range.
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise InvalidParameterError(f"{name} must be an integer in [0, 65535], got {port!r}")
    return port


def parse_address(url: str, *, allow_remote: bool = False) -> tuple[str, int]:
    """``udp://HOST:PORT`` as (host, port); a non-loopback host only with ``allow_remote``.

    Raises:
        InvalidParameterError: another scheme, no host, an IPv6 host, no port or one out
            of [1, 65535], anything after the port, or a non-loopback host without
            ``allow_remote``.
    """
    form = f"device must be udp://HOST:PORT, got {url!r}"
    try:
        parsed = urlparse(url)
        port = parsed.port
    except ValueError as exc:  # a port that is not a number or beyond 65535, a bad IPv6 host
        raise InvalidParameterError(f"{form}: {exc}") from None
    if parsed.scheme != "udp" or not parsed.hostname or port is None or port == 0:
        raise InvalidParameterError(form)
    if parsed.path or parsed.query or parsed.fragment or parsed.username is not None:
        raise InvalidParameterError(form)
    host = parsed.hostname
    if ":" in host:
        raise InvalidParameterError(f"{form}: the link speaks IPv4, give an IPv4 address or name")
    if not is_loopback(host) and not allow_remote:
        raise InvalidParameterError(
            f"device host must be a loopback address (127.0.0.1) unless remote devices are "
            f"allowed explicitly (--allow-remote), got {host!r}"
        )
    return host, port


class UdpDevice:
    """A device at the other end of a UDP link speaking :mod:`softmpc.realtime.protocol`.

    On opening it sends a hello with a new session number, so the device knows where to
    send its measurements and whose commands to take; a command is sent with each
    :meth:`write`, a bye on :meth:`close`.

    Args:
        host: the device's address (loopback unless the caller allowed more).
        port: the device's UDP port.
        n: number of segments (size of q and q̇).
        n_u: size of the command u.
        n_z: size of the measured actuator state z (0: none).
        bind: the local address to bind (default 127.0.0.1, any free port).
        connect_timeout: how long to wait for the first measurement [s] (0: do not wait).
        session: the session number (default: a random one, never 0).

    Raises:
        DeviceError: no measurement arrived within ``connect_timeout`` (the message says
            what came instead, if anything), or the socket could not be opened.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        n: int,
        n_u: int,
        n_z: int = 0,
        bind: str = "127.0.0.1",
        connect_timeout: float = CONNECT_TIMEOUT,
        session: int | None = None,
    ) -> None:
        self.n, self.n_u, self.n_z = n, n_u, n_z
        self.address = (host, check_port(port))
        self.session = session if session is not None else secrets.randbits(32) or 1
        self.counters = LinkCounters()
        self.count = measurement_count(n, n_z, n_u)
        """The number of values a measurement carries."""
        self._sequence = 0
        self.samples: list[Measurement] = []
        """Every valid measurement the last :meth:`read` accepted, oldest first."""
        self._last: int | None = None
        self._start = time.perf_counter()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._closed = False
        try:
            self._sock.bind((bind, 0))
            self._sock.setblocking(False)
            self._send(Kind.HELLO, ())
            self._pending: Measurement | None = None
            if connect_timeout > 0:
                self._pending = self._wait(connect_timeout)
            self.first = self._pending
            """The first measurement (None without ``connect_timeout``): what the device gives."""
        except OSError as exc:
            self._sock.close()
            raise DeviceError(
                f"cannot open the link to udp://{host}:{port}: {exc.strerror or exc}"
            ) from None
        except BaseException:
            self._sock.close()
            raise

    def _wait(self, timeout: float) -> Measurement:
        deadline = time.perf_counter() + timeout
        while time.perf_counter() < deadline:
            found = self.read()
            if found is not None:
                return found
            self._send(Kind.HELLO, ())
            time.sleep(0.01)
        where = f"udp://{self.address[0]}:{self.address[1]}"
        why = self.counters.why_dropped(self.count)
        if why is not None:
            raise DeviceError(
                f"no valid measurement from the device at {where} within {timeout:g} s: {why}"
            )
        hint = "is `softmpc device-sim` running on that port?"
        if self.counters.last_error:
            hint = f"{self.counters.last_error}: {hint}"
        raise DeviceError(
            f"no measurement from the device at {where} within {timeout:g} s ({hint})"
        )

    def _send(self, kind: Kind, values: npt.ArrayLike) -> int:
        self._sequence = (self._sequence + 1) % 2**32
        packet = encode(
            kind, self._sequence, time.perf_counter() - self._start, values, session=self.session
        )
        try:
            self._sock.sendto(packet, self.address)
        except OSError as exc:  # e.g. ICMP port unreachable reported on a later send
            self.counters.errors += 1
            self.counters.last_error = exc.strerror or str(exc)
        return self._sequence

    def accept(self, data: bytes) -> Measurement | None:
        """One datagram as a measurement of this session, or None (dropped and counted)."""
        try:
            packet = decode(data, Kind.MEASUREMENT)
        except ProtocolError:
            if len(data) >= HEADER.size and data[:4] == MAGIC and data[4] != VERSION:
                self.counters.version += 1
                self.counters.last_version = data[4]
            else:
                self.counters.malformed += 1
            return None
        if packet.session != self.session:
            self.counters.foreign += 1
            return None
        values = packet.values
        if values.size != self.count:
            self.counters.wrong_count += 1
            self.counters.last_count = values.size
            return None
        if not newer(packet.sequence, self._last):
            self.counters.old += 1
            return None
        n, n_z = self.n, self.n_z
        q = values[:n]
        if not np.isfinite(q).all():
            self.counters.malformed += 1
            return None
        applied = values[2 * n + n_z :]
        echo = bool(packet.flags & FLAG_APPLIED) and bool(np.isfinite(applied).all())
        if self._last is not None:
            self.counters.lost += (packet.sequence - self._last - 1) % 2**32
        self._last = packet.sequence
        self.counters.received += 1
        late = bool(packet.flags & FLAG_LATE)
        self.counters.late += late
        return Measurement(
            timestamp=packet.timestamp,
            q=q.copy(),
            dq=values[n : 2 * n].copy() if packet.flags & FLAG_DQ else None,
            z=values[2 * n : 2 * n + n_z].copy() if packet.flags & FLAG_Z and n_z else None,
            sequence=packet.sequence,
            applied=applied.copy() if echo else None,
            applied_sequence=packet.echo if echo else None,
            late=late,
        )

    def read(self) -> Measurement | None:
        """The newest valid measurement that arrived since the last call, or None."""
        best, self._pending = self._pending, None
        samples = self.samples = [] if best is None else [best]
        while True:
            try:
                data = self._sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # connection refused: the device went away
                self.counters.errors += 1
                self.counters.last_error = exc.strerror or str(exc)
                break
            sample = self.accept(data)
            if sample is None:
                continue
            if best is not None:
                self.counters.superseded += 1
            best = sample
            samples.append(sample)
        return best

    def write(self, command: np.ndarray) -> int:
        """Send the command u (shape (n_u,)); returns the packet's sequence number."""
        return self._send(Kind.COMMAND, np.asarray(command, dtype=float).reshape(self.n_u))

    def close(self) -> None:
        """End the session (a bye) and close the socket (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._send(Kind.BYE, ())
        self._sock.close()

    def __enter__(self) -> UdpDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
