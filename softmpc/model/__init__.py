"""The model: the arm, PCC kinematics, the RPPR equivalent (URDF + mapping), the coordinate
layout of a model (rigid joints, then each arm's segments, by their kind), its dynamics in
curvature space (RobotDynamics: an arm alone, CurvatureDynamics, or a robot carrying arms,
HybridRobot), actuators and the plant (layer 2 of docs/architecture.md)."""
