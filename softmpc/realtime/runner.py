"""The real-time runner: the same controller at a fixed rate against a device.

:func:`control` calls ``controller(t, q, dq, reference)`` once per period Δt = 1/rate,
on the wall clock (a sleep to just before the deadline, then a short spin), with the
newest measurement the device gave, q̇ from the device or from the estimator
(:mod:`softmpc.realtime.estimator`) and, with a predictor
(:mod:`softmpc.realtime.predictor`), the state advanced over the commands the device has
not applied yet, and writes the command at once. The runner enforces the command limits
whatever the controller returns (clipped, counted; a non-finite command becomes the safe
command), and a watchdog sends the safe command and stops when no valid measurement
arrived for ``watchdog_periods`` periods. Any exception, Ctrl-C included, sends the safe
command before it propagates.

Per period it records the loop latency (read → write), the jitter (the period's start
behind its deadline), overruns (a period that ended after the next deadline), periods
without a new measurement, the delay (commands pending at the sample) and the link's
counters; a sample is late when it is read more than half a period after the earliest any
sample was (its age beyond the link's smallest, on the runner's clock), or when its time
stamp is not after the last one's (it is then not used). The log (:class:`RunLog`) has a
row per sample with the command the device held after it (the device's echo), so that it
is unbiased fit data for ``softmpc fit``.
"""

from __future__ import annotations

import gc
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from threadpoolctl import threadpool_limits

from softmpc._validation import positive, positive_int
from softmpc.controllers.base import Controller, Reference
from softmpc.errors import InvalidParameterError, SoftMPCWarning
from softmpc.model.actuators import PressureLag, ValveChamber
from softmpc.model.plant import Plant
from softmpc.realtime.device import Device, Measurement
from softmpc.realtime.log import RunLog
from softmpc.realtime.predictor import CommandTimeline, DelayPredictor

__all__ = [
    "ControlResult",
    "RunStatistics",
    "command_limits",
    "control",
    "controller_capacity",
    "realtime_priority",
]

SPIN = 2e-4
"""How long before a deadline the runner stops sleeping and spins [s]."""

LATE = 0.5
"""A sample read more than this many periods after the link's smallest age is late."""

SYNC_WAIT = 0.5
"""With ``sync``, how long after its deadline a period waits for a sample, in periods."""

SYNC_CREEP = 1e-3
"""With ``sync``, how far the deadlines creep earlier each period that found a sample
waiting, in periods (a period that waited moves them later by half the wait)."""

DRIFT = 1e-3
"""How fast the smallest age relaxes upwards, per sample, in periods (clock drift; a delay
that stays is no longer late after about 1/DRIFT samples)."""


@dataclass
class RunStatistics:
    """Per-period timing and link counts of a run.

    Attributes:
        period: the control period Δt [s].
        latency: read → write time of each period [s].
        jitter: each period's start behind its deadline [s].
        controller_time: the controller call's time per period [s].
        delay: commands pending at the sample each period used (the loop's delay in periods).
        overruns: periods that ended after the next period's deadline.
        missed: periods without a new valid measurement.
        late: samples read after their period (beyond the link's smallest age by more
            than :data:`LATE` periods) or with a time stamp not after the last one's.
        clipped: commands clipped to the limits.
        non_finite: non-finite commands replaced by the safe command.
        unlogged: samples left out of the log because the command after them is unknown
            (the next sample, which says, was lost).
        link: the device's link counters at the end (received, malformed, old, lost), if any.
    """

    period: float
    latency: np.ndarray = field(default_factory=lambda: np.empty(0))
    jitter: np.ndarray = field(default_factory=lambda: np.empty(0))
    controller_time: np.ndarray = field(default_factory=lambda: np.empty(0))
    delay: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))
    overruns: int = 0
    missed: int = 0
    late: int = 0
    clipped: int = 0
    non_finite: int = 0
    unlogged: int = 0
    link: dict[str, int] = field(default_factory=dict)

    @property
    def periods(self) -> int:
        """Periods run."""
        return len(self.latency)

    def summary(self) -> dict[str, Any]:
        """The run in numbers: counts, overrun rate, latency and jitter p50/p99/max [ms]."""
        out: dict[str, Any] = {
            "periods": self.periods,
            "rate_hz": 1.0 / self.period,
            "overruns": self.overruns,
            "overrun_rate": self.overruns / max(self.periods, 1),
            "missed": self.missed,
            "late": self.late,
            "clipped": self.clipped,
            "non_finite": self.non_finite,
            "unlogged": self.unlogged,
            **self.link,
        }
        if len(self.delay):
            out["delay_periods_mean"] = float(np.mean(self.delay))
            out["delay_periods_max"] = int(np.max(self.delay))
        for name, values in (
            ("latency", self.latency),
            ("jitter", self.jitter),
            ("controller", self.controller_time),
        ):
            if len(values):
                arr = np.asarray(values) * 1e3
                out[f"{name}_ms_p50"] = float(np.percentile(arr, 50))
                out[f"{name}_ms_p99"] = float(np.percentile(arr, 99))
                out[f"{name}_ms_max"] = float(arr.max())
        return out


