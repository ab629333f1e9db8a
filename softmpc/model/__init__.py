"""The model: the arm, PCC kinematics, the RPPR equivalent (URDF + mapping), the
curvature-space dynamics, actuators and the plant (layer 2 of docs/architecture.md)."""
