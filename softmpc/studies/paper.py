"""The paper's simulation study (Sec. IV) as a library function.

:func:`reproduce` runs both scenarios of the paper, the ramp reference eq. (50) and the
sine reference eq. (52), with both controllers, the analytic MPC with the weights of
eq. (51) and the PID with K_p = 4, K_i = 1, K_d = 0, for 3 s each on the paper's arm
(Table III), and writes into one output folder:

* the reproductions of the paper's Figs. 4-11 (``fig04_...png`` ... ``fig11_...png``,
  :data:`softmpc.analysis.plots.PAPER_FIGURES`);
* ``metrics.json`` (settings, the paper's reported numbers, softmpc's numbers) and
  ``metrics.md`` (the same side by side as a Markdown table);
* one HTML replay per scenario, of the MPC run (``replay_ramp_mpc.html``, ...), when
  :mod:`softmpc.viz.replay` is available;
* the raw runs (``runs/<scenario>_<controller>.npz``);
* unless ``extended=False``, the extended comparison beyond the paper
  (:mod:`softmpc.studies.comparison`, docs/control.md "Beyond the paper"): every controller on the
  ramp under input limits, model mismatch and a tip force, as ``extended_comparison.png``,
  a section appended to ``metrics.md`` and the ``extended`` key of ``metrics.json``;
* unless ``actuation=None``, the pressure-actuation study (:mod:`softmpc.studies.actuation`,
  docs/actuation.md): the scenarios through lagging chambers and through valves with a
  pressure loop, in its ``quick`` preset (the ramp at T = 0, 20, 50 ms and the default
  valve) or its ``full`` one, as ``actuation_*.png``, a section of ``metrics.md`` and the
  ``actuation`` key of ``metrics.json``;
* unless ``nmpc=False``, the NonlinearMPC study (:mod:`softmpc.studies.nmpc`,
  docs/control.md "NonlinearMPC"): NonlinearMPC against the paper's MPC on the ramp, a
  grasp around an obstacle under the chambers' torque box and the ramp through chambers
  lagging 20 ms, as ``nmpc_*.png``, a section of ``metrics.md`` and the ``nmpc`` key of
  ``metrics.json``.

The folder is written under a temporary name next to its destination and renamed into
place only when complete (:func:`softmpc._atomic.staged_directory`).

The scenarios are :data:`PAPER_SCENARIOS` of :data:`softmpc.references.SCENARIOS`, the
controllers those tagged ``paper`` in :data:`softmpc.controllers.CONTROLLERS`, built with
their defaults, which are the paper's settings; each run is
:func:`softmpc.studies.run.run_scenario`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

from softmpc._atomic import staged_directory
from softmpc.analysis.plots import paper_figures, save_figure
from softmpc.controllers import CONTROLLERS
from softmpc.errors import MissingDependencyError
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.kinematics import paper_eq1_tip, tip_position
from softmpc.references import SCENARIOS
from softmpc.sim.result import SimulationResult
from softmpc.studies.actuation import ActuationStudy, preset_runs, run_actuation_study
from softmpc.studies.actuation_report import (
    actuation_document,
    actuation_figures,
    actuation_markdown,
)
from softmpc.studies.comparison import (
    CASES,
    COMPARISON_CONTROLLERS,
    COMPARISON_FIGURE,
    Comparison,
    comparison_document,
    comparison_figure,
    comparison_markdown,
    run_comparison,
)
from softmpc.studies.nmpc import GRASP_TIME, LAG, NMPC_RUNS, NmpcStudy, run_nmpc_study
from softmpc.studies.nmpc_report import nmpc_document, nmpc_figures, nmpc_markdown
from softmpc.studies.run import json_ready, result_metrics, run_scenario, viewer_write_replay

__all__ = [
    "PAPER_INTEGRATOR",
    "PAPER_REPORTED",
    "PAPER_SCENARIOS",
    "PAPER_TARGET_Q",
    "REPLAY_CONTROLLER",
    "Reproduction",
    "ReproductionReport",
    "metrics_document",
    "metrics_markdown",
    "paper_controllers",
    "reproduce",
    "run_reproduction",
    "step_count",
    "write_reproduction",
]

# ---- what the paper reports (Sec. IV), to compare against ---------------------------------

PAPER_TARGET_Q = (0.35, 0.45)
"""Final bending angles of the ramp reference eq. (50) [rad]."""

PAPER_REPORTED: dict[str, Any] = {
    "source": "Sec. IV of the paper (text accompanying Fig. 9)",
    "ramp": {
        "mpc": {"tip_error_final_mm": [0.071, 0.038]},
        "pid": {"tip_error_final_mm": [0.272, 0.556]},
    },
    "target_tip_mm_eq1": [2.087, 141.397],
}
"""The numbers the paper reports for its own simulation, Sec. IV: the final tip error of
the ramp scenario (x, y) [mm] for MPC and PID, and the target tip position (x, y) [mm],
which is the literal composition of eq. (1) at q = (0.35, 0.45) (docs/paper-notes.md, item 1).
They are the paper's results, shown beside softmpc's; they are not expected outputs."""

CONTROL_DT = 1e-3
"""The paper's sampling time Δt [s] (Sec. IV)."""

