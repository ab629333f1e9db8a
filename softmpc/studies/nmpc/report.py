"""The NonlinearMPC study's outputs: a JSON-ready document, a Markdown section and figures.

:func:`nmpc_document` is the ``nmpc`` key of ``softmpc reproduce``'s ``metrics.json``;
:func:`nmpc_markdown` its section of ``metrics.md``; :func:`nmpc_figures` the figures: the
grasp's tip paths around the obstacle with the inputs (:data:`GRASP_FIGURE`) and the ramp
and lag runs' curvatures and inputs (:data:`TRACKING_FIGURE`).

Per run: the final tip error and the RMS tip error over the run (to the tip of the
reference's curvatures, or the grasp's target) [mm], the RMS curvature error [rad], the
peak |τ| per segment [N·m] (the chambers' torque on the lag plant, with the peak pressure
command [kPa]), the controller's step time (median and p99) [µs]. The grasp adds the time
the tip comes within :data:`~softmpc.studies.nmpc.runs.GRASP_TOLERANCE` of the target for
good, and the arm's least clearance of the obstacle over the run, measured on
:data:`~softmpc.studies.nmpc.runs.CLEARANCE_SAMPLES` points per segment (negative: the arm
went into it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc.analysis.markdown import number, table
from softmpc.controllers import CONTROLLERS
from softmpc.model.kinematics import arc_points
from softmpc.sim.result import SimulationResult
from softmpc.studies.nmpc.runs import (
    CLEARANCE_SAMPLES,
    GRASP_DEADLINE,
    GRASP_DISTANCE,
    GRASP_TOLERANCE,
    NmpcRuns,
)
from softmpc.studies.run import json_ready

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "GRASP_FIGURE",
    "TRACKING_FIGURE",
    "grasp_clearance",
    "nmpc_document",
    "nmpc_figures",
    "nmpc_markdown",
    "reach_time",
]

GRASP_FIGURE = "nmpc_grasp.png"
"""The grasp: tip paths, the obstacle, the target, the arm at the end; the inputs."""

TRACKING_FIGURE = "nmpc_tracking.png"
"""The ramp and the lag runs: curvatures against the reference, and the inputs."""

# ---- metrics ---------------------------------------------------------------------------------


def reach_time(result: SimulationResult, target: np.ndarray, tolerance: float) -> float | None:
    """The first time from which the tip stays within ``tolerance`` of ``target`` [s].

    None when the tip is not within it at the end of the run.
    """
    off = np.linalg.norm(result.tip - target, axis=1) > tolerance
    if off[-1]:
        return None
    outside = np.flatnonzero(off)
    return float(result.t[0] if outside.size == 0 else result.t[outside[-1] + 1])


def grasp_clearance(result: SimulationResult, study: NmpcRuns) -> np.ndarray:
    """The arm's least distance to the obstacle's edge at every sample [m] (< 0: inside)."""
    obstacle = study.grasp["obstacle"]
    clearance = np.empty(result.t.shape[0])
    for k, q in enumerate(result.q):
        points = arc_points(q, study.arm, CLEARANCE_SAMPLES)
        clearance[k] = np.min(np.linalg.norm(points - obstacle.centre, axis=1))
    return clearance - obstacle.radius


def _summary(result: SimulationResult, target: np.ndarray | None = None) -> dict[str, Any]:
    goal = result.tip_ref if target is None else np.broadcast_to(target, result.tip.shape)
    tip_error = np.linalg.norm(result.tip - goal, axis=1)
    error = result.q - result.q_ref
    times = result.controller_time * 1e6
    summary: dict[str, Any] = {
        "tip_error_final_mm": 1e3 * float(tip_error[-1]),
        "tip_error_rms_mm": 1e3 * float(np.sqrt(np.mean(tip_error**2))),
        "tip_error_max_after_1s_mm": None,
        "curvature_error_rms_rad": float(np.sqrt(np.mean(error**2))),
        "tau_max_abs": np.max(np.abs(result.tau), axis=0).tolist(),
        "step_median_us": float(np.median(times[1:] if times.size > 1 else times)),
        "step_p99_us": float(np.percentile(times, 99.0)),
    }
    late = result.t >= 1.0
    if late.any():
        summary["tip_error_max_after_1s_mm"] = 1e3 * float(np.max(tip_error[late]))
    if result.u is not None:
        summary["command_max"] = np.max(result.u, axis=0).tolist()
    return summary


def nmpc_document(study: NmpcRuns) -> dict[str, Any]:
    """The study as a JSON-ready dict.

    Returns:
        ``{"settings", "grasp": {target, obstacle, box, deadline, ...}, "scenarios":
        {scenario: {controller: summary}}, "wall_time_s"}``.
    """
    grasp = study.grasp
    target = grasp["target"]
    scenarios: dict[str, dict[str, Any]] = {}
    for scenario, runs in study.runs.items():
        scenarios[scenario] = {}
        for name, result in runs.items():
            if scenario != "grasp":
                scenarios[scenario][name] = _summary(result)
                continue
            summary = _summary(result, target)
            clearance = grasp_clearance(result, study)
            reached = reach_time(result, target, GRASP_TOLERANCE)
            summary.update(
                reach_time_s=reached,
                reached_by_deadline=reached is not None and reached <= GRASP_DEADLINE,
                clearance_min_mm=1e3 * float(clearance.min()),
                hits_obstacle=bool(clearance.min() < 0.0),
                time_in_obstacle_s=float(np.sum(clearance < 0.0) * result.control_dt),
            )
            scenarios[scenario][name] = summary
    obstacle = grasp["obstacle"]
    doc = {
        "settings": {
            **study.settings,
            "controllers": {
                name: CONTROLLERS[name].label for runs in study.runs.values() for name in runs
            },
        },
        "grasp": {
            "distance_m": GRASP_DISTANCE,
            "deadline_s": GRASP_DEADLINE,
            "tolerance_m": GRASP_TOLERANCE,
            "target_m": target,
            "obstacle": {"centre_m": obstacle.centre, "radius_m": obstacle.radius},
            "tau_min_Nm": grasp["tau_min"],
            "tau_max_Nm": grasp["tau_max"],
            "mpc_reference": repr(grasp["reference"]),
            "controllers": grasp.get("counters", {}),
        },
        "scenarios": scenarios,
        "wall_time_s": study.wall_time,
    }
    ready: dict[str, Any] = json_ready(doc)
    return ready


# ---- Markdown --------------------------------------------------------------------------------


def _sig(value: Any) -> str:
    """3 significant digits (:func:`~softmpc.analysis.markdown.number`)."""
    return number(value, "significant")


def nmpc_markdown(doc: Mapping[str, Any]) -> str:
    """The study's section of ``metrics.md`` (the output of :func:`nmpc_document`)."""
    s = doc["scenarios"]
    g = doc["grasp"]
    labels = doc["settings"]["controllers"]
    titles = {"ramp": "the paper's ramp", "lag": "the ramp, chambers lagging"}
    tracking = [
        [
            titles[scenario],
            labels.get(name, name),
            _sig(m["tip_error_final_mm"]),
            _sig(m["tip_error_rms_mm"]),
            _sig(m["curvature_error_rms_rad"]),
            _sig(m["tau_max_abs"]),
            f"{_sig(m['step_median_us'])} / {_sig(m['step_p99_us'])}",
        ]
        for scenario in ("ramp", "lag")
        for name, m in s.get(scenario, {}).items()
    ]
    grasp = [
        [
            labels.get(name, name),
            _sig(m["reach_time_s"]),
            "yes" if m["reached_by_deadline"] else "no",
            _sig(m["tip_error_final_mm"]),
            _sig(m["clearance_min_mm"]),
            _sig(m["time_in_obstacle_s"]),
            _sig(m["tau_max_abs"]),
            f"{_sig(m['step_median_us'])} / {_sig(m['step_p99_us'])}",
        ]
        for name, m in s.get("grasp", {}).items()
    ]
    target = number([1e3 * v for v in g["target_m"]], "significant", 4)
    centre = number([1e3 * v for v in g["obstacle"]["centre_m"]], "significant", 4)
    lines = [
        "## NonlinearMPC against the paper's MPC",
        "",
        f"DP5 plant, {1e3 * doc['settings']['control_dt']:g} ms control period; tip errors "
        "to the tip of the reference's curvatures (the grasp: to its target).",
        "",
        *table(
            [
                "scenario",
                "controller",
                "final tip error [mm]",
                "RMS tip error [mm]",
                "RMS curvature error [rad]",
                "peak abs τ1, τ2 [N·m]",
                "step median / p99 [µs]",
            ],
            tracking,
            "llrrrrr",
        ),
        "",
        f"Lag: the finger's chambers with T_up = T_down = {1e3 * doc['settings']['lag_s']:g} "
        "ms; τ is the chambers' torque.",
        "",
        f"Grasp: the tip to ({target}) mm, {1e3 * g['distance_m']:g} mm from the straight "
        f"arm's tip, by {g['deadline_s']:g} s (within {1e3 * g['tolerance_m']:g} mm) and "
        f"held; τ in [{_sig(g['tau_min_Nm'])}] to [{_sig(g['tau_max_Nm'])}] N·m (the "
        f"chambers' box); obstacle: circle at ({centre}) mm, radius "
        f"{1e3 * g['obstacle']['radius_m']:g} mm.",
        "",
        *table(
            [
                "controller",
                "reached at [s]",
                "by the deadline",
                "final tip error [mm]",
                "least clearance [mm]",
                "time inside the obstacle [s]",
                "peak τ1, τ2 [N·m]",
                "step median / p99 [µs]",
            ],
            grasp,
            "lrlrrrrr",
        ),
        "",
    ]
    return "\n".join(lines)


