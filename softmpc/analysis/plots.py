"""Figures of closed-loop runs, including the paper's Figs. 4-11 (Sec. IV).

Every function takes :class:`softmpc.SimulationResult` objects (anything with the
attributes ``t``, ``q``, ``q_ref``, ``tau``, ``tip``, ``tip_ref``, ``objective``) and
returns a :class:`matplotlib.figure.Figure`. Figures are drawn with the Agg canvas
directly (no pyplot), so using this module never changes the backend of a user's
interactive session and needs no display. :func:`save_figure` writes a PNG atomically.

Runs are passed as a mapping from a label (``"mpc"``, ``"pid"``) to a result; all runs of
one figure must share the reference. A label that names a registered controller is drawn
as its registry entry says (:func:`controller_style`): the same colour and legend entry
in every figure of every study.
"""

from __future__ import annotations

from collections.abc import Mapping
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from softmpc._atomic import staged_file
from softmpc.controllers import CONTROLLERS
from softmpc.errors import InvalidParameterError

__all__ = [
    "PAPER_FIGURES",
    "control_input_figure",
    "controller_style",
    "curvature_error_figure",
    "curvature_figure",
    "objective_figure",
    "paper_figures",
    "save_figure",
    "tip_path_figure",
]

Results = Mapping[str, Any]
"""Label -> SimulationResult."""

# Drawn above the runs (zorder), so it stays visible where a run tracks it closely.
_REFERENCE_STYLE = {
    "color": "black",
    "linestyle": "--",
    "linewidth": 1.2,
    "label": "desired",
    "zorder": 3,
}
_SIZE = (7.0, 4.0)

PAPER_FIGURES: dict[int, str] = {
    4: "fig04_curvature_segment1_ramp.png",
    5: "fig05_curvature_segment2_ramp.png",
    6: "fig06_curvature_error_ramp.png",
    7: "fig07_control_input_ramp.png",
    8: "fig08_mpc_objective_ramp.png",
    9: "fig09_tip_path_ramp.png",
    10: "fig10_curvature_segment1_sine.png",
    11: "fig11_curvature_segment2_sine.png",
}
"""The paper's figure number -> the file name of its reproduction."""


def controller_style(name: str, label: str | None = None) -> dict[str, Any]:
    """How a controller's runs are drawn: its registry entry's colour and legend entry.

    Args:
        name: a registered controller, by its name, label or class name in any case
            (``"mpc"``, ``"PID"``, ``"AnalyticMPC"``); any other text is a plain label.
        label: the legend entry (None: the entry's :attr:`~softmpc.controllers.
            ControllerEntry.label`, or ``name`` itself when no controller matches).

    Returns:
        Keywords for Matplotlib's ``plot``: ``label``, and ``color`` when the controller
        has one (otherwise the colour cycle's next is drawn).
    """
    key = name.lower()
    for entry in CONTROLLERS.values():
        if key in (entry.name, entry.label.lower(), entry.class_name.lower()):
            style: dict[str, Any] = {"label": entry.label if label is None else label}
            if entry.color is not None:
                style["color"] = entry.color
            return style
    return {"label": name if label is None else label}


