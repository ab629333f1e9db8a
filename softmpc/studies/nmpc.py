"""NonlinearMPC against the paper's MPC: the ramp, a grasp around an obstacle, lagging chambers.

:func:`run_nmpc_study` runs three scenarios on the paper's arm, each with NonlinearMPC
(registry name ``nonlinear-mpc``) and the paper's AnalyticMPC (``mpc``):

* ``ramp``: the paper's ramp (eq. (50)) tracked in curvature for 3 s, both controllers at
  their defaults, unlimited (NonlinearMPC is the drop-in ``NonlinearMPC(dyn, dt=1e-3)``).
* ``grasp``: the tip to :func:`grasp_target`, :data:`GRASP_DISTANCE` from the straight
  arm's tip, within :data:`GRASP_DEADLINE` and held, the torque limited to what the
  finger's chambers give (:meth:`InverseActuator.torque_limits` of
  ``models/pneumatic_finger.toml``: 0 to 0.15 N·m, one-sided), with the circular obstacle
  :func:`grasp_obstacle` across the path the curvatures' straight line takes. NonlinearMPC
  runs in tip mode with the obstacle, grown by :data:`GRASP_MARGIN`, on
  :data:`GRASP_POINTS` of every segment;
  AnalyticMPC tracks the straight line in curvature to the target's curvatures
  (:func:`grasp_reference`), clipped to the same box, and knows nothing of the obstacle.
* ``lag``: the paper's ramp on the finger's chambers lagging T_up = T_down =
  :data:`LAG` (the plant's state holds the pressures): NonlinearMPC on that plant, which
  commands the pressures within their box, against AnalyticMPC through the inverse static
  map (:class:`InverseActuator`), as :func:`~softmpc.studies.run.plant_controller` builds
  both; ActuatorMPC, the lag-aware MPC of the actuation study, beside them.

Every run uses the paper's DP5 plant integrator at the 1 ms control period.
:func:`run_nmpc_study` takes the reproduction's runs where it has them (the paper's MPC on
the ramp; the actuation study's runs at T = 20 ms) instead of repeating them.
:mod:`softmpc.studies.nmpc_report` summarises a study (docs/control.md, "NonlinearMPC").
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softmpc.controllers.base import Controller
from softmpc.controllers.inverse_actuator import InverseActuator
from softmpc.controllers.nonlinear_mpc import Circle, NonlinearMPC
from softmpc.controllers.registry import CONTROLLERS
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.kinematics import tip_position
from softmpc.model.plant import Plant
from softmpc.references import RampReference, ramp
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult
from softmpc.studies.actuation import finger_chambers
from softmpc.studies.run import run_scenario

__all__ = [
    "GRASP_DEADLINE",
    "GRASP_DISTANCE",
    "GRASP_MARGIN",
    "GRASP_OBSTACLE_RADIUS",
    "GRASP_POINTS",
    "GRASP_RAMP_TIME",
    "GRASP_TIME",
    "LAG",
    "LAG_CONTROLLERS",
    "NMPC_CONTROLLERS",
    "NMPC_RUNS",
    "STUDY_INTEGRATOR",
    "NmpcStudy",
    "grasp_limits",
    "grasp_obstacle",
    "grasp_reference",
    "grasp_target",
    "run_nmpc_study",
]

STUDY_INTEGRATOR = "dp5"
"""The plant integrator of every run (the paper's, as ``softmpc reproduce``)."""

NMPC_CONTROLLERS = ("nonlinear-mpc", "mpc")
"""The two controllers of every scenario: NonlinearMPC and the paper's AnalyticMPC."""

LAG_CONTROLLERS = ("nonlinear-mpc", "mpc", "actuator-mpc")
"""The lag scenario's controllers (ActuatorMPC: the actuation study's lag-aware MPC)."""

NMPC_RUNS = 2 * len(NMPC_CONTROLLERS) + len(LAG_CONTROLLERS)
"""Runs of :func:`run_nmpc_study` (its progress steps), those taken as known included."""

GRASP_DISTANCE = 0.04
"""The grasp target's distance from the straight arm's tip [m]."""

GRASP_DEADLINE = 0.5
"""The grasp must reach its target (within :data:`GRASP_TOLERANCE`) by this time [s]."""

GRASP_TOLERANCE = 1e-3
"""The tip is on the target when within this distance of it [m]."""

GRASP_TIME = 1.0
"""Simulated time of a grasp run [s]: the reach and half a second of hold."""

GRASP_RAMP_TIME = 0.25
"""AnalyticMPC's reference goes from straight to the target's curvatures over this [s]."""

GRASP_OBSTACLE_RADIUS = 0.004
"""The grasp obstacle's radius [m]."""

GRASP_OBSTACLE_OFFSET = 0.001
"""The obstacle's centre lies this far outwards (away from the base) of the curvatures'
straight line's tip path at its middle [m]: no route passes outside it (beyond the arm's
reach), the tip must pass inside, the tip segment bent more than the base segment."""

GRASP_MARGIN = 0.001
"""NonlinearMPC keeps its points this much further off the obstacle than its radius [m]:
the constraint holds at the nodes, 5 ms apart, and the tip moves up to ~2 mm between two
(without the margin the arm grazed the obstacle by 0.36 mm, docs/control.md)."""

GRASP_POINTS = (0.5, 1.0)
"""Where on every segment NonlinearMPC keeps its points off the obstacle (arc fractions)."""

LAG = 0.02
"""The lag scenario's chamber time constant T_up = T_down [s]."""

CLEARANCE_SAMPLES = 32
"""Arc points per segment at which a run's clearance of the obstacle is measured."""

Progress = Callable[[str], None]


def _target_curvature(arm: SoftArm) -> float:
    """a with |tip(a, …, a) − tip(0)| = :data:`GRASP_DISTANCE` (bisection; bending +x)."""
    start = tip_position(np.zeros(arm.n_segments), arm)
    low, high = 0.0, 1.5
    for _ in range(80):
        mid = 0.5 * (low + high)
        far = np.linalg.norm(tip_position(np.full(arm.n_segments, mid), arm) - start)
        low, high = (mid, high) if far < GRASP_DISTANCE else (low, mid)
    return 0.5 * (low + high)


def grasp_reference(arm: SoftArm = PAPER_ARM) -> RampReference:
    """AnalyticMPC's reference: straight to q* = (a, …, a) over :data:`GRASP_RAMP_TIME`.

    q* bends every segment equally and puts the tip :data:`GRASP_DISTANCE` from the
    straight arm's (:func:`grasp_target`).
    """
    a = _target_curvature(arm)
    return ramp(np.zeros(arm.n_segments), np.full(arm.n_segments, a), 0.0, GRASP_RAMP_TIME)


def grasp_target(arm: SoftArm = PAPER_ARM) -> np.ndarray:
    """The grasp's tip target [m], shape (2,): the tip at q* of :func:`grasp_reference`."""
    return tip_position(grasp_reference(arm)(GRASP_RAMP_TIME), arm)


def grasp_obstacle(arm: SoftArm = PAPER_ARM) -> Circle:
    """The obstacle: a circle across the tip's path along the curvatures' straight line.

    Centred :data:`GRASP_OBSTACLE_OFFSET` outwards of that path's middle (tip(q*/2)),
    radius :data:`GRASP_OBSTACLE_RADIUS`.
    """
    middle = tip_position(0.5 * grasp_reference(arm)(GRASP_RAMP_TIME), arm)
    outwards = middle / np.linalg.norm(middle)
    return Circle(middle + GRASP_OBSTACLE_OFFSET * outwards, GRASP_OBSTACLE_RADIUS)


def grasp_limits(arm: SoftArm = PAPER_ARM) -> tuple[np.ndarray, np.ndarray]:
    """The torque box of the finger's chambers on ``arm`` (τ_min, τ_max) [N·m]."""
    dyn = CurvatureDynamics(arm)
    plant = Plant(dyn, finger_chambers(0.0))
    return InverseActuator(CONTROLLERS.build("mpc", dyn, dt=1e-3), plant).torque_limits()


@dataclass
class NmpcStudy:
    """The runs of the study.

    Attributes:
        arm: the arm.
        settings: t_final [s] (ramp and lag), grasp time [s], control_dt [s], integrator.
        runs: scenario (``ramp``, ``grasp``, ``lag``) -> controller -> result.
        wall_time: scenario -> controller -> wall time of the run [s] (None: taken from
            the reproduction).
        grasp: the grasp's target [m], obstacle, torque box [N·m] and reference.
    """

    arm: SoftArm
    settings: dict[str, Any]
    runs: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)
    wall_time: dict[str, dict[str, float | None]] = field(default_factory=dict)
    grasp: dict[str, Any] = field(default_factory=dict)


