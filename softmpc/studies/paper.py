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
  :mod:`softmpc.viz.viewer` is available;
* the raw runs (``runs/<scenario>_<controller>.npz``);
* unless ``extended=False``, the extended comparison beyond the paper
  (:mod:`softmpc.studies.comparison`, docs/control.md "Beyond the paper"): every controller on the
  ramp under input limits, model mismatch and a tip force, as ``extended_comparison.png``,
  a section appended to ``metrics.md`` and the ``extended`` key of ``metrics.json``.

The folder is written under a temporary name next to its destination and renamed into
place only when complete (:func:`softmpc._atomic.staged_directory`).

The scenarios and controllers are registries (:data:`SCENARIOS`, :data:`CONTROLLERS`);
the command line's ``run`` and ``view`` take their names from there.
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

import numpy as np

from softmpc._atomic import staged_directory, staged_file
from softmpc.analysis.metrics import compute_metrics
from softmpc.analysis.plots import (
    control_input_figure,
    curvature_error_figure,
    curvature_figure,
    objective_figure,
    paper_figures,
    save_figure,
    tip_path_figure,
)
from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.controllers.base import Controller, Reference
from softmpc.controllers.pid import PID
from softmpc.errors import InvalidParameterError, MissingDependencyError
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.kinematics import paper_eq1_tip, tip_position
from softmpc.references import paper_ramp, paper_sine
from softmpc.sim.loop import SimulationResult, simulate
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

