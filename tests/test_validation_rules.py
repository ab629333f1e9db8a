"""One test per input-validation rule, across every public entry point.

The triggers (one bad input each, through the public API) live in
scripts/tools/error_messages.py, whose output is the table in docs/errors.md; here each is run
and its error checked: the specific class, the builtin it must also be (so ``except
ValueError`` keeps working), and the message, which must name the quantity, what was
expected and what came.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest
from cli_helpers import error_line

from softmpc.cli import main
from softmpc.errors import (
    ConfigError,
    ControllerError,
    DataError,
    FitError,
    InvalidParameterError,
    NonFiniteError,
    OutputExistsError,
    RunTooLongError,
    ShapeError,
    SimulationDiverged,
    SoftMPCError,
    SoftMPCTypeError,
)

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "errors.md"


def _load_script() -> ModuleType:
    path = ROOT / "scripts" / "tools" / "error_messages.py"
    spec = importlib.util.spec_from_file_location("error_messages", path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look the module up by name
    spec.loader.exec_module(module)
    return module


SCRIPT = _load_script()
RULES = {(rule.area, rule.rule): rule for rule in SCRIPT.RULES}

V, T = ValueError, TypeError
FLOAT = r"-?[0-9.]+(?:e[-+][0-9]+)?"

# (area, rule): (error class, builtin it also is, regex the whole message must match)
EXPECTED: dict[tuple[str, str], tuple[type[SoftMPCError], type[Exception], str]] = {
    ("Segment", "length > 0"): (
        InvalidParameterError,
        V,
        r"segment length must be > 0 \[m\], got 0\.0",
    ),
    ("Segment", "mass > 0"): (
        InvalidParameterError,
        V,
        r"segment mass must be > 0 \[kg\], got -0\.02",
    ),
    ("Segment", "stiffness >= 0"): (
        InvalidParameterError,
        V,
        r"segment stiffness must be >= 0 \[N·m/rad\], got -0\.068",
    ),
    ("Segment", "viscoelastic branches are pairs"): (
        SoftMPCTypeError,
        T,
        r"segment viscoelastic\[0\] must be a \(stiffness \[N·m/rad\], time_constant \[s\]\) "
        r"pair, got \(0\.03,\)",
    ),
    ("Segment", "a branch's time constant > 0"): (
        InvalidParameterError,
        V,
        r"segment viscoelastic\[0\] time_constant must be > 0 \[s\], got -0\.2",
    ),
    ("Segment", "damping >= 0"): (
        InvalidParameterError,
        V,
        r"segment damping must be >= 0 \[N·m·s/rad\], got -0\.001",
    ),
    ("Segment", "inertia >= 0"): (
        InvalidParameterError,
        V,
        r"segment inertia must be >= 0 \[kg·m²\], got -1e-06",
    ),
    ("Segment", "radius > 0"): (
        InvalidParameterError,
        V,
        r"segment radius must be > 0 \[m\], got 0\.0",
    ),
    ("Segment", "every field within the range of a soft segment"): (
        InvalidParameterError,
        V,
        r"segment length must be in \[1e-06, 100\] \[m\] \(a soft bending segment, in SI "
        r"units\), got 1e-09",
    ),
    ("Segment", "every field finite"): (
        NonFiniteError,
        V,
        r"segment length must be finite, got nan",
    ),
    ("Segment", "every field a real number"): (
        SoftMPCTypeError,
        T,
        r"segment length must be a real number in SI units, got str '67 mm'",
    ),
    ("SoftArm", "at least one segment"): (
        InvalidParameterError,
        V,
        r"segments must hold at least one Segment, got 0",
    ),
    ("SoftArm", "segments a sequence"): (
        SoftMPCTypeError,
        T,
        r"segments must be a sequence of Segment, got Segment",
    ),
    ("SoftArm", "each segment a Segment"): (
        SoftMPCTypeError,
        T,
        r"segments\[1\] must be a Segment, got float",
    ),
    ("SoftArm", "gravity a 3-vector"): (
        ShapeError,
        V,
        r"gravity must have shape \(3,\), got \(2,\)",
    ),
    ("SoftArm", "gravity finite"): (
        NonFiniteError,
        V,
        r"gravity must be finite, got \[0\.0, inf, 0\.0\]",
    ),
    ("SoftArm", "gravity within 1000 m/s²"): (
        InvalidParameterError,
        V,
        r"gravity must have a magnitude <= 1000 \[m/s²\], got \[0\.0, -9810\.0, 0\.0\]",
    ),
    ("Segment", "a planar segment has no spatial fields"): (
        InvalidParameterError,
        V,
        r"segment axial_stiffness: a spatial segment's \(spatial=True\); a planar segment has "
        r"one bending angle, got axial_stiffness = 2\.0 with spatial=False",
    ),
    ("Segment", "spatial True or False"): (
        SoftMPCTypeError,
        TypeError,
        r"segment spatial must be True or False, got 'yes'",
    ),
    ("Segment", "axial stiffness only with elongation"): (
        InvalidParameterError,
        V,
        r"segment axial_stiffness and axial_damping act on the elongation e, which a segment "
        r"has only with elongation=True; got axial_stiffness=2\.0, axial_damping=0\.0 without it",
    ),
    ("Segment", "viscoelastic branches on planar segments"): (
        InvalidParameterError,
        V,
        r"segment viscoelastic branches are for planar segments in this version, got 1 "
        r"branch\(es\) on a spatial segment",
    ),
    ("SoftArm", "segments of one kind"): (
        InvalidParameterError,
        V,
        r"segments must be all planar or all spatial, got segment 1 planar and segment 2 spatial",
    ),
    ("SoftArm", "chambers at angles are a spatial segment's"): (
        InvalidParameterError,
        V,
        r"chamber_angles: chambers at angles are a spatial segment's; a planar segment's "
        r"chamber bends it in its one plane, got chamber_angles = \(0\.0, 2\.0, 4\.0\) on "
        r"an actuator sized for 1 planar segment\(s\)",
    ),
    ("SoftArm", "a spatial arm's chambers have no antagonistic or gain_q"): (
        InvalidParameterError,
        V,
        r"antagonistic and gain_q are a planar segment's: a spatial segment's chambers are at "
        r"chamber_angles with a constant gain, got antagonistic = True and gain_q = \(0\.0,\)",
    ),
    ("CurvatureDynamics", "a spatial bending angle < 2π"): (
        InvalidParameterError,
        V,
        r"bending angle \|b\| of segment 1 must be < 2π = 6\.283185 \[rad\], got 6\.32456 "
        r"\(b = \[6\.0, 2\.0\], in q = \[6\.0, 2\.0\]\)",
    ),
    ("run_scenario", "a scenario of the arm's kind"): (
        InvalidParameterError,
        V,
        r"the ramp scenario is for planar arms, got a spatial arm; its scenarios are "
        r"\['circle', 'figure8'\]",
    ),
    ("SoftArm.scaled", "factors > 0"): (
        InvalidParameterError,
        V,
        r"mass scale must be > 0, got 0\.0",
    ),
    ("tip_position", "q of shape (n,)"): (ShapeError, V, r"q must have shape \(2,\), got \(1,\)"),
    ("tip_position", "q finite"): (NonFiniteError, V, r"q must be finite, got \[nan\]"),
    ("arc_points", "samples_per_segment an integer >= 1"): (
        InvalidParameterError,
        V,
        r"samples_per_segment must be an integer >= 1, got 0",
    ),
    ("segment_transform", "q finite"): (NonFiniteError, V, r"q must be finite, got nan"),
    ("segment_transform", "length > 0"): (
        InvalidParameterError,
        V,
        r"length must be > 0 \[m\], got -0\.067",
    ),
    ("build_urdf", "arm a SoftArm"): (SoftMPCTypeError, T, r"arm must be a SoftArm, got str"),
    ("paper_eq1_tip", "lengths > 0"): (
        InvalidParameterError,
        V,
        r"lengths must be > 0 \[m\], got \[0\.067, -0\.077\]",
    ),
    ("CurvatureMapping", "lengths > 0"): (
        InvalidParameterError,
        V,
        r"lengths must be > 0 \[m\], got \[0\.067, 0\.0\]",
    ),
    ("CurvatureMapping", "at least one length"): (
        ShapeError,
        V,
        r"lengths must hold at least one value, got shape \(0,\)",
    ),
    ("CurvatureMapping", "q of shape (n,)"): (
        ShapeError,
        V,
        r"q must have shape \(2,\), got \(3,\)",
    ),
    ("CurvatureDynamics", "arm a SoftArm"): (
        SoftMPCTypeError,
        T,
        r"arm must be a SoftArm, got str",
    ),
    ("CurvatureDynamics", "Pinocchio's data fits in memory"): (
        InvalidParameterError,
        V,
        r"the dynamics of a 500-segment arm \(2000 rigid joints\) would need [0-9.]+ [GT]iB but "
        r"[0-9.]+ [GT]iB of memory is available \(at most 50% of it may be used\)\. Remedy: fewer "
        r"segments \(Pinocchio's data grows as the cube of the joints, four per segment\)",
    ),
    ("CurvatureDynamics", "q of shape (n,)"): (
        ShapeError,
        V,
        r"q must have shape \(2,\), got \(3,\)",
    ),
    ("CurvatureDynamics", "q numeric"): (
        SoftMPCTypeError,
        T,
        r"q must be numeric, got tuple \('a', 'b'\)",
    ),
    ("CurvatureDynamics", "q finite"): (NonFiniteError, V, r"q must be finite, got \[nan, 0\.2\]"),
    ("CurvatureDynamics", "dq of shape (n,)"): (
        ShapeError,
        V,
        r"dq must have shape \(2,\), got \(1,\)",
    ),
    ("CurvatureDynamics", "dq finite"): (
        NonFiniteError,
        V,
        r"dq must be finite, got \[0\.0, inf\]",
    ),
    ("CurvatureDynamics", "tau of shape (n,)"): (
        ShapeError,
        V,
        r"tau must have shape \(2,\), got \(3,\)",
    ),
    ("CurvatureDynamics", "tau finite"): (
        NonFiniteError,
        V,
        r"tau must be finite, got \[nan, 0\.0\]",
    ),
    ("CurvatureDynamics", "f_ext of shape (2,)"): (
        ShapeError,
        V,
        r"f_ext must have shape \(2,\), got \(3,\)",
    ),
    ("CurvatureDynamics", "f_ext finite"): (
        NonFiniteError,
        V,
        r"f_ext must be finite, got \[inf, 0\.0\]",
    ),
    ("CurvatureDynamics", "ddq of shape (n,)"): (
        ShapeError,
        V,
        r"ddq must have shape \(2,\), got \(1,\)",
    ),
    ("HybridRobot", "robot a known name"): (
        InvalidParameterError,
        V,
        r"robot must be a URDF path, a pinocchio.Model or one of \[.*'panda'.*'ur5'.*\], "
        r"got 'pandas'",
    ),
    ("HybridRobot", "robot a URDF file that exists"): (
        InvalidParameterError,
        V,
        r"robot URDF file '.*no.urdf' does not exist",
    ),
    ("HybridRobot", "robot a name, a URDF path or a pinocchio.Model"): (
        SoftMPCTypeError,
        T,
        r"robot must be a pinocchio.Model, a URDF path or a robot name, got int",
    ),
    ("HybridRobot", "mount a frame of the robot"): (
        InvalidParameterError,
        V,
        r"mount frame 'panda_hnd' is not a frame of panda; did you mean 'panda_hand'.*",
    ),
    ("HybridRobot", "rigid joints revolute or prismatic, one coordinate"): (
        InvalidParameterError,
        V,
        r"joint 'joint1' of double_pendulum_continuous must be revolute or prismatic with one "
        r"coordinate, got JointModelRUBX with nq=2 \(a continuous joint: .*\)",
    ),
    ("HybridRobot", "placement an SE3 or (xyz, rpy)"): (
        InvalidParameterError,
        V,
        r"placement must be a pinocchio.SE3 or \(xyz \[m\], rpy \[rad\]\) with three finite "
        r"numbers each, got \(0.0, 0.1\)",
    ),
    ("HybridRobot", "arm a SoftArm"): (SoftMPCTypeError, T, r"arm must be a SoftArm, got str"),
    ("HybridRobot", "q of shape (n,)"): (
        ShapeError,
        V,
        r"q must have shape \(11,\), got \(2,\)",
    ),
    ("HybridRobot", "f_ext only on an arm alone"): (
        InvalidParameterError,
        V,
        r"f_ext is a tip force on an arm alone; this model has 2 rigid joints and "
        r"1 arm\(s\), got f_ext = \(0\.1, 0\.0\)",
    ),
    ("AnalyticMPC", "dyn a dynamics model"): (
        SoftMPCTypeError,
        T,
        r"dyn must be a CurvatureDynamics \(with n and mass_matrix_and_bias\), got str",
    ),
    ("AnalyticMPC", "dt > 0"): (InvalidParameterError, V, r"dt must be > 0 \[s\], got 0\.0"),
    ("AnalyticMPC", "horizon >= 1"): (
        InvalidParameterError,
        V,
        r"horizon must be an integer >= 1, got 0",
    ),
    ("AnalyticMPC", "control_horizon <= horizon"): (
        InvalidParameterError,
        V,
        r"control_horizon must be <= horizon \(m <= p\), got m = 3 and p = 2",
    ),
    ("AnalyticMPC", "psi_q one weight per prediction step"): (
        ShapeError,
        V,
        r"psi_q must have one weight per prediction step \(p\), shape \(2,\), "
        r"or be a \(4, 4\) matrix, got shape \(3,\)",
    ),
    ("AnalyticMPC", "psi_q weights > 0"): (
        InvalidParameterError,
        V,
        r"psi_q entries must be > 0, got \[800\.0, 0\.0\]",
    ),
    ("AnalyticMPC", "psi_tau weights finite"): (
        NonFiniteError,
        V,
        r"psi_tau must be finite, got \[5\.0, nan\]",
    ),
    ("AnalyticMPC", "psi_q matrix symmetric"): (
        InvalidParameterError,
        V,
        r"psi_q must be a symmetric matrix, got \[\[1\.0, 1\.0, 1\.0, 1\.0\], \[0\.0, .*\]\]",
    ),
    ("AnalyticMPC", "psi_tau matrix positive definite"): (
        InvalidParameterError,
        V,
        r"psi_tau must be positive definite, got smallest eigenvalue -1",
    ),
    ("AnalyticMPC", "reference of shape (n,)"): (
        ControllerError,
        RuntimeError,
        r"reference at t = 0\.001 s: reference\(t\) must have shape \(2,\), got \(1,\)",
    ),
    ("PressureLag", "time constants >= 0"): (
        InvalidParameterError,
        V,
        r"tau_up must be >= 0 \[s\], got -0\.01",
    ),
    ("PressureLag", "time constants all > 0 or all 0"): (
        InvalidParameterError,
        V,
        r"tau_up and tau_down must be all > 0 \[s\] \(a lag\) or all 0 \(an ideal pressure "
        r"source\), got tau_up = 0\.03 and tau_down = 0\.0",
    ),
    ("PressureLag", "p_min < p_max"): (
        InvalidParameterError,
        V,
        r"p_min must be < p_max \[Pa\], got p_min = 200000\.0 and p_max = 150000\.0",
    ),
    ("PressureLag", "delay >= 0"): (
        InvalidParameterError,
        V,
        r"delay must be >= 0 \[s\], got -0\.001",
    ),
    ("PressureLag", "at least 3 chamber angles"): (
        InvalidParameterError,
        V,
        r"chamber_angles must hold at least 3 angles \[rad\] \(pressures >= 0 reach every "
        r"bending direction only from 3 chambers on\), got 2: \[0\.0, 3\.14159\]",
    ),
    ("PressureLag", "chamber angles distinct"): (
        InvalidParameterError,
        V,
        r"chamber_angles must be distinct modulo 2π \[rad\], got \[0\.0, 1\.0, 1\.0\]",
    ),
    ("PressureLag", "chamber angles reach every bending direction"): (
        InvalidParameterError,
        V,
        r"chamber_angles must leave no gap of π or more between neighbouring chambers \(else "
        r"pressures >= 0 cannot bend the segment towards the gap\), got \[0\.0, 0\.5, 1\.0\] "
        r"rad with a gap of 302\.704°",
    ),
    ("PressureLag", "chamber_radius > 0"): (
        InvalidParameterError,
        V,
        r"chamber_radius must be > 0 \[m\], got 0\.0",
    ),
    ("PressureLag", "per-segment values one per segment"): (
        ShapeError,
        V,
        r"tau_up must hold 2 \(one per segment\) values, got 3",
    ),
    ("simulate", "actuator delay a whole number of periods"): (
        InvalidParameterError,
        V,
        r"the actuator's delay must be a whole number of control periods, got delay = 0\.0025 s "
        r"and control_dt = 0\.001 s \(ratio 2\.5\)",
    ),
    ("ValveChamber", "sized for an arm before use (every actuator)"): (
        InvalidParameterError,
        V,
        r"ValveChamber is not sized for an arm: n must be an integer >= 1 \(segments\), got 0; "
        r"size it with ValveChamber\(\.\.\.\)\.for_segments\(n\) before calling state_derivative "
        r"\(softmpc\.Plant and softmpc\.SoftArm do so\)",
    ),
    ("ValveChamber", "supply above the atmosphere"): (
        InvalidParameterError,
        V,
        r"supply_pressure must be > 0 \[Pa, gauge\], got 0\.0",
    ),
    ("ValveChamber", "volume > 0 over the bending range"): (
        InvalidParameterError,
        V,
        r"volume \+ volume_slope · q must stay > 0 \[m³\] for \|q\| <= 2π rad, got volume = 8e-06 "
        rf"and volume_slope = 2e-06 \(smallest volume {FLOAT} m³\)",
    ),
    ("ValveChamber", "critical ratio < 1"): (
        InvalidParameterError,
        V,
        r"critical_ratio must be < 1 \[1\], got 1\.0",
    ),
    ("simulate", "valve command in [-1, 1]"): (
        ControllerError,
        RuntimeError,
        r"controller: valve command u\[0\] must be in \[-1, 1\], got 1\.5 at step 0 \(t = 0 s\)",
    ),
    ("PlantSession", "physics_dt None with a built period integrator"): (
        InvalidParameterError,
        V,
        r"physics_dt must be None with a built period integrator \(it has its own step\), got "
        r"physics_dt = 0\.0001 s",
    ),
    ("PlantSession", "x0 of the plant's state shape"): (
        ShapeError,
        V,
        r"x0 must have shape \(4,\), got \(1,\)",
    ),
    ("PlantSession", "reset before the first step"): (
        InvalidParameterError,
        V,
        r"the session has not been reset: call reset\(x0\) first",
    ),
    ("FixedStep", "no tip force (the simulated device's period)"): (
        InvalidParameterError,
        V,
        r"FixedStep integrates the plant without a tip force: force must be None, got a function",
    ),
    ("ActuatorMPC", "plant with PressureLag chambers"): (
        SoftMPCTypeError,
        T,
        r"ActuatorMPC needs a plant with PressureLag chambers \(pressure commands\) or Tendons "
        r"\(tension commands\), got ValveChamber \(a valve: close a pressure loop around it and "
        r"give this controller the loop's equivalent PressureLag\)",
    ),
    ("ActuatorMPC", "step a whole number of periods"): (
        InvalidParameterError,
        V,
        r"step must be a whole number of control periods, got step = 0\.0025 s and dt = 0\.001 s",
    ),
    ("NonlinearMPC", "horizon in [1, 1000]"): (
        InvalidParameterError,
        V,
        r"horizon must be an integer in \[1, 1000\], got 5000",
    ),
    ("NonlinearMPC", "interval > 0"): (
        InvalidParameterError,
        V,
        r"interval must be > 0 \[s\], got 0\.0",
    ),
    ("NonlinearMPC", "tracking_weight > 0"): (
        InvalidParameterError,
        V,
        r"tracking_weight must be > 0 \[1/rad²\], got -1\.0",
    ),
    ("NonlinearMPC", "effort_weight + rate_weight > 0"): (
        InvalidParameterError,
        V,
        r"effort_weight \+ rate_weight must be > 0 \(a strictly convex QP\), got effort_weight = "
        r"0\.0 and rate_weight = 0\.0",
    ),
    ("NonlinearMPC", "tip_target an (x, y) or (x, y, z) point"): (
        ShapeError,
        V,
        r"tip_target must have shape \(2,\) or \(3,\), got \(4,\)",
    ),
    ("NonlinearMPC", "tip_target in the arm's world (2-D planar, 3-D spatial)"): (
        InvalidParameterError,
        V,
        r"tip_target must be 2-D \(x, y\) on a planar arm \(its world is 2-D\), got 3-D: "
        r"\[0\.05, 0\.1, 0\.0\] m",
    ),
    ("NonlinearMPC", "obstacles in the arm's world (2-D planar, 3-D spatial)"): (
        InvalidParameterError,
        V,
        r"obstacles\[0\] \(Sphere\) must be 2-D \(x, y\) on a planar arm \(its world is "
        r"2-D\), got 3-D: centre \[0\.05, 0\.1, 0\.0\]",
    ),
    ("NonlinearMPC", "u_min/u_max a scalar or one per input"): (
        ShapeError,
        V,
        r"u_min must be a scalar or have shape \(2,\), got \(3,\)",
    ),
    ("NonlinearMPC", "u_min < u_max"): (
        InvalidParameterError,
        V,
        r"u_min must be < u_max entry by entry, got u_min = \[0\.1, 0\.1\] and u_max = "
        r"\[-0\.1, -0\.1\]",
    ),
    ("NonlinearMPC", "q_min < q_max"): (
        InvalidParameterError,
        V,
        r"q_min must be < q_max \[rad\] entry by entry, got q_min = \[0\.5, 0\.5\] and q_max = "
        r"\[0\.1, 0\.1\]",
    ),
    ("NonlinearMPC", "a circular obstacle leaves the base outside"): (
        InvalidParameterError,
        V,
        r"a circular obstacle must leave the arm's base \(the origin\) outside, got centre = "
        r"\[0\.0, 0\.01\] m and radius = 0\.02 m \(distance to the base 0\.01 m\)",
    ),
    ("NonlinearMPC", "a half-plane obstacle leaves the base allowed"): (
        InvalidParameterError,
        V,
        r"a half-plane obstacle must leave the arm's base \(the origin\) in the allowed side "
        r"nᵀp ≥ b, i\.e\. b < 0, got normal = \[0\.0, 1\.0\] and b = 0\.01 m \(for the unit "
        r"normal\)",
    ),
    ("NonlinearMPC", "obstacles are circles or half-planes"): (
        SoftMPCTypeError,
        T,
        r"an obstacle must be a Circle, a Sphere, a HalfPlane, \('circle', \(x, y\), r\), "
        r"\('sphere', \(x, y, z\), r\) or \('half-plane', \(nx, ny\[, nz\]\), b\), got 'wall'",
    ),
    ("NonlinearMPC", "point_fractions in (0, 1]"): (
        InvalidParameterError,
        V,
        r"point_fractions must hold at least one value in \(0, 1\], got \[0\.0\]",
    ),
    ("NonlinearMPC", "a reference in curvature mode"): (
        ControllerError,
        RuntimeError,
        r"NonlinearMPC in curvature mode needs a reference \(t -> q_d\), got None",
    ),
    ("nonlinear-mpc", "no torque limits on an actuated plant"): (
        InvalidParameterError,
        V,
        r"nonlinear-mpc commands the actuator within its own box; torque limits do not apply, "
        r"got tau_min = -0\.1 and tau_max = 0\.1",
    ),
    ("InverseActuator", "actuator with a static map"): (
        SoftMPCTypeError,
        T,
        r"InverseActuator needs an actuator with a static map from command to torque "
        r"\(IdealTorque, PressureLag or Tendons\), got ValveChamber \(its command sets a flow: "
        r"close a pressure loop around it first\)",
    ),
    ("PID", "gains >= 0"): (InvalidParameterError, V, r"kp must be >= 0, got \[-4\.0\]"),
    ("PID", "gains finite"): (NonFiniteError, V, r"ki must be finite, got \[inf\]"),
    ("PID", "gains numeric"): (SoftMPCTypeError, T, r"kd must be numeric, got str 'fast'"),
    ("PID", "dt > 0"): (InvalidParameterError, V, r"dt must be > 0 \[s\], got -0\.001"),
    ("PID", "limits ordered"): (
        InvalidParameterError,
        V,
        r"tau_min must be < tau_max, got tau_min = \[0\.1\] and tau_max = \[-0\.1\] \[N·m\]",
    ),
    ("PID", "gains one per segment"): (
        ShapeError,
        V,
        r"kp must be a scalar or have shape \(2,\) for a 2-segment arm, got \(3,\)",
    ),
    ("ConstrainedMPC", "limits ordered"): (
        InvalidParameterError,
        V,
        r"tau_min must be < tau_max for every segment, got tau_min = \[0\.1, 0\.1\] and "
        r"tau_max = \[-0\.1, -0\.1\] \[N·m\]",
    ),
    ("ConstrainedMPC", "limits one per segment"): (
        ShapeError,
        V,
        r"tau_min must be a scalar or have shape \(2,\) \(one limit per segment\), "
        r"got shape \(3,\)",
    ),
    ("ConstrainedMPC", "limits finite"): (NonFiniteError, V, r"tau_min must be finite, got nan"),
    ("ComputedTorque", "kp > 0"): (
        InvalidParameterError,
        V,
        r"kp must be > 0 \[1/s²\], got \[0\.0, 0\.0\]",
    ),
    ("ComputedTorque", "gains finite"): (NonFiniteError, V, r"kd must be finite, got \[inf, inf\]"),
    ("ComputedTorque", "gains numeric"): (
        SoftMPCTypeError,
        T,
        r"kp must be numeric, got str 'stiff'",
    ),
    ("ComputedTorque", "both limits or neither"): (
        InvalidParameterError,
        V,
        r"give both tau_min and tau_max or neither, got tau_min = -1\.0 and tau_max = None",
    ),
    ("IntegralMPC", "ki >= 0"): (
        InvalidParameterError,
        V,
        r"ki must be >= 0 \[1/s\], got \[-1\.0, -1\.0\]",
    ),
    ("CONTROLLERS.build", "name registered"): (
        InvalidParameterError,
        V,
        r"controller must be one of \['actuator-mpc', 'mpc', 'computed-torque', 'constrained-mpc', "
        r"'integral-mpc', 'nonlinear-mpc', 'pid', 'pressure-pid'\], got 'constraint-mpc'; did "
        r"you mean 'constrained-mpc'\?",
    ),
    ("CONTROLLERS.build", "constrained-mpc given limits"): (
        InvalidParameterError,
        V,
        r"constrained-mpc needs input limits: give tau_min and tau_max \[N·m\] \(ConstrainedMPC "
        r"keeps τ within them\), got tau_min = None and tau_max = None",
    ),
    ("simulate", "plant a Plant or CurvatureDynamics"): (
        SoftMPCTypeError,
        T,
        r"plant must be a Plant, a CurvatureDynamics or a HybridRobot \(the plant\), got SoftArm",
    ),
    ("plant_eigenvalues", "dyn a CurvatureDynamics"): (
        SoftMPCTypeError,
        T,
        r"dyn must be a CurvatureDynamics or a HybridRobot \(the plant\), got SoftArm",
    ),
    ("simulate_batch", "at least one plant"): (
        InvalidParameterError,
        V,
        r"plants must hold at least one plant, got an empty sequence",
    ),
    ("simulate_batch", "one controller per plant"): (
        InvalidParameterError,
        V,
        r"controllers must have one entry per plant \(2\), got 1",
    ),
    ("simulate_batch", "one reference per plant"): (
        InvalidParameterError,
        V,
        r"reference must have one entry per plant \(2\), got 1",
    ),
    ("simulate_batch", "t_final > 0"): (
        InvalidParameterError,
        V,
        r"t_final must be > 0 \[s\], got -1\.0",
    ),
    ("simulate_batch", "threads >= 1"): (
        InvalidParameterError,
        V,
        r"threads must be an integer >= 1, got 0",
    ),
    ("simulate_batch", "errors raise or return"): (
        InvalidParameterError,
        V,
        r"errors must be one of raise, return, got 'skip'",
    ),
    ("PID", "state finite when called"): (
        NonFiniteError,
        V,
        r"q must be finite, got \[nan, 0\.1\]",
    ),
    ("simulate", "t_final > 0"): (InvalidParameterError, V, r"t_final must be > 0 \[s\], got 0\.0"),
    ("simulate", "control_dt > 0"): (
        InvalidParameterError,
        V,
        r"control_dt must be > 0 \[s\], got -0\.001",
    ),
    ("simulate", "physics_dt > 0"): (
        InvalidParameterError,
        V,
        r"physics_dt must be > 0 \[s\], got 0\.0",
    ),
    ("simulate", "physics_dt divides control_dt"): (
        InvalidParameterError,
        V,
        r"physics_dt must divide control_dt into a whole number of steps .*, "
        r"got physics_dt = 0\.0003 s and control_dt = 0\.001 s \(ratio 3\.333+\)",
    ),
    ("simulate", "t_final a whole number of periods"): (
        InvalidParameterError,
        V,
        r"t_final must be a whole number of control periods, "
        r"got t_final = 0\.0105 s and control_dt = 0\.001 s",
    ),
    ("simulate", "controller.dt equals control_dt"): (
        InvalidParameterError,
        V,
        r"controller\.dt must equal control_dt, got controller\.dt = 0\.002 s "
        r"and control_dt = 0\.001 s",
    ),
    ("simulate", "estimator.dt equals control_dt"): (
        InvalidParameterError,
        V,
        r"estimator\.dt must equal control_dt, got estimator\.dt = 0\.002 s "
        r"and control_dt = 0\.001 s",
    ),
    ("simulate", "sensor_noise >= 0"): (
        InvalidParameterError,
        V,
        r"sensor_noise must be >= 0 \[rad\], got -0\.001",
    ),
    ("simulate", "q0 of shape (n,)"): (ShapeError, V, r"q0 must have shape \(2,\), got \(3,\)"),
    ("simulate", "dq0 finite"): (NonFiniteError, V, r"dq0 must be finite, got \[0\.0, nan\]"),
    ("simulate", "f_ext of shape (2,)"): (
        ShapeError,
        V,
        r"f_ext must have shape \(2,\), got \(1,\)",
    ),
    ("simulate", "integrator known"): (
        InvalidParameterError,
        V,
        r"integrator must be one of \('dp5', 'exprb43', 'radau'\) \(or None for the default\), "
        r"got 'euler'",
    ),
    ("simulate", "radau takes no physics_dt"): (
        InvalidParameterError,
        V,
        r"integrator 'radau' chooses its own steps; physics_dt must be None, got 0\.0001 s",
    ),
    ("simulate", "record_every divides the periods"): (
        InvalidParameterError,
        V,
        r"record_every must divide the number of control periods, got record_every = 3 and "
        r"10 periods",
    ),
    ("simulate", "the recording fits in memory"): (
        InvalidParameterError,
        V,
        rf"the recording would need {FLOAT} [KMGT]iB \(10000000001 samples of 17 floats\) but "
        rf"{FLOAT} [KMGT]iB of memory is available; record_every = 1 period\(s\)\. Remedy: a "
        r"shorter t_final, or record every k-th period \(record_every=k, with k >= \d+\)",
    ),
    ("simulate", "mass matrix well conditioned"): (
        InvalidParameterError,
        V,
        rf"the arm's mass matrix M\(q0\) has condition number {FLOAT}, expected <= 1e\+12: "
        rf"its lightest mode \(time constant {FLOAT} s\) cannot be integrated in double "
        r"precision\. Remedy: give the segments rotational inertia \(inertia, \[kg·m²\], in "
        r"the arm file\) or use fewer, longer segments",
    ),
    ("simulate", "estimated wall time within max_wall_time"): (
        RunTooLongError,
        RuntimeError,
        rf"the run would take about {FLOAT} (s|min|h|days) of wall time \(more than "
        r"max_wall_time = 1 s\): 10000000 control periods x about 6 evaluations of the "
        rf"plant each \(exprb43 at physics_dt = 0\.001 s\) x {FLOAT} µs per evaluation\. "
        r"Remedy: .*",
    ),
    ("simulate", "a control period within 1 s (Ctrl-C is served between periods)"): (
        RunTooLongError,
        RuntimeError,
        r"one control period would take about [0-9.]+ (s|min) of wall time \(more than 1 s: "
        r"Ctrl-C is served between periods\): 10 control periods x about 6e\+06 evaluations of "
        r"the plant each \(dp5 at physics_dt = 1e-09 s\) x [0-9.]+ µs per evaluation\. Remedy: a "
        r"larger physics_dt \(the integrator's default: physics_dt=None\), or pass "
        r"max_wall_time=None to run anyway",
    ),
    ("simulate", "controller callable"): (
        SoftMPCTypeError,
        T,
        r"controller must be callable as controller\(t, q, dq, reference\) and have reset\(\), "
        r"got ndarray",
    ),
    ("simulate", "reference callable"): (
        SoftMPCTypeError,
        T,
        r"reference must be a callable t -> q_d, got tuple",
    ),
    ("simulate", "controller output of shape (n,)"): (
        ControllerError,
        RuntimeError,
        r"controller must return shape \(2,\), got \(3,\) at step 0 \(t = 0 s\)",
    ),
    ("simulate", "controller output finite"): (
        ControllerError,
        RuntimeError,
        r"controller returned a non-finite value \[0\.0, nan\] at step 0 \(t = 0 s\)",
    ),
    ("simulate", "reference output of shape (n,)"): (
        ControllerError,
        RuntimeError,
        r"reference must return shape \(2,\), got \(1,\) at step 0 \(t = 0 s\)",
    ),
    ("simulate", "reference output finite"): (
        ControllerError,
        RuntimeError,
        # The trigger's reference turns infinite after t = 4 ms: step 5 is the first.
        r"reference returned a non-finite value \[0\.1, inf\] at step 5 \(t = 0\.005 s\)",
    ),
    ("simulate", "f_ext(t) output finite"): (
        ControllerError,
        RuntimeError,
        r"f_ext\(t\) must return a finite force of shape \(2,\) \[N\], got \[0\.0, nan\] "
        r"\(shape \(2,\)\) at t = 0\.0 s",
    ),
    ("simulate", "state stays finite and in range (divergence)"): (
        SimulationDiverged,
        RuntimeError,
        rf"simulation diverged at t = {FLOAT} s with physics_dt = 0\.001 s: "
        rf"q = \[.*\] rad, dq = \[.*\] rad/s left the range \(finite, \|q\| <= 4π rad, "
        rf"\|dq\| <= 10000 rad/s\); the period started at t = {FLOAT} s from q = \[.*\] rad, "
        rf"dq = \[.*\] rad/s\. Remedy: use a smaller physics_dt, e\.g\. the default "
        rf"\(physics_dt=None, here {FLOAT} s\); at q0 the plant's fastest time constant is "
        rf"{FLOAT} s and the largest stable DP5 step is {FLOAT} s",
    ),
    ("arm file", "no unknown keys"): (
        ConfigError,
        V,
        r"unknown key 'segments\[0\]\.stifness'; did you mean 'stiffness'\? "
        r"\(valid keys: length, mass, stiffness, damping, inertia, radius, viscoelastic, "
        r"spatial, elongation, stiffness_y, damping_y, axial_stiffness, axial_damping, "
        r"axial_inertia, actuator\)",
    ),
    ("arm file", "no unknown top-level keys"): (
        ConfigError,
        V,
        r"unknown key 'gravity_vector'; did you mean 'gravity'\? \(valid keys: environment, "
        r"gravity, segments, tendons\)",
    ),
    ("arm file", "required fields present"): (
        ConfigError,
        V,
        r"segments\[0\] is missing stiffness, damping \(SI units\)",
    ),
    ("arm file", "viscoelastic branch fields present"): (
        ConfigError,
        V,
        r"segments\[0\]\.viscoelastic\[0\] is missing time_constant \(SI units\)",
    ),
    ("arm file", "at least one segment"): (
        ConfigError,
        V,
        r"segments is empty: an arm needs at least one segment",
    ),
    ("arm file", "segments present"): (
        ConfigError,
        V,
        r"missing \[\[segments\]\]: an arm needs at least one segment",
    ),
    ("arm file", "numbers, not strings with units"): (
        ConfigError,
        V,
        r"segments\[0\]\.length must be a number in SI units \[m\], got the string '67 mm'; "
        r"write SI floats without units, e\.g\. 0\.067 for 67 mm",
    ),
    ("arm file", "numbers, not other types"): (
        ConfigError,
        V,
        r"segments\[0\]\.mass must be a number in SI units \[kg\], got bool True",
    ),
    ("arm file", "values in range"): (
        ConfigError,
        V,
        r"segments\[0\]: segment mass must be > 0 \[kg\], got -0\.02",
    ),
    ("arm file", "gravity three numbers"): (
        ConfigError,
        V,
        r"gravity must be an array of 3 numbers \[m/s²\], got \[0\.0, -9\.81\]",
    ),
    ("arm file", "valid TOML"): (
        ConfigError,
        V,
        r"<tmp>/arm\.toml: invalid TOML: .*\(at line 1, column 11\)",
    ),
    ("arm file", "file exists"): (ConfigError, V, r"<tmp>/missing\.toml: arm file not found"),
    ("ramp", "t_end > t_start"): (
        InvalidParameterError,
        V,
        r"t_end must be > t_start = 1\.5 s, got 0\.5 s",
    ),
    ("ramp", "q_end as long as q_start"): (
        ShapeError,
        V,
        r"q_end must have shape \(2,\), got \(1,\)",
    ),
    ("sine", "frequency > 0"): (
        InvalidParameterError,
        V,
        r"frequency must be > 0 \[Hz\], got 0\.0",
    ),
    ("sine", "per-segment values of one length"): (
        ShapeError,
        V,
        r"offset must be a scalar or have shape \(3,\), got \(2,\)",
    ),
    ("sine", "values numeric"): (SoftMPCTypeError, T, r"offset must be numeric, got str '30 deg'"),
    ("interpolated", "times strictly increasing"): (
        InvalidParameterError,
        V,
        r"t_samples must be strictly increasing, got \[0\.0, 1\.0, 1\.0\]",
    ),
    ("interpolated", "one sample row per time"): (
        ShapeError,
        V,
        r"q_samples must have shape \(2, n\), got \(3, 2\)",
    ),
    ("constant", "q_d finite"): (NonFiniteError, V, r"q_d must be finite, got \[0\.1, nan\]"),
    ("references", "t a real number"): (
        SoftMPCTypeError,
        T,
        r"t must be a real number in SI units, got str '0\.5 s'",
    ),
    ("compute_metrics", "result a SimulationResult"): (
        SoftMPCTypeError,
        T,
        r"result must be a SimulationResult, got dict",
    ),
    ("compute_metrics", "settle_band > 0"): (
        InvalidParameterError,
        V,
        r"settle_band must be > 0, got 0\.0",
    ),
    ("write_replay", "fps > 0"): (InvalidParameterError, V, r"fps must be > 0 \[1/s\], got 0\.0"),
    ("write_replay", "result matches the arm"): (
        ShapeError,
        V,
        r"result\.q must have shape \(3, 3\), got \(3, 2\)",
    ),
    ("output", "existing results folder not overwritten"): (
        OutputExistsError,
        FileExistsError,
        r"output folder <tmp>/results exists already; refusing to overwrite it",
    ),
    ("output", "not the working folder or a folder above it"): (
        InvalidParameterError,
        V,
        r"output folder '\.' is the working folder or a folder above it; replacing it would "
        r"pull the working folder away: name a new folder for the output",
    ),
    ("output", "an existing output of the kind asked for"): (
        InvalidParameterError,
        V,
        r"output file <tmp> exists and is a folder, expected a file",
    ),
    ("output", "its folder can be written"): (
        InvalidParameterError,
        V,
        r"cannot write output file <tmp>/a_file/x\.csv: <tmp>/a_file is not a folder",
    ),
    ("output", "outputs name distinct paths"): (
        InvalidParameterError,
        V,
        r"--html and --video both name <tmp>/x\.gif: give each output its own path",
    ),
    ("output", "no output below another's path"): (
        InvalidParameterError,
        V,
        r"--html <tmp>/run/r\.html is inside --out <tmp>/run, which the command writes \(a "
        r"folder\): give it a path outside it",
    ),
    ("output", "an output neither is nor holds an input"): (
        InvalidParameterError,
        V,
        r"--out <tmp> contains the input --arm <tmp>/arm\.toml; writing the output there would "
        r"lose it: write the output elsewhere",
    ),
    ("sweep study", "the reference has one entry per segment"): (
        ConfigError,
        V,
        r"study\.scenario: the ramp scenario, eq\. \(50\), is for 2 segments, got an arm with 3",
    ),
    ("sweep study", "t_final a whole number of periods"): (
        ConfigError,
        V,
        r"study\.t_final: t_final must be a whole number of control periods, got t_final = "
        r"0\.0105 s and control_dt = 0\.001 s",
    ),
    ("sweep study", "each run within simulate's budget"): (
        ConfigError,
        V,
        r"integrator 'dp5': one control period would take about [0-9.]+ (s|min) of wall time "
        r"\(more than 1 s: Ctrl-C is served between periods\): .*",
    ),
    ("sweep study", "the points fit in memory"): (
        ConfigError,
        V,
        r"grid\.plant\.mass_scale\.num: 1000000000000 points would need [0-9.]+ PiB but [0-9.]+ "
        r"[GT]iB of memory is available \(at most 50% of it may be used\)\. A study keeps every "
        r"point and row in memory: split it into smaller studies \(fewer grid values or Monte "
        r"Carlo samples\)",
    ),
    ("sweep study", "a distribution of finite width"): (
        ConfigError,
        V,
        r"monte_carlo\.parameters\.plant\.mass_scale: uniform needs a finite width high - low, "
        r"got low=-1e\+308, high=1e\+308",
    ),
    ("sweep study", "every draw within its parameter's range"): (
        ConfigError,
        V,
        r"monte_carlo\.parameters\.plant\.mass_scale: sample 0 drew -1\.135656539689805 from "
        r"normal\(mean=-1, std=0\.1\), which the parameter refuses \(plant\.mass_scale must be "
        r"> 0, got -1\.135656539689805\); draw from a distribution within its range "
        r"\(truncnormal, lognormal, loguniform\)",
    ),
    ("sweep study", "no simulation setting drawn"): (
        ConfigError,
        V,
        r"monte_carlo\.parameters\.sim\.physics_dt: only plant and controller parameters can "
        r"be drawn \(a drawn physics step would not divide control_dt\): put it in \[grid\]",
    ),
    ("sweep journal", "UTF-8 text"): (
        ConfigError,
        V,
        r"<tmp>/journal\.jsonl: not a sweep journal \(not UTF-8 text\); use another --out, or "
        r"start over with --force",
    ),
    ("sweep journal", "rows of this study"): (
        ConfigError,
        V,
        r"<tmp>/journal\.jsonl, line 2: index must be an integer in \[0, 1\), got 99; the "
        r"journal is damaged: use another --out, or start over with --force",
    ),
    ("sweep", "scheduler address [SCHEME://]HOST:PORT"): (
        InvalidParameterError,
        V,
        r"scheduler must be an address like tcp://HOST:PORT, got 'tcp://127\.0\.0\.1:99999': "
        r"the port must be an integer in 1-65535, got '99999'",
    ),
    ("sweep", "local workers at most 2 per core"): (
        InvalidParameterError,
        V,
        r"workers = 1000 would start 1000 worker processes on \d+ cores \(about [0-9.]+ [GT]iB "
        r"of memory\): a sweep's points are CPU-bound, so more than 2 per core only cost memory "
        r"and start-up time; give at most \d+ \(default: one per core\)",
    ),
    ("reproduce", "torque input for the paper's studies"): (
        InvalidParameterError,
        V,
        r"softmpc reproduce's paper study runs torque controllers \[N·m\] on the arm, but this "
        r"arm's segments carry a PressureLag actuator, whose commands are not torques; give an "
        r"arm without \[segments\.actuator\] tables \(docs/actuation\.md\)",
    ),
    ("reproduce", "a registered study"): (
        InvalidParameterError,
        V,
        r"study must be one of \['paper', 'extended', 'actuation', 'nmpc', 'hybrid', "
        r"'tendons'\], got 'nmcp'; did you mean 'nmpc'\?",
    ),
    ("reproduce", "an option the study has"): (
        InvalidParameterError,
        V,
        r"the actuation study's options are \['preset'\], got \['presett'\]",
    ),
    ("reproduce", "a preset of the actuation study"): (
        InvalidParameterError,
        V,
        r"the actuation study's preset must be one of \['full', 'quick'\], got 'fast'",
    ),
    ("fit", "known parameter names"): (
        InvalidParameterError,
        V,
        r"unknown parameter 'stifness'; did you mean 'stiffness'\? \(known: stiffness, damping, "
        r"mass, inertia, stiffness_y, damping_y, axial_stiffness, axial_damping, "
        r"axial_inertia, gain, tau_up, tau_down, delay, tendon_gain, friction, offset, "
        r"relaxation, each also as NAME:shared\)",
    ),
    ("fit", "a known Jacobian method"): (
        InvalidParameterError,
        V,
        r"jacobian must be one of sensitivity, fd, got 'exact'",
    ),
    ("rollout_sensitivities", "u of shape (N, n_u)"): (
        ShapeError,
        V,
        r"u must have shape \(N >= 1, 2\), got \(5, 1\)",
    ),
    ("rollout_sensitivities", "a plant the method covers"): (
        SoftMPCTypeError,
        T,
        r"rollout sensitivities do not support the ValveChamber actuator",
    ),
    ("fit", "bounds include the initial guess"): (
        InvalidParameterError,
        V,
        r"bounds of mass1 exclude its initial guess: 0\.02 \[kg\] is not in \[0\.03, 0\.1\]",
    ),
    ("fit data", "the arm's columns present"): (
        DataError,
        V,
        r"data\.csv: missing column\(s\) q2, tau2 \(the arm has 2 segments and 2 inputs "
        r"tau1\.\.tau2; found columns t, q1, tau1\)",
    ),
    ("fit data", "time strictly increasing"): (
        DataError,
        V,
        r"data\.csv: time must be strictly increasing, got t = 0\.0 s then 0\.0 s at samples 0 "
        r"and 1",
    ),
    ("fit data", "samples finite"): (
        DataError,
        V,
        r"data\.csv: q1 is not finite \(nan\) at sample 1 \(t = 0\.001 s\); drop those rows "
        r"\(a gap is handled\) or fill them",
    ),
    ("fit data", "uniform sampling (gaps of whole periods are split)"): (
        DataError,
        V,
        r"data\.csv: non-uniform sampling: the interval after t = 0\.005 s is 0\.0014 s, the "
        r"period is 0\.001 s; resample the log to a fixed period first \(e\.g\. numpy\.interp "
        r"onto numpy\.arange\(t0, t1, dt\)\)",
    ),
    ("fit data", "enough samples for the parameters"): (
        DataError,
        V,
        r"the training data \(data\.csv\) hold 5 samples \(10 residuals\); identifying 6 "
        r"parameters and 4 initial-state values needs at least 64 residuals: give a longer "
        r"record",
    ),
    ("fit data", "no near-duplicate time stamps (a copied row)"): (
        DataError,
        V,
        r"data\.csv: near-duplicate time stamps: the interval after t = 0\.002 s is 5e-06 s, "
        r"0\.005 of the period 0\.001 s \(a duplicated or inserted row, samples 2 and 3\); "
        r"remove it, or resample the log",
    ),
    ("fit data", "sample times on a uniform grid"): (
        DataError,
        V,
        rf"data\.csv: the sample times drift off a uniform grid by up to {FLOAT} s \(at t = "
        rf"{FLOAT} s\), more than 0\.01 of the period {FLOAT} s \(a clock running at a varying "
        r"rate, or rows missing or inserted\); resample the log to a fixed period first",
    ),
    ("fit data", "bending angles within a full circle"): (
        DataError,
        V,
        r"data\.csv: q1 = 20 rad at sample 1 \(t = 0\.001 s\) is beyond a full circle "
        r"\(±6\.283 rad\): angles in degrees, or a corrupt sample\?",
    ),
    ("fit data", "a well-formed CSV"): (
        DataError,
        V,
        r"data\.csv: malformed CSV at row 3: a quoted cell runs over rows 3-4 \(a stray "
        r"quote\?\)",
    ),
    ("fit data", "an NPZ archive of t, q and tau"): (
        DataError,
        V,
        r"data\.npz: missing array\(s\) tau \(found q, t\); the NPZ needs t, q and tau",
    ),
    ("fit data", "a sampling period the arm's motion shows (t in seconds)"): (
        DataError,
        V,
        rf"data\.csv: the sampling period is 1 s, {FLOAT} times the arm's slowest time "
        rf"constant \({FLOAT} s\): samples that far apart cannot show its motion \(and its "
        r"replay would simulate 99 s\); are the times in milliseconds or sample numbers\? t "
        r"must be in seconds",
    ),
    ("fit", "the initial model does not diverge on the data"): (
        FitError,
        RuntimeError,
        r"data\.csv: the initial model diverges on the data \(t = 0-0\.099 s\), so the fit "
        r"could learn nothing from them: the rollout diverged in the period from t = .* "
        r"Check the record: its "
        r"first samples \(the initial state\), an absurd input, the time unit \(seconds\); "
        r"or give an initial arm closer to the truth",
    ),
    ("fit", "the data determine a parameter"): (
        FitError,
        RuntimeError,
        r"the fit learned nothing from data\.csv: the data determine none of the fitted "
        r"parameters \(standard errors relative to their values: stiffness1 unbounded: no "
        r"effect, stiffness2 unbounded: no effect, damping1 unbounded: no effect, damping2 "
        r"unbounded: no effect, mass1 unbounded: no effect, mass2 unbounded: no effect\); the "
        r"records hold no motion these parameters act on\. Record one that excites them "
        r"\(softmpc excite\), or check the input columns",
    ),
    ("fit", "initial_state estimate, rest or data"): (
        InvalidParameterError,
        V,
        r"initial_state must be one of estimate, rest, data, got 'guess'",
    ),
    ("fit", "seed an integer >= 0"): (
        InvalidParameterError,
        V,
        r"seed must be an integer >= 0, got -1",
    ),
    ("fit data (MCAP, bag)", "a complete MCAP file"): (
        DataError,
        V,
        r"<tmp>/run\.mcap: cannot read it as an MCAP file or ROS 2 bag \(File end magic is "
        r"invalid\.\); is it complete \(a recording cut short has no summary at its end\)\?",
    ),
    ("fit data (MCAP, bag)", "a bag folder has metadata.yaml"): (
        DataError,
        V,
        r"<tmp>: not a ROS 2 bag folder \(it has no metadata\.yaml\); give the bag's folder "
        r"or an \.mcap file",
    ),
    ("fit data (MCAP, bag)", "the input topic present"): (
        DataError,
        V,
        r"run\.mcap: no input topic /pressure_command \(topics: /joint_states "
        r"\(sensor_msgs/msg/JointState\), .*\); name another with --input-topic",
    ),
    ("fit data (MCAP, bag)", "as many joints as the arm's coordinates"): (
        DataError,
        V,
        r"run\.mcap: /joint_states has 2 joints \(segment1, segment2\), the arm has 3 "
        r"coordinates \(segment1, segment2, segment3\): wrong joint count \(data for another "
        r"arm\?\)",
    ),
    ("FoxgloveViewer", "host a loopback address unless allow_remote"): (
        InvalidParameterError,
        V,
        r"the server's host must be a loopback address \(127\.0\.0\.1\) unless remote clients "
        r"are allowed explicitly \(allow_remote, --allow-remote\), got '0\.0\.0\.0'",
    ),
    ("real-time loop", "assumed delay a whole number of periods >= 0"): (
        InvalidParameterError,
        V,
        r"delay_periods must be an integer >= 0, got -1",
    ),
    ("real-time loop", "real-time priority in 1-99"): (
        InvalidParameterError,
        V,
        r"priority must be an integer in \[1, 99\], got 0",
    ),
    ("real-time loop", "command limits in order"): (
        InvalidParameterError,
        V,
        r"command_min must be <= command_max, got \[1\.0, 1\.0\] and \[0\.0, 0\.0\]",
    ),
    ("real-time loop", "supervisor limits integers >= 0"): (
        InvalidParameterError,
        V,
        r"missed must be an integer >= 0, got -1",
    ),
    ("device address", "udp://HOST:PORT, the port a number in 1-65535"): (
        InvalidParameterError,
        V,
        r"device must be udp://HOST:PORT, got 'udp://127\.0\.0\.1:abc': Port could not be cast "
        r"to integer value as 'abc'",
    ),
    ("device address", "IPv4"): (
        InvalidParameterError,
        V,
        r"device must be udp://HOST:PORT, got 'udp://\[::1\]:47600': the link speaks IPv4, give "
        r"an IPv4 address or name",
    ),
    ("SimulatedDevice", "seed an integer >= 0"): (
        InvalidParameterError,
        V,
        r"seed must be an integer >= 0, got -1",
    ),
    ("SimulatedDevice", "port in 0-65535"): (
        InvalidParameterError,
        V,
        r"port must be an integer in \[0, 65535\], got 70000",
    ),
    ("RunLog", "a name per coordinate"): (
        InvalidParameterError,
        V,
        r"coordinates must give a name per coordinate, 2 names, got 1: \['bx1'\]",
    ),
    ("device faults", "stall duration >= 0"): (
        InvalidParameterError,
        V,
        r"stall duration must be >= 0 \[s\], got -0\.03",
    ),
    ("simulate a robot", "no planar tip force"): (
        InvalidParameterError,
        V,
        r"f_ext is a planar tip force on an arm alone; a robot carrying the arm \(2 rigid "
        r"joints\) takes no f_ext, got \(0\.1, 0\.0\)",
    ),
    ("HybridActuator", "effort limits >= 0"): (
        InvalidParameterError,
        V,
        r"effort must be a vector of effort limits >= 0 \[N·m\], got \[87\.0, -1\.0\]",
    ),
    ("HybridController", "model a HybridRobot"): (
        SoftMPCTypeError,
        T,
        r"model must be a HybridRobot \(with n, n_rigid and mass_matrix_and_bias\), got "
        r"CurvatureDynamics",
    ),
    ("HybridController", "the soft controller's dt equals dt"): (
        InvalidParameterError,
        V,
        r"the soft controller's dt must equal dt, got 0\.002 s and 0\.001 s",
    ),
    ("RobotScene", "meshes visual or collision"): (
        InvalidParameterError,
        V,
        r"meshes must be one of \['visual', 'collision'\], got 'wireframe'",
    ),
    ("softmpc run --robot", "--hand-path three numbers"): (
        InvalidParameterError,
        V,
        r"--hand-path must be 3 comma-separated numbers \[m\], got '0\.3,0'",
    ),
    ("Sphere", "radius > 0"): (
        InvalidParameterError,
        V,
        r"Sphere radius must be > 0 \[m\], got -0\.01",
    ),
    ("Plane", "normal non-zero"): (
        InvalidParameterError,
        V,
        r"Plane normal must be non-zero, got \[0\.0, 0\.0, 0\.0\]",
    ),
    ("Plane", "friction >= 0"): (
        InvalidParameterError,
        V,
        r"Plane friction must be >= 0, got -0\.1",
    ),
    ("Plane", "stiffness > 0"): (
        InvalidParameterError,
        V,
        r"Plane stiffness must be > 0 \[N/m\^1\.5\], got 0\.0",
    ),
    ("Plane", "slip_velocity > 0"): (
        InvalidParameterError,
        V,
        r"Plane slip_velocity must be > 0 \[m/s\], got 0\.0",
    ),
    ("Cylinder", "length > 0 or None"): (
        InvalidParameterError,
        V,
        r"Cylinder length must be > 0 \[m\], got -0\.02",
    ),
    ("Box", "half_extents > 0"): (
        InvalidParameterError,
        V,
        r"Box half_extents must be > 0 \[m\] each, got \[0\.01, 0\.0, 0\.01\]",
    ),
    ("Box", "rotation a rotation matrix"): (
        InvalidParameterError,
        V,
        r"Box rotation must be a rotation matrix \(RᵀR = I, det R = \+1, to 1e-9\), got "
        r"\[\[1\.0, 0\.0, 0\.0\], \[0\.0, 1\.0, 0\.0\], \[0\.0, 0\.0, -1\.0\]\] "
        r"\(\|RᵀR − I\| = 0, det R = -1\)",
    ),
    ("RigidObject", "mass > 0"): (
        InvalidParameterError,
        V,
        r"RigidObject mass must be > 0 \[kg\], got 0\.0",
    ),
    ("RigidObject", "shape a Sphere, Box or Cylinder"): (
        SoftMPCTypeError,
        T,
        r"RigidObject shape must be a Sphere, Box or Cylinder, got Plane",
    ),
    ("RigidObject", "inertia positive definite"): (
        InvalidParameterError,
        V,
        r"RigidObject inertia must be symmetric positive definite \[kg·m²\], got "
        r"\[\[1e-05, 0\.0, 0\.0\], \[0\.0, -1e-05, 0\.0\], \[0\.0, 0\.0, 1e-05\]\] "
        r"\(eigenvalues \[-1e-05, 1e-05, 1e-05\]\)",
    ),
    ("free objects", "no object inside an obstacle at the start"): (
        InvalidParameterError,
        V,
        r"objects\[0\] starts inside environment\[0\] \(Plane\): it overlaps it by "
        r"0\.005 m \(at most 1e-06 m is allowed\)",
    ),
    ("Plant", "several arms: the ideal torque"): (
        InvalidParameterError,
        V,
        r"a plant of 2 arms drives them by the ideal torque \(u = τ on every segment\) in this "
        r"step, got the actuator PressureLag",
    ),
    ("Plant", "several arms: a fixed base"): (
        InvalidParameterError,
        V,
        r"a plant of 2 arms takes them on a fixed base in this step, got a robot with 2 rigid "
        r"joints \(carry one arm, or mount the arms on a base without joints\)",
    ),
    ("NonlinearMPC", "tip target: an arm alone"): (
        InvalidParameterError,
        V,
        r"NonlinearMPC's tip target and obstacles are an arm alone's \(its tip and body in its "
        r"base frame\), got a model with 0 rigid joints and 2 arm\(s\): track the curvatures "
        r"\(no tip_target, no obstacles\)",
    ),
    ("Plant", "free objects: a fixed base (no rigid joints)"): (
        InvalidParameterError,
        V,
        r"free objects move in the world's x-y plane, which a robot's rigid joints could turn "
        r"its arms out of: give them a fixed base, got 2 rigid joints",
    ),
    ("Plant", "free objects: every arm in the world's x-y plane"): (
        InvalidParameterError,
        V,
        r"free objects move in the world's x-y plane, so every arm must bend in it: arm 1's "
        r"base frame has its z axis along \[0\.0, -0\.29552\d*, 0\.95533\d*\], expected "
        r"\(0, 0, ±1\)",
    ),
    ("HybridRobot", "gravity three finite numbers"): (
        NonFiniteError,
        V,
        r"gravity must be finite, got \[0\.0, nan, 0\.0\]",
    ),
    ("scene file", "the field named"): (
        ConfigError,
        V,
        r"environment\[0\]: Sphere radius must be > 0 \[m\], got 0\.0",
    ),
    ("simulate", "environment: the arm not inside an obstacle at the start"): (
        InvalidParameterError,
        V,
        r"the arm starts inside environment\[0\] \(Box\): segment 2 overlaps it by 28 mm at "
        r"q0 = \[0\.0, 0\.0\] rad \(at most 0\.001 mm is allowed\); move the obstacle or "
        r"start from another q0",
    ),
    ("simulate", "environment: the arm not inside a free object at the start"): (
        InvalidParameterError,
        V,
        r"the arm starts inside free object 0 \(Sphere\): segment 1 overlaps it by 18 mm at "
        r"q0 = \[0\.0, 0\.0\] rad \(at most 0\.001 mm is allowed\); move the obstacle or "
        r"start from another q0",
    ),
    ("simulate", "environment: at least one obstacle"): (
        InvalidParameterError,
        V,
        r"environment must hold at least one obstacle, got an empty sequence \(pass "
        r"environment=None for free space\)",
    ),
    ("ExtendedKalmanFilter", "a plant in free space"): (
        InvalidParameterError,
        V,
        r"the estimators model an arm in free space, but this plant has an environment \(1 "
        r"fixed obstacle and 0 free objects\): estimation among obstacles and free objects is "
        r"not supported yet; give the estimator the plant without it",
    ),
    ("NonlinearMPC", "a model without free objects"): (
        InvalidParameterError,
        V,
        r"NonlinearMPC's model cannot hold free objects yet \(their state is not fed back to "
        r"it\): build it on the plant without them, or with fixed obstacles only",
    ),
    ("SimulatedDevice", "a plant in free space"): (
        InvalidParameterError,
        V,
        r"the simulated device runs its arm in free space in this step \(its fixed substeps "
        r"are chosen on a free motion\); give it the plant without its environment, got one "
        r"with 1 fixed obstacle and 0 free objects",
    ),
    ("sweep, lag study, softmpc control", "a free-space scenario"): (
        InvalidParameterError,
        V,
        r"a sweep runs in free space: the wall scenario meets obstacles \(contact\), which it "
        r"does not simulate; use softmpc run --scenario wall, or one of \['ramp', 'sine'\]",
    ),
}


def test_every_rule_has_an_expectation() -> None:
    assert set(RULES) == set(EXPECTED)


def _cases() -> list[object]:
    return [pytest.param(key, id=" / ".join(key)) for key in EXPECTED]


@pytest.mark.parametrize("key", _cases())
def test_rule(key: tuple[str, str], tmp_path: Path) -> None:
    error, builtin, pattern = EXPECTED[key]
    assert issubclass(error, builtin)
    full = pattern.replace(SCRIPT.TMP_PLACEHOLDER, re.escape(str(tmp_path)))
    with pytest.raises(error, match=full) as info:
        RULES[key].trigger(tmp_path)
    # Exactly this class, also the builtin, and the whole message as expected (fullmatch:
    # no quantity, expected value or actual value missing).
    assert type(info.value) is error
    assert isinstance(info.value, builtin)
    assert re.fullmatch(full, str(info.value)), str(info.value)


def test_builtin_catches_rule_error() -> None:
    """``except ValueError`` catches a shape error raised deep in the library."""
    raised = SCRIPT.run_rule(RULES[("simulate", "q0 of shape (n,)")])
    assert isinstance(raised, ShapeError)
    with pytest.raises(ValueError, match=r"q0 must have shape \(2,\), got \(3,\)"):
        raise raised


# The state of a diverged run (q = [...], dq = [...]): round-off in the dynamics changes its
# last digits (and with them how many digits are printed), which the divergence amplifies,
# so the doc check compares it masked, as it does the machine's own figures below. Every
# other number (inputs, limits, 3-6 digit remedies) is exact.
_DIVERGED_STATE = re.compile(r"(\bd?q = )\[[^\]]*\]")
# The memory available and the wall-time estimates are the machine's, measured when the
# rule runs.
_MACHINE = re.compile(
    r"(?<=need )[0-9.e+]+ [KMGTPE]?i?B|[0-9.]+ [KMGTPE]?i?B(?= of memory)|"
    r"(?<=take about )[0-9.]+ (s|min|h|days)|(?<=x )[0-9.]+(?= µs per evaluation)|(?<=k >= )\d+|"
    r"(?<=on )\d+(?= cores)|(?<=give at most )\d+"
)


def _masked(text: str) -> str:
    return _MACHINE.sub("#", _DIVERGED_STATE.sub(r"\1[#]", text))


def test_script_exits_zero_and_doc_is_its_output(capsys: pytest.CaptureFixture[str]) -> None:
    """docs/errors.md holds the script's table as printed by a run of today's code."""
    status = SCRIPT.main([])
    table = capsys.readouterr().out
    assert status == 0, table
    doc = DOC.read_text(encoding="utf-8")
    assert _masked(table) in _masked(doc), (
        "docs/errors.md is out of date: paste the output of python scripts/tools/error_messages.py"
    )


# ---- the command line: every SoftMPCError is one line on stderr and exit code 2 -----------


def test_cli_divergence_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    """A run that diverges (DP5 at 1 ms, docs/paper-notes.md, item 8) exits 2, with the remedy."""
    argv = ["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "0.05"]
    argv += ["--integrator", "dp5"]
    assert main([*argv, "--physics-dt", "1e-3"]) == 2
    line = error_line(capsys)
    assert re.fullmatch(
        rf"softmpc: error: simulation diverged at t = {FLOAT} s with physics_dt = 0\.001 s: "
        r"q = \[.*\] rad, dq = \[.*\] rad/s left the range .*Remedy: use a smaller physics_dt.*",
        line,
    ), line
    assert main([*argv, "--physics-dt", "1e-3", "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert "SimulationDiverged" in err


def test_cli_out_of_range_arm_value_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "arm.toml"
    path.write_text(
        "[[segments]]\nlength = 0.067\nmass = -0.02\nstiffness = 0.068\ndamping = 0.0029\n",
        encoding="utf-8",
    )
    assert main(["info", "--arm", str(path)]) == 2
    assert error_line(capsys) == (
        f"softmpc: error: {path}: segments[0]: segment mass must be > 0 [kg], got -0.02"
    )


def test_cli_existing_replay_file_not_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    html = tmp_path / "replay.html"
    html.write_text("mine", encoding="utf-8")
    argv = ["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "0.01"]
    assert main([*argv, "--html", str(html)]) == 2
    line = error_line(capsys)
    assert str(html) in line
    assert "exists already" in line
    assert html.read_text(encoding="utf-8") == "mine"


def test_divergence_detected_at_the_physics_step_inside_a_period() -> None:
    """The state is checked after every physics step, not only at the control samples.

    With a 5 ms control period and a 1 ms physics step (beyond the paper's arm's stable
    DP5 step, docs/paper-notes.md, item 8) the bent arm blows up at the 4th physics step: the
    error names t = 4 ms, inside the first period, with the offending state.
    """
    controller = SCRIPT.FixedOutput([0.0, 0.0], dt=5e-3)
    with pytest.raises(SimulationDiverged, match=r"^simulation diverged at t = 0\.004 s") as info:
        SCRIPT._simulate(
            controller=controller,
            control_dt=5e-3,
            integrator="dp5",
            physics_dt=1e-3,
            t_final=0.1,
            q0=(0.3, 0.3),
        )
    message = str(info.value)
    dq = re.search(r"dq = \[([^\]]*)\] rad/s", message)
    assert dq is not None, message
    assert max(abs(float(v)) for v in dq.group(1).split(",")) > 1e4  # DQ_BOUND
    assert "Remedy: use a smaller physics_dt" in message
