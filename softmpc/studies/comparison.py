"""Beyond the paper: every controller on the ramp under input limits, mismatch and a tip force.

:func:`run_comparison` runs the paper's ramp reference (eq. 50) for 3 s on the paper's arm
with five controllers, in three cases (:data:`CASES`):

* ``limited``: τ limited to ±:data:`TAU_LIMIT` N·m on every controller. AnalyticMPC's
  output is *clipped* (its law does not know the limits); ConstrainedMPC and IntegralMPC
  respect them through the QP; PID and ComputedTorque are saturated with anti-windup.
* ``mismatch``: the plant's masses and stiffnesses are :data:`MISMATCH` × the controllers'
  model (``arm.scaled(mass=1.2, stiffness=1.2)``); no limits.
* ``tip_force``: the nominal plant with the contact force :func:`contact_force` at the
  tip during the grasp (hold) phase of the ramp; no limits.

ConstrainedMPC runs with its ±:data:`TAU_LIMIT` N·m limits in every case (it is the MPC
for a real actuator; at the final hold the limits are inactive). The controllers are
names of the controller registry :data:`softmpc.controllers.CONTROLLERS`, built with their
defaults; :data:`COMPARISON_CONTROLLERS` lists them and how each is shown.
:func:`comparison_document` gives the metrics as a JSON-ready dict (the ``extended`` key
of ``softmpc reproduce``'s ``metrics.json``), :func:`comparison_markdown` the table
appended to ``metrics.md``, and :func:`comparison_figure` the figure
(``extended_comparison.png``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc.analysis.metrics import compute_metrics
from softmpc.controllers import CONTROLLERS
from softmpc.controllers.base import Controller, Reference
from softmpc.controllers.registry import require_torque_input
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.references import paper_ramp
from softmpc.sim.disturbances import ContactForce
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "CASES",
    "COMPARISON_CONTROLLERS",
    "COMPARISON_FIGURE",
    "MISMATCH",
    "TAU_LIMIT",
    "Comparison",
    "ComparisonCase",
    "ComparisonStyle",
    "ContactForce",
    "build_controller",
    "case_limit",
    "comparison_document",
    "comparison_figure",
    "comparison_markdown",
    "contact_force",
    "run_comparison",
]

COMPARISON_FIGURE = "extended_comparison.png"
"""The file name of :func:`comparison_figure` in ``softmpc reproduce``'s output folder."""

TAU_LIMIT = 0.1
"""The input limit of the ``limited`` case, |τ_i| ≤ 0.1 N·m [N·m]."""

MISMATCH = 1.2
"""The plant's masses and stiffnesses over the model's in the ``mismatch`` case."""

# ---- the tip force --------------------------------------------------------------------


_CONTACT = ContactForce(force=(-0.1, 0.0), t_on=2.0, rise=0.1)


def contact_force(t: float) -> np.ndarray:
    """The comparison's grasp contact: 0.1 N against the bending (−x) from t = 2 s.

    The ramp reference (eq. 50) reaches its target at 1.5 s; from 2.0 s the tip presses on
    an object that pushes back along −x with 0.1 N, built up over 0.1 s (raised cosine)
    and held to the end. It enters the plant as J_tipᵀ f in eq. (2).

    Args:
        t: time [s].

    Returns:
        (f_x, f_y), shape (2,), [N].
    """
    return _CONTACT(t)


# ---- controllers ------------------------------------------------------------------------


@dataclass(frozen=True)
class ComparisonStyle:
    """How the comparison shows one registered controller.

    Attributes:
        label: its name in the table and the figure (the class name: three MPCs compete).
        color: the figure's line colour.
        limits: how it meets input limits (for ``metrics.json``).
    """

    label: str
    color: str
    limits: str


COMPARISON_CONTROLLERS: dict[str, ComparisonStyle] = {
    "mpc": ComparisonStyle("AnalyticMPC", "tab:blue", "clipped"),
    "constrained-mpc": ComparisonStyle(
        "ConstrainedMPC", "tab:cyan", f"±{TAU_LIMIT} N·m in every case (QP)"
    ),
    "integral-mpc": ComparisonStyle("IntegralMPC", "tab:purple", "QP, anti-windup"),
    "pid": ComparisonStyle("PID", "tab:red", "saturated, anti-windup"),
    "computed-torque": ComparisonStyle("ComputedTorque", "tab:green", "saturated, anti-windup"),
}
"""The comparison's controllers, names of :data:`softmpc.controllers.CONTROLLERS` in table
order, and how each is shown. Each is built by the registry with its defaults (the paper's
settings for the MPCs and the PID)."""


