"""The metrics of one run of the actuation study (:mod:`softmpc.studies.actuation.runs`).

:func:`run_summary` summarises an :class:`ActuatedRun`: RMS curvature error, final tip
error, the chamber pressures' range (tendons: their tensions'), the fraction of control
periods with a command at a limit of :func:`command_limits` and the number of commands
outside it (clipped by the actuator), whether the run is stable (:func:`is_stable`: no
divergence, no bang-bang limit cycle, a small final error) and its wall time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from softmpc.errors import InvalidParameterError
from softmpc.model.actuators import Actuator, PressureLag, Tendons, ValveChamber
from softmpc.sim.result import SimulationResult

__all__ = [
    "FINAL_WINDOW",
    "STABLE_RMS",
    "ActuatedRun",
    "chamber_pressures",
    "clipped_commands",
    "command_limits",
    "is_stable",
    "limit_switches",
    "run_summary",
]

FINAL_WINDOW = 0.5
"""The final stretch of a run [s] over which :func:`is_stable` judges it."""

STABLE_RMS = 0.1
"""The largest RMS curvature error over :data:`FINAL_WINDOW` of a stable run [rad]
(docs/actuation.md: about a quarter of the ramp's targets, 0.35 and 0.45 rad)."""


@dataclass
class ActuatedRun:
    """One run of the study.

    Attributes:
        actuator: the plant's actuator, sized.
        result: the run (None if it failed).
        failure: the error's type and message if it failed (None otherwise).
        wall_time: wall time of the run [s] (None: the same run made earlier in the
            reproduction).
    """

    actuator: Actuator
    result: SimulationResult | None
    failure: str | None
    wall_time: float | None


def command_limits(actuator: Actuator) -> tuple[np.ndarray, np.ndarray]:
    """The command's range per entry: p_min to p_max [Pa] for chambers, −1 to 1 for valves,
    0 to tension_max [N] for tendons (the actuator's ``command_box``)."""
    if not isinstance(actuator, PressureLag | ValveChamber | Tendons):
        raise InvalidParameterError(
            "the study's actuators are PressureLag, ValveChamber or Tendons, got "
            f"{type(actuator).__name__}"
        )
    low, high = actuator.command_box()
    return low.copy(), high.copy()


def chamber_pressures(run: ActuatedRun) -> np.ndarray:
    """The chambers' gauge pressures at every sample [Pa], shape (N+1, chambers); for
    tendons their tensions at the motors [N], shape (N+1, m).

    The state z, or the clipped command for chambers (tendons) without a lag (the pressure,
    the tension then).
    """
    result = run.result
    if result is None:
        raise InvalidParameterError(f"the run failed and has no pressures: {run.failure}")
    actuator = run.actuator
    if isinstance(actuator, Tendons):
        if actuator.has_lag and result.z is not None:
            return result.z[:, : actuator.n_tendons]
        if result.u is None:
            raise InvalidParameterError("a run of Tendons without commands")
        return actuator.command(result.u)
    if result.z is not None and result.z.shape[1]:
        return result.z
    if not isinstance(actuator, PressureLag) or result.u is None:
        raise InvalidParameterError(f"a run of {type(actuator).__name__} without pressures")
    return np.asarray(actuator.command(result.u))


def _commands(run: ActuatedRun) -> np.ndarray:
    if run.result is None or run.result.u is None:
        raise InvalidParameterError(f"the run has no commands: {run.failure}")
    return run.result.u


def _at_limits(run: ActuatedRun, window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample and command entry: at the lower limit, at the upper limit."""
    low, high = command_limits(run.actuator)
    u = np.clip(_commands(run)[window], low, high)
    margin = 1e-9 * (high - low)
    return u <= low + margin, u >= high - margin


def clipped_commands(run: ActuatedRun) -> int:
    """How many command entries of the control periods lie outside :func:`command_limits`
    (the actuator clips them: a negative tension, a pressure above p_max)."""
    low, high = command_limits(run.actuator)
    u = _commands(run)[:-1]  # the last sample repeats the last period's command
    return int(np.count_nonzero((u < low) | (u > high)))


def limit_switches(run: ActuatedRun, window: np.ndarray) -> list[int]:
    """How often each command entry goes from one limit to the other within ``window``.

    Args:
        run: a run that did not fail.
        window: a boolean mask of the samples.

    Returns:
        One count per command entry (a bang-bang limit cycle switches twice per cycle).
    """
    lower, upper = _at_limits(run, window)
    counts = []
    for i in range(lower.shape[1]):
        sides = np.where(lower[:, i], -1, np.where(upper[:, i], 1, 0))
        sides = sides[sides != 0]
        counts.append(int(np.count_nonzero(sides[1:] != sides[:-1])))
    return counts


def is_stable(summary: dict[str, Any]) -> bool:
    """Whether a run is stable, from :func:`run_summary`'s fields.

    Stable: it did not fail (diverge, or its solver fail), it is not in a bang-bang limit
    cycle (no command entry goes from one limit to the other twice, a full cycle, within
    the final :data:`FINAL_WINDOW`), and its RMS curvature error over that window is at
    most :data:`STABLE_RMS`.
    """
    if summary["status"] != "ok":
        return False
    return not summary["limit_cycle"] and summary["curvature_error_rms_final_rad"] <= STABLE_RMS


def run_summary(run: ActuatedRun, *, pressure_range: tuple[float, float]) -> dict[str, Any]:
    """The metrics of one run, JSON-ready.

    Args:
        run: the run.
        pressure_range: the pressures the chambers should stay within [Pa] (gauge).

    Returns:
        ``status`` ("ok", or the failure's exception name), ``failure`` (its message or
        None), ``stable`` (:func:`is_stable`), ``wall_time_s``, and for a run that did not
        fail: ``curvature_error_rms_rad`` (the whole run), ``curvature_error_rms_final_rad``
        (the final :data:`FINAL_WINDOW`), ``tip_error_final_mm`` (x, y) and its norm
        ``tip_error_final_norm_mm``, ``pressure_max_Pa`` and ``pressure_min_Pa`` per
        chamber, ``pressures_within_limits``, ``at_limit_fraction`` (control periods with
        any command entry at a limit of :func:`command_limits`), ``clipped_commands``
        (:func:`clipped_commands`), ``limit_switches_final`` (:func:`limit_switches` over
        the final window) and ``limit_cycle``. For tendons the tensions' keys replace the
        pressures': ``tension_max_N``, ``tension_min_N``, ``tensions_within_limits``
        (``pressure_range`` then the tensions' [N]).
    """
    summary: dict[str, Any] = {
        "status": "ok" if run.failure is None else run.failure.split(":", 1)[0],
        "failure": run.failure,
        "wall_time_s": run.wall_time,
    }
    result = run.result
    if result is None:
        summary["stable"] = False
        return summary
    error = result.q - result.q_ref
    final = result.t >= result.t[-1] - FINAL_WINDOW
    periods = np.ones(result.t.shape[0], dtype=bool)
    periods[-1] = False  # the last sample repeats the last command
    pressures = chamber_pressures(run)
    lower, upper = _at_limits(run, periods)
    switches = limit_switches(run, final & periods)
    tip = np.abs(result.tip[-1] - result.tip_ref[-1]) * 1e3
    low, high = pressure_range
    level, unit = ("tension", "N") if isinstance(run.actuator, Tendons) else ("pressure", "Pa")
    summary.update(
        {
            "curvature_error_rms_rad": float(np.sqrt(np.mean(error**2))),
            "curvature_error_rms_final_rad": float(np.sqrt(np.mean(error[final] ** 2))),
            "tip_error_final_mm": [float(v) for v in tip],
            "tip_error_final_norm_mm": float(np.hypot(*tip)),
            f"{level}_max_{unit}": [float(v) for v in pressures.max(axis=0)],
            f"{level}_min_{unit}": [float(v) for v in pressures.min(axis=0)],
            f"{level}s_within_limits": bool(np.all(pressures >= low) and np.all(pressures <= high)),
            "at_limit_fraction": float(np.mean(np.any(lower | upper, axis=1))),
            "clipped_commands": clipped_commands(run),
            "limit_switches_final": switches,
            "limit_cycle": bool(max(switches) >= 2),
        }
    )
    summary["stable"] = is_stable(summary)
    return summary
