"""B closed loops run together: :func:`simulate_batch`, one :func:`~softmpc.simulate` per item.

Each item is a plant, a controller and a reference (and optionally its integrator, physics
step and initial state), checked and set up exactly as :func:`~softmpc.simulate` sets it up
(:func:`~softmpc.sim.loop.prepare_run`). The items whose loop is compiled whole (the
ideal-torque plant on the compiled core, exprb43 or DP5, a controller with a compiled law:
:mod:`softmpc.sim.compiled_loop`) run together in the core over the whole horizon: one call
of ``run_closed_loops`` per :attr:`~softmpc.sim.budget.Projection.CHECK_EVERY` periods
advances every such loop (``softmpc/model/_core/closed_loop.hpp``'s ``run_loops``), the
loops split across ``threads`` threads with the GIL released, each with its own core, law,
state, reference rows and recording. Between two calls each item's wall-time budget is
checked as :func:`~softmpc.simulate` checks it, on the batch's wall time.

Every other item runs its loop from Python, one after another, as :func:`~softmpc.simulate`
does: an item whose loop is not compiled whole, whose plant or controller model shares a
compiled core (or whose controller is the same object) with an earlier batched item (two
threads must not evaluate one core), or whose loop failed in the core (a divergence, a law
that cannot step): its loop then runs from the start in Python and raises its error. So each
result equals :func:`~softmpc.simulate`'s of that item, the same arithmetic
(tests/sim/test_batched_loop.py), and so does each error, but for the wall-time budget,
which a batch spends on all its items at once.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, Literal, overload

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive, positive_int
from softmpc.controllers.base import Controller, Reference
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.sim.budget import Projection
from softmpc.sim.compiled_loop import CompiledRun
from softmpc.sim.loop import MAX_WALL_TIME, PreparedRun, prepare_run
from softmpc.sim.result import SimulationResult

__all__ = ["ERROR_MODES", "simulate_batch"]

ERROR_MODES = ("raise", "return")
"""What :func:`simulate_batch` does with an item's error: raise the first (in item order)
once every item has run, or return it in the item's place."""

Outcome = SimulationResult | Exception


@overload
def simulate_batch(
    plants: Sequence[object],
    controllers: Sequence[Controller],
    reference: Reference | Sequence[Reference],
    *,
    t_final: float = ...,
    control_dt: float = ...,
    integrator: str | Sequence[str | None] | None = ...,
    physics_dt: float | Sequence[float | None] | None = ...,
    q0: Sequence[npt.ArrayLike | None] | None = ...,
    dq0: Sequence[npt.ArrayLike | None] | None = ...,
    record_every: int = ...,
    max_wall_time: float | None = ...,
    threads: int | None = ...,
    errors: Literal["raise"] = ...,
) -> list[SimulationResult]: ...


@overload
def simulate_batch(
    plants: Sequence[object],
    controllers: Sequence[Controller],
    reference: Reference | Sequence[Reference],
    *,
    t_final: float = ...,
    control_dt: float = ...,
    integrator: str | Sequence[str | None] | None = ...,
    physics_dt: float | Sequence[float | None] | None = ...,
    q0: Sequence[npt.ArrayLike | None] | None = ...,
    dq0: Sequence[npt.ArrayLike | None] | None = ...,
    record_every: int = ...,
    max_wall_time: float | None = ...,
    threads: int | None = ...,
    errors: Literal["return"],
) -> list[Outcome]: ...


