"""Spatial constant-curvature segments: the prototype of the spatial kind (docs/model.md).

A spatial segment bends in any direction (bending vector b = (bx, by)) and may elongate
(e); its rigid equivalent is an eight-joint chain of URDF revolute and prismatic joints
whose joint values are smooth functions of (b, e). The modules here are self-contained:
parameters (:mod:`~softmpc.model.spatial.arm`), kinematics, the chain and its mapping,
its URDF, and the dynamics pulled back through the mapping with their analytical
derivatives, on Pinocchio's Python bindings.
"""

from softmpc.model.spatial.arm import MAX_BENDING
from softmpc.model.spatial.kinematics import tip_jacobian, tip_position, tip_rotation

__all__ = [
    "MAX_BENDING",
    "tip_jacobian",
    "tip_position",
    "tip_rotation",
]