__all__ = [
    "CONTROLLERS",
    "PAPER_REPORTED",
    "PAPER_TARGET_Q",
    "REPLAY_CONTROLLER",
    "SCENARIOS",
    "ControllerSpec",
    "Reproduction",
    "ReproductionReport",
    "Scenario",
    "metrics_document",
    "metrics_markdown",
    "reproduce",
    "result_metrics",
    "run_reproduction",
    "run_scenario",
    "step_count",
    "write_replay_file",
    "write_reproduction",
    "write_run",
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
which is the literal composition of eq. (1) at q = (0.35, 0.45) (PAPER-NOTES item 1).
They are the paper's results, shown beside softmpc's; they are not expected outputs."""

CONTROL_DT = 1e-3
"""The paper's sampling time Δt [s] (Sec. IV)."""

T_FINAL = 3.0
"""Simulated time of each scenario [s] (PAPER-NOTES item 10)."""

# ---- the registries ---------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """A reference of the paper's study.

    Attributes:
        name: short name (``ramp``).
        reference: t [s] -> q_d, shape (2,), [rad].
        equation: the paper's equation number.
        description: one line.
    """

    name: str
    reference: Reference
    equation: str
    description: str


SCENARIOS: dict[str, Scenario] = {
    "ramp": Scenario(
        "ramp", paper_ramp, "(50)", "step to 0.1 rad, ramps to (0.35, 0.45) rad over 0.5-1.5 s"
    ),
    "sine": Scenario("sine", paper_sine, "(52)", "q1 = q2 = 30° + 10° sin(4πt), 2 Hz"),
}
"""Scenario name -> :class:`Scenario`."""


@dataclass(frozen=True)
class ControllerSpec:
    """A controller of the paper's study: how to build it and with which settings.

    Attributes:
        label: the name in figures and tables.
        settings: keyword arguments of ``build`` (the paper's values, Sec. IV).
        build: ``build(dyn, control_dt, **settings) -> Controller``.
    """

    label: str
    settings: Mapping[str, Any]
    build: Callable[..., Controller]

    def make(self, dyn: CurvatureDynamics, control_dt: float = CONTROL_DT) -> Controller:
        """A fresh controller for the model ``dyn`` at the control period [s]."""
        return self.build(dyn, control_dt, **self.settings)


def _build_mpc(dyn: CurvatureDynamics, control_dt: float, **settings: Any) -> Controller:
    return AnalyticMPC(dyn, dt=control_dt, **settings)


def _build_pid(dyn: CurvatureDynamics, control_dt: float, **settings: Any) -> Controller:
    del dyn  # model-free
    return PID(dt=control_dt, **settings)


CONTROLLERS: dict[str, ControllerSpec] = {
    "mpc": ControllerSpec(
        "MPC",
        {"horizon": 2, "control_horizon": 2, "psi_q": (800.0, 100.0), "psi_tau": (5.0, 0.1)},
        _build_mpc,
    ),
    "pid": ControllerSpec("PID", {"kp": 4.0, "ki": 1.0, "kd": 0.0}, _build_pid),
}
"""Controller name -> :class:`ControllerSpec` with the paper's settings (m = p = 2,
eq. (51); PID K_p = 4, K_i = 1, K_d = 0)."""

REPLAY_CONTROLLER = "mpc"
"""The controller whose run of each scenario is written as an HTML replay."""


def _lookup(registry: Mapping[str, Any], name: str, what: str) -> Any:
    if name not in registry:
        raise InvalidParameterError(f"{what} must be one of {sorted(registry)}, got {name!r}")
    return registry[name]


# ---- running --------------------------------------------------------------------------


def run_scenario(
    scenario: str,
    controller: str,
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = T_FINAL,
    control_dt: float = CONTROL_DT,
    physics_dt: float | None = None,
) -> SimulationResult:
    """One closed-loop run of the paper's study.

    Args:
        scenario: a key of :data:`SCENARIOS` (``ramp``, ``sine``).
        controller: a key of :data:`CONTROLLERS` (``mpc``, ``pid``).
        arm: the arm (plant and, for MPC, model); two segments for the paper's references.
        t_final: simulated time [s].
        control_dt: control period [s].
        physics_dt: plant step [s] (None: :func:`softmpc.sim.loop.default_physics_step`).

    Returns:
        The run, from straight and at rest.

    Raises:
        InvalidParameterError: an unknown scenario or controller name, an arm whose
            number of segments is not the reference's, or bad times.
        SimulationDiverged, ControllerError: from :func:`softmpc.simulate`.
    """
    spec: Scenario = _lookup(SCENARIOS, scenario, "scenario")
    ctrl: ControllerSpec = _lookup(CONTROLLERS, controller, "controller")
    size = np.shape(spec.reference(0.0))[0]
    if size != arm.n_segments:
        raise InvalidParameterError(
            f"the {scenario} scenario (eq. {spec.equation}) is for {size} segments, "
            f"got an arm with {arm.n_segments}"
        )
    dyn = CurvatureDynamics(arm)
    return simulate(
        dyn,
        ctrl.make(dyn, control_dt),
        spec.reference,
        t_final,
        control_dt=control_dt,
        physics_dt=physics_dt,
    )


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
    """

    arm: SoftArm
    t_final: float
    control_dt: float
    runs: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)
    wall_time: dict[str, dict[str, float]] = field(default_factory=dict)
    extended: Comparison | None = None


def run_reproduction(
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = T_FINAL,
    control_dt: float = CONTROL_DT,
    physics_dt: float | None = None,
    progress: Progress | None = None,
    extended: bool = True,
) -> Reproduction:
    """Run every scenario of :data:`SCENARIOS` with every controller of :data:`CONTROLLERS`.

    Args:
        arm: the arm.
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        physics_dt: plant step [s] (None: the simulation's default).
        progress: called with a label after each run (e.g. to advance a progress bar).
        extended: also run the extended comparison (two-segment arms only).

    Returns:
        The runs.
    """
    rep = Reproduction(arm=arm, t_final=t_final, control_dt=control_dt)
    for scenario in SCENARIOS:
        rep.runs[scenario] = {}
        rep.wall_time[scenario] = {}
        for controller in CONTROLLERS:
            start = time.perf_counter()
            rep.runs[scenario][controller] = run_scenario(
                scenario,
                controller,
                arm=arm,
                t_final=t_final,
                control_dt=control_dt,
                physics_dt=physics_dt,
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
            progress=progress,
        )
    return rep


