"""What a run will cost, checked before it starts: its recording's memory and its wall time.

A run that cannot fit in memory, or would take longer than the caller allows, is refused
up front with the estimate and a remedy, instead of failing (or running for hours) later.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import numpy as np

from softmpc.errors import InvalidParameterError, RunTooLongError

__all__ = [
    "Projection",
    "available_memory",
    "check_memory",
    "check_wall_time",
    "time_per_call",
]

MEMORY_FRACTION = 0.5
"""A recording may use at most this fraction of the memory available when the run starts."""


def available_memory() -> int | None:
    """The memory available to new allocations [bytes] (Linux MemAvailable), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _size(nbytes: float) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB"):
        if nbytes < 1024.0 or unit == "TiB":
            return f"{nbytes:.3g} {unit}"
        nbytes /= 1024.0
    return f"{nbytes:.3g} TiB"  # pragma: no cover


def check_memory(samples: int, floats_per_sample: int, record_every: int) -> None:
    """Refuse a recording of ``samples`` rows of float64 that would not fit.

    Raises:
        InvalidParameterError: the recording needs more than :data:`MEMORY_FRACTION` of the
            available memory (the message gives both sizes and the remedy).
    """
    needed = 8.0 * samples * floats_per_sample
    available = available_memory()
    if available is not None and needed > MEMORY_FRACTION * available:
        fits = max(1, int(MEMORY_FRACTION * available / (8.0 * floats_per_sample)))
        minimum = max(2, -(-samples // fits) * record_every)
        raise InvalidParameterError(
            f"the recording would need {_size(needed)} ({samples} samples of "
            f"{floats_per_sample} floats) but {_size(available)} of memory is available; "
            f"record_every = {record_every} period(s). Remedy: a shorter t_final, or record "
            f"every k-th period (record_every=k, with k >= {minimum})"
        )


def time_per_call(call: Callable[[], object], repeats: int = 21) -> float:
    """The median wall time of ``call()`` [s] over ``repeats`` calls after one warm-up."""
    call()
    times = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        call()
        times[i] = time.perf_counter() - start
    return float(np.median(times))


def check_wall_time(estimate: float, limit: float | None, detail: str) -> None:
    """Refuse a run whose estimated wall time [s] exceeds ``limit`` [s] (None: no limit).

    Raises:
        RunTooLongError: the estimate is over the limit (with ``detail``: how it was
            estimated and what would make it cheaper).
    """
    if limit is not None and estimate > limit:
        raise RunTooLongError(
            f"the run would take about {_duration(estimate)} of wall time (more than "
            f"max_wall_time = {_duration(limit)}): {detail}"
        )


def _duration(seconds: float) -> str:
    if seconds < 120.0:
        return f"{seconds:.3g} s"
    if seconds < 7200.0:
        return f"{seconds / 60.0:.3g} min"
    if seconds < 2.0 * 86400.0:
        return f"{seconds / 3600.0:.3g} h"
    return f"{seconds / 86400.0:.3g} days"


class Projection:
    """Watches a running loop and stops it once its projected wall time is over the limit.

    The up-front estimate counts the plant's evaluations only; this catches what it cannot
    see (a slow controller, an integrator refining its steps for a stiff plant).

    Args:
        total: the number of iterations of the run.
        limit: the wall-time budget [s] (None: never stop).
        detail: what to say after the projection (the remedy).
    """

    CHECK_EVERY = 64
    """Iterations between two looks at the clock."""

    MIN_ELAPSED = 5.0
    """No projection before this much wall time [s] (the first periods may be atypical)."""

    def __init__(self, total: int, limit: float | None, detail: str) -> None:
        self.total, self.limit, self.detail = total, limit, detail
        self.start = time.perf_counter()

    def check(self, done: int, t: float) -> None:
        """After ``done`` iterations (simulated time t [s]): raise if over the budget.

        Raises:
            RunTooLongError: the run so far projects to more than the limit.
        """
        if self.limit is None or done % self.CHECK_EVERY:
            return
        elapsed = time.perf_counter() - self.start
        if elapsed < self.MIN_ELAPSED:
            return
        projected = elapsed / done * self.total
        if projected > self.limit:
            raise RunTooLongError(
                f"stopped at t = {t:.6g} s after {_duration(elapsed)}: at this rate the run "
                f"would take about {_duration(projected)} of wall time (more than "
                f"max_wall_time = {_duration(self.limit)}). {self.detail}"
            )
