"""What each period of a simulated device cost, first periods apart.

A device holds its rate when every period's work (integrate the plant, build and send
the sample) fits in the period, from the first on. :class:`PeriodTimes` keeps, per
period, the work's wall time and the CPU time of the device's thread (which a busy
machine does not inflate: it measures the work alone), for the first
:data:`FIRST_PERIODS` periods and a window of the latest ones, the worst period and when
it was, and the latest any period started after its boundary.
:meth:`PeriodTimes.summary` gives the figures ``softmpc device-sim`` prints at the end,
among them the first-periods factors: the median of the first periods over the
steady-state median, of the wall and of the CPU time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["FIRST_PERIODS", "PeriodTimes"]

FIRST_PERIODS = 16
"""The periods counted as the first ones."""

WINDOW = 100_000
"""The latest periods kept for the steady-state percentiles."""


class PeriodTimes:
    """Per-period work times [s] of a device (module docstring)."""

    def __init__(self) -> None:
        self.first = np.zeros((FIRST_PERIODS, 2))
        """(wall, CPU) time of the first periods [s]."""
        self._window = np.zeros((WINDOW, 2))
        self.count = 0
        """Periods recorded."""
        self.worst = 0.0
        """The slowest period's wall time [s]."""
        self.worst_at = 0.0
        """Its plant time [s]."""
        self.worst_lateness = 0.0
        """The latest any period started after its boundary [s]."""

    def record(self, work: float, cpu: float, lateness: float, t: float) -> None:
        """One period: its work's wall and CPU time [s], how late it started [s], its plant
        time [s]."""
        k = self.count
        if k < FIRST_PERIODS:
            self.first[k] = work, cpu
        else:
            self._window[(k - FIRST_PERIODS) % WINDOW] = work, cpu
        if work > self.worst:
            self.worst, self.worst_at = work, t
        self.worst_lateness = max(self.worst_lateness, lateness)
        self.count = k + 1

    def steady(self) -> np.ndarray:
        """(wall, CPU) times after the first periods (the latest :data:`WINDOW`) [s], (N, 2)."""
        return self._window[: min(max(self.count - FIRST_PERIODS, 0), WINDOW)]

    def summary(self) -> dict[str, Any]:
        """Counts and times [ms] (module docstring): the first periods' max and median, the
        steady median and p99 (wall; ``cpu_`` the same of the CPU time), the worst period
        and its time, the first-periods factors."""
        first = self.first[: min(self.count, FIRST_PERIODS)]
        steady = self.steady()
        out: dict[str, Any] = {"periods": self.count}
        for prefix, column in (("", 0), ("cpu_", 1)):
            if len(first):
                out[f"{prefix}first_ms_max"] = float(first[:, column].max() * 1e3)
                out[f"{prefix}first_ms_median"] = float(np.median(first[:, column]) * 1e3)
            if len(steady):
                median = float(np.median(steady[:, column]))
                out[f"{prefix}steady_ms_median"] = median * 1e3
                out[f"{prefix}steady_ms_p99"] = float(np.percentile(steady[:, column], 99) * 1e3)
                if len(first) and median > 0:
                    out[f"{prefix}first_factor"] = float(np.median(first[:, column]) / median)
        out["worst_ms"] = self.worst * 1e3
        out["worst_at_s"] = self.worst_at
        out["worst_lateness_ms"] = self.worst_lateness * 1e3
        return out