def _label(name: str) -> str:
    style = COMPARISON_CONTROLLERS.get(name)
    return style.label if style is not None else CONTROLLERS[name].label


def case_limit(controller: str, case: ComparisonCase) -> float | None:
    """The symmetric input limit [N·m] ``controller`` runs with in ``case``, or None.

    The case's limit; a controller that needs limits (tag ``needs-limits``:
    ConstrainedMPC) keeps ±:data:`TAU_LIMIT` in the cases without.
    """
    if case.limit is None and "needs-limits" in CONTROLLERS[controller].tags:
        return TAU_LIMIT
    return case.limit


def build_controller(
    controller: str, model: CurvatureDynamics, control_dt: float, case: ComparisonCase
) -> Controller:
    """A fresh registered ``controller`` on ``model`` for ``case`` (:func:`case_limit`)."""
    limit = case_limit(controller, case)
    if limit is None:
        return CONTROLLERS.build(controller, model, dt=control_dt)
    return CONTROLLERS.build(controller, model, dt=control_dt, tau_min=-limit, tau_max=limit)


# ---- cases ------------------------------------------------------------------------------


@dataclass(frozen=True)
class ComparisonCase:
    """One column of the comparison.

    Attributes:
        name: short name.
        description: one line, for the table.
        mismatch: the plant's masses and stiffnesses over the model's.
        f_ext: the tip force (None, or t -> (2,) [N]).
        limit: the symmetric input limit [N·m], or None.
    """

    name: str
    description: str
    mismatch: float = 1.0
    f_ext: Callable[[float], np.ndarray] | None = None
    limit: float | None = None

    def plant(self, arm: SoftArm) -> SoftArm:
        """The plant's arm for the controllers' model ``arm``."""
        if self.mismatch == 1.0:
            return arm
        return arm.scaled(mass=self.mismatch, stiffness=self.mismatch)


CASES: dict[str, ComparisonCase] = {
    "limited": ComparisonCase(
        "limited", f"τ limited to ±{TAU_LIMIT} N·m (AnalyticMPC clipped)", limit=TAU_LIMIT
    ),
    "mismatch": ComparisonCase(
        "mismatch",
        f"plant masses and stiffnesses × {MISMATCH} (no limits)",
        mismatch=MISMATCH,
    ),
    "tip_force": ComparisonCase(
        "tip_force",
        "tip contact 0.1 N along −x from t = 2 s (no limits)",
        f_ext=contact_force,
    ),
}
"""Case name -> :class:`ComparisonCase`."""

# ---- running ------------------------------------------------------------------------------


@dataclass
class Comparison:
    """The runs of the comparison.

    Attributes:
        arm: the controllers' model arm (the plant is derived per case).
        t_final: simulated time [s].
        control_dt: control period [s].
        runs: case -> controller -> result.
        wall_time: case -> controller -> wall time of the run [s].
    """

    arm: SoftArm
    t_final: float
    control_dt: float
    runs: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)
    wall_time: dict[str, dict[str, float]] = field(default_factory=dict)