PAPER_INTEGRATOR = "dp5"
"""The reproduction integrates the plant with fixed-step Dormand-Prince 5, as the paper does
(Sec. IV), at the step of the convergence study (docs/control.md)."""

T_FINAL = 3.0
"""Simulated time of each scenario [s] (docs/paper-notes.md, item 10)."""

PAPER_SCENARIOS = ("ramp", "sine")
"""The paper's two scenarios, keys of :data:`softmpc.references.SCENARIOS`: the ramp
eq. (50) and the sine eq. (52)."""

REPLAY_CONTROLLER = "mpc"
"""The controller whose run of each scenario is written as an HTML replay."""


def paper_controllers() -> tuple[str, ...]:
    """The controllers of the paper's study: those tagged ``paper`` (``mpc``, ``pid``)."""
    return CONTROLLERS.names("paper")


# ---- running --------------------------------------------------------------------------

Progress = Callable[[str], None]


@dataclass
class Reproduction:
    """The runs of the paper's study.

    Attributes:
        arm: the arm simulated.
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        runs: scenario -> controller -> result.
        wall_time: scenario -> controller -> wall time of the run [s].
        extended: the extended comparison (:func:`softmpc.studies.comparison.run_comparison`),
            or None when not run.
        actuation: the actuation study
            (:func:`softmpc.studies.actuation.run_actuation_study`), or None when not run.
        nmpc: the NonlinearMPC study (:func:`softmpc.studies.nmpc.run_nmpc_study`), or
            None when not run.
    """

    arm: SoftArm
    t_final: float
    control_dt: float
    runs: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)
    wall_time: dict[str, dict[str, float]] = field(default_factory=dict)
    extended: Comparison | None = None
    actuation: ActuationStudy | None = None
    nmpc: NmpcStudy | None = None


def run_reproduction(
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = T_FINAL,
    control_dt: float = CONTROL_DT,
    physics_dt: float | None = None,
    integrator: str = PAPER_INTEGRATOR,
    progress: Progress | None = None,
    extended: bool = True,
    actuation: str | None = "quick",
    nmpc: bool = True,
) -> Reproduction:
    """Run every scenario of :data:`PAPER_SCENARIOS` with every :func:`paper_controllers`.

    Args:
        arm: the arm.
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        physics_dt: plant step [s] (None: the integrator's default).
        integrator: the plant integrator (default :data:`PAPER_INTEGRATOR`, the paper's).
        progress: called with a label after each run (e.g. to advance a progress bar).
        extended: also run the extended comparison (two-segment arms only).
        actuation: also run the actuation study in this preset (``"quick"`` or ``"full"``,
            two-segment arms only), or None.
        nmpc: also run the NonlinearMPC study (two-segment arms only); it takes the paper's
            MPC ramp run and the actuation study's runs at its lag from this reproduction.

    Returns:
        The runs.
    """
    rep = Reproduction(arm=arm, t_final=t_final, control_dt=control_dt)
    for scenario in PAPER_SCENARIOS:
        rep.runs[scenario] = {}
        rep.wall_time[scenario] = {}
        for controller in paper_controllers():
            start = time.perf_counter()
            rep.runs[scenario][controller] = run_scenario(
                scenario,
                controller,
                arm=arm,
                t_final=t_final,
                control_dt=control_dt,
                physics_dt=physics_dt,
                integrator=integrator,
            )
            rep.wall_time[scenario][controller] = time.perf_counter() - start
            if progress is not None:
                progress(f"{scenario}/{controller}")
    if extended and arm.n_segments == len(PAPER_TARGET_Q):
        rep.extended = run_comparison(
            arm=arm,
            t_final=t_final,
            control_dt=control_dt,
            physics_dt=physics_dt,
            integrator=integrator,
            progress=progress,
        )
    if actuation is not None and arm.n_segments == len(PAPER_TARGET_Q):
        rep.actuation = run_actuation_study(
            actuation,
            arm=arm,
            t_final=t_final,
            control_dt=control_dt,
            integrator=integrator,
            physics_dt=physics_dt,
            progress=progress,
        )
    if nmpc and arm.n_segments == len(PAPER_TARGET_Q):
        rep.nmpc = run_nmpc_study(
            arm=arm,
            t_final=t_final,
            grasp_time=min(GRASP_TIME, t_final),
            control_dt=control_dt,
            integrator=integrator,
            known=_known_nmpc_runs(rep, physics_dt),
            progress=progress,
        )
    return rep


