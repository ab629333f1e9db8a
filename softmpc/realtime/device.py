"""Devices: what the real-time runner reads measurements from and writes commands to.

A :class:`Device` has ``read() -> Measurement | None`` (the newest valid measurement that
arrived since the last call, or None), ``write(command)`` and ``close()``. A device may
also say which command it held over each sample interval (:attr:`Measurement.applied`),
which is what makes a run's log unbiased fit data, and keep every valid sample of a read
(:attr:`UdpDevice.samples`), not only the newest.
:class:`UdpDevice` speaks the wire protocol of :mod:`softmpc.realtime.protocol` over UDP:
it drops and counts malformed packets and old ones (reordered or replayed sequence
numbers), and counts the measurements lost (gaps in the sequence).
"""

from __future__ import annotations

import math
import socket
import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable
from urllib.parse import urlparse

import numpy as np
import numpy.typing as npt

from softmpc._validation import is_loopback
from softmpc.errors import DeviceError, InvalidParameterError, ProtocolError
from softmpc.realtime.protocol import (
    FLAG_APPLIED,
    FLAG_DQ,
    FLAG_Z,
    Kind,
    decode,
    encode,
    measurement_count,
    newer,
)

__all__ = ["Device", "LinkCounters", "Measurement", "UdpDevice", "parse_address"]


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
            (0: none yet, the device's initial command), or None.
    """

    timestamp: float
    q: np.ndarray
    dq: np.ndarray | None = None
    z: np.ndarray | None = None
    sequence: int = 0
    applied: np.ndarray | None = None
    applied_sequence: int | None = None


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
        malformed: packets refused by the protocol (bad magic, version, kind, size).
        old: packets dropped for an old sequence number (reordered or replayed).
        lost: measurements never received (gaps in the sequence numbers).
        superseded: valid measurements overtaken by a newer one in the same read.
    """

    received: int = 0
    malformed: int = 0
    old: int = 0
    lost: int = 0
    superseded: int = 0
    errors: list[str] = field(default_factory=list)


def parse_address(url: str, *, allow_remote: bool = False) -> tuple[str, int]:
    """``udp://HOST:PORT`` as (host, port); a non-loopback host only with ``allow_remote``.

    Raises:
        InvalidParameterError: another scheme, no port, or a non-loopback host without
            ``allow_remote``.
    """
    parsed = urlparse(url)
    if parsed.scheme != "udp" or parsed.hostname is None or parsed.port is None:
        raise InvalidParameterError(f"device must be udp://HOST:PORT, got {url!r}")
    host = parsed.hostname
    if not is_loopback(host) and not allow_remote:
        raise InvalidParameterError(
            f"device host must be a loopback address (127.0.0.1) unless remote devices are "
            f"allowed explicitly (--allow-remote), got {host!r}"
        )
    return host, parsed.port


class UdpDevice:
    """A device at the other end of a UDP link speaking :mod:`softmpc.realtime.protocol`.

    On opening it sends a hello, so the device knows where to send its measurements; a
    command is sent with each :meth:`write`.

    Args:
        host: the device's address (loopback unless the caller allowed more).
        port: the device's UDP port.
        n: number of segments (size of q and q̇).
        n_u: size of the command u.
        n_z: size of the measured actuator state z (0: none).
        bind: the local address to bind (default 127.0.0.1, any free port).
        connect_timeout: how long to wait for the first measurement [s] (0: do not wait).

    Raises:
        DeviceError: no measurement arrived within ``connect_timeout``.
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
        connect_timeout: float = 1.0,
    ) -> None:
        self.n, self.n_u, self.n_z = n, n_u, n_z
        self.address = (host, int(port))
        self.counters = LinkCounters()
        self._count = measurement_count(n, n_z, n_u)
        self._sequence = 0
        self.samples: list[Measurement] = []
        """Every valid measurement the last :meth:`read` accepted, oldest first."""
        self._last: int | None = None
        self._start = time.perf_counter()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((bind, 0))
            self._sock.setblocking(False)
            self._send(Kind.HELLO, ())
            self._pending: Measurement | None = None
            if connect_timeout > 0:
                self._pending = self._wait(connect_timeout)
            self.first = self._pending
            """The first measurement (None without ``connect_timeout``): what the device gives."""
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
        raise DeviceError(
            f"no measurement from the device at udp://{self.address[0]}:{self.address[1]} "
            f"within {timeout:g} s (is `softmpc device-sim` running on that port?)"
        )

    def _send(self, kind: Kind, values: npt.ArrayLike) -> int:
        self._sequence += 1
        packet = encode(kind, self._sequence, time.perf_counter() - self._start, values)
        try:
            self._sock.sendto(packet, self.address)
        except OSError as exc:  # e.g. ICMP port unreachable reported on a later send
            self.counters.errors.append(str(exc))
        return self._sequence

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
                self.counters.errors.append(str(exc))
                break
            try:
                packet = decode(data, Kind.MEASUREMENT, self._count)
            except ProtocolError:
                self.counters.malformed += 1
                continue
            if not newer(packet.sequence, self._last):
                self.counters.old += 1
                continue
            values = packet.values
            n, n_z = self.n, self.n_z
            applied = bool(packet.flags & FLAG_APPLIED) and math.isfinite(values[-1])
            sample = Measurement(
                timestamp=packet.timestamp,
                q=values[:n].copy(),
                dq=values[n : 2 * n].copy() if packet.flags & FLAG_DQ else None,
                z=values[2 * n : 2 * n + n_z].copy() if packet.flags & FLAG_Z and n_z else None,
                sequence=packet.sequence,
                applied=values[2 * n + n_z : -1].copy() if applied else None,
                applied_sequence=int(values[-1]) if applied else None,
            )
            if not np.isfinite(sample.q).all():
                self.counters.malformed += 1
                continue
            if self._last is not None:
                self.counters.lost += (packet.sequence - self._last - 1) % 2**32
            self._last = packet.sequence
            self.counters.received += 1
            if best is not None:
                self.counters.superseded += 1
            best = sample
            samples.append(sample)
        return best

    def write(self, command: np.ndarray) -> int:
        """Send the command u (shape (n_u,)); returns the packet's sequence number."""
        return self._send(Kind.COMMAND, np.asarray(command, dtype=float).reshape(self.n_u))

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self._sock.close()

    def __enter__(self) -> UdpDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
