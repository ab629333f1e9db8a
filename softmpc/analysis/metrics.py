"""Scalar summaries of a run: tip and curvature errors, effort, overshoot, settling, timing.

:func:`compute_metrics` returns plain floats and lists (JSON-ready). Definitions, per
segment i, with e_i(t) = q_i(t) − q_ref,i(t):

- final errors: at the last sample; tip error per axis |tip − tip_ref| in [mm].
- RMS curvature error: sqrt(mean over samples (and segments) of e²) [rad].
- peak effort: max over samples of |τ_i| [N·m].
- overshoot: with the step Δ_i = q_ref,i(t_N) − q_i(t_0) from the initial state to the
  reference's final value, overshoot_i = max(0, max_t sign(Δ_i)(q_i(t) − q_ref,i(t_N)))
  [rad], also as a percentage of |Δ_i| (None when Δ_i = 0).
- settling time: the first sample time after which |q_i − q_ref,i(t_N)| stays within
  ``settle_band`` · |Δ_i| (default 2 %) until the end [s]; None if the last sample is
  outside the band or Δ_i = 0. It measures settling to the final reference value, so it
  is meaningful for references that end constant (the ramp), not for the sine.
- controller time: median and 99th percentile of the per-call wall time [µs].
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc._validation import positive
from softmpc.errors import SoftMPCTypeError
from softmpc.sim.result import SimulationResult

__all__ = ["compute_metrics"]


def _floats(values: np.ndarray) -> list[float]:
    return [float(v) for v in values]


def _settling_time(t: np.ndarray, distance: np.ndarray, band: float) -> float | None:
    outside = np.nonzero(distance > band)[0]
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    if last == t.shape[0] - 1:
        return None
    return float(t[last + 1])


def compute_metrics(result: SimulationResult, settle_band: float = 0.02) -> dict[str, Any]:
    """All summary metrics of a run, as a dict of plain floats and lists (JSON-ready).

    Args:
        result: the recorded run.
        settle_band: settling band as a fraction of each segment's step |Δ_i| (see the
            module docstring), > 0.

    Returns:
        Keys: ``tip_error_final_mm`` [|dx|, |dy|]; ``curvature_error_final_rad`` [n];
        ``curvature_error_rms_rad`` (scalar over samples and segments);
        ``curvature_error_rms_per_segment_rad`` [n]; ``tau_max_abs`` [n], [N·m];
        ``overshoot_rad`` [n]; ``overshoot_percent`` [n, None where Δ_i = 0];
        ``settling_time_s`` [n, None if not settled]; ``settle_band`` (the fraction
        used); ``controller_time_median_us``, ``controller_time_p99_us``; ``t_final_s``,
        ``control_dt_s``, ``physics_dt_s`` (None for Radau). A run among obstacles
        (``result.contacts``) adds ``contact_force_peak_n``, ``contact_force_mean_n`` and
        ``contact_force_final_n`` (of Σ_p |f_p| over the samples, [N]),
        ``contact_fraction`` (of samples touching anything), ``first_contact_s`` (None if
        never) and ``penetration_max_mm`` (the deepest active gap); with free objects,
        per object, ``object_displacement_max_mm`` and ``object_displacement_final_mm`` (its
        distance in the plane from its start) and ``object_speed_final_mm_s`` (over the
        last sample).
    """
    if not isinstance(result, SimulationResult):
        raise SoftMPCTypeError(f"result must be a SimulationResult, got {type(result).__name__}")
    band = positive(settle_band, "settle_band")
    error = result.q - result.q_ref
    tip_error_mm = np.abs(result.tip[-1] - result.tip_ref[-1]) * 1e3
    final_ref = result.q_ref[-1]
    step = final_ref - result.q[0]
    direction = np.sign(step)
    beyond = np.max(direction * (result.q - final_ref), axis=0)
    overshoot = np.where(direction != 0.0, np.maximum(beyond, 0.0), 0.0)
    percent: list[float | None] = []
    settling: list[float | None] = []
    for i in range(result.n):
        if step[i] == 0.0:
            percent.append(None)
            settling.append(None)
            continue
        percent.append(float(100.0 * overshoot[i] / abs(step[i])))
        distance = np.abs(result.q[:, i] - final_ref[i])
        settling.append(_settling_time(result.t, distance, band * abs(step[i])))
    times_us = result.controller_time * 1e6
    metrics: dict[str, Any] = {
        "tip_error_final_mm": _floats(tip_error_mm),
        "curvature_error_final_rad": _floats(np.abs(error[-1])),
        "curvature_error_rms_rad": float(np.sqrt(np.mean(error**2))),
        "curvature_error_rms_per_segment_rad": _floats(np.sqrt(np.mean(error**2, axis=0))),
        "tau_max_abs": _floats(np.max(np.abs(result.tau), axis=0)),
        "overshoot_rad": _floats(overshoot),
        "overshoot_percent": percent,
        "settling_time_s": settling,
        "settle_band": band,
        "controller_time_median_us": float(np.median(times_us)),
        "controller_time_p99_us": float(np.percentile(times_us, 99.0)),
        "t_final_s": float(result.t[-1]),
        "control_dt_s": float(result.control_dt),
        "physics_dt_s": None if result.physics_dt is None else float(result.physics_dt),
    }
    if result.contacts is not None:
        metrics.update(_contact_metrics(result))
    return metrics


def _contact_metrics(result: SimulationResult) -> dict[str, Any]:
    """The contact keys of :func:`compute_metrics` (a run among obstacles)."""
    contacts = result.contacts
    assert contacts is not None  # compute_metrics checked it
    total = contacts.total_force
    touching = contacts.active.any(axis=1)
    first = np.flatnonzero(touching)
    return {
        "contact_force_peak_n": float(total.max()),
        "contact_force_mean_n": float(total.mean()),
        "contact_force_final_n": float(total[-1]),
        "contact_fraction": float(touching.mean()),
        "first_contact_s": None if first.size == 0 else float(result.t[first[0]]),
        "penetration_max_mm": float(
            max(0.0, -contacts.gap[contacts.active].min(initial=0.0)) * 1e3
        ),
        **_object_metrics(contacts.objects, result.t),
    }


def _object_metrics(objects: np.ndarray | None, t: np.ndarray) -> dict[str, Any]:
    """The free objects' keys (one entry per object): how far each centre moved from its
    start (in the plane in a planar world, in space in a spatial one), at most and at the
    end [mm], and its speed over the last sample [mm/s]."""
    if objects is None:
        return {}
    d = 2 if objects.shape[2] == 3 else 3  # (x, y, θ) or (x, y, z, quaternion)
    moved = np.linalg.norm(objects[:, :, :d] - objects[0, :, :d], axis=2) * 1e3
    speed = np.zeros(objects.shape[1])
    if objects.shape[0] > 1 and t[-1] > t[-2]:
        step = np.linalg.norm(objects[-1, :, :d] - objects[-2, :, :d], axis=1)
        speed = step * 1e3 / (t[-1] - t[-2])
    return {
        "object_displacement_max_mm": moved.max(axis=0),
        "object_displacement_final_mm": moved[-1],
        "object_speed_final_mm_s": speed,
    }
