"""What each period of a simulated device cost on the wall clock, first periods apart.

A device holds its rate when every period's work (integrate the plant, build and send
the sample) fits in the period, from the first on. :class:`PeriodTimes` keeps the work
time of the first :data:`FIRST_PERIODS` periods, a window of the latest ones for the
steady-state percentiles, the worst period and when it was, and the latest any period
started; :meth:`PeriodTimes.summary` gives the figures ``softmpc device-sim`` prints at
the end, among them the first-periods factor: the slowest of the first periods
over the steady-state median.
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
        self.first = np.zeros(FIRST_PERIODS)
        self._window = np.zeros(WINDOW)
        self.count = 0
        """Periods recorded."""
        self.worst = 0.0
        """The slowest period's work [s]."""
        self.worst_at = 0.0
        """Its plant time [s]."""
        self.worst_lateness = 0.0
        """The latest any period started after its boundary [s]."""

    def record(self, work: float, lateness: float, t: float) -> None:
        """One period: its work [s], how late it started [s], its plant time [s]."""
        k = self.count
        if k < FIRST_PERIODS:
            self.first[k] = work
        else:
            self._window[(k - FIRST_PERIODS) % WINDOW] = work
        if work > self.worst:
            self.worst, self.worst_at = work, t
        self.worst_lateness = max(self.worst_lateness, lateness)
        self.count = k + 1

    def steady(self) -> np.ndarray:
        """The work times after the first periods (the latest :data:`WINDOW`) [s]."""
        return self._window[: min(max(self.count - FIRST_PERIODS, 0), WINDOW)]

    def summary(self) -> dict[str, Any]:
        """Counts and times [ms]: first periods' max and median, steady median and p99, the
        worst period and its time, the first-periods factor (max of the first / steady median)."""
        first = self.first[: min(self.count, FIRST_PERIODS)]
        steady = self.steady()
        out: dict[str, Any] = {"periods": self.count}
        if len(first):
            out["first_ms_max"] = float(first.max() * 1e3)
            out["first_ms_median"] = float(np.median(first) * 1e3)
        if len(steady):
            median = float(np.median(steady))
            out["steady_ms_median"] = median * 1e3
            out["steady_ms_p99"] = float(np.percentile(steady, 99) * 1e3)
            if len(first) and median > 0:
                out["first_factor"] = float(first.max() / median)
        out["worst_ms"] = self.worst * 1e3
        out["worst_at_s"] = self.worst_at
        out["worst_lateness_ms"] = self.worst_lateness * 1e3
        return out