def simulate_batch(
    plants: Sequence[object],
    controllers: Sequence[Controller],
    reference: Reference | Sequence[Reference],
    *,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    integrator: str | Sequence[str | None] | None = None,
    physics_dt: float | Sequence[float | None] | None = None,
    q0: Sequence[npt.ArrayLike | None] | None = None,
    dq0: Sequence[npt.ArrayLike | None] | None = None,
    record_every: int = 1,
    max_wall_time: float | None = MAX_WALL_TIME,
    threads: int | None = None,
    errors: str = "raise",
) -> list[SimulationResult] | list[Outcome]:
    """Run B closed loops, item i being ``simulate(plants[i], controllers[i], reference_i,
    ...)``, the compiled ones together in the core (module docstring).

    Args:
        plants: the B plants (anything :func:`~softmpc.simulate` takes as its plant).
        controllers: the B controllers, one per plant.
        reference: one reference t -> q_d [rad] for every item, or a sequence of B.
        t_final: duration of every item [s]; a whole number of control periods.
        control_dt: control period Δt of every item [s].
        integrator: an integrator name (or None: the default) for every item, or B of them.
        physics_dt: the integrator's step [s] (or None: its default) for every item, or B.
        q0: None (every item straight), or B initial bending angles [rad] (None each: 0).
        dq0: None (every item at rest), or B initial bending rates [rad/s] (None each: 0).
        record_every: record one sample every this many control periods (every item).
        max_wall_time: each item's wall-time budget [s] (None: no limit), checked up front
            per item as :func:`~softmpc.simulate` checks it and, in the batch, on the
            batch's wall time.
        threads: threads the batched loops are split across (None: ``os.cpu_count()``).
        errors: ``"raise"``: raise the first item's error (in item order) once every item
            has run; ``"return"``: put each item's error in its place of the list.

    Returns:
        One :class:`~softmpc.sim.result.SimulationResult` per item, in item order (with
        ``errors="return"``, the exception an item raised in its place).

    Raises:
        SoftMPCTypeError: plants or controllers that are not sequences, a reference that is
            neither callable nor a sequence.
        InvalidParameterError: an empty batch, sequences whose lengths differ from the
            plants', a non-positive t_final or control_dt, threads < 1, an unknown errors
            mode; with ``errors="raise"``, any error :func:`~softmpc.simulate` raises for an
            item.
    """
    count = _count(plants, controllers)
    t_final = positive(t_final, "t_final", "s")
    control_dt = positive(control_dt, "control_dt", "s")
    if errors not in ERROR_MODES:
        raise InvalidParameterError(
            f"errors must be one of {', '.join(ERROR_MODES)}, got {errors!r}"
        )
    workers = (os.cpu_count() or 1) if threads is None else positive_int(threads, "threads")
    references = _per_item(reference, "reference", count, single=callable(reference))
    integrators = _per_item(integrator, "integrator", count, single=_single(integrator, str))
    physics = _per_item(physics_dt, "physics_dt", count, single=_single(physics_dt, float, int))
    starts = _per_item(q0, "q0", count, single=q0 is None)
    rates = _per_item(dq0, "dq0", count, single=dq0 is None)
    outcomes: list[Outcome | None] = [None] * count
    batched: list[tuple[int, PreparedRun, CompiledRun]] = []
    later: list[tuple[int, PreparedRun]] = []  # run one by one, as simulate runs them
    owners: list[object] = []  # what a batched loop owns: its controller and cores
    for i in range(count):
        try:
            run = prepare_run(
                plants[i], controllers[i], references[i], t_final, control_dt,
                integrators[i], physics[i], starts[i], rates[i],
                record_every=record_every, max_wall_time=max_wall_time,
            )  # fmt: skip
        except Exception as exc:  # the item's error, as simulate raises it
            outcomes[i] = exc
            continue
        owned = _owned(run)
        compiled = None
        if run.compilable and not any(o is p for o in owners for p in owned):
            run.controller.reset()
            compiled = CompiledRun.of(
                run.plant, run.controller, run.reference, run.session, run.log, run.periods
            )
        if compiled is None:
            later.append((i, run))
        else:
            owners.extend(owned)
            batched.append((i, run, compiled))
    later.extend(_run_batched(batched, workers, outcomes))
    for i, run in sorted(later, key=lambda item: item[0]):
        try:
            outcomes[i] = run.run()
        except Exception as exc:  # the item's error, as simulate raises it
            outcomes[i] = exc
    done = [o for o in outcomes if o is not None]
    if len(done) != count:  # every path above sets its item's outcome
        raise RuntimeError(f"simulate_batch left {count - len(done)} items without an outcome")
    if errors == "raise":
        for outcome in done:
            if isinstance(outcome, Exception):
                raise outcome
    return done


