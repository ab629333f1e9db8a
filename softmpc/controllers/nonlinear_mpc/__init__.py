"""NonlinearMPC: the multiple-shooting nonlinear MPC and its optimal-control problem.

``settings`` groups the controller's settings (:class:`NonlinearMPCSettings`: the
shooting grid, the cost, the constraints, the solver); ``problem`` holds the problem
(:class:`OcpData`), its discretisation (:func:`discrete_step`), cost (:func:`ocp_cost`)
and constraints (:func:`ocp_constraints`); ``sqp`` the real-time-iteration SQP step;
``controller`` the controller (docs/control.md, "NonlinearMPC").
"""

from softmpc.controllers.nonlinear_mpc.controller import NonlinearMPC
from softmpc.controllers.nonlinear_mpc.problem import (
    Circle,
    HalfPlane,
    OcpData,
    OcpSolution,
    OcpWeights,
    Sphere,
    discrete_step,
    ocp_constraints,
    ocp_cost,
    ocp_residuals,
    rk4_step,
    rollout,
    step_matrix,
)
from softmpc.controllers.nonlinear_mpc.settings import (
    ConstraintSettings,
    CostSettings,
    NonlinearMPCSettings,
    ShootingSettings,
    SolverSettings,
)

__all__ = [
    "Circle",
    "ConstraintSettings",
    "CostSettings",
    "HalfPlane",
    "NonlinearMPC",
    "NonlinearMPCSettings",
    "OcpData",
    "OcpSolution",
    "OcpWeights",
    "ShootingSettings",
    "SolverSettings",
    "Sphere",
    "discrete_step",
    "ocp_constraints",
    "ocp_cost",
    "ocp_residuals",
    "rk4_step",
    "rollout",
    "step_matrix",
]
