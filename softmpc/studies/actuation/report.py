"""The actuation study's outputs: a JSON-ready document, Markdown tables and figures.

:func:`actuation_document` is the ``actuation`` key of ``softmpc reproduce``'s
``metrics.json``; :func:`actuation_markdown` its section of ``metrics.md``;
:func:`actuation_figures` the figures: the RMS curvature error against the lag per
controller and scenario (:data:`LAG_FIGURE`), the chamber pressures at T = 20 ms for each
controller (:data:`PRESSURE_FIGURE`) and the valve study's RMS error and pressures
(:data:`VALVE_FIGURE`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc.analysis.markdown import number, table
from softmpc.controllers import CONTROLLERS
from softmpc.studies.actuation.metrics import FINAL_WINDOW, STABLE_RMS, chamber_pressures
from softmpc.studies.actuation.runs import ActuationRuns, LagRuns, ValveRuns
from softmpc.studies.run import json_ready

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "LAG_FIGURE",
    "PRESSURE_FIGURE",
    "TRACE_LAG",
    "VALVE_FIGURE",
    "actuation_document",
    "actuation_figures",
    "actuation_markdown",
]

LAG_FIGURE = "actuation_lag_rms.png"
"""RMS curvature error against the lag, per controller and scenario."""

PRESSURE_FIGURE = "actuation_pressures_20ms.png"
"""Chamber pressures at T = :data:`TRACE_LAG` for each controller."""

VALVE_FIGURE = "actuation_valve.png"
"""The valve study: RMS curvature error and chamber pressures."""

TRACE_LAG = 0.02
"""The lag whose pressure traces :data:`PRESSURE_FIGURE` shows [s]."""

RAMP_TARGET_RMS = 0.015
"""The ramp's RMS curvature error an actuator-aware MPC should keep at T = 20 ms [rad],
drawn in :data:`LAG_FIGURE`."""


# ---- the document ---------------------------------------------------------------------------


def _lag_document(study: LagRuns) -> dict[str, Any]:
    gain, _, p_min, p_max = study.chambers.static_map_parameters()
    return {
        "settings": {
            **study.settings,
            "lags_s": list(study.lags),
            "chambers": {
                "type": "pressure_lag",
                "gain_Nm_per_Pa": gain,
                "p_min_Pa": p_min,
                "p_max_Pa": p_max,
                "tau_up = tau_down": "T, each of lags_s",
            },
            "controllers": {name: CONTROLLERS[name].label for name in study.controllers},
        },
        "scenarios": study.summaries(),
    }


def _valve_document(study: ValveRuns) -> dict[str, Any]:
    lags = study.equivalent_lags()
    return {
        "settings": {
            **study.settings,
            "scenario": study.scenario,
            "supplies_Pa": list(study.supplies),
            "conductances_m3_per_s_Pa": list(study.conductances),
            "loop_gain": study.loop_gain,
            "p_max_Pa": study.p_max,
            "controllers": {name: CONTROLLERS[name].label for name in study.controllers},
        },
        "equivalent_lags": [
            [{"tau_up_s": lag.tau_up, "tau_down_s": lag.tau_down} for lag in row] for row in lags
        ],
        "controllers": study.summaries(),
    }


def actuation_document(study: ActuationRuns) -> dict[str, Any]:
    """The study as a JSON-ready dict.

    Returns:
        ``{"preset", "stability": {...}, "lag": {"settings", "scenarios": {scenario:
        {controller: [summary per lag]}}}, "valve": {"settings", "equivalent_lags",
        "controllers": {controller: [[summary per conductance] per supply]}} or None}``
        with the summaries of :func:`softmpc.studies.actuation.run_summary`.
    """
    doc = {
        "preset": study.preset,
        "stability": {
            "final_window_s": FINAL_WINDOW,
            "max_final_rms_rad": STABLE_RMS,
            "definition": "no divergence or solver failure; no command entry from one limit "
            "to the other twice within the final window; RMS curvature error over the final "
            "window <= max_final_rms_rad",
        },
        "lag": _lag_document(study.lag),
        "valve": None if study.valve is None else _valve_document(study.valve),
    }
    plain: dict[str, Any] = json_ready(doc)
    return plain


# ---- Markdown -------------------------------------------------------------------------------


def _values(value: float | list[float], scale: float = 1.0) -> str:
    """A scalar or per-segment parameter, scaled: ``1e-06`` or ``(1e-06, 2e-06)``."""
    if isinstance(value, list):
        return "(" + number([v * scale for v in value], "significant", 6) + ")"
    return number(value * scale, "significant", 6)


def _cell(summary: Mapping[str, Any]) -> str:
    if summary["status"] != "ok":
        return f"diverged ({summary['status']})"
    mark = "" if summary["stable"] else " ✗"
    return f"{number(summary['curvature_error_rms_rad'], 'fixed')}{mark}"


_DETAIL = (
    ("controller", "l"),
    ("", "l"),  # the run's knob, named per table
    ("RMS curvature error [rad]", "r"),
    ("final tip error [mm]", "r"),
    ("max pressure p1, p2 [kPa]", "l"),
    ("periods at a limit", "r"),
    ("pressures in range", "l"),
    ("stable", "l"),
    ("wall time [s]", "r"),
)
"""The columns of a table of every run: title and alignment."""


def _detail_table(knob: str, rows: list[tuple[str, str, Mapping[str, Any]]]) -> list[str]:
    """The table of every run: (controller label, the knob's value, summary) per row."""
    header = [knob if i == 1 else title for i, (title, _) in enumerate(_DETAIL)]
    cells = []
    for label, value, s in rows:
        wall = number(s["wall_time_s"], "fixed", 1)
        if s["status"] != "ok":
            cells.append([label, value, s["status"], "", "", "", "", "no", wall])
            continue
        cells.append(
            [
                label,
                value,
                number(s["curvature_error_rms_rad"], "fixed"),
                number(s["tip_error_final_norm_mm"], "fixed", 2),
                number([p / 1e3 for p in s["pressure_max_Pa"]], "fixed", 0),
                f"{number(100 * s['at_limit_fraction'], 'fixed', 0)} %",
                "yes" if s["pressures_within_limits"] else "NO",
                "yes" if s["stable"] else "no",
                wall,
            ]
        )
    return table(header, cells, "".join(a for _, a in _DETAIL))


def _lag_markdown(lag: Mapping[str, Any]) -> list[str]:
    settings = lag["settings"]
    chambers = settings["chambers"]
    lags = settings["lags_s"]
    labels = settings["controllers"]
    lines = [
        "### Through lagging chambers (PressureLag, T_up = T_down = T)",
        "",
        f"Chambers g = {_values(chambers['gain_Nm_per_Pa'])} N·m/Pa, "
        f"{_values(chambers['p_min_Pa'], 1e-3)} to {_values(chambers['p_max_Pa'], 1e-3)} "
        f"kPa; {settings['t_final']:g} s per run, {settings['integrator']}. RMS curvature "
        "error [rad]; ✗: not stable.",
        "",
    ]
    header = ["controller", *(f"T = {t * 1e3:g} ms" for t in lags)]
    for scenario, by_controller in lag["scenarios"].items():
        rows = [[labels[ctrl], *map(_cell, summaries)] for ctrl, summaries in by_controller.items()]
        lines += [f"{scenario}:", "", *table(header, rows, "l" + "r" * len(lags)), ""]
    for scenario, by_controller in lag["scenarios"].items():
        runs = [
            (labels[ctrl], f"{t * 1e3:g}", s)
            for ctrl, summaries in by_controller.items()
            for t, s in zip(lags, summaries, strict=True)
        ]
        lines += [f"{scenario}, every run:", "", *_detail_table("T [ms]", runs), ""]
    return lines


def _valve_markdown(valve: Mapping[str, Any]) -> list[str]:
    settings = valve["settings"]
    labels = settings["controllers"]
    supplies, conductances = settings["supplies_Pa"], settings["conductances_m3_per_s_Pa"]
    header = ["supply [kPa]", *(f"C = {c:g}" for c in conductances)]
    align = "l" + "r" * len(conductances)
    lags = [
        [f"{supply / 1e3:g}"]
        + [f"{lag['tau_up_s'] * 1e3:.1f} / {lag['tau_down_s'] * 1e3:.1f}" for lag in row]
        for supply, row in zip(supplies, valve["equivalent_lags"], strict=True)
    ]
    lines = [
        "### Through valves (ValveChamber) with a pressure loop",
        "",
        f"The {settings['scenario']}; the loop u = clip(k (p_des − p) / 100 kPa, −1, 1), "
        f"k = {settings['loop_gain']:g}, p_des ≤ {settings['p_max_Pa'] / 1e3:g} kPa; "
        f"{settings['t_final']:g} s per run, {settings['integrator']}. The equivalent lag "
        "T_up / T_down [ms] of each valve, then each controller's RMS curvature error "
        "[rad] (✗: not stable):",
        "",
        *table(header, lags, align),
        "",
    ]
    for ctrl, rows in valve["controllers"].items():
        cells = [
            [f"{supply / 1e3:g}", *map(_cell, row)]
            for supply, row in zip(supplies, rows, strict=True)
        ]
        lines += [f"{labels[ctrl]}:", "", *table(header, cells, align), ""]
    runs = [
        (labels[ctrl], f"{supply / 1e3:g}, {c:g}", s)
        for ctrl, rows in valve["controllers"].items()
        for supply, row in zip(supplies, rows, strict=True)
        for c, s in zip(conductances, row, strict=True)
    ]
    lines += [*_detail_table("supply [kPa], C", runs), ""]
    return lines


def actuation_markdown(doc: Mapping[str, Any]) -> str:
    """The study as a Markdown section (appended to ``metrics.md``).

    Args:
        doc: the output of :func:`actuation_document`.
    """
    stability = doc["stability"]
    lines = [
        "## Pressure actuation: lagging chambers and valves",
        "",
        f"Stable: {stability['definition']} (final window {stability['final_window_s']:g} s, "
        f"{stability['max_final_rms_rad']:g} rad). See docs/actuation.md.",
        "",
    ]
    lines += _lag_markdown(doc["lag"])
    if doc["valve"] is not None:
        lines += _valve_markdown(doc["valve"])
    return "\n".join(lines)


# ---- figures --------------------------------------------------------------------------------


def _figure(rows: int, cols: int, width: float, height: float) -> tuple[Figure, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # matplotlib only when drawing
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False)


def lag_figure(study: LagRuns) -> Figure:
    """RMS curvature error [rad] against T [ms], one panel per scenario (✗: not stable),
    each controller in its registry colour."""
    from softmpc.analysis.plots import controller_style

    summaries = study.summaries()
    fig, axes = _figure(1, len(study.scenarios), 5.2 * len(study.scenarios), 4.2)
    lags_ms = np.array(study.lags) * 1e3
    for ax, scenario in zip(axes[0], study.scenarios, strict=True):
        for name, runs in summaries[scenario].items():
            rms = np.array(
                [s["curvature_error_rms_rad"] if s["status"] == "ok" else np.nan for s in runs]
            )
            stable = np.array([s["stable"] for s in runs])
            line = ax.semilogy(lags_ms, rms, "-o", markersize=4, **controller_style(name))[0]
            ax.semilogy(lags_ms[~stable], rms[~stable], "x", color=line.get_color(), markersize=10)
        if scenario == "ramp":
            ax.axhline(RAMP_TARGET_RMS, color="black", linestyle=":", linewidth=0.8)
        ax.set_title(f"{scenario} (×: not stable)", fontsize=10)
        ax.set_xlabel("pressure lag T [ms]")
        ax.set_ylabel("RMS curvature error [rad]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=8)
    return fig


def pressure_figure(study: LagRuns, lag: float = TRACE_LAG) -> Figure:
    """Chamber pressures [kPa] over time at T = ``lag``, one panel per controller and scenario."""
    index = int(np.argmin(np.abs(np.array(study.lags) - lag)))
    cols = len(study.controllers)
    fig, axes = _figure(len(study.scenarios), cols, 3.0 * cols, 2.6 * len(study.scenarios))
    _, _, p_min, p_max = study.chambers.static_map_parameters()
    for row, scenario in enumerate(study.scenarios):
        for col, name in enumerate(study.controllers):
            ax = axes[row][col]
            run = study.runs[scenario][name][index]
            if run.result is None:
                ax.text(0.5, 0.5, "diverged", ha="center", transform=ax.transAxes)
            else:
                p = chamber_pressures(run) / 1e3
                for i in range(p.shape[1]):
                    ax.plot(run.result.t, p[:, i], linewidth=0.8, label=f"p{i + 1}")
            for bound in (np.min(p_min), np.max(p_max)):
                ax.axhline(bound / 1e3, color="black", linestyle=":", linewidth=0.8)
            ax.set_title(f"{CONTROLLERS[name].label}, {scenario}", fontsize=9)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("pressure [kPa]")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"Chamber pressures at T = {study.lags[index] * 1e3:g} ms", fontsize=11)
    return fig


def valve_figure(study: ValveRuns) -> Figure:
    """Top: RMS error against conductance per supply; bottom: pressure p1 per supply at the
    middle conductance; one column per controller."""
    summaries = study.summaries()
    cols = len(study.controllers)
    fig, axes = _figure(2, cols, 4.6 * cols, 6.4)
    middle = len(study.conductances) // 2
    for col, name in enumerate(study.controllers):
        top, bottom = axes[0][col], axes[1][col]
        for i, supply in enumerate(study.supplies):
            rows = summaries[name][i]
            rms = [s["curvature_error_rms_rad"] if s["status"] == "ok" else np.nan for s in rows]
            label = f"supply {supply / 1e3:g} kPa"
            top.loglog(study.conductances, rms, "-o", color=f"C{i}", label=label, markersize=4)
            run = study.runs[name][i][middle]
            if run.result is not None:
                p = chamber_pressures(run)[:, 0] / 1e3
                bottom.plot(run.result.t, p, color=f"C{i}", linewidth=0.8, label=label)
        top.set_title(f"{CONTROLLERS[name].label}: RMS error", fontsize=10)
        top.set_xlabel("valve conductance C [m³/(s·Pa)]")
        top.set_ylabel("RMS curvature error [rad]")
        top.grid(True, which="both", alpha=0.3)
        bottom.axhline(study.p_max / 1e3, color="black", linestyle=":", linewidth=0.8)
        bottom.set_title(
            f"{CONTROLLERS[name].label}: p1 at C = {study.conductances[middle]:g}", fontsize=10
        )
        bottom.set_xlabel("t [s]")
        bottom.set_ylabel("pressure [kPa]")
    axes[0][0].legend(fontsize=8)
    return fig


def actuation_figures(study: ActuationRuns) -> dict[str, Figure]:
    """File name -> figure: :data:`LAG_FIGURE`, :data:`PRESSURE_FIGURE` (when the study ran
    T = :data:`TRACE_LAG`) and :data:`VALVE_FIGURE` (when the valve study ran)."""
    figures = {LAG_FIGURE: lag_figure(study.lag)}
    if any(abs(t - TRACE_LAG) < 1e-12 for t in study.lag.lags):
        figures[PRESSURE_FIGURE] = pressure_figure(study.lag)
    if study.valve is not None:
        figures[VALVE_FIGURE] = valve_figure(study.valve)
    return figures