def _run_batched(
    runs: list[tuple[int, PreparedRun, CompiledRun]], threads: int, outcomes: list[Any]
) -> list[tuple[int, PreparedRun]]:
    """Run the compiled loops together, CHECK_EVERY periods per call of the core, into
    ``outcomes``; returns the items whose loop failed in the core (their controller reset,
    their session untouched) for their Python loop."""
    from softmpc.model.backends.compiled import run_closed_loops

    failed: list[tuple[int, PreparedRun]] = []
    chunk, k0 = Projection.CHECK_EVERY, 0
    while runs:
        ends = [min(k0 + chunk, compiled.periods) for _, _, compiled in runs]
        results = run_closed_loops(
            [compiled.arguments(k0, k1) for (_, _, compiled), k1 in zip(runs, ends, strict=True)],
            threads,
        )
        going = []
        for (i, run, compiled), k1, result in zip(runs, ends, results, strict=True):
            if not compiled.advanced(result):
                failed.append((i, run))
                continue
            try:
                dt = run.session.control_dt
                run.projection.check(k1, (k1 - 1) * dt + dt)  # as run_compiled gives t
                if k1 < compiled.periods:
                    going.append((i, run, compiled))
                else:
                    outcomes[i] = run.finish(compiled.finish())
            except Exception as exc:  # the item's error, as simulate raises it
                outcomes[i] = exc
        runs, k0 = going, k0 + chunk
    return failed


def _owned(run: PreparedRun) -> tuple[object, ...]:
    """What a batched loop must not share with another: its controller and the compiled
    cores of its plant and of its controller's model."""
    cores = (
        getattr(getattr(model, "backend", None), "core", None)
        for model in (getattr(run.plant, "dynamics", None), getattr(run.controller, "model", None))
    )
    return (run.controller, *(core for core in cores if core is not None))


def _count(plants: object, controllers: object) -> int:
    """B, the number of items: plants and controllers are sequences of one length >= 1."""
    for name, value in (("plants", plants), ("controllers", controllers)):
        if not isinstance(value, Sequence) or isinstance(value, str):
            raise SoftMPCTypeError(
                f"{name} must be a sequence (one per item), got {type(value).__name__}"
            )
    count = len(plants)  # type: ignore[arg-type]  # checked above
    if count == 0:
        raise InvalidParameterError("plants must hold at least one plant, got an empty sequence")
    if len(controllers) != count:  # type: ignore[arg-type]  # checked above
        raise InvalidParameterError(
            f"controllers must have one entry per plant ({count}), got {len(controllers)}"  # type: ignore[arg-type]  # checked above
        )
    return count


def _single(value: object, *kinds: type) -> bool:
    """Whether ``value`` is one setting for every item (None or of ``kinds``), not B."""
    return value is None or (isinstance(value, kinds) and not isinstance(value, bool))


def _per_item(value: Any, name: str, count: int, *, single: bool) -> list[Any]:
    """``value`` once per item: repeated when ``single``, else a sequence of ``count``."""
    if single:
        return [value] * count
    if not isinstance(value, Sequence | np.ndarray) or isinstance(value, str):
        raise SoftMPCTypeError(
            f"{name} must be one value for every item or a sequence of {count} (one per "
            f"plant), got {type(value).__name__}"
        )
    if len(value) != count:
        raise InvalidParameterError(
            f"{name} must have one entry per plant ({count}), got {len(value)}"
        )
    return list(value)