# ---- figures ---------------------------------------------------------------------------------


def _grasp_figure(study: NmpcRuns) -> Figure:
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle as CirclePatch

    from softmpc.analysis.plots import controller_style

    fig = Figure(figsize=(11, 4.5), layout="constrained")
    paths, inputs = fig.subplots(1, 2, width_ratios=(1.2, 1))
    obstacle, target = study.grasp["obstacle"], study.grasp["target"]
    paths.add_patch(
        CirclePatch(tuple(1e3 * obstacle.centre), 1e3 * obstacle.radius, color="0.6", alpha=0.6)
    )
    tips = []
    for name, result in study.runs["grasp"].items():
        style = controller_style(name)
        colour, label = style.get("color"), style["label"]
        paths.plot(1e3 * result.tip[:, 0], 1e3 * result.tip[:, 1], color=colour, label=label)
        arm = 1e3 * arc_points(result.q[-1], study.arm, CLEARANCE_SAMPLES)
        paths.plot(arm[:, 0], arm[:, 1], color=colour, lw=0.8, ls="--")
        tips.append(1e3 * result.tip)
        inputs.plot(result.t, result.tau[:, 0], color=colour, label=f"{label} τ1")
        inputs.plot(result.t, result.tau[:, 1], color=colour, ls="--", label=f"{label} τ2")
    paths.plot(*(1e3 * target), marker="x", color="k", ms=9, ls="", label="target")
    corner_low = np.min(np.vstack(tips), axis=0) - 5.0
    corner_high = np.max(np.vstack(tips), axis=0) + 5.0
    paths.set(xlim=(corner_low[0], corner_high[0]), ylim=(corner_low[1], corner_high[1]))
    paths.set(xlabel="x [mm]", ylabel="y [mm]", title="grasp: tip paths (arms at the end dashed)")
    paths.set_aspect("equal", adjustable="box")
    paths.legend(loc="lower left")
    inputs.axhline(study.grasp["tau_max"][0], color="0.5", lw=0.8, ls=":")
    inputs.axhline(study.grasp["tau_min"][0], color="0.5", lw=0.8, ls=":")
    inputs.axvline(GRASP_DEADLINE, color="0.5", lw=0.8, ls="--")
    inputs.set(xlabel="t [s]", ylabel="τ [N·m]", title="inputs (the chambers' box dotted)")
    inputs.legend(fontsize="small")
    return fig


