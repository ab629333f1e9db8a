"""Hybrid rigid-soft robots: a rigid robot from a URDF carrying PCC soft arms.

:class:`HybridRobot` composes the robot (``robots``) and the arms' RPPR chains
(``compose``) into one Pinocchio model, maps q = (q_rigid, q_arms) to its joints
(``layout``) and evaluates the pulled-back dynamics (``robot``; the compiled core in
``compiled``).
"""

from softmpc.model.hybrid.robot import HybridRobot

__all__ = ["HybridRobot"]