def _new_figure(rows: int = 1, height: float | None = None) -> tuple[Figure, list[Any]]:
    fig = Figure(figsize=(_SIZE[0], height or _SIZE[1]), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    return fig, axes


def _title(number: int | None, text: str) -> str:
    return f"Fig. {number} (reproduced): {text}" if number is not None else text


def _check(results: Results) -> None:
    if not results:
        raise InvalidParameterError("results must hold at least one run, got none")


def _first(results: Results) -> Any:
    return next(iter(results.values()))


def _coordinate(result: Any, i: int) -> tuple[str, str]:
    """(name, unit) of column i of a run's q: ``q<i+1>`` [rad], or a spatial arm's
    coordinate name (``bx1`` [rad], ``e1`` [-])."""
    names = getattr(result, "coordinate_names", None)
    if names is None:
        return f"q{i + 1}", "rad"
    return names[i], "-" if names[i].startswith("e") else "rad"


def _segment_index(results: Results, segment: int) -> int:
    n = int(np.shape(_first(results).q)[1])
    if not 1 <= segment <= n:
        raise InvalidParameterError(f"segment must be in 1..{n}, got {segment}")
    return segment - 1


def curvature_figure(
    results: Results,
    segment: int,
    *,
    figure_number: int | None = None,
    scenario: str = "",
) -> Figure:
    """Curvature q_i of one segment over time, desired and each run (Figs. 4, 5, 10, 11).

    Args:
        results: label -> result; the desired curvature is taken from the first run.
        segment: the segment, counted from 1 at the base.
        figure_number: the paper's figure number, shown in the title (None: none).
        scenario: a short name of the reference, shown in the title.

    Returns:
        The figure.
    """
    _check(results)
    i = _segment_index(results, segment)
    fig, (ax,) = _new_figure()
    ref = _first(results)
    ax.plot(ref.t, ref.q_ref[:, i], **_REFERENCE_STYLE)
    for label, res in results.items():
        ax.plot(res.t, res.q[:, i], linewidth=1.4, **controller_style(label))
    ax.set_xlabel("time t [s]")
    name, unit = _coordinate(ref, i)
    if name == f"q{segment}":
        ax.set_ylabel(f"curvature q{segment} [rad]")
        what = f"curvature of segment {segment}"
    else:
        ax.set_ylabel(f"{name} [{unit}]")
        what = f"coordinate {name}"
    ax.set_title(_title(figure_number, f"{what}, {scenario}".rstrip(", ")))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def curvature_error_figure(
    results: Results, *, figure_number: int | None = None, scenario: str = ""
) -> Figure:
    """Curvature error q_d - q of every segment (one panel each, base first) (Fig. 6).

    Args:
        results: label -> result.
        figure_number: the paper's figure number, shown in the title.
        scenario: a short name of the reference, shown in the title.
    """
    _check(results)
    n = int(np.shape(_first(results).q)[1])
    fig, axes = _new_figure(n, height=2.4 * n + 0.6)
    for i, ax in enumerate(axes):
        for label, res in results.items():
            ax.plot(res.t, res.q_ref[:, i] - res.q[:, i], linewidth=1.2, **controller_style(label))
        ax.axhline(0.0, color="black", linewidth=0.6)
        name, unit = _coordinate(_first(results), i)
        ax.set_ylabel(
            f"segment {i + 1}: q_d − q [rad]" if name == f"q{i + 1}" else f"{name}: error [{unit}]"
        )
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle(_title(figure_number, f"curvature errors, {scenario}".rstrip(", ")))
    return fig


def control_input_figure(
    results: Results,
    *,
    figure_number: int | None = None,
    scenario: str = "",
    zoom_start: float = 0.05,
) -> Figure:
    """Control input τ_i of every segment (one panel each, base first) (Fig. 7).

    Args:
        results: label -> result.
        figure_number: the paper's figure number, shown in the title.
        scenario: a short name of the reference, shown in the title.
        zoom_start: an inset shows t >= zoom_start · t_final at its own scale (0: none).
    """
    _check(results)
    n = int(np.shape(_first(results).tau)[1])
    fig, axes = _new_figure(n, height=2.4 * n + 0.6)
    t_end = float(_first(results).t[-1])
    for i, ax in enumerate(axes):
        for label, res in results.items():
            ax.step(res.t, res.tau[:, i], where="post", linewidth=1.0, **controller_style(label))
        ax.set_ylabel(f"segment {i + 1}: τ [N·m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
        # The initial step of the reference makes a short large kick; an inset shows the
        # rest of the run at its own scale.
        t_zoom = zoom_start * t_end
        if t_end > 0.0 and t_zoom > 0.0:
            inset = ax.inset_axes((0.3, 0.38, 0.42, 0.5))
            low, high = np.inf, -np.inf
            for label, res in results.items():
                keep = res.t >= t_zoom
                inset.step(
                    res.t[keep],
                    res.tau[keep, i],
                    where="post",
                    linewidth=0.8,
                    color=controller_style(label).get("color"),
                )
                if keep.any():
                    low = min(low, float(res.tau[keep, i].min()))
                    high = max(high, float(res.tau[keep, i].max()))
            if np.isfinite(low) and np.isfinite(high):
                pad = 0.1 * (high - low) or 1e-6
                inset.set_xlim(t_zoom, t_end)
                inset.set_ylim(low - pad, high + pad)
            inset.set_title(f"t ≥ {t_zoom:.3g} s", fontsize=7, pad=2)
            inset.tick_params(labelsize=6)
            inset.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle(_title(figure_number, f"control inputs, {scenario}".rstrip(", ")))
    return fig


def objective_figure(
    result: Any, *, figure_number: int | None = None, scenario: str = "", label: str = "MPC"
) -> Figure:
    """The MPC objective, eq. (16), over time (Fig. 8).

    Args:
        result: a run of a controller that records its objective (``result.objective``).
        figure_number: the paper's figure number, shown in the title.
        scenario: a short name of the reference, shown in the title.
        label: the controller's name in the legend.

    Raises:
        InvalidParameterError: the run has no objective (e.g. a PID run).
    """
    if getattr(result, "objective", None) is None:
        raise InvalidParameterError(
            "result.objective is None: the objective figure needs a run of a controller "
            "that records last_objective (e.g. AnalyticMPC)"
        )
    fig, (ax,) = _new_figure()
    objective = np.asarray(result.objective, dtype=float)
    ax.plot(
        result.t,
        objective,
        color=controller_style(label).get("color"),
        label=f"{label} objective J",
    )
    if np.all(objective > 0.0):
        # The initial step makes J thousands of times larger than later on: a log axis
        # shows its rise during the ramp, which the paper discusses.
        ax.set_yscale("log")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("objective J, eq. (16) [-]")
    ax.set_title(_title(figure_number, f"MPC objective over time, {scenario}".rstrip(", ")))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def tip_path_figure(
    results: Results,
    *,
    figure_number: int | None = None,
    scenario: str = "",
    marker: npt.ArrayLike | None = None,
    marker_label: str = "",
    zoom_mm: float = 1.0,
) -> Figure:
    """The tip's path in the x-y plane, desired and each run, in millimetres (Fig. 9); a
    spatial arm's projected on its x-y plane, across its straight backbone.

    Args:
        results: label -> result; the desired path is the first run's ``tip_ref``.
        figure_number: the paper's figure number, shown in the title.
        scenario: a short name of the reference, shown in the title.
        marker: an extra point to mark, shape (2,), [m] (e.g. the paper's target).
        marker_label: its legend entry.
        zoom_mm: half-width of an inset around the desired final tip [mm] (0: none).
    """
    _check(results)
    fig, (ax,) = _new_figure(height=5.0)
    ref = _first(results)
    tip_ref = np.asarray(ref.tip_ref) * 1e3
    ax.plot(tip_ref[:, 0], tip_ref[:, 1], **_REFERENCE_STYLE)
    ax.plot(tip_ref[-1, 0], tip_ref[-1, 1], "k+", markersize=12, label="desired final tip")
    for label, res in results.items():
        tip = np.asarray(res.tip) * 1e3
        ax.plot(tip[:, 0], tip[:, 1], linewidth=1.2, **controller_style(label))
    if marker is not None:
        point = np.asarray(marker, dtype=float) * 1e3
        ax.plot(point[0], point[1], "x", color="tab:green", markersize=9, label=marker_label)
    if zoom_mm > 0.0:
        # The final errors are fractions of a millimetre: an inset around the desired
        # final tip shows them.
        inset = ax.inset_axes((0.08, 0.08, 0.38, 0.38))
        inset.plot(tip_ref[:, 0], tip_ref[:, 1], **dict(_REFERENCE_STYLE, label=None))
        inset.plot(tip_ref[-1, 0], tip_ref[-1, 1], "k+", markersize=12)
        for label, res in results.items():
            tip = np.asarray(res.tip) * 1e3
            inset.plot(
                tip[:, 0],
                tip[:, 1],
                linewidth=1.0,
                marker=".",
                markersize=2,
                color=controller_style(label).get("color"),
            )
            inset.plot(
                tip[-1, 0],
                tip[-1, 1],
                "o",
                markersize=4,
                color=controller_style(label).get("color"),
            )
        inset.set_xlim(tip_ref[-1, 0] - zoom_mm, tip_ref[-1, 0] + zoom_mm)
        inset.set_ylim(tip_ref[-1, 1] - zoom_mm, tip_ref[-1, 1] + zoom_mm)
        inset.set_title(f"final tip, ±{zoom_mm:g} mm (dots: t_final)", fontsize=7)
        inset.tick_params(labelsize=6)
        inset.grid(True, alpha=0.3)
    ax.set_xlabel("tip x [mm]")
    ax.set_ylabel("tip y [mm]")
    ax.legend(loc="upper right")
    plane = "x-y plane" if tip_ref.shape[1] == 2 else "x-y plane (seen along the straight backbone)"
    ax.set_title(_title(figure_number, f"tip path in the {plane}, {scenario}".rstrip(", ")))
    ax.grid(True, alpha=0.3)
    return fig


def paper_figures(
    ramp: Results, sine: Results, *, objective_label: str = "mpc", paper_target: Any = None
) -> dict[str, Figure]:
    """The reproductions of the paper's Figs. 4-11, keyed by file name (:data:`PAPER_FIGURES`).

    Args:
        ramp: label -> result of the ramp scenario, eq. (50) (Figs. 4-9).
        sine: label -> result of the sine scenario, eq. (52) (Figs. 10-11).
        objective_label: the run of ``ramp`` whose objective is Fig. 8.
        paper_target: the paper's target tip (literal eq. (1)), shape (2,), [m], marked
            in Fig. 9 (None: not marked).

    Returns:
        File name -> figure, in figure order.

    Raises:
        InvalidParameterError: ``objective_label`` is not a run of ``ramp``.
    """
    if objective_label not in ramp:
        raise InvalidParameterError(
            f"objective_label must be one of {sorted(ramp)}, got {objective_label!r}"
        )
    ramp_name, sine_name = "ramp reference eq. (50)", "sine reference eq. (52)"
    figures = {
        4: curvature_figure(ramp, 1, figure_number=4, scenario=ramp_name),
        5: curvature_figure(ramp, 2, figure_number=5, scenario=ramp_name),
        6: curvature_error_figure(ramp, figure_number=6, scenario=ramp_name),
        7: control_input_figure(ramp, figure_number=7, scenario=ramp_name),
        8: objective_figure(ramp[objective_label], figure_number=8, scenario=ramp_name),
        9: tip_path_figure(
            ramp,
            figure_number=9,
            scenario=ramp_name,
            marker=paper_target,
            marker_label="paper's target (literal eq. (1))",
        ),
        10: curvature_figure(sine, 1, figure_number=10, scenario=sine_name),
        11: curvature_figure(sine, 2, figure_number=11, scenario=sine_name),
    }
    return {PAPER_FIGURES[number]: fig for number, fig in figures.items()}


def save_figure(fig: Figure, path: str | PathLike[str], *, dpi: int = 120) -> Path:
    """Write a figure as PNG, atomically (a temporary file renamed into place).

    Args:
        fig: the figure.
        path: the destination; the format is PNG whatever the suffix.
        dpi: resolution [dots per inch].

    Returns:
        The path written.
    """
    dest = Path(path)
    with staged_file(dest) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return dest