def _known_nmpc_runs(rep: Reproduction, physics_dt: float | None) -> dict[str, Any]:
    """The reproduction's runs the NonlinearMPC study would repeat (same settings)."""
    if physics_dt is not None:  # the study runs at the integrator's default step
        return {}
    known: dict[str, Any] = {"ramp": {"mpc": rep.runs["ramp"]["mpc"]}}
    study = rep.actuation
    if study is not None and "ramp" in study.lag.runs and LAG in study.lag.lags:
        index = study.lag.lags.index(LAG)
        known["lag"] = {
            name: runs[index].result
            for name, runs in study.lag.runs["ramp"].items()
            if runs[index].result is not None
        }
    return known


# ---- metrics --------------------------------------------------------------------------


def metrics_document(rep: Reproduction) -> dict[str, Any]:
    """The content of ``metrics.json``: settings, the paper's numbers, softmpc's numbers.

    Args:
        rep: the runs.

    Returns:
        ``{"settings": ..., "paper": PAPER_REPORTED, "target_tip_mm": ...,
        "scenarios": {scenario: {controller: metrics}}, "wall_time_s": ...}``.
    """
    first = next(iter(next(iter(rep.runs.values())).values()))
    settings = {
        "control_dt": rep.control_dt,
        "physics_dt": first.physics_dt,
        "integrator": first.integrator,
        "t_final": rep.t_final,
        "initial_state": "q = 0, dq = 0 (straight, at rest)",
        "controllers": {name: dict(CONTROLLERS[name].defaults) for name in paper_controllers()},
        "scenarios": {
            name: f"eq. {SCENARIOS[name].equation}: {SCENARIOS[name].description}"
            for name in PAPER_SCENARIOS
        },
        "arm": {
            "gravity": list(rep.arm.gravity),
            "segments": [
                {
                    "length": s.length,
                    "mass": s.mass,
                    "stiffness": s.stiffness,
                    "damping": s.damping,
                    "inertia": s.inertia,
                }
                for s in rep.arm.segments
            ],
        },
    }
    doc: dict[str, Any] = {
        "settings": json_ready(settings),
        "paper": json_ready(PAPER_REPORTED),
        "scenarios": {
            scenario: {ctrl: result_metrics(res) for ctrl, res in runs.items()}
            for scenario, runs in rep.runs.items()
        },
        "wall_time_s": json_ready(rep.wall_time),
    }
    if rep.arm.n_segments == len(PAPER_TARGET_Q):
        doc["target_tip_mm"] = {
            "q": list(PAPER_TARGET_Q),
            "paper_eq1_literal": (paper_eq1_tip(PAPER_TARGET_Q, rep.arm.lengths) * 1e3).tolist(),
            "consistent_arc": (tip_position(PAPER_TARGET_Q, rep.arm) * 1e3).tolist(),
        }
    return doc


def _fmt(values: Any) -> str:
    """Numbers for the tables: 3 decimals, or 3 significant digits below 0.001."""
    if values is None:
        return "n/a"
    if isinstance(values, (list, tuple)):
        return ", ".join(_fmt(v) for v in values)
    x = float(values)
    if x == 0.0 or abs(x) >= 1e-3 or not math.isfinite(x):
        return f"{x:.3f}"
    return f"{x:.2e}"