def _grasp_runs(
    arm: SoftArm, control_dt: float, integrator: str, grasp_time: float
) -> tuple[dict[str, tuple[SimulationResult, float]], dict[str, Any]]:
    target, obstacle = grasp_target(arm), grasp_obstacle(arm)
    tau_min, tau_max = grasp_limits(arm)
    reference = grasp_reference(arm)
    dyn = CurvatureDynamics(arm)
    nmpc = NonlinearMPC(
        dyn,
        dt=control_dt,
        tip_target=target,
        u_min=tau_min,
        u_max=tau_max,
        obstacles=[Circle(obstacle.centre, obstacle.radius + GRASP_MARGIN)],
        point_fractions=GRASP_POINTS,
    )
    controllers: dict[str, Controller] = {
        "nonlinear-mpc": nmpc,
        "mpc": CONTROLLERS.build("mpc", dyn, dt=control_dt, tau_min=tau_min, tau_max=tau_max),
    }
    runs = {}
    for name, controller in controllers.items():
        start = time.perf_counter()
        result = simulate(
            dyn, controller, reference, grasp_time, control_dt=control_dt, integrator=integrator
        )
        runs[name] = (result, time.perf_counter() - start)
    info = {
        "target": target,
        "obstacle": obstacle,
        "tau_min": tau_min,
        "tau_max": tau_max,
        "reference": reference,
        "counters": {
            "nonlinear-mpc": {
                "fallback_steps": nmpc.fallback_count,
                "slack_steps": nmpc.slack_count,
            }
        },
    }
    return runs, info


