"""A simulated device: the plant advancing in wall-clock time behind the wire protocol.

:class:`SimulatedDevice` binds a UDP socket (127.0.0.1 by default), takes sessions and
commands as :class:`~softmpc.realtime.session.CommandInbox` says, answers a session's
hello with the initial state, and from the first command on advances the plant one device
period at a time on the wall clock, holding the newest valid command as it is (through
the plant's :class:`~softmpc.sim.session.PlantSession`, ``as_given``: the inbox checked
it, and the device models no transport delay), and sends a
measurement each period to the session's client: q with Gaussian noise, optionally q̇
and the chamber pressures, and the command it held over the period with that command's
sequence number (what a run's log needs to be unbiased fit data).

It holds its rate: a period's work is bounded and known, a fixed number of exprb43
substeps chosen and checked at start-up (:class:`~softmpc.realtime.fixed_step.FixedStep`),
and every path a period takes is run before the first sample is served. When it falls
behind nonetheless (a machine busy with other work), it keeps its clock: the periods it
missed are integrated each with the newest command that had arrived by its boundary (the
kernel stamps each datagram's arrival), as an on-time device would have held them, and
their samples sent at once, late, flagged (:data:`~softmpc.realtime.protocol.FLAG_LATE`)
and counted, and an event says so; after a ``stall`` (a freeze of the device itself) the
missed periods hold the command it held, as a frozen device reads none.
:attr:`SimulatedDevice.times` has each period's work time. The knobs of
:class:`~softmpc.realtime.faults.Faults` give the faults a real link has (latency, jitter,
loss, reordering, a blackout) and a freeze of the device (stall). With ``drifts`` the
arm's parameters drift (:class:`~softmpc.sim.drift.Drift`, ``stiffness=1.2@1.0:2.0``): the
device switches to the plant of each level of the staircase
(:func:`~softmpc.sim.drift.level_times`) when its time comes, every level's plant and
period integrator (the substeps chosen at start-up for the arm as given) built before the
first sample is served.
It runs in a thread (:meth:`SimulatedDevice.start` / :meth:`SimulatedDevice.stop`, or
``with``) or in the foreground (:meth:`SimulatedDevice.serve`, ``softmpc device-sim``).
"""

from __future__ import annotations

import dataclasses
import gc
import math
import socket
import struct
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector, non_negative, positive
from softmpc.errors import (
    DeviceError,
    InvalidParameterError,
    SimulationDiverged,
    SoftMPCTypeError,
)
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant, as_plant
from softmpc.realtime.device import check_port
from softmpc.realtime.faults import Faults, Outbox
from softmpc.realtime.fixed_step import FixedStep
from softmpc.realtime.limits import command_limits, device_range
from softmpc.realtime.period_times import PeriodTimes
from softmpc.realtime.protocol import (
    FLAG_APPLIED,
    FLAG_DQ,
    FLAG_LATE,
    FLAG_Z,
    VERSION,
    Kind,
    encode,
)
from softmpc.realtime.session import CommandInbox, Refusals
from softmpc.sim.drift import Drift, drifted_arm, level_times
from softmpc.sim.session import PlantSession

__all__ = ["DeviceCounters", "SimulatedDevice"]

WARM_UP_PERIODS = 20
"""Periods run on a scratch state before the first sample is served."""

SO_TIMESTAMPNS: int | None = getattr(
    socket, "SO_TIMESTAMPNS", 35 if sys.platform == "linux" else None
)
"""The socket option that has Linux stamp each datagram's arrival (``<asm/socket.h>``; the
socket module does not export it); None elsewhere: the arrival is when it was read."""


