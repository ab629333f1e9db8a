"""A simulated device: the plant advancing in wall-clock time behind the wire protocol.

:class:`SimulatedDevice` binds a UDP socket (127.0.0.1 by default), answers a client's
hello with the initial state, and from the client's first command on advances the plant
one device period at a time on the wall clock, holding the newest valid command, and
sends a measurement each period to the client: q with Gaussian noise, optionally q̇ and
the chamber pressures, and the command it held over the period with that command's
sequence number (what a run's log needs to be unbiased fit data). Knobs give the faults a
real link has: measurement latency, packet loss, reordering and a blackout window in which
nothing is sent. It runs in a thread (:meth:`SimulatedDevice.start` / :meth:`SimulatedDevice.stop`,
or ``with``) or in the foreground (:meth:`SimulatedDevice.serve`, ``softmpc device-sim``).
"""

from __future__ import annotations

import heapq
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector, non_negative, positive
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    ProtocolError,
    SimulationDiverged,
)
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant, as_plant
from softmpc.realtime.protocol import FLAG_APPLIED, FLAG_DQ, FLAG_Z, Kind, decode, encode, newer
from softmpc.sim.integrators import default_integrator, integrator_class

__all__ = ["DeviceCounters", "SimulatedDevice"]


@dataclass
class DeviceCounters:
    """What the simulated device saw and did.

    Attributes:
        periods: plant periods advanced.
        sent: measurements sent.
        dropped: measurements dropped on purpose (loss, blackout).
        reordered: measurements sent after the next one on purpose.
        commands: valid commands accepted.
        refused: packets refused (malformed, old sequence, command out of range).
        overruns: periods started late by more than one period (the device fell behind).
    """

    periods: int = 0
    sent: int = 0
    dropped: int = 0
    reordered: int = 0
    commands: int = 0
    refused: int = 0
    overruns: int = 0


