"""How the bench times things: loops of fast calls, individual steps, whole runs.

Every figure is taken after a warm-up with ``time.perf_counter``; a figure from repeats is
their median. On a shared machine wall time includes the time other processes held the
core, so whole runs also report their CPU time (``time.process_time``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from softmpc._validation import positive, positive_int

__all__ = ["time_call", "time_runs", "time_steps"]

T = TypeVar("T")

MAX_LOOP = 1 << 24
"""The longest loop :func:`time_call` grows to (calls per timed repeat)."""


def time_call(
    fn: Callable[[], object], repeats: int = 7, min_loop_time: float = 0.02
) -> dict[str, Any]:
    """Seconds per call of ``fn``, timeit-style: median over ``repeats`` timed loops.

    One warm-up call, then the loop length is doubled until a loop takes ``min_loop_time``;
    each repeat times that loop and divides by its length.

    Args:
        fn: the call to time (no arguments).
        repeats: timed loops; the median is reported.
        min_loop_time: the shortest duration of one timed loop [s].

    Returns:
        ``{"median_s", "min_s", "repeats", "loop"}``: seconds per call [s], the number of
        repeats and the calls per loop.

    Raises:
        InvalidParameterError: ``repeats`` < 1 or ``min_loop_time`` <= 0.
    """
    repeats = positive_int(repeats, "repeats")
    min_loop = positive(min_loop_time, "min_loop_time", "s")
    fn()
    perf_counter = time.perf_counter
    loop = 1
    while True:
        start = perf_counter()
        for _ in range(loop):
            fn()
        if perf_counter() - start >= min_loop or loop >= MAX_LOOP:
            break
        loop *= 2
    samples = []
    for _ in range(repeats):
        start = perf_counter()
        for _ in range(loop):
            fn()
        samples.append((perf_counter() - start) / loop)
    return {
        "median_s": float(np.median(samples)),
        "min_s": float(np.min(samples)),
        "repeats": repeats,
        "loop": loop,
    }


def time_steps(step: Callable[[int], object], count: int) -> dict[str, Any]:
    """Median and 99th percentile of ``count`` individual calls ``step(k)``, k = 0..count-1.

    ``step(0)`` is called once first as a warm-up (not counted).

    Returns:
        ``{"median_s", "p99_s", "count"}`` [s].

    Raises:
        InvalidParameterError: ``count`` < 1.
    """
    count = positive_int(count, "count")
    step(0)
    perf_counter = time.perf_counter
    samples = np.empty(count)
    for k in range(count):
        start = perf_counter()
        step(k)
        samples[k] = perf_counter() - start
    return {
        "median_s": float(np.median(samples)),
        "p99_s": float(np.percentile(samples, 99)),
        "count": count,
    }


def time_runs(run: Callable[[], T], repeats: int) -> tuple[dict[str, Any], T]:
    """Wall and CPU time of ``repeats`` calls of ``run`` (no warm-up: the caller's choice).

    Returns:
        (``{"wall_s", "wall_runs_s", "cpu_s"}``: the median wall time [s], every run's
        wall time [s] and the median CPU time of the process [s]; the last run's result).

    Raises:
        InvalidParameterError: ``repeats`` < 1.
    """
    walls, cpus = [], []
    for _ in range(positive_int(repeats, "repeats")):
        start, cpu = time.perf_counter(), time.process_time()
        result = run()
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    timing = {
        "wall_s": float(np.median(walls)),
        "wall_runs_s": walls,
        "cpu_s": float(np.median(cpus)),
    }
    return timing, result
