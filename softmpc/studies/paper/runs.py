"""The paper's simulation study (Sec. IV): its settings, what it reports, and its runs.

:func:`run_paper` runs both scenarios of the paper, the ramp reference eq. (50) and the
sine reference eq. (52) (:data:`PAPER_SCENARIOS` of :data:`softmpc.references.SCENARIOS`),
with both controllers, those tagged ``paper`` in :data:`softmpc.controllers.CONTROLLERS`
(the analytic MPC with the weights of eq. (51) and the PID with K_p = 4, K_i = 1,
K_d = 0, built with their defaults, which are the paper's settings), for 3 s each on the
paper's arm (Table III); each run is :func:`softmpc.studies.run.run_scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product
from typing import Any

from softmpc.controllers import CONTROLLERS
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.sim.result import SimulationResult
from softmpc.studies.grid import ScenarioRuns
from softmpc.studies.registry import Progress

__all__ = [
    "CONTROL_DT",
    "PAPER_INTEGRATOR",
    "PAPER_REPORTED",
    "PAPER_SCENARIOS",
    "PAPER_TARGET_Q",
    "REPLAY_CONTROLLER",
    "T_FINAL",
    "PaperRuns",
    "paper_controllers",
    "run_paper",
]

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


@dataclass
class PaperRuns:
    """The runs of the paper's study.

    Attributes:
        arm: the arm simulated.
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        runs: scenario -> controller -> result.
        wall_time: scenario -> controller -> wall time of the run [s] (None: the same run
            made earlier in the reproduction).
    """

    arm: SoftArm
    t_final: float
    control_dt: float
    runs: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)
    wall_time: dict[str, dict[str, float | None]] = field(default_factory=dict)


def run_paper(
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = T_FINAL,
    control_dt: float = CONTROL_DT,
    physics_dt: float | None = None,
    integrator: str = PAPER_INTEGRATOR,
    runs: ScenarioRuns | None = None,
    progress: Progress | None = None,
) -> PaperRuns:
    """Run every scenario of :data:`PAPER_SCENARIOS` with every :func:`paper_controllers`.

    Args:
        arm: the arm (two segments: the paper's references).
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        physics_dt: plant step [s] (None: the integrator's default).
        integrator: the plant integrator (default :data:`PAPER_INTEGRATOR`, the paper's).
        runs: the reproduction's shared runs (None: a fresh record).
        progress: called with ``"scenario/controller"`` after each run.

    Returns:
        The runs.

    Raises:
        InvalidParameterError, SimulationDiverged, ControllerError: from
            :func:`~softmpc.studies.run.run_scenario`.
    """
    shared = ScenarioRuns() if runs is None else runs
    settings = {
        "arm": arm,
        "t_final": t_final,
        "control_dt": control_dt,
        "physics_dt": physics_dt,
        "integrator": integrator,
    }
    grid = shared.grid(
        product(PAPER_SCENARIOS, paper_controllers()),
        lambda scenario, controller: {"scenario": scenario, "controller": controller, **settings},
        label="{}/{}".format,
        progress=progress,
    )
    return PaperRuns(arm, t_final, control_dt, grid.values_nested(), grid.wall_times_nested())