@dataclass
class DeviceCounters:
    """What the simulated device saw and did.

    Attributes:
        periods: plant periods advanced.
        sent: measurements sent.
        dropped: measurements dropped on purpose (loss, blackout) or failed to send.
        reordered: measurements sent after the next one on purpose.
        commands: valid commands accepted.
        refused: datagrams refused, by reason (:class:`~softmpc.realtime.session.Refusals`).
        sessions: sessions opened.
        late: periods whose sample was sent more than a period after its boundary (the
            device fell behind, kept its clock and caught up).
        stalls: freezes of the ``stall`` knob done.
    """

    periods: int = 0
    sent: int = 0
    dropped: int = 0
    reordered: int = 0
    commands: int = 0
    refused: Refusals = field(default_factory=Refusals)
    sessions: int = 0
    late: int = 0
    stalls: int = 0

    def __str__(self) -> str:
        refused = ", ".join(f"{k} {v}" for k, v in self.refused.as_dict().items()) or "none"
        return (
            f"{self.periods} periods, {self.sent} measurements sent, {self.dropped} dropped, "
            f"{self.reordered} reordered, {self.late} late, {self.commands} commands taken, "
            f"refused: {refused}, {self.sessions} sessions, {self.stalls} stalls"
        )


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
        faults: the link's and the device's faults (:class:`~softmpc.realtime.faults.Faults`).
        measure_dq: send q̇ too (flag bit 0).
        measure_z: send the chamber pressures z too (flag bit 1).
        seed: the noise and fault generator's seed (an integer >= 0).
        q0: initial bending angles [rad] (default 0).
        on_event: called with a line of text when the device falls behind or stalls
            (default: kept in :attr:`events` only).
        drifts: parameters of the arm drifting linearly over plant time (module
            docstring; an arm's plant only, its own actuator).
        **knobs: the fields of :class:`~softmpc.realtime.faults.Faults` one by one
            (``latency=``, ``loss=``, ...), instead of ``faults``.

    Raises:
        InvalidParameterError: a non-positive rate, negative noise, a bad fault knob, a
            negative seed, a plant the device cannot integrate at its rate, or drifts on
            a plant that is not an arm alone.
        SoftMPCTypeError: ``faults`` and knobs both given, or an unknown knob.
        DeviceError: the address cannot be bound (in use, not this machine's).
    """

    def __init__(
        self,
        plant: Plant | object,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        rate: float = 1000.0,
        noise: float = 0.0,
        faults: Faults | None = None,
        measure_dq: bool = False,
        measure_z: bool = False,
        seed: int = 0,
        q0: npt.ArrayLike | None = None,
        on_event: Callable[[str], None] | None = None,
        drifts: Sequence[Drift] = (),
        **knobs: object,
    ) -> None:
        seed, port = _seed(seed), check_port(port)  # the cheap checks before any work
        given = as_plant(plant)
        # its own dynamics: the compiled core's period integrators release the GIL and keep
        # workspace per core, so a device thread must not share a core with the runner
        if given.environment is not None:
            raise InvalidParameterError(
                "the simulated device runs its arm in free space in this step (its fixed "
                "substeps are chosen on a free motion); give it the plant without its "
                f"environment, got one with {given.environment.summary}"
            )
        self.plant = (
            Plant(CurvatureDynamics(given.dynamics.arm), given.actuator)
            if isinstance(given.dynamics, CurvatureDynamics)
            else given
        )
        self.period = 1.0 / positive(rate, "rate", "Hz")
        self.noise = non_negative(noise, "noise", "rad")
        self.faults = _faults(faults, knobs)
        self.measure_dq, self.measure_z = measure_dq, measure_z and self.plant.n_za > 0
        self.counters = DeviceCounters()
        self.times = PeriodTimes()
        """The wall and CPU time of each period's work."""
        self.events: list[str] = []
        """What the device reported (fell behind, stalled), in order."""
        self._on_event = on_event
        n = self.plant.n
        q_init = np.zeros(n) if q0 is None else as_vector(q0, "q0", n)
        safe, _, _ = command_limits(self.plant)
        stepper = FixedStep.choose(self.plant, self.period, q_init, safe)
        self.session = PlantSession(self.plant, stepper, self.period, as_given=True)
        """The plant's period: the inbox's command held as it is (no delay line: the device
        models none), advanced by a :class:`FixedStep` (its substeps, error and cost
        checked at start-up)."""
        self.session.reset(self.plant.initial_state(q_init, np.zeros(n)))
        self._levels = self._drifting(tuple(drifts), stepper.substeps)
        self._level = 0
        self.inbox = CommandInbox(*device_range(self.plant), safe)
        self._applied = (self.inbox.command, 0)
        self._seed = seed
        self._rng = np.random.default_rng(self._seed)
        self._outbox = Outbox(self.faults, self._rng)
        self._sequence = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._stalled = False
        self._versions_said: set[int] = set()
        self._inbound: deque[tuple[float, bytes, tuple[str, int]]] = deque()
        """Datagrams read from the socket, not yet taken: (arrival [s], data, sender)."""
        self.t = 0.0
        """The plant's time since the first command [s]."""
        self.error: str | None = None
        """Why the device stopped on its own (the plant diverged), or None."""
        self._sock = _bind(host, port)
        self._sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        """Where the warm-up's samples go (127.0.0.1, any free port)."""
        try:
            self._sink.bind(("127.0.0.1", 0))
            self._sink.setblocking(False)
            self._warm_up(WARM_UP_PERIODS)
        except BaseException:
            self._sock.close()
            self._sink.close()
            raise

    @property
    def port(self) -> int:
        """The UDP port the device listens on."""
        return int(self._sock.getsockname()[1])

    @property
    def x(self) -> np.ndarray:
        """The plant's state (q, q̇, z)."""
        return self.session.x

    @property
    def stepper(self) -> FixedStep:
        """The period integrator (of the drifting plant's level now)."""
        return cast(FixedStep, self.session.integrator)

    @property
    def held(self) -> np.ndarray:
        """The command the device holds now."""
        return self.inbox.command

    def _event(self, text: str) -> None:
        self.events.append(text)
        if self._on_event is not None:
            self._on_event(text)

    def _drain(self) -> None:
        """Move every datagram waiting on the socket to the inbound queue, with its arrival
        time on the perf_counter clock (the kernel's time stamp where it gives one)."""
        offset = time.time() - time.perf_counter()
        while True:
            try:
                data, ancillary, _, sender = self._sock.recvmsg(65536, 64)
            except (BlockingIOError, InterruptedError, ConnectionError):
                return
            arrived = _arrival(ancillary)
            self._inbound.append(
                (time.perf_counter() if arrived is None else arrived - offset, data, sender)
            )

    def _receive(self, up_to: float) -> None:
        """Take the datagrams that arrived by ``up_to`` [s, perf_counter], in order."""
        self._drain()
        inbound = self._inbound
        while inbound and inbound[0][0] <= up_to:
            arrived, data, sender = inbound.popleft()
            self.inbox.handle(data, sender, arrived)
            if self.inbox.refused.versions_seen - self._versions_said:
                self._versions_said |= self.inbox.refused.versions_seen
                self._event(
                    f"refused packets of protocol version "
                    f"{sorted(self._versions_said)} from {sender[0]}:{sender[1]}: this device "
                    f"speaks version {VERSION}"
                )

    def _measurement(self, flags: int) -> bytes:
        n = self.plant.n
        q = self.x[:n] + (self._rng.normal(0.0, self.noise, n) if self.noise else 0.0)
        dq = self.x[n : 2 * n] if self.measure_dq else np.full(n, np.nan)
        za = self.plant.n_za  # the actuator's state: a viscoelastic branch is not measured
        z = self.x[2 * n : 2 * n + za] if self.measure_z else np.full(za, np.nan)
        flags |= (FLAG_DQ if self.measure_dq else 0) | (FLAG_Z if self.measure_z else 0)
        command, sequence = self._applied
        self._sequence += 1
        payload = np.concatenate((q, dq, z, command))
        return encode(
            Kind.MEASUREMENT, self._sequence, self.t, payload, flags | FLAG_APPLIED,
            session=self.inbox.session, echo=sequence,
        )  # fmt: skip

    def _send_sample(self, now: float, flags: int = 0) -> None:
        client = self.inbox.client
        if client is not None:
            self._outbox.queue(self._measurement(flags), client, now, self.t)
        self._outbox.flush(self._sock, now)

    def _drifting(self, drifts: tuple[Drift, ...], substeps: int) -> list[tuple[float, FixedStep]]:
        """The staircase of ``drifts``: (time [s], the period integrator from then on)."""
        if not drifts:
            return []
        dynamics = self.plant.dynamics
        if not isinstance(dynamics, CurvatureDynamics):
            raise InvalidParameterError(
                f"drifts need an arm's plant (a CurvatureDynamics), got {type(dynamics).__name__}"
            )
        levels = []
        for t in level_times(drifts):
            arm = drifted_arm(dynamics.arm, drifts, math.nextafter(t, math.inf))
            plant = Plant(CurvatureDynamics(arm, backend=dynamics.backend.name))
            levels.append((t, FixedStep(plant, self.period, substeps)))
        return levels

    def _period(self, k: int, started: float, late: bool) -> None:
        """Advance the plant over period k with the command held, send its sample."""
        levels = self._levels
        while self._level < len(levels) and levels[self._level][0] <= self.t + 1e-9:
            self.session.switch(levels[self._level][1])  # the drifting plant's next level
            self._level += 1
        self._applied = (self.inbox.command, self.inbox.sequence)
        self.session.step(self._applied[0], self.t)
        self.t = k * self.period
        self.counters.periods += 1
        self._send_sample(started, FLAG_LATE if late else 0)

    def _warm_up(self, periods: int) -> None:
        """Run every path a period takes, a session's packets included, ``periods`` times on
        scratch copies: the state, the inbox, the outbox and a sink socket (nothing reaches
        a client)."""
        saved = (self.x.copy(), self.t, self._sequence, self._applied, self.inbox, self._outbox)
        stepper, level = self.stepper, self._level
        count, rng = self.counters.periods, self._rng
        inbox = CommandInbox(self.inbox.low, self.inbox.high, self.inbox.command)
        self._rng = np.random.default_rng(0)
        self.inbox, self._outbox = inbox, Outbox(self.faults, self._rng)
        try:
            address = self._sink.getsockname()
            inbox.handle(encode(Kind.HELLO, 1, 0.0, session=1), address, 0.0)
            for k in range(periods):
                command = encode(Kind.COMMAND, k + 2, 0.0, inbox.command, session=1)
                inbox.handle(command, address, 0.0)
                self._period(k + 1, time.perf_counter(), late=bool(k % 2))
            self._outbox.flush(self._sock, float("inf"))
            while True:  # empty the sink
                try:
                    self._sink.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
        finally:
            x, self.t, self._sequence, self._applied, self.inbox, self._outbox = saved
            self.counters.periods, self._rng = count, rng
            self.session.switch(stepper)  # the level and the state it had
            self.session.x, self._level = x, level

    def _stall(self, now: float) -> bool:
        """Freeze now if the stall knob says so; whether it froze."""
        stall = self.faults.stall
        if stall is None or self._stalled or self.t < stall[1]:
            return False
        self._stalled = True
        self.counters.stalls += 1
        time.sleep(stall[0])  # frozen: nothing read, integrated or sent
        self._event(
            f"stalled for {(time.perf_counter() - now) * 1e3:.3g} ms at t = {self.t:.6g} s "
            f"(the stall knob)"
        )
        return True

    def _before_first_command(self) -> None:
        """Rest at the initial state until a command came; answer each hello with it. A
        scratch period each period keeps the period's path as warm as it is when serving."""
        clock = time.perf_counter
        warm = clock()
        while self.inbox.commands == 0 and not self._stop.is_set():
            now = clock()
            self._receive(now)
            if self.inbox.hellos:
                self.inbox.hellos = 0
                self._send_sample(now)
            self._outbox.flush(self._sock, now)
            if now >= warm:
                self._warm_up(1)
                warm = now + self.period
            time.sleep(2e-4)

    def serve(self, duration: float | None = None, *, collect_garbage: bool = True) -> None:
        """Run in the foreground until :meth:`stop` (or ``duration`` [s] of plant time).

        ``collect_garbage=False`` disables Python's cyclic garbage collector while serving
        (``softmpc device-sim``: no collector pause in a period; a device in a thread of
        another program leaves the collector as it is)."""
        collecting = gc.isenabled()
        if not collect_garbage:
            gc.collect()
            gc.freeze()
            gc.disable()
        try:
            self._before_first_command()
            self._run(duration)
        finally:
            self._counts()
            if not collect_garbage:
                gc.unfreeze()
                if collecting:
                    gc.enable()

    def _run(self, duration: float | None) -> None:
        clock, period = time.perf_counter, self.period
        start = clock()
        k = 0
        try:
            while not self._stop.is_set() and (duration is None or self.t < duration):
                deadline = start + (k + 1) * period
                while (now := clock()) < deadline:
                    self._receive(now)
                    self._outbox.flush(self._sock, now)
                    remaining = deadline - clock()
                    if remaining > 2e-4:
                        time.sleep(min(remaining - 1e-4, 1e-3))
                frozen = self._stall(now)
                due = math.floor((clock() - start) / period)
                if due > k + 1:
                    self._catch_up(k, due, start, frozen)
                    k = due - 1
                k += 1
                began, cpu = clock(), time.thread_time()
                self._receive(began)
                self._period(k, began, late=False)
                self.times.record(
                    clock() - began, time.thread_time() - cpu, began - (start + k * period), self.t
                )
        except SimulationDiverged as exc:  # the plant broke: go silent, as a device would
            self.error = str(exc)

    def _catch_up(self, k: int, due: int, start: float, frozen: bool) -> None:
        """Periods k+1 .. due-1 are past: integrate each with the command the device would
        have held (the newest that had arrived by its boundary; after a freeze, the one it
        held: a frozen device reads none) and send their samples late, flagged and counted."""
        clock = time.perf_counter
        behind = clock() - (start + (k + 1) * self.period)
        for j in range(k + 1, due):
            began, cpu = clock(), time.thread_time()
            if not frozen:
                self._receive(start + j * self.period)
            self._period(j, began, late=True)
            self.counters.late += 1
            self.times.record(
                clock() - began, time.thread_time() - cpu, began - (start + j * self.period), self.t
            )
        self._event(
            f"fell behind by {behind * 1e3:.3g} ms at t = {(k + 1) * self.period:.6g} s: "
            f"kept the clock, sent {due - k - 1} sample{'s' if due - k - 2 else ''} late"
        )

    def _counts(self) -> None:
        counters = self.counters
        counters.sent, counters.dropped = self._outbox.sent, self._outbox.dropped
        counters.reordered = self._outbox.reordered
        counters.commands, counters.sessions = self.inbox.commands, self.inbox.sessions
        counters.refused = self.inbox.refused

    def start(self) -> SimulatedDevice:
        """Serve in a background thread (stopped by :meth:`stop`)."""
        self._thread = threading.Thread(target=self.serve, name="softmpc-device-sim", daemon=True)
        self._thread.start()
        return self

    def request_stop(self) -> None:
        """Ask :meth:`serve` to return after the current period (safe from a signal handler)."""
        self._stop.set()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop serving, join the thread (if any) and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._counts()
        self._sock.close()
        self._sink.close()

    def __enter__(self) -> SimulatedDevice:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _faults(faults: Faults | None, knobs: dict[str, object]) -> Faults:
    """``faults``, or the knobs given one by one as a :class:`Faults`.

    Raises:
        SoftMPCTypeError: both given, or a knob Faults does not have.
    """
    names = {f.name for f in dataclasses.fields(Faults)}
    unknown = sorted(set(knobs) - names)
    if unknown or (faults is not None and knobs):
        raise SoftMPCTypeError(
            f"give the faults as faults=Faults(...) or as the knobs {sorted(names)}, not both "
            f"and no other, got faults={faults!r} and {sorted(knobs)}"
        )
    return faults if faults is not None else Faults(**knobs)  # type: ignore[arg-type]


def _seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def _arrival(ancillary: list[tuple[int, int, bytes]]) -> float | None:
    """The kernel's arrival time stamp of a datagram [s, the real-time clock], or None."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
            seconds, nanoseconds = struct.unpack("qq", data[:16])
            return seconds + nanoseconds * 1e-9
    return None


def _bind(host: str, port: int) -> socket.socket:
    """A non-blocking UDP socket bound to (host, port).

    Raises:
        DeviceError: the port is out of range, in use, or the host is not this machine's.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if SO_TIMESTAMPNS is not None:  # the kernel stamps each datagram's arrival
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        reason = exc.strerror or str(exc)
        raise DeviceError(f"cannot serve on udp://{host}:{port}: {reason}") from None
    sock.setblocking(False)
    return sock
