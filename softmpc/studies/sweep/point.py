"""One point of a study: build the plant and the controller, simulate, return the row.

:func:`run_point` is the Dask task. The plant is the study's arm with the point's
``plant.*`` scales (mismatched against the controller's nominal model when a scale is not
1); the controller is built on the nominal model through the registry
(:mod:`softmpc.studies.sweep.controllers`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc.errors import SoftMPCError
from softmpc.references import SCENARIOS
from softmpc.studies.sweep.controllers import build_controller

if TYPE_CHECKING:
    from softmpc.studies.sweep.study import Study, StudyPoint

__all__ = ["STATUS_FAILED", "STATUS_OK", "SWEEP_METRICS", "run_point"]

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
    """Simulate one point and return its row (this is the Dask task).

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
    from softmpc.analysis.metrics import compute_metrics
    from softmpc.model.dynamics import CurvatureDynamics
    from softmpc.sim.loop import simulate

    row: dict[str, Any] = {"index": point.index, "controller": point.controller}
    if point.sample is not None:
        row["sample"] = point.sample
    row.update(point.values)
    values = {**study.fixed, **dict(point.values)}
    metrics: dict[str, float | None] = {}
    error = ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scale = {key: float(values.get(f"plant.{key}_scale", 1.0)) for key in _PLANT_SCALES}
            nominal = CurvatureDynamics(study.arm)
            plant = (
                nominal
                if set(scale.values()) == {1.0}
                else CurvatureDynamics(study.arm.scaled(**scale))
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
            result = simulate(
                plant,
                controller,
                SCENARIOS[study.scenario].reference,
                t_final=study.t_final,
                control_dt=study.control_dt,
                integrator=None if integrator is None else str(integrator),
                physics_dt=None if physics_dt is None else float(physics_dt),
            )
            metrics = _flatten_metrics(compute_metrics(result))
        except Exception as exc:  # recorded in the row: a failing point must not stop a study
            error = f"{type(exc).__name__}: {exc}"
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
