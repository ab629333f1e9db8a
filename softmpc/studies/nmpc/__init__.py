"""NonlinearMPC against the paper's MPC: the ramp, a grasp around an obstacle, lagging chambers.

``runs`` holds the scenarios (the grasp's target, obstacle and torque box) and
:func:`run_nmpc_study`; ``report`` the study's ``nmpc`` key of ``metrics.json``, its
Markdown and its figures; ``study`` registers it in :data:`softmpc.studies.STUDIES` as
``nmpc`` (docs/control.md, "NonlinearMPC").
"""

from softmpc.studies.nmpc.report import (
    GRASP_FIGURE,
    TRACKING_FIGURE,
    grasp_clearance,
    nmpc_document,
    nmpc_figures,
    nmpc_markdown,
    reach_time,
)
from softmpc.studies.nmpc.runs import (
    CLEARANCE_SAMPLES,
    GRASP_DEADLINE,
    GRASP_DISTANCE,
    GRASP_MARGIN,
    GRASP_OBSTACLE_RADIUS,
    GRASP_POINTS,
    GRASP_RAMP_TIME,
    GRASP_TIME,
    GRASP_TOLERANCE,
    LAG,
    LAG_CONTROLLERS,
    NMPC_CONTROLLERS,
    NMPC_RUNS,
    STUDY_INTEGRATOR,
    NmpcRuns,
    grasp_limits,
    grasp_obstacle,
    grasp_reference,
    grasp_target,
    run_nmpc_study,
)
from softmpc.studies.nmpc.study import NmpcStudy

__all__ = [
    "CLEARANCE_SAMPLES",
    "GRASP_DEADLINE",
    "GRASP_DISTANCE",
    "GRASP_FIGURE",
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
    "TRACKING_FIGURE",
    "NmpcRuns",
    "NmpcStudy",
    "grasp_clearance",
    "grasp_limits",
    "grasp_obstacle",
    "grasp_reference",
    "grasp_target",
    "nmpc_document",
    "nmpc_figures",
    "nmpc_markdown",
    "reach_time",
    "run_nmpc_study",
]
