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
defaults; :data:`COMPARISON_CONTROLLERS` lists them and how each meets input limits.
:mod:`softmpc.studies.extended.report` turns the runs into the ``extended`` key of
``softmpc reproduce``'s ``metrics.json``, its section of ``metrics.md`` and
``extended_comparison.png``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import product

import numpy as np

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
from softmpc.studies.grid import run_grid
from softmpc.studies.registry import Progress

__all__ = [
    "CASES",
    "COMPARISON_CONTROLLERS",
    "CONTACT",
    "MISMATCH",
    "TAU_LIMIT",
    "Comparison",
    "ComparisonCase",
    "ContactForce",
    "build_controller",
    "case_limit",
    "contact_force",
    "run_comparison",
]

TAU_LIMIT = 0.1
"""The input limit of the ``limited`` case, |τ_i| ≤ 0.1 N·m [N·m]."""

MISMATCH = 1.2
"""The plant's masses and stiffnesses over the model's in the ``mismatch`` case."""

# ---- the tip force --------------------------------------------------------------------


CONTACT = ContactForce(force=(-0.1, 0.0), t_on=2.0, rise=0.1)
"""The comparison's grasp contact (:func:`contact_force`)."""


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
    return CONTACT(t)


# ---- controllers ------------------------------------------------------------------------


COMPARISON_CONTROLLERS: dict[str, str] = {
    "mpc": "clipped",
    "constrained-mpc": f"±{TAU_LIMIT} N·m in every case (QP)",
    "integral-mpc": "QP, anti-windup",
    "pid": "saturated, anti-windup",
    "computed-torque": "saturated, anti-windup",
}
"""The comparison's controllers, names of :data:`softmpc.controllers.CONTROLLERS` in table
order, and how each meets input limits (for ``metrics.json``). Each is built by the
registry with its defaults (the paper's settings for the MPCs and the PID) and shown by
its class name (:attr:`~softmpc.controllers.ControllerEntry.class_name`: three MPCs
compete) in its registry colour."""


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
        cases: the cases run, by name.
    """

    arm: SoftArm
    t_final: float
    control_dt: float
    runs: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)
    wall_time: dict[str, dict[str, float]] = field(default_factory=dict)
    cases: dict[str, ComparisonCase] = field(default_factory=dict)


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
    progress: Progress | None = None,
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
    plants = {
        name: model if case.mismatch == 1.0 else CurvatureDynamics(case.plant(arm))
        for name, case in cases.items()
    }

    def run(name: str, controller: str) -> SimulationResult:
        case = cases[name]
        return simulate(
            plants[name],
            build_controller(controller, model, control_dt, case),
            reference,
            t_final,
            control_dt=control_dt,
            physics_dt=physics_dt,
            integrator=integrator,
            f_ext=case.f_ext,
        )

    grid = run_grid(product(cases, names), run, label="{}/{}".format, progress=progress)
    return Comparison(
        arm, t_final, control_dt, grid.values_nested(), grid.wall_times_nested(), dict(cases)
    )
