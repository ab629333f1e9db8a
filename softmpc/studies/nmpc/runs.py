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
  map (:class:`InverseActuator`), as :func:`~softmpc.controllers.plant_controller` builds
  both; ActuatorMPC, the lag-aware MPC of the actuation study, beside them.

Every run uses the paper's DP5 plant integrator at the 1 ms control period. The ramp and
lag runs are :func:`~softmpc.studies.run.run_scenario` runs, so in a reproduction those
another study made already (the paper's MPC on the ramp; the actuation study's runs at
T = 20 ms) are taken from its shared runs instead of repeated.
:mod:`softmpc.studies.nmpc.report` summarises a study (docs/control.md, "NonlinearMPC").
"""

from __future__ import annotations

import functools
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
from softmpc.studies.actuation.runs import finger_chambers
from softmpc.studies.grid import ScenarioRuns, run_grid
from softmpc.studies.registry import Progress

__all__ = [
    "CLEARANCE_SAMPLES",
    "GRASP_DEADLINE",
    "GRASP_DISTANCE",
    "GRASP_MARGIN",
    "GRASP_OBSTACLE_RADIUS",
    "GRASP_POINTS",
    "GRASP_RAMP_TIME",
    "GRASP_TIME",
    "GRASP_TOLERANCE",
    "LAG",
    "LAG_CONTROLLERS",
    "NMPC_CONTROLLERS",
    "NMPC_RUNS",
    "STUDY_INTEGRATOR",
    "NmpcRuns",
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
"""Runs of :func:`run_nmpc_study` (its progress steps), those taken from others included."""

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
class NmpcRuns:
    """The runs of the study.

    Attributes:
        arm: the arm.
        settings: t_final [s] (ramp and lag), grasp time [s], control_dt [s], integrator.
        runs: scenario (``ramp``, ``grasp``, ``lag``) -> controller -> result.
        wall_time: scenario -> controller -> wall time of the run [s] (None: the same run
            made earlier in the reproduction).
        grasp: the grasp's target [m], obstacle, torque box [N·m] and reference.
    """

    arm: SoftArm
    settings: dict[str, Any]
    runs: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)
    wall_time: dict[str, dict[str, float | None]] = field(default_factory=dict)
    grasp: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Grasp:
    """The grasp scenario: the plant, AnalyticMPC's reference, the two controllers."""

    dynamics: CurvatureDynamics
    reference: RampReference
    nmpc: NonlinearMPC
    mpc: Controller
    info: dict[str, Any]

    @classmethod
    def build(cls, arm: SoftArm, control_dt: float) -> _Grasp:
        """The scenario on ``arm``: its target, obstacle and torque box in ``info``."""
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
        mpc = CONTROLLERS.build("mpc", dyn, dt=control_dt, tau_min=tau_min, tau_max=tau_max)
        info = {
            "target": target,
            "obstacle": obstacle,
            "tau_min": tau_min,
            "tau_max": tau_max,
            "reference": reference,
        }
        return cls(dyn, reference, nmpc, mpc, info)

    def controller(self, name: str) -> Controller:
        """``nonlinear-mpc`` or ``mpc``."""
        return self.nmpc if name == "nonlinear-mpc" else self.mpc

    def document(self) -> dict[str, Any]:
        """``info`` and NonlinearMPC's counters of fallback and slack steps."""
        counters = {
            "fallback_steps": self.nmpc.fallback_count,
            "slack_steps": self.nmpc.slack_count,
        }
        return {**self.info, "counters": {"nonlinear-mpc": counters}}


def run_nmpc_study(
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = 3.0,
    grasp_time: float = GRASP_TIME,
    control_dt: float = 1e-3,
    integrator: str = STUDY_INTEGRATOR,
    runs: ScenarioRuns | None = None,
    progress: Progress | None = None,
) -> NmpcRuns:
    """The three scenarios (module docstring) with their controllers.

    Args:
        arm: the arm (two segments: the paper's ramp).
        t_final: simulated time of the ramp and lag runs [s].
        grasp_time: simulated time of the grasp runs [s].
        control_dt: control period [s].
        integrator: the plant integrator.
        runs: the reproduction's shared runs: a ramp or lag run made earlier with exactly
            this scenario's settings is taken from there (None: a fresh record).
        progress: called with ``"nmpc/scenario/controller"`` after each run.

    Raises:
        InvalidParameterError: an arm the paper's ramp does not fit.
        SimulationDiverged, ControllerError, SolverError: a run failed.
    """
    shared = ScenarioRuns() if runs is None else runs
    settings = {
        "t_final": t_final,
        "grasp_time": grasp_time,
        "control_dt": control_dt,
        "integrator": integrator,
        "lag_s": LAG,
    }
    lag_arm = SoftArm(segments=arm.segments, gravity=arm.gravity, actuator=finger_chambers(LAG))
    ramp_arms = {"ramp": arm, "lag": lag_arm}
    grasp = functools.cache(lambda: _Grasp.build(arm, control_dt))  # at the first grasp run

    def ramp_run(scenario: str, name: str) -> dict[str, Any]:
        return {
            "scenario": "ramp",
            "controller": name,
            "arm": ramp_arms[scenario],
            "t_final": t_final,
            "control_dt": control_dt,
            "integrator": integrator,
        }

    def run(scenario: str, name: str) -> SimulationResult:
        if scenario != "grasp":
            return shared.run(**ramp_run(scenario, name))
        return simulate(
            grasp().dynamics,
            grasp().controller(name),
            grasp().reference,
            grasp_time,
            control_dt=control_dt,
            integrator=integrator,
        )

    def known(scenario: str, name: str) -> SimulationResult | None:
        return None if scenario == "grasp" else shared.known(**ramp_run(scenario, name))

    cells = [
        *(("ramp", name) for name in NMPC_CONTROLLERS),
        *(("grasp", name) for name in NMPC_CONTROLLERS),
        *(("lag", name) for name in LAG_CONTROLLERS),
    ]
    grid = run_grid(cells, run, label="nmpc/{}/{}".format, progress=progress, known=known)
    return NmpcRuns(
        arm, settings, grid.values_nested(), grid.wall_times_nested(), grasp().document()
    )
