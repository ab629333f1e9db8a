"""The paper study's outputs: its part of ``metrics.json``, its Markdown and Figs. 4-11.

:func:`paper_document` is the top of ``softmpc reproduce``'s ``metrics.json``: the
settings (the actuator too: the ideal torque, u = τ), the numbers the paper reports
(:data:`~softmpc.studies.paper.runs.PAPER_REPORTED`), softmpc's numbers per scenario and
controller (:func:`softmpc.studies.run.result_metrics`), the wall times and the target tip;
:func:`paper_markdown` the table beside the paper's numbers that opens ``metrics.md``;
:func:`paper_figure_files` the reproductions of the paper's Figs. 4-11
(:data:`softmpc.analysis.plots.PAPER_FIGURES`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.analysis.markdown import number, table
from softmpc.controllers import CONTROLLERS
from softmpc.model.kinematics import paper_eq1_tip, tip_position
from softmpc.references import SCENARIOS
from softmpc.studies.paper.runs import (
    PAPER_REPORTED,
    PAPER_SCENARIOS,
    PAPER_TARGET_Q,
    REPLAY_CONTROLLER,
    PaperRuns,
    paper_controllers,
)
from softmpc.studies.run import json_ready, result_metrics

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["TORQUE_INPUT", "paper_document", "paper_figure_files", "paper_markdown"]

TORQUE_INPUT = "IdealTorque: u = τ [N·m]"
"""The actuator of every run of the paper's study, as ``metrics.json`` records it."""


def paper_document(runs: PaperRuns) -> dict[str, Any]:
    """The paper study's keys of ``metrics.json``: settings, the paper's numbers, softmpc's.

    Args:
        runs: the runs.

    Returns:
        ``{"settings": ..., "paper": PAPER_REPORTED, "scenarios": {scenario: {controller:
        metrics}}, "wall_time_s": ..., "target_tip_mm": ...}``.
    """
    first = next(iter(next(iter(runs.runs.values())).values()))
    settings = {
        "control_dt": runs.control_dt,
        "physics_dt": first.physics_dt,
        "integrator": first.integrator,
        "t_final": runs.t_final,
        "initial_state": "q = 0, dq = 0 (straight, at rest)",
        "controllers": {name: dict(CONTROLLERS[name].defaults) for name in paper_controllers()},
        "scenarios": {
            name: f"eq. {SCENARIOS[name].equation}: {SCENARIOS[name].description}"
            for name in PAPER_SCENARIOS
        },
        "arm": {
            "gravity": list(runs.arm.gravity),
            "segments": [
                {
                    "length": s.length,
                    "mass": s.mass,
                    "stiffness": s.stiffness,
                    "damping": s.damping,
                    "inertia": s.inertia,
                }
                for s in runs.arm.segments
            ],
        },
        "actuator": TORQUE_INPUT,
    }
    return {
        "settings": json_ready(settings),
        "paper": json_ready(PAPER_REPORTED),
        "scenarios": {
            scenario: {ctrl: result_metrics(res) for ctrl, res in by_controller.items()}
            for scenario, by_controller in runs.runs.items()
        },
        "wall_time_s": json_ready(runs.wall_time),
        "target_tip_mm": {
            "q": list(PAPER_TARGET_Q),
            "paper_eq1_literal": (paper_eq1_tip(PAPER_TARGET_Q, runs.arm.lengths) * 1e3).tolist(),
            "consistent_arc": (tip_position(PAPER_TARGET_Q, runs.arm) * 1e3).tolist(),
        },
    }


def paper_markdown(doc: Mapping[str, Any]) -> str:
    """softmpc's numbers beside the paper's, as Markdown tables (the top of ``metrics.md``).

    Args:
        doc: the output of :func:`paper_document`.
    """
    paper, settings = doc["paper"], doc["settings"]
    rows = []
    for scenario, by_controller in doc["scenarios"].items():
        for ctrl, m in by_controller.items():
            reported = paper.get(scenario, {}).get(ctrl, {}).get("tip_error_final_mm")
            rows.append(
                [
                    scenario,
                    CONTROLLERS[ctrl].label if ctrl in CONTROLLERS else ctrl,
                    number(m.get("tip_error_final_mm")),
                    number(reported) if reported is not None else "not reported",
                    number(m.get("curvature_error_final_rad")),
                    number(m.get("curvature_error_rms_rad")),
                    number(m.get("tau_max_abs")),
                ]
            )
    header = [
        "scenario",
        "controller",
        "final tip error x, y [mm] (softmpc)",
        "(paper)",
        "final curvature error q1, q2 [rad]",
        "RMS curvature error [rad]",
        "max abs τ1, τ2 [N·m]",
    ]
    target = doc["target_tip_mm"]
    lines = [
        "# softmpc's reproduction of the paper's Sec. IV, beside the paper's numbers",
        "",
        f"Each run: {settings['t_final']:g} s from straight and at rest, control period "
        f"{settings['control_dt'] * 1e3:g} ms, plant step "
        f"{number(settings['physics_dt'])} s ({settings['integrator']}).",
        "Tip errors are |tip_desired - tip| at the final time, per axis, in mm.",
        "",
        *table(header, rows),
        "",
        f"Target tip at q = ({number(target['q'])}) rad [mm]: the paper reports "
        f"({number(paper['target_tip_mm_eq1'])}); the literal eq. (1) composed by softmpc "
        f"gives ({number(target['paper_eq1_literal'])}); the consistent arc model that "
        f"softmpc simulates puts it at ({number(target['consistent_arc'])}).",
        "",
        f"The paper's numbers: {paper['source']}.",
        "",
    ]
    return "\n".join(lines)


def paper_figure_files(runs: PaperRuns) -> dict[str, Figure]:
    """File name -> the reproduction of the paper's Figs. 4-11
    (:func:`softmpc.analysis.plots.paper_figures`; Fig. 8 is the MPC's objective, Fig. 9
    marks the paper's target tip from the literal eq. (1))."""
    from softmpc.analysis.plots import paper_figures  # matplotlib only when drawing

    target = paper_eq1_tip(PAPER_TARGET_Q, runs.arm.lengths)
    return paper_figures(
        runs.runs["ramp"],
        runs.runs["sine"],
        objective_label=REPLAY_CONTROLLER,
        paper_target=target,
    )
