"""The extended comparison's outputs: its part of ``metrics.json``, its Markdown, its figure.

:func:`comparison_document` gives the metrics as a JSON-ready dict (the ``extended`` key of
``softmpc reproduce``'s ``metrics.json``), :func:`comparison_markdown` the section of
``metrics.md`` and :func:`comparison_figure` the figure (:data:`COMPARISON_FIGURE`). Each
controller is shown by its class name (three MPCs compete) in its registry colour.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc.analysis.markdown import number, table
from softmpc.analysis.metrics import compute_metrics
from softmpc.controllers import CONTROLLERS
from softmpc.errors import InvalidParameterError
from softmpc.sim.result import SimulationResult
from softmpc.studies.extended.runs import (
    COMPARISON_CONTROLLERS,
    CONTACT,
    TAU_LIMIT,
    Comparison,
    contact_force,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "COMPARISON_FIGURE",
    "comparison_document",
    "comparison_figure",
    "comparison_markdown",
]

COMPARISON_FIGURE = "extended_comparison.png"
"""The file name of :func:`comparison_figure` in ``softmpc reproduce``'s output folder."""


def _run_summary(result: SimulationResult, limit: float | None) -> dict[str, Any]:
    metrics = compute_metrics(result)
    tip = metrics["tip_error_final_mm"]
    summary = {
        "tip_error_final_mm": tip,
        "tip_error_final_norm_mm": float(math.hypot(*tip)),
        "curvature_error_final_rad": metrics["curvature_error_final_rad"],
        "curvature_error_rms_rad": metrics["curvature_error_rms_rad"],
        "tau_max_abs": metrics["tau_max_abs"],
        "overshoot_rad": metrics["overshoot_rad"],
        "settling_time_s": metrics["settling_time_s"],
        "controller_time_median_us": metrics["controller_time_median_us"],
    }
    if limit is not None:
        summary["limit_exceeded"] = bool(np.any(np.abs(result.tau) > limit))
        summary["saturated_fraction"] = float(np.mean(np.any(np.abs(result.tau) >= limit, axis=1)))
    return summary


def comparison_document(comp: Comparison) -> dict[str, Any]:
    """The comparison as a JSON-ready dict (``metrics.json``'s ``extended`` key).

    Returns:
        ``{"settings": ..., "cases": {case: {controller: summary}}, "wall_time_s": ...}``;
        the settings of each controller are its label, how it meets limits and its
        registry defaults (:attr:`softmpc.controllers.ControllerEntry.defaults`);
        a summary holds the final tip error per axis and its norm [mm], the final and RMS
        curvature errors [rad], the peak |τ| [N·m], overshoot [rad], settling time [s],
        the median controller time [µs] and, in a limited case, whether any τ exceeded the
        limit and the fraction of steps at it.
    """
    cases = comp.cases
    first_runs = next(iter(comp.runs.values()))
    first = next(iter(first_runs.values()))
    return {
        "settings": {
            "t_final": comp.t_final,
            "control_dt": comp.control_dt,
            "physics_dt": first.physics_dt,
            "reference": "ramp, eq. (50)",
            "cases": {
                name: {
                    "description": case.description,
                    "mismatch": case.mismatch,
                    "limit_Nm": case.limit,
                    "f_ext": _force(case.f_ext),
                }
                for name, case in cases.items()
            },
            "controllers": {name: _controller_settings(name) for name in first_runs},
        },
        "cases": {
            name: {ctrl: _run_summary(res, cases[name].limit) for ctrl, res in runs.items()}
            for name, runs in comp.runs.items()
        },
        "wall_time_s": {name: dict(times) for name, times in comp.wall_time.items()},
    }


def _force(f_ext: Any) -> str | None:
    """A case's tip force for ``metrics.json``: the contact's parameters, or its repr."""
    if f_ext is None:
        return None
    return repr(CONTACT) if f_ext is contact_force else repr(f_ext)


def _controller_settings(name: str) -> dict[str, Any]:
    limits = COMPARISON_CONTROLLERS.get(name)
    entry = CONTROLLERS[name]
    how = {} if limits is None else {"limits": limits}
    return {"label": entry.class_name, **how, **entry.defaults}


