"""The real-time runner: the same controller at a fixed rate against a device.

:func:`control` calls ``controller(t, q, dq, reference)`` once per period Δt = 1/rate,
on the wall clock (:mod:`~softmpc.realtime.clock`: a sleep to just before the deadline,
then a short spin, optionally locked to the device's phase), with the newest measurement
the device gave (:mod:`~softmpc.realtime.samples`), q̇ from the device or from the
estimator (:mod:`~softmpc.realtime.estimator`, or any of :data:`softmpc.estimators.ESTIMATORS`;
a model-holding controller is given an adapting estimator's model after each sample,
``controller.update_model``) and, with a predictor
(:mod:`~softmpc.realtime.predictor`), the state advanced over the commands the device has
not applied yet (:mod:`~softmpc.realtime.timeline`, which also checks the device's echo:
a command the runner never sent stops the run), and writes the command at once. The
runner enforces the command limits whatever the controller returns (clipped, counted; a
non-finite command becomes the safe command); with a supervisor
(:mod:`~softmpc.realtime.supervisor`) a fallback commands while the link does what the
controller does not tolerate; the watchdog sends the safe command and stops when no
valid measurement arrived for ``watchdog_periods`` periods. Any exception, Ctrl-C
included, sends the safe command before it propagates. At the end the runner sends the
safe command and waits up to ``confirm_time`` for the device to echo it
(:attr:`~softmpc.realtime.statistics.ControlResult.safe_confirmed`).

Per period it records the loop latency (read → write), the jitter (the period's start
behind its deadline), overruns (a period that ended after the next deadline), periods
without a new measurement, the delay (commands pending at the sample) and the link's
counters (:mod:`~softmpc.realtime.statistics`). The log
(:class:`~softmpc.realtime.log.RunLog`) has a row per sample with the command the device
held after it (the device's echo), so that it is unbiased fit data for ``softmpc fit``.
"""

from __future__ import annotations

import gc
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from softmpc.controllers.base import Controller, Reference, uses_actuator_state
from softmpc.errors import DeviceError, InvalidParameterError, SoftMPCWarning
from softmpc.realtime.clock import PeriodClock, wait_until
from softmpc.realtime.device import Device, Measurement
from softmpc.realtime.fallback import RampToSafe
from softmpc.realtime.log import RunLog
from softmpc.realtime.options import ControlOptions
from softmpc.realtime.predictor import DelayPredictor
from softmpc.realtime.protocol import newer
from softmpc.realtime.samples import SampleStream
from softmpc.realtime.statistics import ControlResult, RunStatistics
from softmpc.realtime.supervisor import LinkState, Supervisor, Watchdog
from softmpc.realtime.timeline import CommandTimeline
from softmpc.sim.estimated import adapting

__all__ = ["control", "controller_capacity"]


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


