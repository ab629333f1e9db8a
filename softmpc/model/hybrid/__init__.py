"""Hybrid rigid-soft robots: a rigid robot from a URDF carrying PCC soft arms.

:class:`HybridRobot` is the model (:class:`~softmpc.model.dynamics.RobotDynamics`) with
rigid joints: it loads the robot (``robots``), composes it and the arms' chains into one
Pinocchio model (``compose``: appendModel and the combined URDF) and lays out q =
(q_rigid, q_arms) (:mod:`softmpc.model.layout`); its dynamics are every model's.
"""

from softmpc.model.hybrid.robot import HybridRobot

__all__ = ["HybridRobot"]
