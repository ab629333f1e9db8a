"""The hybrid study's outputs: its part of ``metrics.json``, its Markdown and its figures.

:func:`hybrid_document` is the ``hybrid`` key of ``softmpc reproduce --hybrid``'s
``metrics.json``; :func:`hybrid_markdown` its section of ``metrics.md``;
:func:`hybrid_figures` the figures (:data:`HYBRID_FIGURES`): the finger's curvature error
with the hand moving and holding, its RMS per controller, and the reach (docs/hybrid.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc.analysis.markdown import number, table
from softmpc.controllers import CONTROLLERS
from softmpc.errors import InvalidParameterError
from softmpc.studies.hybrid.runs import HybridRuns
from softmpc.studies.hybrid.scenarios import carry_metrics

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "HYBRID_FIGURES",
    "carry_error_figure",
    "carry_rms_figure",
    "hybrid_document",
    "hybrid_figures",
    "hybrid_markdown",
    "reach_figure",
]

HYBRID_FIGURES = ("hybrid_carry_error.png", "hybrid_carry_rms.png", "hybrid_reach.png")
"""The file names of :func:`carry_error_figure`, :func:`carry_rms_figure` and
:func:`reach_figure`."""


def hybrid_document(study: HybridRuns) -> dict[str, Any]:
    """The study as a JSON-ready dict: ``settings``, ``carry`` (controller -> mode ->
    :func:`~softmpc.studies.hybrid.scenarios.carry_metrics`), ``reach``
    (:func:`~softmpc.studies.hybrid.scenarios.reach_metrics`) and ``wall_time_s``."""
    return study.metrics()


def hybrid_markdown(doc: Mapping[str, Any]) -> str:
    """The study's section of ``metrics.md`` (the output of :func:`hybrid_document`)."""
    settings, reach = doc["settings"], doc["reach"]

    def mm(metres: float) -> str:
        return number(1e3 * metres, "significant")

    band, entered = mm(reach["band_m"]), reach["time_within_band_s"]
    within = (
        f"within {band} mm from t = {number(entered, 'significant')} s"
        if entered is not None
        else f"not within {band} mm at the end"
    )
    rows = [
        [
            CONTROLLERS[name].label,
            number(runs["holding"]["finger_curvature_rms_rad"], "significant"),
            number(runs["moving"]["finger_curvature_rms_rad"], "significant"),
            number(runs["moving"]["finger_curvature_max_rad"], "significant"),
            number(runs["moving"]["rigid_error_max_rad"], "significant"),
        ]
        for name, runs in doc["carry"].items()
    ]
    header = [
        "finger controller",
        "RMS holding [rad]",
        "RMS moving [rad]",
        "max moving [rad]",
        "arm's max error moving [rad]",
    ]
    lines = [
        "## A Panda carrying the finger",
        "",
        f"Carry: the hand moves by ({number(settings['hand_path_m'], 'significant')}) m "
        "(world frame) over 0.5-1.5 s while the finger tracks the paper's ramp (eq. 50), "
        f"{settings['t_final_s']:g} s per run; the finger's curvature error. See "
        "docs/hybrid.md.",
        "",
        *table(header, rows, "lrrrr"),
        "",
        f"Reach: the world tip to a point {mm(reach['tip_error_start_m'])} mm away, "
        f"{settings['reach_t_final_s']:g} s: {mm(reach['tip_error_final_m'])} mm from it at the "
        f"end, {within}; the finger's final bending angles "
        f"({number(reach['finger_final_rad'], 'significant')}) rad.",
        "",
    ]
    return "\n".join(lines)


def _figure(rows: int, height: float) -> tuple[Figure, list[Any]]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # matplotlib only when drawing
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]


def carry_error_figure(study: HybridRuns) -> Figure:
    """The finger's curvature error per segment over time, hand moving (solid) and holding."""
    from softmpc.analysis.plots import controller_style

    n = study.robot.arms[0].n_segments
    fig, axes = _figure(n, 2.2 * n + 0.8)
    for name, runs in study.carry.items():
        for mode, line in (("moving", "-"), ("holding", ":")):
            finger = runs[mode].soft()
            style = controller_style(name)
            style["label"] = f"{style['label']}, hand {mode}"
            for ax_index, ax in enumerate(axes):
                error = finger.q[:, ax_index] - finger.q_ref[:, ax_index]
                ax.plot(finger.t, np.degrees(error), line, **style)
    first = next(iter(study.carry.values()))["moving"]
    start, end = 0.5, 1.5
    for i, ax in enumerate(axes):
        ax.axvspan(start, end, color="0.9", zorder=0)
        ax.set_ylabel(f"segment {i + 1} error [deg]")
        ax.grid(True, alpha=0.3)
        ax.set_xlim(first.t[0], first.t[-1])
    axes[-1].set_xlabel("t [s] (shaded: the hand moves 0.3 m)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title("Finger curvature error on the Panda: hand moving vs holding")
    return fig


def carry_rms_figure(study: HybridRuns) -> Figure:
    """The finger's curvature RMS error per controller, hand moving and holding."""
    fig, (ax,) = _figure(1, 3.2)
    names = list(study.carry)
    x = np.arange(len(names))
    for k, mode in enumerate(("holding", "moving")):
        values = [carry_metrics(study.carry[n][mode])["finger_curvature_rms_rad"] for n in names]
        bars = ax.bar(x + (k - 0.5) * 0.38, np.degrees(values), 0.38, label=f"hand {mode}")
        ax.bar_label(bars, fmt="%.3g", fontsize=7)
    ax.set_xticks(x, [CONTROLLERS[n].label for n in names])
    ax.set_ylabel("curvature RMS error [deg]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("Finger's ramp on the Panda: the arm's motion as a disturbance")
    return fig


def reach_figure(study: HybridRuns) -> Figure:
    """The reach: the world tip's distance to the target, and the finger's bending angles."""
    run = study.reach
    if run.tip_world is None:
        raise InvalidParameterError("reach_figure needs a robot's run (tip_world), got None")
    fig, (top, bottom) = _figure(2, 5.0)
    distance = np.linalg.norm(run.tip_world - study.target, axis=1)
    top.semilogy(run.t, np.maximum(distance, 1e-6) * 1e3)
    top.axhline(5.0, color="0.5", linestyle=":", label="5 mm")
    top.set_ylabel("tip to target [mm]")
    top.legend(fontsize=8)
    top.grid(True, alpha=0.3)
    top.set_title("Reaching a world point with the arm and the finger")
    finger = run.soft()
    for i in range(finger.n):
        line = bottom.plot(finger.t, np.degrees(finger.q[:, i]), label=f"segment {i + 1}")
        bottom.plot(finger.t, np.degrees(finger.q_ref[:, i]), "--", color=line[0].get_color())
    bottom.set_ylabel("finger bending [deg]")
    bottom.set_xlabel("t [s]")
    bottom.legend(fontsize=8)
    bottom.grid(True, alpha=0.3)
    return fig


def hybrid_figures(study: HybridRuns) -> dict[str, Figure]:
    """File name -> figure (:data:`HYBRID_FIGURES`)."""
    figures = (carry_error_figure(study), carry_rms_figure(study), reach_figure(study))
    return dict(zip(HYBRID_FIGURES, figures, strict=True))
