"""NonlinearMPC: the multiple-shooting nonlinear MPC and its optimal-control problem.

``problem`` holds the problem (:class:`OcpData`), its discretisation (:func:`discrete_step`),
cost (:func:`ocp_cost`) and constraints (:func:`ocp_constraints`); ``sqp`` the
real-time-iteration SQP step; ``controller`` the controller (docs/control.md,
"NonlinearMPC").
"""

from softmpc.controllers.nonlinear_mpc.controller import NonlinearMPC
from softmpc.controllers.nonlinear_mpc.problem import (
    Circle,
    HalfPlane,
    OcpData,
    OcpSolution,
    OcpWeights,
    discrete_step,
    ocp_constraints,
    ocp_cost,
    ocp_residuals,
    rk4_step,
    rollout,
    step_matrix,
)

__all__ = [
    "Circle",
    "HalfPlane",
    "NonlinearMPC",
    "OcpData",
    "OcpSolution",
    "OcpWeights",
    "discrete_step",
    "ocp_constraints",
    "ocp_cost",
    "ocp_residuals",
    "rk4_step",
    "rollout",
    "step_matrix",
]