def run_comparison(
    *,
    arm: SoftArm = PAPER_ARM,
    reference: Reference = paper_ramp,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    physics_dt: float | None = None,
    integrator: str | None = None,
    cases: Mapping[str, ComparisonCase] | None = None,
    controllers: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> Comparison:
    """Run every controller in every case, from straight and at rest.

    Args:
        arm: the controllers' model (and the nominal plant).
        reference: t -> q_d (default: the paper's ramp, eq. 50).
        t_final: simulated time [s].
        control_dt: control period [s].
        physics_dt: plant step [s] (None: the integrator's default).
        integrator: the plant integrator (None: the simulation's default).
        cases: the cases (default :data:`CASES`).
        controllers: registered controller names (default: those of
            :data:`COMPARISON_CONTROLLERS`), each built by :func:`build_controller`.
        progress: called with ``"case/controller"`` after each run.

    Returns:
        The runs.

    Raises:
        InvalidParameterError: no cases or no controllers, or an unknown controller name.
        SimulationDiverged, ControllerError, SolverError: a run failed.
    """
    cases = CASES if cases is None else cases
    names = list(COMPARISON_CONTROLLERS if controllers is None else controllers)
    if not cases or not names:
        raise InvalidParameterError(
            f"the comparison needs at least one case and one controller, got "
            f"{len(cases)} cases and {len(names)} controllers"
        )
    for ctrl_name in names:
        CONTROLLERS[ctrl_name]  # an unknown name fails before any run
    require_torque_input(arm)
    model = CurvatureDynamics(arm)
    comp = Comparison(arm=arm, t_final=t_final, control_dt=control_dt)
    for name, case in cases.items():
        plant = model if case.mismatch == 1.0 else CurvatureDynamics(case.plant(arm))
        comp.runs[name], comp.wall_time[name] = {}, {}
        for ctrl_name in names:
            start = time.perf_counter()
            comp.runs[name][ctrl_name] = simulate(
                plant,
                build_controller(ctrl_name, model, control_dt, case),
                reference,
                t_final,
                control_dt=control_dt,
                physics_dt=physics_dt,
                integrator=integrator,
                f_ext=case.f_ext,
            )
            comp.wall_time[name][ctrl_name] = time.perf_counter() - start
            if progress is not None:
                progress(f"{name}/{ctrl_name}")
    return comp


# ---- the table --------------------------------------------------------------------------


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


def comparison_document(
    comp: Comparison, cases: Mapping[str, ComparisonCase] | None = None
) -> dict[str, Any]:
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
    cases = CASES if cases is None else cases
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
                    "f_ext": None if case.f_ext is None else repr(_CONTACT),
                }
                for name, case in cases.items()
                if name in comp.runs
            },
            "controllers": {name: _controller_settings(name) for name in first_runs},
        },
        "cases": {
            name: {
                ctrl: _run_summary(res, cases[name].limit if name in cases else None)
                for ctrl, res in runs.items()
            }
            for name, runs in comp.runs.items()
        },
        "wall_time_s": {name: dict(times) for name, times in comp.wall_time.items()},
    }


def _controller_settings(name: str) -> dict[str, Any]:
    style = COMPARISON_CONTROLLERS.get(name)
    limits = {} if style is None else {"limits": style.limits}
    return {"label": _label(name), **limits, **CONTROLLERS[name].defaults}


def _num(x: float | None) -> str:
    if x is None:
        return "n/a"
    if x == 0.0 or 1e-3 <= abs(x) < 1e4:
        return f"{x:.3f}" if abs(x) < 100 else f"{x:.0f}"
    return f"{x:.2e}"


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
    for name, case in settings["cases"].items():
        lines += [
            f"### {name}: {case['description']}",
            "",
            "| controller | final tip error [mm] | x, y [mm] | final curvature error "
            "q1, q2 [rad] | RMS curvature error [rad] | max abs τ1, τ2 [N·m] |"
            + (" steps at limit |" if case["limit_Nm"] is not None else ""),
            "|---|---|---|---|---|---|" + ("---|" if case["limit_Nm"] is not None else ""),
        ]
        for ctrl, s in doc["cases"][name].items():
            row = (
                f"| {labels.get(ctrl, ctrl)} | {_num(s['tip_error_final_norm_mm'])} "
                f"| {', '.join(_num(v) for v in s['tip_error_final_mm'])} "
                f"| {', '.join(_num(v) for v in s['curvature_error_final_rad'])} "
                f"| {_num(s['curvature_error_rms_rad'])} "
                f"| {', '.join(_num(v) for v in s['tau_max_abs'])} |"
            )
            if case["limit_Nm"] is not None:
                row += f" {100 * s['saturated_fraction']:.1f} % |"
            lines.append(row)
        lines.append("")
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
        case = CASES.get(name)
        top, bottom = axes[0][col], axes[1][col]
        for ctrl, res in comp.runs[name].items():
            known = COMPARISON_CONTROLLERS.get(ctrl)
            style = {"label": _label(ctrl), "linewidth": 1.0}
            if known is not None:
                style["color"] = known.color
            error_mm = np.linalg.norm(res.tip - res.tip_ref, axis=1) * 1e3
            top.semilogy(res.t, np.maximum(error_mm, 1e-9), **style)
            bottom.plot(res.t, res.tau[:, 0], **style)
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
