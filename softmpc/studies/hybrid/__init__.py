"""A Panda carrying the paper's finger: the arm's motion as a disturbance, and reaching with both.

``scenarios`` holds the robot, its trajectories and the carry and reach scenarios (and
:func:`run_robot`, what ``softmpc run --robot`` runs); ``runs`` the study's runs; ``report``
its ``hybrid`` key of ``metrics.json``, its Markdown and its figures; ``study`` registers
it in :data:`softmpc.studies.STUDIES` as ``hybrid``, which ``softmpc reproduce`` runs only
when asked (``--hybrid``; docs/hybrid.md).
"""

from softmpc.studies.hybrid.report import (
    HYBRID_FIGURES,
    carry_error_figure,
    carry_rms_figure,
    hybrid_document,
    hybrid_figures,
    hybrid_markdown,
    reach_figure,
)
from softmpc.studies.hybrid.runs import (
    CARRY_MODES,
    FINGER_CONTROLLERS,
    REACH_T_FINAL,
    HybridRuns,
    run_hybrid_study,
)
from softmpc.studies.hybrid.scenarios import (
    HAND_PATH,
    PANDA_PLACEMENT,
    PANDA_READY,
    JointTrajectory,
    RobotReference,
    carry_metrics,
    hand_path_trajectory,
    minimum_jerk,
    panda_finger,
    reach_configuration,
    reach_metrics,
    run_carry,
    run_reach,
    run_robot,
    soft_model,
    start_pose,
    tip_jacobian,
)
from softmpc.studies.hybrid.study import MESHES, ROBOT, HybridStudy

__all__ = [
    "CARRY_MODES",
    "FINGER_CONTROLLERS",
    "HAND_PATH",
    "HYBRID_FIGURES",
    "MESHES",
    "PANDA_PLACEMENT",
    "PANDA_READY",
    "REACH_T_FINAL",
    "ROBOT",
    "HybridRuns",
    "HybridStudy",
    "JointTrajectory",
    "RobotReference",
    "carry_error_figure",
    "carry_metrics",
    "carry_rms_figure",
    "hand_path_trajectory",
    "hybrid_document",
    "hybrid_figures",
    "hybrid_markdown",
    "minimum_jerk",
    "panda_finger",
    "reach_configuration",
    "reach_figure",
    "reach_metrics",
    "run_carry",
    "run_hybrid_study",
    "run_reach",
    "run_robot",
    "soft_model",
    "start_pose",
    "tip_jacobian",
]