def comparison_markdown(doc: Mapping[str, Any]) -> str:
    """The comparison as a Markdown section (appended to ``metrics.md``).

    Args:
        doc: the output of :func:`comparison_document`.
    """
    settings = doc["settings"]
    labels = {name: c["label"] for name, c in settings["controllers"].items()}
    lines = [
        "## Beyond the paper: input limits, model mismatch, tip force",
        "",
        f"The ramp (eq. 50), {settings['t_final']:g} s from straight and at rest; control "
        f"period {settings['control_dt'] * 1e3:g} ms. Final tip error = |tip_desired − tip| "
        "at the final time (Euclidean norm, and per axis).",
        "",
    ]
    header = [
        "controller",
        "final tip error [mm]",
        "x, y [mm]",
        "final curvature error q1, q2 [rad]",
        "RMS curvature error [rad]",
        "max abs τ1, τ2 [N·m]",
    ]
    for name, case in settings["cases"].items():
        limited = case["limit_Nm"] is not None
        rows = []
        for ctrl, s in doc["cases"][name].items():
            cells = [
                labels.get(ctrl, ctrl),
                number(s["tip_error_final_norm_mm"]),
                number(s["tip_error_final_mm"]),
                number(s["curvature_error_final_rad"]),
                number(s["curvature_error_rms_rad"]),
                number(s["tau_max_abs"]),
            ]
            if limited:
                cells.append(f"{number(100 * s['saturated_fraction'], 'fixed', 1)} %")
            rows.append(cells)
        columns = [*header, "steps at limit"] if limited else header
        lines += [f"### {name}: {case['description']}", "", *table(columns, rows), ""]
    lines += [
        "AnalyticMPC's output is clipped in the limited case (its law ignores the limits); "
        f"ConstrainedMPC keeps its ±{TAU_LIMIT:g} N·m limits in every case. "
        'See docs/control.md, "Beyond the paper".',
        "",
    ]
    return "\n".join(lines)


# ---- the figure -------------------------------------------------------------------------


def comparison_figure(
    comp: Comparison,
    *,
    cases: list[str] | None = None,
    t_max: float | None = None,
) -> Figure:
    """Tip error and first-segment input over time, one column per case.

    Row 1: |tip − tip_desired| [mm] (log scale); row 2: τ₁ [N·m] (the segment that
    carries the other's weight), with the limit drawn in the limited case.

    Args:
        comp: the runs.
        cases: the cases to draw, in order (default: all of ``comp.runs``).
        t_max: draw up to this time [s] (default: the whole run).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # matplotlib only when drawing
    from matplotlib.figure import Figure

    from softmpc.analysis.plots import controller_style

    names = list(comp.runs) if cases is None else cases
    unknown = [name for name in names if name not in comp.runs]
    if unknown or not names:
        raise InvalidParameterError(
            f"cases must be a non-empty list of {sorted(comp.runs)}, got {names!r}"
        )
    fig = Figure(figsize=(max(4.2 * len(names), 7.0), 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(names), squeeze=False)
    for col, name in enumerate(names):
        case = comp.cases.get(name)
        top, bottom = axes[0][col], axes[1][col]
        for ctrl, res in comp.runs[name].items():
            style = controller_style(ctrl, CONTROLLERS[ctrl].class_name)
            error_mm = np.linalg.norm(res.tip - res.tip_ref, axis=1) * 1e3
            top.semilogy(res.t, np.maximum(error_mm, 1e-9), linewidth=1.0, **style)
            bottom.plot(res.t, res.tau[:, 0], linewidth=1.0, **style)
        top.set_title(case.description if case else name, fontsize=9)
        top.set_ylabel("tip error [mm]")
        top.set_ylim(1e-6, None)
        top.grid(True, which="major", alpha=0.3)
        if t_max is not None:
            top.set_xlim(0.0, t_max)
            bottom.set_xlim(0.0, t_max)
        bottom.set_xlabel("t [s]")
        bottom.set_ylabel("τ₁ [N·m]")
        bottom.grid(True, alpha=0.3)
        if case is not None and case.limit is not None:
            for sign in (-1.0, 1.0):
                bottom.axhline(sign * case.limit, color="black", linestyle=":", linewidth=0.8)
            bottom.set_ylim(-1.5 * case.limit, 1.5 * case.limit)
        else:
            bottom.set_ylim(-0.1, 0.2)
    axes[0][0].legend(fontsize=8, loc="upper right")
    fig.suptitle("Ramp (eq. 50): limits, 20 % mismatch, tip force", fontsize=11)
    return fig