def metrics_markdown(doc: Mapping[str, Any]) -> str:
    """``metrics.md``: softmpc's numbers beside the paper's, as Markdown tables.

    Args:
        doc: the output of :func:`metrics_document`.
    """
    paper = doc["paper"]
    lines = [
        "# softmpc's reproduction of the paper's Sec. IV, beside the paper's numbers",
        "",
        f"Each run: {doc['settings']['t_final']:g} s from straight and at rest, control period "
        f"{doc['settings']['control_dt'] * 1e3:g} ms, plant step "
        f"{_fmt(doc['settings']['physics_dt'])} s ({doc['settings']['integrator']}).",
        "Tip errors are |tip_desired - tip| at the final time, per axis, in mm.",
        "",
        "| scenario | controller | final tip error x, y [mm] (softmpc) | (paper) "
        "| final curvature error q1, q2 [rad] | RMS curvature error [rad] | max abs τ1, τ2 [N·m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for scenario, runs in doc["scenarios"].items():
        for ctrl, m in runs.items():
            reported = paper.get(scenario, {}).get(ctrl, {}).get("tip_error_final_mm")
            lines.append(
                f"| {scenario} | {CONTROLLERS[ctrl].label if ctrl in CONTROLLERS else ctrl} "
                f"| {_fmt(m.get('tip_error_final_mm'))} "
                f"| {_fmt(reported) if reported is not None else 'not reported'} "
                f"| {_fmt(m.get('curvature_error_final_rad'))} "
                f"| {_fmt(m.get('curvature_error_rms_rad'))} "
                f"| {_fmt(m.get('tau_max_abs'))} |"
            )
    target = doc.get("target_tip_mm")
    if target is not None:
        lines += [
            "",
            f"Target tip at q = ({_fmt(target['q'])}) rad [mm]: the paper reports "
            f"({_fmt(paper['target_tip_mm_eq1'])}); the literal eq. (1) composed by softmpc "
            f"gives ({_fmt(target['paper_eq1_literal'])}); the consistent arc model that "
            f"softmpc simulates puts it at ({_fmt(target['consistent_arc'])}).",
        ]
    lines += ["", f"The paper's numbers: {paper['source']}.", ""]
    return "\n".join(lines)


# ---- writing --------------------------------------------------------------------------


def step_count(
    *,
    replays: bool = True,
    extended: bool = True,
    actuation: str | None = "quick",
    nmpc: bool = True,
) -> int:
    """Progress steps of :func:`reproduce`: runs, figures, metrics, replays, extended,
    actuation, NonlinearMPC."""
    runs = len(PAPER_SCENARIOS) * len(paper_controllers())
    more = len(CASES) * len(COMPARISON_CONTROLLERS) + 1 if extended else 0
    more += preset_runs(actuation) + 1 if actuation is not None else 0
    more += NMPC_RUNS + 1 if nmpc else 0
    return runs + 2 + (len(PAPER_SCENARIOS) if replays else 0) + more


@dataclass
class ReproductionReport:
    """What :func:`reproduce` wrote.

    Attributes:
        out: the output folder.
        files: the files written, relative paths under ``out`` made absolute.
        notes: remarks for the user (e.g. replays not written, and why).
        markdown: the content of ``metrics.md``.
        metrics: the content of ``metrics.json``.
        wall_time: total wall time [s].
    """

    out: Path
    files: list[Path]
    notes: list[str]
    markdown: str
    metrics: dict[str, Any]
    wall_time: float


def write_reproduction(
    rep: Reproduction,
    folder: str | PathLike[str],
    *,
    replays: bool = True,
    progress: Progress | None = None,
) -> tuple[list[str], list[str], dict[str, Any], str]:
    """Write the figures, metrics and replays of ``rep`` into an existing folder.

    This writes in place; :func:`reproduce` calls it on a staged folder.

    Returns:
        (relative file names written, notes, metrics document, metrics Markdown).
    """
    out = Path(folder)
    step = progress or (lambda label: None)
    written: list[str] = []
    notes: list[str] = []

    runs_dir = out / "runs"
    runs_dir.mkdir(exist_ok=True)
    for scenario, runs in rep.runs.items():
        for ctrl, res in runs.items():
            name = f"runs/{scenario}_{ctrl}.npz"
            res.save_npz(out / name)
            written.append(name)

    target = (
        paper_eq1_tip(PAPER_TARGET_Q, rep.arm.lengths)
        if rep.arm.n_segments == len(PAPER_TARGET_Q)
        else None
    )
    figures = paper_figures(
        rep.runs["ramp"], rep.runs["sine"], objective_label=REPLAY_CONTROLLER, paper_target=target
    )
    for name, fig in figures.items():
        save_figure(fig, out / name)
        written.append(name)
    step("figures")

    doc = metrics_document(rep)
    markdown = metrics_markdown(doc)
    if rep.extended is not None:
        doc["extended"] = comparison_document(rep.extended)
        markdown += "\n" + comparison_markdown(doc["extended"])
        save_figure(comparison_figure(rep.extended), out / COMPARISON_FIGURE)
        written.append(COMPARISON_FIGURE)
        step("extended comparison")
    if rep.actuation is not None:
        doc["actuation"] = actuation_document(rep.actuation)
        markdown += "\n" + actuation_markdown(doc["actuation"])
        for name, fig in actuation_figures(rep.actuation).items():
            save_figure(fig, out / name)
            written.append(name)
        step("actuation study")
    if rep.nmpc is not None:
        doc["nmpc"] = nmpc_document(rep.nmpc)
        markdown += "\n" + nmpc_markdown(doc["nmpc"])
        for name, fig in nmpc_figures(rep.nmpc).items():
            save_figure(fig, out / name)
            written.append(name)
        step("NonlinearMPC study")
    (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    (out / "metrics.md").write_text(markdown, encoding="utf-8")
    written += ["metrics.json", "metrics.md"]
    step("metrics")

    if replays:
        try:
            write_replay = viewer_write_replay()
        except MissingDependencyError as exc:
            notes.append(f"HTML replays not written: {exc}")
        else:
            for scenario, runs in rep.runs.items():
                name = f"replay_{scenario}_{REPLAY_CONTROLLER}.html"
                write_replay(runs[REPLAY_CONTROLLER], rep.arm, out / name)
                written.append(name)
                step(f"replay {scenario}")
            notes.append(
                f"the HTML replays show the {CONTROLLERS[REPLAY_CONTROLLER].label} runs "
                "(open them in a browser; no server needed)"
            )
    return written, notes, doc, markdown


def reproduce(
    out: str | PathLike[str] = "results",
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = T_FINAL,
    control_dt: float = CONTROL_DT,
    physics_dt: float | None = None,
    force: bool = False,
    replays: bool = True,
    progress: Progress | None = None,
    extended: bool = True,
    actuation: str | None = "quick",
    nmpc: bool = True,
) -> ReproductionReport:
    """Reproduce the paper's Sec. IV into the folder ``out`` (see the module docstring).

    The folder is staged: it appears complete or not at all; an existing ``out`` is
    refused before anything runs, unless ``force``, and then replaced only at the end.

    Args:
        out: the output folder.
        arm: the arm (two segments, for the paper's references).
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        physics_dt: plant step [s] (None: the simulation's default).
        force: replace an existing ``out``.
        replays: write the HTML replays (when the viewer is available).
        progress: called with a label after each step (:func:`step_count` steps).
        extended: also run and write the extended comparison (15 more runs).
        actuation: also run and write the actuation study in this preset (``"quick"``:
            :func:`softmpc.studies.actuation.preset_runs` runs; ``"full"``), or None.
        nmpc: also run and write the NonlinearMPC study.

    Returns:
        What was written.

    Raises:
        OutputExistsError: ``out`` exists and ``force`` is false.
        InvalidParameterError: ``out`` cannot be written, or bad settings.
        SimulationDiverged, ControllerError: a run failed (nothing is written then).
    """
    start = time.perf_counter()
    dest = Path(out)
    with staged_directory(dest, force=force) as tmp:
        rep = run_reproduction(
            arm=arm,
            t_final=t_final,
            control_dt=control_dt,
            physics_dt=physics_dt,
            progress=progress,
            extended=extended,
            actuation=actuation,
            nmpc=nmpc,
        )
        written, notes, doc, markdown = write_reproduction(
            rep, tmp, replays=replays, progress=progress
        )
    return ReproductionReport(
        out=dest,
        files=[dest / name for name in written],
        notes=notes,
        markdown=markdown,
        metrics=doc,
        wall_time=time.perf_counter() - start,
    )
