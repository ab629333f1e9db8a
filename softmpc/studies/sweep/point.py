"""One point of a study: build the plant and the controller, simulate, return the row.

:func:`run_point` runs one point, :func:`run_points` a chunk of points together (through
:func:`softmpc.sim.batched_loop.simulate_batch`, with the same rows): the Dask task of a
sweep. The plant is the study's arm with the point's ``plant.*`` scales (mismatched
against the controller's nominal model when a scale is not 1); the controller is built on
the nominal model through the registry (:mod:`softmpc.studies.sweep.controllers`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc.errors import SoftMPCError
from softmpc.references import SCENARIOS
from softmpc.studies.sweep.controllers import build_controller

if TYPE_CHECKING:
    from softmpc.studies.sweep.study import Study, StudyPoint

__all__ = ["STATUS_FAILED", "STATUS_OK", "SWEEP_METRICS", "run_point", "run_points"]

STATUS_OK = "ok"
"""``status`` of a row whose simulation finished."""

STATUS_FAILED = "failed"
"""``status`` of a row whose simulation or controller raised (the row's ``error`` says what)."""

SWEEP_METRICS = (
    "tip_error_final_mm",
    "curvature_error_final_rad",
    "curvature_error_rms_rad",
    "curvature_error_rms_per_segment_rad",
    "tau_max_abs",
    "overshoot_percent",
    "settling_time_s",
)
"""The entries of :func:`softmpc.compute_metrics` a sweep records, in column order. Its
settings (``t_final_s``, ``settle_band``, ...) are not results, and its controller wall
times are left out on purpose: they differ from run to run, and a sweep's table must not."""

_VECTOR_LABELS = {"tip_error_final_mm": ("x", "y")}
"""Suffixes of vector metrics that are not per segment (those get _1, _2, ...)."""

_PLANT_SCALES = ("mass", "stiffness", "damping")


def run_point(study: Study, point: StudyPoint) -> dict[str, Any]:
    """Simulate one point and return its row (a Dask task of one point).

    A failure of the simulation or of the controller is recorded in the row (status
    ``"failed"``, ``error`` = ``"<ExceptionType>: <message>"``), never raised, so one point
    cannot stop a study. Warnings are recorded in ``warning`` the same way in every
    process, so serial and distributed runs give the same rows.

    Args:
        study: the study.
        point: one of ``study.points()``.

    Returns:
        ``{"index", "controller", ["sample"], <parameters>, "status", "error", "warning",
        <metrics>}``; metrics are floats, or None for a failed point.
    """
    from softmpc.sim.loop import simulate

    row = _row_head(point)
    metrics: dict[str, float | None] = {}
    error = ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            item = _item(study, point)
            result = simulate(
                item.plant,
                item.controller,
                SCENARIOS[study.scenario].planar_reference,
                t_final=study.t_final,
                control_dt=study.control_dt,
                integrator=item.integrator,
                physics_dt=item.physics_dt,
            )
            metrics = _metrics(result)
        except Exception as exc:  # recorded in the row: a failing point must not stop a study
            error = _error(exc)
    return _row(row, error, caught, metrics)


def run_points(
    study: Study, points: Sequence[StudyPoint], threads: int | None = None
) -> list[dict[str, Any]]:
    """Simulate a chunk of points together and return their rows (a Dask task of a chunk).

    The rows equal :func:`run_point`'s, point by point: each point's plant and controller
    are built as there, the chunk's runs go through :func:`softmpc.sim.batched_loop.
    simulate_batch` (the compiled loops together in the core, the others one by one, each
    with :func:`~softmpc.simulate`'s result), a point that fails is recorded in its row
    alone. A chunk whose batched run warns is run again point by point, so that every
    warning is recorded in the row of the point that raised it.

    Args:
        study: the study.
        points: some of ``study.points()``.
        threads: threads the chunk's compiled loops are split across (None: the machine's
            cores; 1 in a Dask worker, whose process is one of several on the machine).

    Returns:
        One row per point, in the order of ``points``.
    """
    from softmpc.sim.batched_loop import simulate_batch

    heads, errors, caught, items = [], [], [], []
    for point in points:
        heads.append(_row_head(point))
        with warnings.catch_warnings(record=True) as building:
            warnings.simplefilter("always")
            try:
                items.append(_item(study, point))
                errors.append("")
            except Exception as exc:  # recorded in the row, as run_point records it
                errors.append(_error(exc))
        caught.append(building)
    refused = False
    with warnings.catch_warnings(record=True) as running:
        warnings.simplefilter("always")
        try:
            outcomes = simulate_batch(
                [item.plant for item in items],
                [item.controller for item in items],
                SCENARIOS[study.scenario].planar_reference,
                t_final=study.t_final,
                control_dt=study.control_dt,
                integrator=[item.integrator for item in items],
                physics_dt=[item.physics_dt for item in items],
                threads=threads,
                errors="return",
            ) if items else []  # fmt: skip
        except Exception:  # the batch itself refused: each point then says why in its row
            refused = True
    if refused or running:
        return [run_point(study, point) for point in points]
    results = iter(outcomes)
    rows = []
    for head, error, building in zip(heads, errors, caught, strict=True):
        metrics: dict[str, float | None] = {}
        outcome = None if error else next(results)
        if isinstance(outcome, Exception):
            error = _error(outcome)
        elif outcome is not None:
            with warnings.catch_warnings(record=True) as measuring:
                warnings.simplefilter("always")
                try:
                    metrics = _metrics(outcome)
                except Exception as exc:  # recorded in the row, as run_point records it
                    error = _error(exc)
            building = [*building, *measuring]
        rows.append(_row(head, error, building, metrics))
    return rows


@dataclass(frozen=True)
class _Item:
    """A point's plant, controller and integrator settings (:func:`_item`)."""

    plant: Any
    controller: Any
    integrator: str | None
    physics_dt: float | None


def _item(study: Study, point: StudyPoint) -> _Item:
    """The point's plant (the study's arm with its ``plant.*`` scales), its controller on
    the nominal model and its integrator settings."""
    from softmpc.model.dynamics import CurvatureDynamics

    values = {**study.fixed, **dict(point.values)}
    scale = {key: float(values.get(f"plant.{key}_scale", 1.0)) for key in _PLANT_SCALES}
    nominal = CurvatureDynamics(study.arm)
    plant = (
        nominal if set(scale.values()) == {1.0} else CurvatureDynamics(study.arm.scaled(**scale))
    )
    controller = build_controller(
        point.controller,
        nominal,
        control_dt=study.control_dt,
        overrides=study.settings_of(point.controller),
        values=values,
    )
    integrator = values.get("sim.integrator", study.integrator)
    physics_dt = values.get("sim.physics_dt", study.physics_dt)
    return _Item(
        plant,
        controller,
        None if integrator is None else str(integrator),
        None if physics_dt is None else float(physics_dt),
    )


def _row_head(point: StudyPoint) -> dict[str, Any]:
    """A row's first columns: the point's index, controller, sample and parameters."""
    row: dict[str, Any] = {"index": point.index, "controller": point.controller}
    if point.sample is not None:
        row["sample"] = point.sample
    row.update(point.values)
    return row


def _metrics(result: Any) -> dict[str, float | None]:
    """The row's metric columns of a result (:func:`_flatten_metrics`)."""
    from softmpc.analysis.metrics import compute_metrics

    return _flatten_metrics(compute_metrics(result))


def _error(exc: Exception) -> str:
    """A row's ``error``: ``"<ExceptionType>: <message>"``."""
    return f"{type(exc).__name__}: {exc}"


def _row(
    head: dict[str, Any], error: str, caught: Sequence[Any], metrics: dict[str, float | None]
) -> dict[str, Any]:
    """The row: its head, status, error, the warnings caught (each once, in order), metrics."""
    row = dict(head)
    row["status"] = STATUS_FAILED if error else STATUS_OK
    row["error"] = error
    row["warning"] = "; ".join(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    row.update(metrics)
    return row


def _flatten_metrics(metrics: Mapping[str, Any]) -> dict[str, float | None]:
    """The :data:`SWEEP_METRICS` as columns: scalars stay, vectors become ``name_1``,
    ``name_2``, ... (``_x``, ``_y`` for the tip). None (e.g. a segment that never settled)
    stays None; a non-finite value is an error (a row never holds a silent NaN)."""
    out: dict[str, float | None] = {}
    for name in SWEEP_METRICS:
        value = metrics[name]
        if isinstance(value, (list, tuple, np.ndarray)):
            labels = _VECTOR_LABELS.get(name, tuple(str(i + 1) for i in range(len(value))))
            items = {f"{name}_{label}": v for label, v in zip(labels, value, strict=True)}
        else:
            items = {name: value}
        for key, v in items.items():
            if v is not None and not math.isfinite(v):
                raise SoftMPCError(f"metric {key} is not finite: {v}")
            out[key] = None if v is None else float(v)
    return out
