"""The faults a simulated device reproduces: a link's, and its own freezes.

:class:`Faults` holds the knobs (validated once); :class:`Outbox` is the sending side of a
device's link with them applied: each measurement is dropped (with probability ``loss``,
or in the blackout window), held back and sent after the next one (``reorder``), and sent
``latency`` plus a uniform random ``jitter`` after it was taken (a jitter above a period
reorders too). A stall is the device's own: the device freezes for ``stall[0]`` seconds
at plant time ``stall[1]`` (it neither reads, integrates nor sends), then resumes on its
clock (docs/hardware.md).
"""

from __future__ import annotations

import heapq
import socket
from dataclasses import dataclass

import numpy as np

from softmpc._validation import non_negative
from softmpc.errors import InvalidParameterError

__all__ = ["Faults", "Outbox"]


def _window(value: tuple[float, float] | None, name: str, first: str, second: str) -> None:
    if value is None:
        return
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"{name} must be ({first}, {second}) in seconds, got {value!r}"
        ) from None
    non_negative(a, f"{name} {first}", "s")
    non_negative(b, f"{name} {second}", "s")


@dataclass(frozen=True)
class Faults:
    """The fault knobs of a simulated device (module docstring).

    Attributes:
        latency: delay between sampling and sending a measurement [s].
        jitter: the largest further random delay of each measurement [s] (uniform from 0).
        loss: probability of dropping a measurement (0 ≤ loss < 1).
        reorder: probability of sending a measurement after the next one (0 ≤ reorder < 1).
        blackout: (start, duration) [s] of plant time in which nothing is sent, or None.
        stall: (duration, time) [s]: the device freezes for ``duration`` at plant time
            ``time``, or None.
    """

    latency: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    reorder: float = 0.0
    blackout: tuple[float, float] | None = None
    stall: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        non_negative(self.latency, "latency", "s")
        non_negative(self.jitter, "jitter", "s")
        for name in ("loss", "reorder"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
                raise InvalidParameterError(f"{name} must be in [0, 1), got {value!r}")
        _window(self.blackout, "blackout", "start", "duration")
        _window(self.stall, "stall", "duration", "time")

    def blacked_out(self, t: float) -> bool:
        """Whether plant time t [s] is in the blackout window."""
        if self.blackout is None:
            return False
        start, length = self.blackout
        return length > 0 and start <= t < start + length


class Outbox:
    """Measurements on their way out, with the link's faults applied (module docstring).

    Args:
        faults: the knobs.
        rng: the generator of the random faults.
    """

    def __init__(self, faults: Faults, rng: np.random.Generator) -> None:
        self.faults = faults
        self._rng = rng
        self._heap: list[tuple[float, int, bytes, tuple[str, int]]] = []
        self._held: tuple[bytes, tuple[str, int]] | None = None
        self._order = 0
        self.dropped = 0
        """Measurements dropped on purpose (loss, blackout) or because the send failed."""
        self.reordered = 0
        """Measurements sent after the next one on purpose."""
        self.sent = 0
        """Measurements handed to the socket."""

    def queue(self, packet: bytes, to: tuple[str, int], now: float, t: float) -> None:
        """Queue ``packet`` (sampled at plant time t [s], wall time ``now`` [s]) for ``to``."""
        faults = self.faults
        if faults.blacked_out(t) or (faults.loss and self._rng.random() < faults.loss):
            self.dropped += 1
            return
        if self._held is None and faults.reorder and self._rng.random() < faults.reorder:
            self._held = (packet, to)
            self.reordered += 1
            return
        self._push(packet, to, now)
        if self._held is not None:
            self._push(*self._held, now)
            self._held = None

    def _push(self, packet: bytes, to: tuple[str, int], now: float) -> None:
        due = now + self.faults.latency
        if self.faults.jitter:
            due += self._rng.uniform(0.0, self.faults.jitter)
        self._order += 1
        heapq.heappush(self._heap, (due, self._order, packet, to))

    def flush(self, sock: socket.socket, now: float) -> None:
        """Send every queued packet that is due at ``now``."""
        heap = self._heap
        while heap and heap[0][0] <= now:
            _, _, packet, to = heapq.heappop(heap)
            try:
                sock.sendto(packet, to)
                self.sent += 1
            except OSError:  # the client went away; keep serving
                self.dropped += 1