def control(
    device: Device,
    controller: Controller,
    reference: Reference,
    options: ControlOptions | None = None,
    *,
    estimator: Any = None,
    predictor: DelayPredictor | None = None,
    fallback: Controller | None = None,
    log: RunLog | None = None,
    on_period: Callable[[int], None] | None = None,
    **settings: Any,
) -> ControlResult:
    """Run ``controller`` against ``device`` at ``options.rate`` for ``options.t_final`` s.

    Args:
        device: the device (:class:`~softmpc.realtime.device.Device`).
        controller: called as ``controller(t, q, dq, reference)`` (with ``z=`` when it
            has ``uses_actuator_state = True``), returning the command u, shape (n_u,).
        reference: callable t -> q_d, shape (n,), [rad].
        options: the run's settings (:class:`~softmpc.realtime.options.ControlOptions`);
            or give its fields as keywords (``n=2, n_u=2, t_final=1.0, rate=500.0``).
        estimator: gives q̇ when the device does not (``update``/``predict``,
            :mod:`softmpc.realtime.estimator`, or the seam of :mod:`softmpc.estimators`),
            fed every sample in order with the command that acted; None: the device must
            give q̇. One that adapts parameters hands its model to the controller after
            each sample (``controller.update_model(estimator.model)``).
        predictor: advances the sample's state over the commands not applied yet before
            the controller is called (:class:`~softmpc.realtime.predictor.DelayPredictor`);
            None: the controller gets the sample's state (held in periods without one).
        fallback: what commands while the supervisor holds the loop
            (:mod:`~softmpc.realtime.fallback`; default: a ramp to the safe command).
        log: where to write each sample's row (None: no log).
        on_period: called with the period number after each period (tests, progress).
        **settings: the fields of :class:`~softmpc.realtime.options.ControlOptions`,
            without ``options``.

    Returns:
        The run's :class:`~softmpc.realtime.statistics.ControlResult`; ``stopped_by`` says
        when the watchdog or an echo alarm stopped it.

    Raises:
        InvalidParameterError: bad settings, a controller whose median call takes longer
            than the period (the message gives the measured time), a device that gives
            no q̇ without an estimator.
        SoftMPCTypeError: an adapting estimator and a controller without update_model.
    """
    if options is None:
        options = ControlOptions(**settings)
    elif settings:
        raise InvalidParameterError(
            f"give the settings either as options or as keywords, got both (keywords "
            f"{sorted(settings)})"
        )
    if options.supervisor is not None and fallback is None:
        fallback = RampToSafe(options.safe)
    run = _Run(device, controller, reference, options, estimator, predictor, fallback, log)
    return run.run(on_period)


class _Trace:
    """What each period did, preallocated for the run."""

    def __init__(self, steps: int, n: int, n_u: int) -> None:
        self.latency, self.jitter, self.spent = np.zeros(steps), np.zeros(steps), np.zeros(steps)
        self.delay = np.zeros(steps, dtype=int)
        self.t, self.q = np.zeros(steps), np.zeros((steps, n))
        self.q_ref, self.u = np.zeros((steps, n)), np.zeros((steps, n_u))
        self.fallback = np.zeros(steps, dtype=bool)
        self.periods = 0