# ---- metrics --------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    """A JSON-ready copy: arrays to lists, NumPy scalars to Python numbers."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def result_metrics(result: SimulationResult) -> dict[str, Any]:
    """:func:`softmpc.analysis.metrics.compute_metrics` of a run, as JSON-ready values."""
    plain: dict[str, Any] = _plain(compute_metrics(result))
    return plain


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
        "controllers": {name: dict(spec.settings) for name, spec in CONTROLLERS.items()},
        "scenarios": {name: f"eq. {s.equation}: {s.description}" for name, s in SCENARIOS.items()},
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
        "settings": _plain(settings),
        "paper": _plain(PAPER_REPORTED),
        "scenarios": {
            scenario: {ctrl: result_metrics(res) for ctrl, res in runs.items()}
            for scenario, runs in rep.runs.items()
        },
        "wall_time_s": _plain(rep.wall_time),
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


def step_count(*, replays: bool = True, extended: bool = True) -> int:
    """Progress steps of :func:`reproduce`: runs, figures, metrics, replays, extended."""
    runs = len(SCENARIOS) * len(CONTROLLERS)
    more = len(CASES) * len(COMPARISON_CONTROLLERS) + 1 if extended else 0
    return runs + 2 + (len(SCENARIOS) if replays else 0) + more


def _viewer_write_replay() -> Callable[..., Path]:
    """softmpc.viz.viewer.write_replay, or MissingDependencyError naming what is missing."""
    try:
        from softmpc.viz.viewer import write_replay
    except ImportError as exc:  # the viewer module or meshcat is not installed
        raise MissingDependencyError(f"HTML replays need softmpc.viz.viewer: {exc}") from exc
    return write_replay


def write_replay_file(
    result: SimulationResult, arm: SoftArm, path: str | PathLike[str], *, force: bool = False
) -> Path:
    """Write one run's HTML replay atomically (:func:`softmpc.viz.viewer.write_replay`).

    Raises:
        MissingDependencyError: the viewer is not available.
        OutputExistsError: ``path`` exists and ``force`` is false.
    """
    write_replay = _viewer_write_replay()
    dest = Path(path)
    with staged_file(dest, force=force) as tmp:
        write_replay(result, arm, tmp)
    return dest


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
    (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    (out / "metrics.md").write_text(markdown, encoding="utf-8")
    written += ["metrics.json", "metrics.md"]
    step("metrics")

    if replays:
        try:
            write_replay = _viewer_write_replay()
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


def write_run(
    result: SimulationResult,
    out: str | PathLike[str],
    *,
    name: str = "run",
    label: str = "run",
    force: bool = False,
) -> list[Path]:
    """Save one run into the folder ``out`` (staged): ``<name>.npz`` and its figures.

    Figures: ``curvature_segment<i>.png`` for each segment, ``curvature_error.png``,
    ``control_input.png``, ``tip_path.png``, and ``objective.png`` when the run has one.

    Args:
        result: the run.
        out: the output folder.
        name: the stem of the ``.npz`` file.
        label: the run's name in the legends (``mpc``/``pid`` get their colours).
        force: replace an existing ``out``.

    Returns:
        The files written.
    """
    dest = Path(out)
    runs = {label: result}
    figures = {
        f"curvature_segment{i + 1}.png": curvature_figure(runs, i + 1) for i in range(result.n)
    }
    figures["curvature_error.png"] = curvature_error_figure(runs)
    figures["control_input.png"] = control_input_figure(runs)
    figures["tip_path.png"] = tip_path_figure(runs)
    if result.objective is not None:
        figures["objective.png"] = objective_figure(result, label=label)
    names = [f"{name}.npz"]
    with staged_directory(dest, force=force) as tmp:
        result.save_npz(tmp / names[0])
        for fname, fig in figures.items():
            save_figure(fig, tmp / fname)
            names.append(fname)
    return [dest / n for n in names]