def _tracking_figure(study: NmpcRuns) -> Figure:
    from matplotlib.figure import Figure

    from softmpc.analysis.plots import controller_style

    fig = Figure(figsize=(11, 6), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for column, scenario in enumerate(("ramp", "lag")):
        runs = study.runs.get(scenario, {})
        top, bottom = axes[0, column], axes[1, column]
        for name, result in runs.items():
            style = controller_style(name)
            colour, label = style.get("color"), style["label"]
            top.plot(result.t, result.q, color=colour, label=[label, None])
            bottom.plot(result.t, result.tau, color=colour, label=[label, None])
        if runs:
            first = next(iter(runs.values()))
            top.plot(first.t, first.q_ref, color="k", ls=":", lw=1, label=["reference", None])
        top.set(ylabel="q [rad]", title=f"{scenario}: curvatures")
        bottom.set(xlabel="t [s]", ylabel="τ [N·m]", title=f"{scenario}: inputs (torque)")
        top.legend(fontsize="small")
    return fig


def nmpc_figures(study: NmpcRuns) -> dict[str, Figure]:
    """File name -> figure: :data:`GRASP_FIGURE` and :data:`TRACKING_FIGURE`."""
    return {GRASP_FIGURE: _grasp_figure(study), TRACKING_FIGURE: _tracking_figure(study)}