class SimulatedDevice:
    """The plant behind the wire protocol, advancing in wall-clock time.

    Args:
        plant: a :class:`~softmpc.model.plant.Plant` or a CurvatureDynamics (for an arm
            the device builds its own dynamics of the same arm and actuator, so that its
            thread shares no compiled core with the caller's).
        host: the address to bind (default 127.0.0.1).
        port: the UDP port (0: any free one; see :attr:`port`).
        rate: the device's rate [Hz] (one plant period and one measurement per 1/rate).
        noise: standard deviation of the Gaussian noise on q [rad].
        latency: delay between sampling and sending a measurement [s].
        loss: probability of dropping a measurement (0 ≤ loss < 1).
        reorder: probability of sending a measurement after the next one (0 ≤ reorder < 1).
        blackout: (start, duration) [s] after the first command in which nothing is sent, or None.
        measure_dq: send q̇ too (flag bit 0).
        measure_z: send the chamber pressures z too (flag bit 1).
        seed: the noise and fault generator's seed.
        q0: initial bending angles [rad] (default 0).

    Raises:
        InvalidParameterError: a non-positive rate, negative noise or latency, a
            probability outside [0, 1).
    """

    def __init__(
        self,
        plant: Plant | object,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        rate: float = 1000.0,
        noise: float = 0.0,
        latency: float = 0.0,
        loss: float = 0.0,
        reorder: float = 0.0,
        blackout: tuple[float, float] | None = None,
        measure_dq: bool = False,
        measure_z: bool = False,
        seed: int = 0,
        q0: npt.ArrayLike | None = None,
    ) -> None:
        given = as_plant(plant)
        # its own dynamics: the compiled core's period integrators release the GIL and keep
        # workspace per core, so a device thread must not share a core with the runner
        self.plant = (
            Plant(CurvatureDynamics(given.dynamics.arm), given.actuator)
            if isinstance(given.dynamics, CurvatureDynamics)
            else given
        )
        self.period = 1.0 / positive(rate, "rate", "Hz")
        self.noise = non_negative(noise, "noise", "rad")
        self.latency = non_negative(latency, "latency", "s")
        for name, value in (("loss", loss), ("reorder", reorder)):
            if not 0.0 <= value < 1.0:
                raise InvalidParameterError(f"{name} must be in [0, 1), got {value!r}")
        self.loss, self.reorder = float(loss), float(reorder)
        self.blackout = blackout
        self.measure_dq, self.measure_z = measure_dq, measure_z and self.plant.n_z > 0
        self.counters = DeviceCounters()
        n = self.plant.n
        q_init = np.zeros(n) if q0 is None else as_vector(q0, "q0", n)
        self.x = self.plant.initial_state(q_init, np.zeros(n))
        name = default_integrator(self.plant, self.period, q_init)
        self._stepper = integrator_class(name)(self.plant, self.period, None, self.x)
        self._u = np.zeros(self.plant.n_u)
        self._u_sequence = 0
        self._applied: tuple[np.ndarray, int] | None = (self._u, 0)  # the initial command
        self._rng = np.random.default_rng(seed)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))
        self._sock.setblocking(False)
        self._client: tuple[str, int] | None = None
        self._hellos = 0
        self._last_command: int | None = None
        self._sequence = 0
        self._outbox: list[tuple[float, int, bytes]] = []
        self._held: bytes | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.t = 0.0
        """The plant's time since the first command [s]."""
        self.error: str | None = None
        """Why the device stopped on its own (the plant diverged), or None."""

    @property
    def port(self) -> int:
        """The UDP port the device listens on."""
        return int(self._sock.getsockname()[1])

    def _receive(self) -> None:
        while True:
            try:
                data, sender = self._sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError, ConnectionError):
                return
            try:
                packet = decode(data)
            except ProtocolError:
                self.counters.refused += 1
                continue
            if packet.kind == Kind.HELLO:
                self._client = sender
                self._hellos += 1
                continue
            if packet.kind != Kind.COMMAND or packet.values.shape != self._u.shape:
                self.counters.refused += 1
                continue
            if not newer(packet.sequence, self._last_command):
                self.counters.refused += 1
                continue
            try:
                self.plant.check_command(packet.values)
            except ControllerError:
                self.counters.refused += 1
                continue
            if not np.isfinite(packet.values).all():
                self.counters.refused += 1
                continue
            self._last_command = packet.sequence
            self._client = sender
            self._u, self._u_sequence = packet.values, packet.sequence
            self.counters.commands += 1

    def _measurement(self) -> bytes:
        n = self.plant.n
        q = self.x[:n] + (self._rng.normal(0.0, self.noise, n) if self.noise else 0.0)
        dq = self.x[n : 2 * n] if self.measure_dq else np.full(n, np.nan)
        z = self.x[2 * n :] if self.measure_z else np.full(self.plant.n_z, np.nan)
        flags = (FLAG_DQ if self.measure_dq else 0) | (FLAG_Z if self.measure_z else 0)
        if self._applied is None:
            applied = np.full(self.plant.n_u + 1, np.nan)
        else:
            applied = np.append(self._applied[0], float(self._applied[1]))
            flags |= FLAG_APPLIED
        self._sequence += 1
        payload = np.concatenate((q, dq, z, applied))
        return encode(Kind.MEASUREMENT, self._sequence, self.t, payload, flags)

    def _queue(self, packet: bytes, now: float) -> None:
        """Apply the faults (blackout, loss, reordering) and queue the packet for sending."""
        start, length = self.blackout if self.blackout is not None else (0.0, 0.0)
        if (length > 0 and start <= self.t < start + length) or (
            self.loss and self._rng.random() < self.loss
        ):
            self.counters.dropped += 1
            return
        if self._held is None and self.reorder and self._rng.random() < self.reorder:
            self._held = packet
            self.counters.reordered += 1
            return
        heapq.heappush(self._outbox, (now + self.latency, self._sequence, packet))
        if self._held is not None:
            heapq.heappush(self._outbox, (now + self.latency, self._sequence + 1, self._held))
            self._held = None

    def _flush(self, now: float) -> None:
        while self._outbox and self._outbox[0][0] <= now and self._client is not None:
            _, _, packet = heapq.heappop(self._outbox)
            try:
                self._sock.sendto(packet, self._client)
                self.counters.sent += 1
            except OSError:  # the client went away; keep serving
                self.counters.dropped += 1

    def serve(self, duration: float | None = None) -> None:
        """Run in the foreground until :meth:`stop` (or ``duration`` [s] of plant time)."""
        clock = time.perf_counter
        # Until the first command the plant rests at its initial state (so t = 0 is when
        # the client starts controlling); a hello is answered with that state.
        while self.counters.commands == 0 and not self._stop.is_set():
            self._receive()
            if self._hellos:
                self._hellos = 0
                self._queue(self._measurement(), clock())
            self._flush(clock())
            time.sleep(2e-4)
        start = clock()
        k = 0
        while not self._stop.is_set() and (duration is None or self.t < duration):
            k += 1
            deadline = start + k * self.period
            while (now := clock()) < deadline:
                self._receive()
                self._flush(now)
                remaining = deadline - clock()
                if remaining > 2e-4:
                    time.sleep(min(remaining - 1e-4, 1e-3))
            if now - deadline > self.period:
                self.counters.overruns += 1
            self._receive()
            self._applied = (self._u, self._u_sequence)
            try:
                self.x = self._stepper.advance(self.x, self._u, self.t, None)
            except SimulationDiverged as exc:  # the plant broke: go silent, as a device would
                self.error = str(exc)
                return
            self.t = k * self.period
            self.counters.periods += 1
            self._queue(self._measurement(), now)
            self._flush(now)

    def start(self) -> SimulatedDevice:
        """Serve in a background thread (stopped by :meth:`stop`)."""
        self._thread = threading.Thread(target=self.serve, name="softmpc-device-sim", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop serving, join the thread (if any) and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._sock.close()

    def __enter__(self) -> SimulatedDevice:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
