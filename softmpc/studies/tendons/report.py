"""The tendon study's outputs: a JSON-ready document, a Markdown table and figures.

:func:`tendon_document` is the ``tendons`` key of ``softmpc reproduce``'s ``metrics.json``;
:func:`tendon_markdown` its section of ``metrics.md``; :func:`tendon_figures` the figures:
each controller's curvatures and tensions on the ramp at the middle μ
(:data:`RAMP_FIGURE`) and the open-loop hysteresis loops (:data:`HYSTERESIS_FIGURE`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.analysis.markdown import number, table
from softmpc.controllers import CONTROLLERS
from softmpc.studies.actuation.metrics import FINAL_WINDOW, STABLE_RMS, chamber_pressures
from softmpc.studies.run import json_ready
from softmpc.studies.tendons.runs import (
    FINGER_OFFSET,
    FINGER_TENSION_MAX,
    HYSTERESIS_RAMP,
    HYSTERESIS_TENSION,
    TendonRuns,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "HYSTERESIS_FIGURE",
    "HYSTERESIS_PROBE",
    "RAMP_FIGURE",
    "tendon_document",
    "tendon_figures",
    "tendon_markdown",
]

RAMP_FIGURE = "tendons_ramp.png"
"""Curvatures and tensions on the ramp, one column per controller, at the middle μ."""

HYSTERESIS_FIGURE = "tendons_hysteresis.png"
"""The tip segment's curvature against the tip tendon's tension, one loop per μ."""

HYSTERESIS_PROBE = 3.0
"""The tension [N] at which the document gives each loop's gap (down less up)."""


def tendon_document(study: TendonRuns) -> dict[str, Any]:
    """The ``tendons`` key of ``metrics.json``: settings, refusals, summaries per μ, loops."""
    loops = None
    if study.hysteresis is not None:
        loops = {
            "peak_tension_N": HYSTERESIS_TENSION,
            "ramp_s": HYSTERESIS_RAMP,
            "probe_tension_N": HYSTERESIS_PROBE,
            "gap_rad": {f"{h.friction:g}": h.gap(HYSTERESIS_PROBE) for h in study.hysteresis},
        }
    return json_ready(
        {
            "settings": study.settings
            | {
                "scenario": study.scenario,
                "frictions": study.frictions,
                "tension_lag_s": study.tau,
                "offset_m": FINGER_OFFSET,
                "tension_max_N": FINGER_TENSION_MAX,
            },
            "controllers": study.controllers,
            "refused": study.refused,
            "stability": {
                "final_window_s": FINAL_WINDOW,
                "max_final_rms_rad": STABLE_RMS,
            },
            "runs": study.summaries(),
            "hysteresis": loops,
        }
    )


_COLUMNS = (
    ("controller", "l"),
    ("μ", "r"),
    ("RMS curvature error [rad]", "r"),
    ("final tip error [mm]", "r"),
    ("max tension T1-T4 [N]", "l"),
    ("commands clipped", "r"),
    ("stable", "l"),
    ("wall time [s]", "r"),
)


