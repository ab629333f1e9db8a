"""What a run will cost, checked before it starts: its recording's memory and its wall time.

A run that cannot fit in memory, would take longer than the caller allows, or whose
control periods would each take longer than :data:`MAX_PERIOD_TIME` (Ctrl-C is served
between periods: the compiled core advances a whole period in one call) is refused up
front with the estimate and a remedy, instead of failing (or running for hours) later.
:func:`run_cost` makes the estimate :func:`softmpc.simulate` and a sweep's validation use.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from softmpc._validation import MEMORY_FRACTION, available_memory, format_size
from softmpc.errors import InvalidParameterError, RunTooLongError
from softmpc.sim.integrators.base import DIVIDES_RTOL

if TYPE_CHECKING:
    from softmpc.model.plant import Plant
    from softmpc.sim.integrators.base import Integrator

__all__ = [
    "MAX_PERIOD_TIME",
    "Projection",
    "RunCost",
    "check_memory",
    "check_recording",
    "check_run_cost",
    "check_wall_time",
    "control_periods",
    "run_cost",
    "time_per_call",
]

MAX_PERIOD_TIME = 1.0
"""The longest one control period may be estimated to take [s]: Ctrl-C is served between
periods (the compiled core advances a whole period in one call), so a run stays
interruptible within about this time."""


def control_periods(t_final: float, control_dt: float) -> int:
    """The number of control periods in ``t_final``, which must be a whole number of them.

    Args:
        t_final: duration [s], > 0.
        control_dt: control period [s], > 0.

    Raises:
        InvalidParameterError: ``t_final`` is not a whole number (>= 1) of control periods
            (to within 1e-9 relative).
    """
    ratio = t_final / control_dt
    n_steps = round(ratio) if np.isfinite(ratio) else 0
    if n_steps < 1 or abs(ratio - n_steps) > DIVIDES_RTOL * ratio:
        raise InvalidParameterError(
            f"t_final must be a whole number of control periods, got t_final = {t_final!r} s "
            f"and control_dt = {control_dt!r} s"
        )
    return int(n_steps)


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
            f"the recording would need {format_size(needed)} ({samples} samples of "
            f"{floats_per_sample} floats) but {format_size(available)} of memory is available; "
            f"record_every = {record_every} period(s). Remedy: a shorter t_final, or record "
            f"every k-th period (record_every=k, with k >= {minimum})"
        )


def check_recording(plant: Plant, periods: int, record_every: int = 1) -> int:
    """Refuse a run whose recording would not fit (:func:`check_memory`); return its samples.

    Args:
        plant: the plant (its sizes set the floats of one sample).
        periods: the run's control periods.
        record_every: one sample every this many periods.

    Raises:
        InvalidParameterError: as :func:`check_memory`.
    """
    samples = periods // record_every + 1
    n, n_u, n_z = plant.n, plant.n_u, plant.n_z
    check_memory(samples, 1 + 4 * n + n_u + n_z + 6, record_every)
    return samples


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


@dataclass(frozen=True)
class RunCost:
    """The estimated wall time of a run: periods x evaluations per period x one evaluation.

    Attributes:
        periods: control periods of the run.
        evaluations: evaluations of the plant per period (the integrator's estimate).
        per_evaluation: wall time of one evaluation of the plant [s].
        integrator: the integrator's name.
        step: its physics step [s] (None: it chooses its own).
    """

    periods: int
    evaluations: float
    per_evaluation: float
    integrator: str
    step: float | None

    @property
    def per_period(self) -> float:
        """Estimated wall time of one control period [s]."""
        return self.evaluations * self.per_evaluation

    @property
    def total(self) -> float:
        """Estimated wall time of the run [s]."""
        return self.periods * self.per_period

    def describe(self) -> str:
        """How the estimate was made, for messages."""
        step = "" if self.step is None else f" at physics_dt = {self.step:.3g} s"
        return (
            f"{self.periods} control periods x about {self.evaluations:.3g} evaluations of the "
            f"plant each ({self.integrator}{step}) x {self.per_evaluation * 1e6:.3g} µs per "
            "evaluation"
        )


def run_cost(plant: Plant, stepper: Integrator, periods: int, x: np.ndarray) -> RunCost:
    """Estimate a run's wall time from one evaluation of the plant at state ``x``.

    Args:
        plant: the plant.
        stepper: the integrator made for the run.
        periods: the run's control periods.
        x: a state of the plant (the initial one).

    Raises:
        numpy.linalg.LinAlgError: the plant cannot be evaluated at ``x`` (M not positive
            definite).
    """
    u_rest = np.zeros(plant.n_u)
    per_call = time_per_call(lambda: plant.derivative(x, u_rest), repeats=9)
    return RunCost(periods, stepper.evaluations_per_period(), per_call, stepper.name, stepper.step)


def check_run_cost(cost: RunCost, limit: float | None, remedy: str) -> None:
    """Refuse a run estimated to exceed ``limit`` [s] (None: no limit) in all, or to take
    longer than :data:`MAX_PERIOD_TIME` per control period (then only with a limit).

    Raises:
        RunTooLongError: the estimate and how it was made, with ``remedy``.
    """
    check_wall_time(cost.total, limit, f"{cost.describe()}. {remedy}")
    if limit is not None and cost.per_period > MAX_PERIOD_TIME:
        raise RunTooLongError(
            f"one control period would take about {_duration(cost.per_period)} of wall time "
            f"(more than {_duration(MAX_PERIOD_TIME)}: Ctrl-C is served between periods): "
            f"{cost.describe()}. Remedy: a larger physics_dt (the integrator's default: "
            "physics_dt=None), or pass max_wall_time=None to run anyway"
        )