@dataclass
class ControlResult:
    """What :func:`control` ran.

    Attributes:
        statistics: the timing and link statistics.
        stopped_by: None when the run reached t_final; else why it stopped (the watchdog).
        t: nominal period times k Δt, shape (N,), [s].
        q: measured bending angles used each period, shape (N, n), [rad].
        q_ref: the reference each period, shape (N, n), [rad].
        u: the command written each period, shape (N, n_u).
    """

    statistics: RunStatistics
    stopped_by: str | None
    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    u: np.ndarray


def controller_capacity(
    controller: Controller, reference: Reference, n: int, repeats: int = 30
) -> float:
    """The median time of one controller call [s] at rest (the controller is reset after)."""
    q = np.zeros(n)
    times = []
    for k in range(repeats):
        start = time.perf_counter()
        controller(k * 1e-3, q, q, reference)
        times.append(time.perf_counter() - start)
    controller.reset()
    return float(np.median(times))


def command_limits(plant: Plant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(safe command, lowest, highest command) of ``plant``'s actuator, each shape (n_u,).

    The safe command takes the arm to rest unactuated: zero torque for the ideal torque
    input, zero gauge pressure (vented; p_min if that is above zero) for pressure chambers,
    a valve fully open to the atmosphere (u = −1) for valves. Limits: none for the torque,
    [p_min, p_max] for pressure commands, [−1, 1] for valve openings.
    """
    n_u = plant.n_u
    actuator = plant.actuator
    if isinstance(actuator, PressureLag):
        _, _, p_min, p_max = actuator.static_map_parameters()
        low, high = np.broadcast_to(p_min, (n_u,)), np.broadcast_to(p_max, (n_u,))
        return np.clip(np.zeros(n_u), low, high), low.astype(float), high.astype(float)
    if isinstance(actuator, ValveChamber):
        return -np.ones(n_u), -np.ones(n_u), np.ones(n_u)
    return np.zeros(n_u), np.full(n_u, -np.inf), np.full(n_u, np.inf)


def realtime_priority(priority: int) -> None:
    """Run this process under the real-time FIFO scheduler at ``priority`` (1-99, Linux).

    A process at real-time priority is not preempted by ordinary ones (the kernel still
    leaves them 5 % of each second by default), which is what keeps a loop's deadlines on
    a machine busy with other work.

    Raises:
        InvalidParameterError: a priority outside 1-99, or the system refuses it (not
            Linux, or no permission: root or CAP_SYS_NICE / an rtprio limit is needed).
    """
    import os

    if not isinstance(priority, int) or not 1 <= priority <= 99:
        raise InvalidParameterError(f"priority must be an integer in [1, 99], got {priority!r}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        raise InvalidParameterError(
            f"priority {priority} needs the real-time scheduler (Linux, root or CAP_SYS_NICE): "
            f"{exc}"
        ) from None


def _wait_until(deadline: float) -> float:
    clock = time.perf_counter
    remaining = deadline - clock()
    if remaining > SPIN:
        time.sleep(remaining - SPIN)
    while (now := clock()) < deadline:
        pass
    return now


class _Samples:
    """The runner's view of the samples: the estimator fed in order, late ones counted,
    the pending commands, and the log's rows joined with the device's echo."""

    def __init__(self, n: int, dt: float, estimator: Any, torque_input: bool, log: RunLog | None):
        self.n, self.dt, self.estimator, self.torque_input, self.log = (
            n, dt, estimator, torque_input, log,
        )  # fmt: skip
        self.last: Measurement | None = None
        self.estimate: tuple[np.ndarray, np.ndarray] | None = None
        self.smallest_age = math.inf
        self.waiting: tuple[Measurement, list[float]] | None = None
        self.echoed = False

    def accept(self, m: Measurement, now: float, stats: RunStatistics, held: np.ndarray) -> bool:
        """Take a sample (estimator, lateness); False when its time stamp is stale.

        ``held`` is the runner's guess of the command held before the sample, for a device
        that does not echo it."""
        last = self.last
        if last is not None and m.timestamp <= last.timestamp:
            stats.late += 1
            return False
        age = now - m.timestamp
        if last is not None:  # the first sample may predate the device's clock (its hello)
            smallest = self.smallest_age
            # the smallest age seen, relaxing upwards for drift; a sudden drop by more
            # than a tenth of a period per sample is followed only gradually (a glitch)
            self.smallest_age = (
                age if math.isinf(smallest)
                else max(min(smallest + DRIFT * self.dt, age), smallest - 0.1 * self.dt)
            )  # fmt: skip
            if age > self.smallest_age + LATE * self.dt:
                stats.late += 1
        if m.dq is None and self.estimator is not None:
            tau = (m.applied if m.applied is not None else held) if self.torque_input else None
            if last is not None:  # lost samples: the estimator predicts over them
                for _ in range(max(0, round((m.timestamp - last.timestamp) / self.dt) - 1)):
                    self.estimator.predict(tau)
            self.estimate = self.estimator.update(m.q, tau)
        else:
            self.estimate = (m.q, m.dq if m.dq is not None else np.zeros(self.n))
        self.echoed = m.applied is not None
        self.last = m
        return True

    def row(
        self, m: Measurement, values: list[float], written: np.ndarray, stats: RunStatistics
    ) -> None:
        """Log sample ``m`` (``values`` without the command): at once when the device gives
        no echo (with the command written), else when the next sample says what was held."""
        if self.log is None:
            return
        waiting = self.waiting
        if waiting is not None:
            if m.applied is not None and m.sequence == waiting[0].sequence + 1:
                self.log.sample(waiting[1], m.applied)
            else:
                stats.unlogged += 1
            self.waiting = None
        if m.applied is None:
            self.log.sample(values, written)
        else:
            self.waiting = (m, values)


def control(
    device: Device,
    controller: Controller,
    reference: Reference,
    *,
    n: int,
    n_u: int,
    t_final: float,
    rate: float = 1000.0,
    estimator: Any = None,
    predictor: DelayPredictor | None = None,
    delay_periods: int = 0,
    torque_input: bool = True,
    safe_command: npt.ArrayLike | None = None,
    command_min: npt.ArrayLike | None = None,
    command_max: npt.ArrayLike | None = None,
    watchdog_periods: int = 20,
    log: RunLog | None = None,
    on_period: Callable[[int], None] | None = None,
    collect_garbage: bool = False,
    sync: bool = False,
) -> ControlResult:
    """Run ``controller`` against ``device`` at ``rate`` for ``t_final`` seconds.

    Args:
        device: the device (:class:`~softmpc.realtime.device.Device`).
        controller: called as ``controller(t, q, dq, reference)`` (with ``z=`` when it
            has ``uses_actuator_state = True``), returning the command u, shape (n_u,).
        reference: callable t -> q_d, shape (n,), [rad].
        n: number of segments.
        n_u: size of the command.
        t_final: duration [s].
        rate: the control rate 1/Δt [Hz].
        estimator: gives q̇ when the device does not (``update``/``predict``,
            :mod:`softmpc.realtime.estimator`), fed every sample in order; None: the
            device must give q̇.
        predictor: advances the sample's state over the commands not applied yet before
            the controller is called (:class:`~softmpc.realtime.predictor.DelayPredictor`);
            None: the controller gets the sample's state (held in periods without one).
        delay_periods: the commands taken as pending at a fresh sample when the device
            does not echo the command it held (with the echo they are counted); it must
            be the device's actual delay (docs/hardware.md).
        torque_input: the command is the torque (the estimator's model takes it as input).
        safe_command: what the watchdog and any failure send (default zeros).
        command_min: lower limit of each command (scalar or (n_u,)), or None.
        command_max: upper limit, or None.
        watchdog_periods: periods without a valid measurement after which the runner
            sends the safe command and stops.
        log: where to write each sample's row (None: no log).
        on_period: called with the period number after each period (tests, progress).
        collect_garbage: let Python's cyclic garbage collector run during the loop
            (default: frozen and disabled for the loop, enabled again after).
        sync: lock the loop's phase to the device's samples: a period that finds no new
            sample polls for one up to :data:`SYNC_WAIT` periods and moves the following
            deadlines towards its arrival (so the command reaches the device within the
            sample's period; the latency is then counted from the read that got it).

    Returns:
        The run's :class:`ControlResult`; ``stopped_by`` says when the watchdog stopped it.

    Raises:
        InvalidParameterError: a non-positive rate or duration, a controller whose median
            call takes longer than the period (the message gives the measured time).
    """
    dt = 1.0 / positive(rate, "rate", "Hz")
    steps = round(positive(t_final, "t_final", "s") / dt)
    limit = positive_int(watchdog_periods, "watchdog_periods")
    if not isinstance(delay_periods, int) or delay_periods < 0:
        raise InvalidParameterError(f"delay_periods must be an integer >= 0, got {delay_periods!r}")
    safe = np.zeros(n_u) if safe_command is None else np.asarray(safe_command, float)
    low = -np.inf if command_min is None else np.asarray(command_min, float)
    high = np.inf if command_max is None else np.asarray(command_max, float)
    with_z = bool(getattr(controller, "uses_actuator_state", False))
    observing: Callable[..., object] = controller  # called with z= too when with_z
    stats = RunStatistics(period=dt)
    latency, jitter, spent = np.zeros(steps), np.zeros(steps), np.zeros(steps)
    delays = np.zeros(steps, dtype=int)
    t_log, q_log = np.zeros(steps), np.zeros((steps, n))
    ref_log, u_log = np.zeros((steps, n)), np.zeros((steps, n_u))
    periods = 0
    stopped_by: str | None = None
    u = safe.copy()
    samples = _Samples(n, dt, estimator, torque_input, log)
    timeline = CommandTimeline(delay_periods)
    written_count = 0
    first_stamp: float | None = None
    since_valid = 0
    clock = time.perf_counter
    collecting = gc.isenabled()
    blas = threadpool_limits(limits=1)  # tiny matrices: BLAS threads only add hand-offs
    try:
        call_time = controller_capacity(controller, reference, n)
        if call_time > dt:
            raise InvalidParameterError(
                f"rate must leave the controller time to run: its median call takes "
                f"{call_time * 1e3:.3g} ms, more than the period {dt * 1e3:.3g} ms at {rate:g} Hz "
                f"(this machine holds at most about {1.0 / call_time:.0f} Hz)"
            )
        if call_time > 0.5 * dt:
            warnings.warn(
                f"the controller's median call takes {call_time * 1e3:.3g} ms, more than half the "
                f"period {dt * 1e3:.3g} ms: expect overruns",
                SoftMPCWarning,
                stacklevel=2,
            )
        controller.reset()
        if estimator is not None:
            estimator.reset()
        if not collect_garbage:
            gc.collect()
            gc.freeze()
            gc.disable()
        start = clock() + dt
        origin = start  # the run's clock (start moves with ``sync``)
        for k in range(steps):
            deadline = start + k * dt
            began = _wait_until(deadline)
            t = k * dt
            newest: Measurement | None = device.read()
            batch = getattr(device, "samples", None) or ([] if newest is None else [newest])
            read_at = began
            if sync and not batch:  # wait a little for the sample, and move the phase to it
                give_up = deadline + SYNC_WAIT * dt
                while not batch and (read_at := clock()) < give_up:
                    time.sleep(0)  # let a device thread in this process run (the GIL)
                    newest = device.read()
                    batch = getattr(device, "samples", None) or ([] if newest is None else [newest])
                if batch:
                    start += 0.5 * (read_at - began)
            elif sync:  # creep earlier until a read finds nothing yet
                start -= SYNC_CREEP * dt
            now = read_at - origin
            held = timeline.assumed_held()
            held = safe if held is None else held
            accepted = [m for m in batch if samples.accept(m, now, stats, held)]
            fresh = bool(accepted)
            if not fresh:
                stats.missed += 1
                since_valid += 1
                if since_valid >= limit:
                    device.write(safe)
                    stopped_by = (
                        f"watchdog: no valid measurement for {since_valid} periods "
                        f"({since_valid * dt * 1e3:.3g} ms) at t = {t:.6g} s; sent the safe "
                        f"command {safe.tolist()}"
                    )
                    if log is not None:
                        log.event(stopped_by)
                    break
                if samples.last is None:  # nothing measured yet: hold the safe command
                    device.write(safe)
                    continue
            sample = samples.last
            if fresh:
                since_valid = 0
                assert sample is not None
                if sample.dq is None and estimator is None:
                    raise InvalidParameterError(
                        "the device gives no q̇: an estimator is needed (estimator=...)"
                    )
                timeline.fresh(sample.applied_sequence)
            assert sample is not None
            assert samples.estimate is not None
            q_hat, dq_hat = samples.estimate
            z = sample.z
            pending = list(timeline.pending)
            if first_stamp is None:
                first_stamp = sample.timestamp
            if predictor is not None and (z is not None or not predictor.plant.n_z):
                x = np.concatenate((q_hat, dq_hat, z if z is not None else ()))
                x = predictor.predict(x, pending, sample.timestamp)
                q_in, dq_in = x[:n], x[n : 2 * n]
                z_in = x[2 * n :] if z is not None else None
                # the time the command acts from, on the device's clock from its first sample
                t = sample.timestamp - first_stamp + len(pending) * dt
            else:
                q_in, dq_in, z_in = q_hat.copy(), dq_hat.copy(), z
            reference_now = np.asarray(reference(t), float)
            called = clock()
            if with_z:
                output = observing(t, q_in, dq_in, reference, z=z_in)
            else:
                output = controller(t, q_in, dq_in, reference)
            spent[periods] = clock() - called
            command = np.asarray(output, float).reshape(n_u)
            if not np.isfinite(command).all():
                stats.non_finite += 1
                command = safe.copy()
            u = np.clip(command, low, high)
            if not np.array_equal(u, command):
                stats.clipped += 1
            sequence = device.write(u)
            done = clock()
            written_count += 1
            seq = sequence if isinstance(sequence, int) else written_count
            timeline.written(seq, u)
            latency[periods], jitter[periods] = done - read_at, began - deadline
            delays[periods] = len(pending)
            if done > deadline + dt:
                stats.overruns += 1
            t_log[periods], q_log[periods], ref_log[periods], u_log[periods] = (
                k * dt, sample.q, reference_now, u,
            )  # fmt: skip
            periods += 1
            if log is not None:
                timing = [now + dt, done - read_at, began - deadline, float(delays[periods - 1])]
                for m in accepted:
                    est = samples.estimate if m is sample else (m.q * np.nan, m.q * np.nan)
                    values = [m.timestamp, *m.q]
                    if log.measured_dq:
                        values += list(m.dq if m.dq is not None else est[1])
                    values += [*reference_now, *est[0], *est[1], k * dt, *timing]
                    samples.row(m, values, u, stats)
            if on_period is not None:
                on_period(k)
    except BaseException:
        device.write(safe)
        raise
    finally:
        blas.restore_original_limits()
        if not collect_garbage:
            gc.unfreeze()
            if collecting:
                gc.enable()
        stats.latency, stats.jitter = latency[:periods], jitter[:periods]
        stats.controller_time, stats.delay = spent[:periods], delays[:periods]
        counters = getattr(device, "counters", None)
        if counters is not None:
            stats.link = {
                name: int(getattr(counters, name))
                for name in ("received", "malformed", "old", "lost", "superseded")
            }
        if log is not None:
            log.finish(stats.summary(), stopped_by)
    if stopped_by is None:
        device.write(safe)  # the run is over: leave the device safe
    if stats.periods and stats.overruns / stats.periods > 0.01 and math.isfinite(dt):
        warnings.warn(
            f"{stats.overruns} overruns in {stats.periods} periods at {rate:g} Hz: the machine "
            f"does not hold this rate (p99 latency "
            f"{np.percentile(stats.latency, 99) * 1e3:.3g} ms)",
            SoftMPCWarning,
            stacklevel=2,
        )
    return ControlResult(
        statistics=stats,
        stopped_by=stopped_by,
        t=t_log[:periods],
        q=q_log[:periods],
        q_ref=ref_log[:periods],
        u=u_log[:periods],
    )