def tendon_markdown(doc: Mapping[str, Any]) -> str:
    """The study as a Markdown section (appended to ``metrics.md``).

    Args:
        doc: the output of :func:`tendon_document`.
    """
    settings = doc["settings"]
    rows = []
    for name, runs in doc["runs"].items():
        for mu, s in zip(settings["frictions"], runs, strict=True):
            wall = number(s["wall_time_s"], "fixed", 1)
            if s["status"] != "ok":
                rows.append(
                    [CONTROLLERS[name].label, f"{mu:g}", s["status"], "", "", "", "no", wall]
                )
                continue
            rows.append(
                [
                    CONTROLLERS[name].label,
                    f"{mu:g}",
                    number(s["curvature_error_rms_rad"], "fixed"),
                    number(s["tip_error_final_norm_mm"], "fixed", 2),
                    number(s["tension_max_N"], "fixed", 1),
                    str(s["clipped_commands"]),
                    "yes" if s["stable"] else "no",
                    wall,
                ]
            )
    lines = [
        "## Tendons: the ramp through four cables with capstan friction",
        "",
        f"The {settings['scenario']} through the tendon finger's two antagonistic pairs "
        f"({settings['offset_m'] * 1e3:g} mm, 0-{settings['tension_max_N']:g} N, tension lag "
        f"{settings['tension_lag_s'] * 1e3:g} ms). See docs/actuation.md.",
        "",
        *table([t for t, _ in _COLUMNS], rows, "".join(a for _, a in _COLUMNS)),
    ]
    if doc["refused"]:
        lines += ["", "Not run (they refuse tendons):", ""]
        lines += [f"- {CONTROLLERS[n].label}: {why}" for n, why in doc["refused"].items()]
    loops = doc["hysteresis"]
    if loops is not None:
        gaps = "; ".join(
            f"μ = {mu}: {number(g, 'fixed', 4)} rad" for mu, g in loops["gap_rad"].items()
        )
        lines += [
            "",
            f"Hysteresis (the tip tendon pulled to {loops['peak_tension_N']:g} N over "
            f"{loops['ramp_s']:g} s and back, open loop): the curvatures on the way down less "
            f"those on the way up at {loops['probe_tension_N']:g} N, {gaps}.",
        ]
    return "\n".join(lines) + "\n"


def _figure(rows: int, cols: int, width: float, height: float) -> tuple[Figure, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # matplotlib only when drawing
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False)


def ramp_figure(study: TendonRuns) -> Figure:
    """Top: curvatures and their reference; bottom: the four tensions [N]; one column per
    controller, at the middle μ of the study."""
    index = len(study.frictions) // 2
    cols = len(study.controllers)
    fig, axes = _figure(2, cols, 3.0 * cols, 5.0)
    for col, name in enumerate(study.controllers):
        run = study.runs[name][index]
        top, bottom = axes[0][col], axes[1][col]
        if run.result is None:
            top.text(0.5, 0.5, "diverged", ha="center", transform=top.transAxes)
        else:
            t = run.result.t
            for i in range(run.result.q.shape[1]):
                line = top.plot(t, run.result.q[:, i], linewidth=1.0, label=f"q{i + 1}")[0]
                top.plot(t, run.result.q_ref[:, i], ":", color=line.get_color(), linewidth=0.8)
            tensions = chamber_pressures(run)
            for j in range(tensions.shape[1]):
                bottom.plot(t, tensions[:, j], linewidth=0.8, label=f"T{j + 1}")
        bottom.axhline(FINGER_TENSION_MAX, color="black", linestyle=":", linewidth=0.8)
        top.set_title(f"{CONTROLLERS[name].label}, μ = {study.frictions[index]:g}", fontsize=9)
        top.set_ylabel("q [rad]")
        bottom.set_ylabel("tension [N]")
        bottom.set_xlabel("t [s]")
    axes[0][0].legend(fontsize=7)
    axes[1][0].legend(fontsize=7, ncol=2)
    return fig


def hysteresis_figure(study: TendonRuns) -> Figure:
    """The tip segment's curvature [rad] against the tip tendon's tension [N], up (solid)
    and down (dashed), one colour per μ."""
    fig, axes = _figure(1, 1, 5.0, 4.0)
    ax = axes[0][0]
    for loop in study.hysteresis or []:
        up = loop.rising
        line = ax.plot(
            loop.tension[up], loop.q[up, -1], linewidth=1.2, label=f"μ = {loop.friction:g}"
        )
        ax.plot(loop.tension[~up], loop.q[~up, -1], "--", linewidth=1.2, color=line[0].get_color())
    ax.set_xlabel("tip tendon's tension T3 [N]")
    ax.set_ylabel("tip segment's q2 [rad]")
    ax.set_title("Hysteresis: pulled in (solid), paid out (dashed)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def tendon_figures(study: TendonRuns) -> dict[str, Figure]:
    """File name -> figure (:data:`RAMP_FIGURE`; :data:`HYSTERESIS_FIGURE` with loops)."""
    figures = {RAMP_FIGURE: ramp_figure(study)}
    if study.hysteresis is not None:
        figures[HYSTERESIS_FIGURE] = hysteresis_figure(study)
    return figures