class _Run:
    """One run of the loop (module docstring): its state between periods."""

    def __init__(
        self,
        device: Device,
        controller: Controller,
        reference: Reference,
        options: ControlOptions,
        estimator: Any,
        predictor: DelayPredictor | None,
        fallback: Controller | None,
        log: RunLog | None,
    ) -> None:
        self.device, self.controller, self.reference = device, controller, reference
        self.options, self.estimator, self.predictor = options, estimator, predictor
        self.fallback, self.log = fallback, log
        dt = options.dt
        self.with_z = uses_actuator_state(controller)
        self.stats = RunStatistics(period=dt)
        self.trace = _Trace(options.steps, options.n, options.n_u)
        self.samples = SampleStream(options.n, dt, estimator)
        self.adapting = estimator is not None and adapting(controller, estimator)
        self.timeline = CommandTimeline(options.delay_periods)
        self.watchdog = Watchdog(options.watchdog_periods)
        self.supervisor = None if options.supervisor is None else Supervisor(options.supervisor, dt)
        self.events: list[str] = []
        self.stopped_by: str | None = None
        self.first_stamp: float | None = None
        self.written = 0
        self.safe_sequence: int | None = None
        self.clock = PeriodClock(dt, options.sync)

    def run(self, on_period: Callable[[int], None] | None) -> ControlResult:
        """The loop, the safe command at the end, the statistics (module docstring)."""
        options = self.options
        collecting = gc.isenabled()
        blas = threadpool_limits(limits=1)  # tiny matrices: BLAS threads only add hand-offs
        confirmed: bool | None = None
        try:
            try:
                self._check_capacity()
                self.controller.reset()
                if self.estimator is not None:
                    self.estimator.reset()
                if not options.collect_garbage:
                    gc.collect()
                    gc.freeze()
                    gc.disable()
                self.clock = PeriodClock(options.dt, options.sync)
                for k in range(options.steps):
                    if not self._period(k):
                        break
                    if on_period is not None:
                        on_period(k)
            except BaseException:
                sequence = self._write(options.safe)
                try:
                    self._confirm(sequence)
                except Exception as exc:  # the device is broken too: report, raise the first
                    self._event(f"the safe command could not be confirmed: {exc}")
                raise
            if self.safe_sequence is None:  # the run is over: leave the device safe
                self.safe_sequence = self._write(options.safe)
            confirmed = self._confirm(self.safe_sequence)
        finally:
            blas.restore_original_limits()
            if not options.collect_garbage:
                gc.unfreeze()
                if collecting:
                    gc.enable()
            self._collect()
            if self.log is not None:
                self.log.finish(self.stats.summary(), self.stopped_by)
        self._warn_overruns()
        trace, periods = self.trace, self.trace.periods
        return ControlResult(
            statistics=self.stats,
            stopped_by=self.stopped_by,
            t=trace.t[:periods],
            q=trace.q[:periods],
            q_ref=trace.q_ref[:periods],
            u=trace.u[:periods],
            fallback=trace.fallback[:periods],
            events=self.events,
            safe_confirmed=confirmed,
        )

    def _check_capacity(self) -> None:
        options, dt = self.options, self.options.dt
        call_time = controller_capacity(self.controller, self.reference, options.n)
        if call_time > dt:
            raise InvalidParameterError(
                f"rate must leave the controller time to run: its median call takes "
                f"{call_time * 1e3:.3g} ms, more than the period {dt * 1e3:.3g} ms at "
                f"{options.rate:g} Hz (this machine holds at most about {1.0 / call_time:.0f} Hz)"
            )
        if call_time > 0.5 * dt:
            warnings.warn(
                f"the controller's median call takes {call_time * 1e3:.3g} ms, more than half "
                f"the period {dt * 1e3:.3g} ms: expect overruns",
                SoftMPCWarning,
                stacklevel=4,
            )

    def _write(self, command: np.ndarray) -> int:
        """Write ``command``; its sequence number (the runner's count without one)."""
        sequence = self.device.write(command)
        self.written += 1
        seq = sequence if isinstance(sequence, int) else self.written
        self.timeline.written(seq, command)
        return seq

    def _event(self, text: str) -> None:
        self.events.append(text)
        if self.log is not None:
            self.log.event(text)

    def _stop(self, why: str) -> None:
        """Stop the run with the safe command (the watchdog, an echo alarm)."""
        self.safe_sequence = self._write(self.options.safe)
        self.stopped_by = f"{why}; sent the safe command {self.options.safe.tolist()}"
        self._event(self.stopped_by)

    def _period(self, k: int) -> bool:
        """Period k; False when the run must stop."""
        options, dt = self.options, self.options.dt
        deadline = self.clock.deadline(k)
        began = wait_until(deadline)
        batch, read_at = self.clock.read(self.device, deadline, began)
        now = read_at - self.clock.origin
        held = self.timeline.assumed_held()
        held = options.safe if held is None else held
        accepted = [m for m in batch if self.samples.accept(m, now, held)]
        fresh = bool(accepted)
        if not fresh:
            self.stats.missed += 1
        if self.watchdog.update(fresh):
            silent = self.watchdog.silent
            self._stop(
                f"watchdog: no valid measurement for {silent} periods "
                f"({silent * dt * 1e3:.3g} ms) at t = {k * dt:.6g} s{self._why_silent()}"
            )
            return False
        sample = self.samples.last
        if sample is None:  # nothing measured yet: hold the safe command
            self._write(options.safe)
            return True
        if fresh:
            if sample.dq is None and self.estimator is None:
                raise InvalidParameterError(
                    "the device gives no q̇: an estimator is needed (estimator=...)"
                )
            try:
                index = round(sample.timestamp / dt)  # the device's period, on its clock
                self.timeline.fresh(sample.applied_sequence, sample.applied, index)
            except DeviceError as alarm:  # the echo names a command never sent
                self._stop(f"echo alarm: {alarm}")
                return False
            if self.adapting:
                self.controller.update_model(self.estimator.model)  # type: ignore[attr-defined]
        on_fallback = self._supervise(k, fresh, sample)
        delay = len(self.timeline.pending)
        u, reference_now, spent = self._command(k, sample, on_fallback)
        self._write(u)
        done = time.perf_counter()
        trace, i = self.trace, self.trace.periods
        trace.latency[i], trace.jitter[i], trace.spent[i] = done - read_at, began - deadline, spent
        trace.delay[i], trace.fallback[i] = delay, on_fallback
        trace.t[i], trace.q[i], trace.q_ref[i], trace.u[i] = k * dt, sample.q, reference_now, u
        trace.periods = i + 1
        self.stats.overruns += done > deadline + dt
        self.stats.fallback_periods += on_fallback
        if self.log is not None:
            timing = [now + dt, done - read_at, began - deadline, float(delay)]
            self._log_rows(k, accepted, sample, reference_now, u, timing)
        return True

    def _why_silent(self) -> str:
        counters = getattr(self.device, "counters", None)
        count = getattr(self.device, "count", None)
        why = None if counters is None or count is None else counters.why_dropped(count)
        return "" if why is None else f" ({why})"

    def _supervise(self, k: int, fresh: bool, sample: Measurement) -> bool:
        """The supervisor's decision this period: True when the fallback commands."""
        supervisor = self.supervisor
        if supervisor is None:
            return False
        timeline = self.timeline
        link = LinkState(
            fresh=fresh,
            since_sample=self.watchdog.silent,
            delay=len(timeline.pending),
            lateness=self.samples.lateness if fresh else 0.0,
            device_late=fresh and sample.late,
            timing_error=timeline.timing_error if fresh else None,
        )
        timeline.timing_error = None  # each error is judged once
        was = supervisor.active
        change = supervisor.update(link)
        if change is None:
            return supervisor.active
        t = k * self.options.dt
        self._event(f"supervisor at t = {t:.6g} s: {change}")
        if supervisor.active:
            self.stats.switches += 1
            trace = self.trace
            last = trace.u[trace.periods - 1] if trace.periods else self.options.safe
            engage = getattr(self.fallback, "engage", None)
            if engage is not None:
                engage(t, last)
        elif was:
            self.controller.reset()  # it starts afresh from the state it finds
        return supervisor.active

    def _state(
        self, k: int, sample: Measurement
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, float]:
        """(q, q̇, z, t) the controller is called with: the sample's estimate, advanced by
        the predictor over the pending commands to the time the new command acts from."""
        assert self.samples.estimate is not None
        q_hat, dq_hat = self.samples.estimate
        z, n, predictor = sample.z, self.options.n, self.predictor
        if self.first_stamp is None:
            self.first_stamp = sample.timestamp
        if predictor is None or (z is None and predictor.plant.n_z):
            return q_hat.copy(), dq_hat.copy(), z, k * self.options.dt
        pending = self.timeline.pending
        x = np.concatenate((q_hat, dq_hat, z if z is not None else ()))
        x = predictor.predict(x, list(pending), sample.timestamp)
        # the time the command acts from, on the device's clock from its first sample
        t = sample.timestamp - self.first_stamp + len(pending) * self.options.dt
        return x[:n], x[n : 2 * n], x[2 * n :] if z is not None else None, t

    def _command(
        self, k: int, sample: Measurement, on_fallback: bool
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(the limited command, the reference at its time, the controller's time [s])."""
        options = self.options
        q_in, dq_in, z_in, t = self._state(k, sample)
        reference_now = np.asarray(self.reference(t), float)
        called = time.perf_counter()
        if on_fallback:
            assert self.fallback is not None
            output = self.fallback(t, q_in, dq_in, self.reference)
        elif self.with_z:
            output = self.controller(t, q_in, dq_in, self.reference, z=z_in)  # type: ignore[call-arg]
        else:
            output = self.controller(t, q_in, dq_in, self.reference)
        spent = time.perf_counter() - called
        command = np.asarray(output, float).reshape(options.n_u)
        if not np.isfinite(command).all():
            self.stats.non_finite += 1
            command = options.safe.copy()
        u = np.clip(command, options.low, options.high)
        if not np.array_equal(u, command):
            self.stats.clipped += 1
        return u, reference_now, spent

    def _log_rows(
        self,
        k: int,
        accepted: list[Measurement],
        sample: Measurement,
        reference_now: np.ndarray,
        u: np.ndarray,
        timing: list[float],
    ) -> None:
        """A row for each sample of the period (NaN estimates for the superseded ones)."""
        log = self.log
        assert log is not None
        for m in accepted:
            est = self.samples.estimate if m is sample else (m.q * np.nan, m.q * np.nan)
            assert est is not None
            values = [m.timestamp, *m.q]
            if log.measured_dq:
                values += list(m.dq if m.dq is not None else est[1])
            values += [*reference_now, *est[0], *est[1]]
            if log.estimates:  # the rest of the estimator's estimate (Estimate.columns())
                row = self.estimator.estimate.columns() if m is sample else {}
                values += [row.get(name, np.nan) for name in log.estimates]
            values += [k * self.options.dt, *timing]
            log.record(m, values, u)

    def _collect(self) -> None:
        """The trace and the device's counters into the statistics."""
        stats, trace, periods = self.stats, self.trace, self.trace.periods
        stats.latency, stats.jitter = trace.latency[:periods], trace.jitter[:periods]
        stats.controller_time, stats.delay = trace.spent[:periods], trace.delay[:periods]
        stats.late = self.samples.late
        stats.estimator_time = np.array(self.samples.update_times)
        if self.log is not None:
            stats.unlogged = self.log.unlogged
        counters = getattr(self.device, "counters", None)
        if counters is not None:
            summary = getattr(counters, "summary", None)
            names = ("received", "malformed", "old", "lost", "superseded")
            stats.link = (
                summary() if summary is not None
                else {name: int(getattr(counters, name)) for name in names}
            )  # fmt: skip

    def _confirm(self, first: int) -> bool | None:
        """Wait up to ``confirm_time`` for a sample echoing the safe command sent as ``first``
        (or a later one), sending it again each period; the outcome is an event. None when
        the device never echoed any command (it cannot say)."""
        options, device, safe = self.options, self.device, self.options.safe
        last = self.samples.last
        if last is None or last.applied_sequence is None:
            return None
        deadline = time.perf_counter() + options.confirm_time
        while True:
            newest = device.read()
            for m in getattr(device, "samples", None) or ([] if newest is None else [newest]):
                echo = m.applied_sequence
                if (
                    echo is not None
                    and (echo == first or newer(echo, first))
                    and m.applied is not None
                    and np.array_equal(m.applied, safe)
                ):
                    self._event(f"the device confirmed the safe command {safe.tolist()}")
                    return True
            if time.perf_counter() >= deadline:
                break
            time.sleep(options.dt)
            self._write(safe)  # once a period again: a lost packet must not leave it unsent
        self._event(
            f"the safe command {safe.tolist()} was NOT confirmed: no sample echoed it within "
            f"{options.confirm_time * 1e3:.3g} ms"
        )
        return False

    def _warn_overruns(self) -> None:
        stats = self.stats
        if stats.periods and stats.overruns / stats.periods > 0.01:
            warnings.warn(
                f"{stats.overruns} overruns in {stats.periods} periods at {self.options.rate:g} "
                f"Hz: the machine does not hold this rate (p99 latency "
                f"{np.percentile(stats.latency, 99) * 1e3:.3g} ms)",
                SoftMPCWarning,
                stacklevel=4,
            )
