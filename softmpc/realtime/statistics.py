"""What a real-time run measured: per-period timing, counts, the link's counters, the result."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ControlResult", "RunStatistics"]


@dataclass
class RunStatistics:
    """Per-period timing and link counts of a run.

    Attributes:
        period: the control period Δt [s].
        latency: read → write time of each period [s].
        jitter: each period's start behind its deadline [s].
        controller_time: the controller call's time per period [s].
        estimator_time: the estimator's update time per sample it estimated q̇ for [s]
            (empty without an estimator, or when the device measures q̇).
        delay: commands pending at the sample each period used (the loop's delay in periods).
        overruns: periods that ended after the next period's deadline.
        missed: periods without a new valid measurement.
        late: samples read after their period (beyond the link's smallest age by more
            than :data:`~softmpc.realtime.samples.LATE` periods) or with a time stamp not
            after the last one's.
        clipped: commands clipped to the limits.
        non_finite: non-finite commands replaced by the safe command.
        unlogged: samples left out of the log because the command after them is unknown
            (the next sample, which says, was lost).
        switches: times the supervisor switched to the fallback.
        fallback_periods: periods the fallback commanded.
        link: the device's link counters at the end (received, malformed, old, lost, ...).
    """

    period: float
    latency: np.ndarray = field(default_factory=lambda: np.empty(0))
    jitter: np.ndarray = field(default_factory=lambda: np.empty(0))
    controller_time: np.ndarray = field(default_factory=lambda: np.empty(0))
    estimator_time: np.ndarray = field(default_factory=lambda: np.empty(0))
    delay: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))
    overruns: int = 0
    missed: int = 0
    late: int = 0
    clipped: int = 0
    non_finite: int = 0
    unlogged: int = 0
    switches: int = 0
    fallback_periods: int = 0
    link: dict[str, int] = field(default_factory=dict)

    @property
    def periods(self) -> int:
        """Periods run."""
        return len(self.latency)

    def summary(self) -> dict[str, Any]:
        """The run in numbers: counts, overrun rate, latency, jitter, controller and estimator
        time p50/p99/max [ms] (``estimator_ms_*`` when an estimator gave q̇)."""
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
            "supervisor_switches": self.switches,
            "fallback_periods": self.fallback_periods,
            **self.link,
        }
        if len(self.delay):
            out["delay_periods_mean"] = float(np.mean(self.delay))
            out["delay_periods_max"] = int(np.max(self.delay))
        for name, values in (
            ("latency", self.latency),
            ("jitter", self.jitter),
            ("controller", self.controller_time),
            ("estimator", self.estimator_time),
        ):
            if len(values):
                arr = np.asarray(values) * 1e3
                out[f"{name}_ms_p50"] = float(np.percentile(arr, 50))
                out[f"{name}_ms_p99"] = float(np.percentile(arr, 99))
                out[f"{name}_ms_max"] = float(arr.max())
        return out


@dataclass
class ControlResult:
    """What :func:`~softmpc.realtime.runner.control` ran.

    Attributes:
        statistics: the timing and link statistics.
        stopped_by: None when the run reached t_final; else why it stopped (the watchdog,
            an echo alarm).
        t: nominal period times k Δt, shape (N,), [s].
        q: measured bending angles used each period, shape (N, n), [rad].
        q_ref: the reference each period, shape (N, n), [rad].
        u: the command written each period, shape (N, n_u).
        fallback: whether the fallback commanded each period, shape (N,).
        events: what the supervisor and the watchdog did, in order (one line each).
        safe_confirmed: whether the device echoed the safe command sent at the end (None:
            the device does not echo).
    """

    statistics: RunStatistics
    stopped_by: str | None
    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    u: np.ndarray
    fallback: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    events: list[str] = field(default_factory=list)
    safe_confirmed: bool | None = None
