"""The real-time runner: the same controller at a fixed rate against a device.

:func:`control` calls ``controller(t, q, dq, reference)`` once per period Δt = 1/rate,
on the wall clock (a sleep to just before the deadline, then a short spin), with the
newest measurement the device gave and q̇ from the device or from the estimator
(:mod:`softmpc.realtime.estimator`), and writes the command at once. The runner enforces
the command limits whatever the controller returns (clipped, counted; a non-finite
command becomes the safe command), and a watchdog sends the safe command and stops when
no valid measurement arrived for ``watchdog_periods`` periods. Any exception, Ctrl-C
included, sends the safe command before it propagates.

Per period it records the loop latency (read → write), the jitter (the period's start
behind its deadline), overruns (a period that ended after the next deadline), periods
without a new measurement, and the link's counters; the log (:class:`RunLog`) is a CSV in
the columns ``softmpc fit`` reads, flushed every row.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive, positive_int
from softmpc.controllers.base import Controller, Reference
from softmpc.errors import InvalidParameterError, SoftMPCWarning
from softmpc.realtime.device import Device, Measurement
from softmpc.realtime.log import RunLog

__all__ = ["ControlResult", "RunStatistics", "control", "controller_capacity"]

SPIN = 2e-4
"""How long before a deadline the runner stops sleeping and spins [s]."""


@dataclass
class RunStatistics:
    """Per-period timing and link counts of a run.

    Attributes:
        period: the control period Δt [s].
        latency: read → write time of each period [s].
        jitter: each period's start behind its deadline [s].
        controller_time: the controller call's time per period [s].
        overruns: periods that ended after the next period's deadline.
        missed: periods without a new valid measurement.
        clipped: commands clipped to the limits.
        non_finite: non-finite commands replaced by the safe command.
        link: the device's link counters at the end (received, malformed, old, lost), if any.
    """

    period: float
    latency: list[float] = field(default_factory=list)
    jitter: list[float] = field(default_factory=list)
    controller_time: list[float] = field(default_factory=list)
    overruns: int = 0
    missed: int = 0
    clipped: int = 0
    non_finite: int = 0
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
            "clipped": self.clipped,
            "non_finite": self.non_finite,
            **self.link,
        }
        for name, values in (
            ("latency", self.latency),
            ("jitter", self.jitter),
            ("controller", self.controller_time),
        ):
            if values:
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


def _wait_until(deadline: float) -> float:
    clock = time.perf_counter
    remaining = deadline - clock()
    if remaining > SPIN:
        time.sleep(remaining - SPIN)
    while (now := clock()) < deadline:
        pass
    return now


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
    torque_input: bool = True,
    safe_command: npt.ArrayLike | None = None,
    command_min: npt.ArrayLike | None = None,
    command_max: npt.ArrayLike | None = None,
    watchdog_periods: int = 20,
    log: RunLog | None = None,
    on_period: Callable[[int], None] | None = None,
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
            :mod:`softmpc.realtime.estimator`); None: the device must give q̇.
        torque_input: the command is the torque (the estimator's model takes it as input).
        safe_command: what the watchdog and any failure send (default zeros).
        command_min: lower limit of each command (scalar or (n_u,)), or None.
        command_max: upper limit, or None.
        watchdog_periods: periods without a valid measurement after which the runner
            sends the safe command and stops.
        log: where to write each period's row (None: no log).
        on_period: called with the period number after each period (tests, progress).

    Returns:
        The run's :class:`ControlResult`; ``stopped_by`` says when the watchdog stopped it.

    Raises:
        InvalidParameterError: a non-positive rate or duration, a controller whose median
            call takes longer than the period (the message gives the measured time).
    """
    dt = 1.0 / positive(rate, "rate", "Hz")
    steps = round(positive(t_final, "t_final", "s") / dt)
    limit = positive_int(watchdog_periods, "watchdog_periods")
    safe = np.zeros(n_u) if safe_command is None else np.asarray(safe_command, float)
    low = -np.inf if command_min is None else np.asarray(command_min, float)
    high = np.inf if command_max is None else np.asarray(command_max, float)
    with_z = bool(getattr(controller, "uses_actuator_state", False))
    observing: Callable[..., object] = controller  # called with z= too when with_z
    stats = RunStatistics(period=dt)
    t_log, q_log, ref_log, u_log = [], [], [], []
    stopped_by: str | None = None
    u = safe.copy()
    q = dq = z = None
    since_valid = 0
    estimating = False
    clock = time.perf_counter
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
        start = clock() + dt
        for k in range(steps):
            deadline = start + k * dt
            began = _wait_until(deadline)
            t = k * dt
            measurement: Measurement | None = device.read()
            tau = u if torque_input else None
            fresh = measurement is not None
            if measurement is not None:
                since_valid = 0
                q, z = measurement.q, measurement.z
                estimating = measurement.dq is None
                if measurement.dq is not None:
                    dq = measurement.dq
                    q_hat, dq_hat = q, dq
                elif estimator is not None:
                    q_hat, dq_hat = estimator.update(q, tau)
                    dq = dq_hat
                else:
                    raise InvalidParameterError(
                        "the device gives no q̇: an estimator is needed (estimator=...)"
                    )
            else:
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
                if q is None or dq is None:  # nothing measured yet: hold the safe command
                    device.write(safe)
                    continue
                if estimating:  # the estimator predicts the period it had no sample
                    q_hat, dq_hat = estimator.predict(tau)
                else:  # the device gives q̇: hold its last measurement
                    q_hat, dq_hat = q, dq
            reference_now = np.asarray(reference(t), float)
            called = clock()
            # the controller sees the estimate (filtered q, and q predicted in a period
            # without a measurement) when there is an estimator, else the measurement
            if with_z:
                output = observing(t, q_hat.copy(), dq_hat.copy(), reference, z=z)
            else:
                output = controller(t, q_hat.copy(), dq_hat.copy(), reference)
            stats.controller_time.append(clock() - called)
            command = np.asarray(output, float).reshape(n_u)
            if not np.isfinite(command).all():
                stats.non_finite += 1
                command = safe.copy()
            clipped = np.clip(command, low, high)
            if not np.array_equal(clipped, command):
                stats.clipped += 1
            u = clipped
            device.write(u)
            done = clock()
            stats.latency.append(done - began)
            stats.jitter.append(began - deadline)
            if done > deadline + dt:
                stats.overruns += 1
            t_log.append(t)
            q_log.append(q.copy())
            ref_log.append(reference_now)
            u_log.append(u.copy())
            if log is not None:
                log.row(
                    t,
                    q,
                    dq if estimator is None else None,
                    reference_now,
                    u,
                    q_hat,
                    dq_hat,
                    (began - start + dt, done - began, began - deadline, fresh),
                )
            if on_period is not None:
                on_period(k)
    except BaseException:
        device.write(safe)
        raise
    finally:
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
    empty = np.empty((0, n))
    return ControlResult(
        statistics=stats,
        stopped_by=stopped_by,
        t=np.asarray(t_log),
        q=np.asarray(q_log) if q_log else empty,
        q_ref=np.asarray(ref_log) if ref_log else empty,
        u=np.asarray(u_log) if u_log else np.empty((0, n_u)),
    )