def run_nmpc_study(
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = 3.0,
    grasp_time: float = GRASP_TIME,
    control_dt: float = 1e-3,
    integrator: str = STUDY_INTEGRATOR,
    known: Mapping[str, Mapping[str, SimulationResult]] | None = None,
    progress: Progress | None = None,
) -> NmpcStudy:
    """The three scenarios (module docstring) with their controllers.

    Args:
        arm: the arm (two segments: the paper's ramp).
        t_final: simulated time of the ramp and lag runs [s].
        grasp_time: simulated time of the grasp runs [s].
        control_dt: control period [s].
        integrator: the plant integrator.
        known: runs already made with exactly this scenario's settings, scenario ->
            controller -> result (``ramp``: the reproduction's; ``lag``: the actuation
            study's at T = :data:`LAG`); they are used instead of running again.
        progress: called with ``"nmpc/scenario/controller"`` after each run.

    Raises:
        InvalidParameterError: an arm the paper's ramp does not fit.
        SimulationDiverged, ControllerError, SolverError: a run failed.
    """
    known = {} if known is None else known
    settings = {
        "t_final": t_final,
        "grasp_time": grasp_time,
        "control_dt": control_dt,
        "integrator": integrator,
        "lag_s": LAG,
    }
    study = NmpcStudy(arm=arm, settings=settings)
    lag_arm = SoftArm(segments=arm.segments, gravity=arm.gravity, actuator=finger_chambers(LAG))
    plan: dict[str, tuple[SoftArm, tuple[str, ...]]] = {
        "ramp": (arm, NMPC_CONTROLLERS),
        "lag": (lag_arm, LAG_CONTROLLERS),
    }
    for scenario in ("ramp", "grasp", "lag"):
        study.runs[scenario], study.wall_time[scenario] = {}, {}
        if scenario == "grasp":
            grasp, study.grasp = _grasp_runs(arm, control_dt, integrator, grasp_time)
            for name, (result, wall) in grasp.items():
                study.runs[scenario][name], study.wall_time[scenario][name] = result, wall
                if progress is not None:
                    progress(f"nmpc/grasp/{name}")
            continue
        run_arm, names = plan[scenario]
        for name in names:
            given = known.get(scenario, {}).get(name)
            if given is not None:
                study.runs[scenario][name], study.wall_time[scenario][name] = given, None
            else:
                start = time.perf_counter()
                study.runs[scenario][name] = run_scenario(
                    "ramp",
                    name,
                    arm=run_arm,
                    t_final=t_final,
                    control_dt=control_dt,
                    integrator=integrator,
                )
                study.wall_time[scenario][name] = time.perf_counter() - start
            if progress is not None:
                progress(f"nmpc/{scenario}/{name}")
    return study
