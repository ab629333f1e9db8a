"""softmpc: model-based control of multi-segment soft bending actuators (PCC).

The data flows from :class:`SoftArm` (arm.py) through the RPPR URDF (urdf.py) and
Pinocchio to :class:`CurvatureDynamics` (dynamics.py), into the controllers
(controllers/), the stepping loop (simulation.py), and out to metrics, plots and the
meshcat viewer. See DESIGN in docs/ for the map.
"""

from softmpc.arm import PAPER_ARM, Segment, SoftArm
from softmpc.controllers import AnalyticMPC
from softmpc.dynamics import CurvatureDynamics
from softmpc.errors import (
    ConfigError,
    ControllerError,
    InvalidParameterError,
    MissingDependencyError,
    NonFiniteError,
    OutputExistsError,
    ShapeError,
    SimulationDiverged,
    SoftMPCError,
    SoftMPCTypeError,
    SolverError,
)
from softmpc.kinematics import (
    arc_points,
    paper_eq1_tip,
    segment_frames,
    segment_transform,
    tip_jacobian,
    tip_position,
)
from softmpc.mapping import CurvatureMapping
from softmpc.urdf import build_urdf
from softmpc.viewer import LiveViewer, write_replay

__version__ = "0.1.0"

__all__ = [
    "PAPER_ARM",
    "AnalyticMPC",
    "ConfigError",
    "ControllerError",
    "CurvatureDynamics",
    "CurvatureMapping",
    "InvalidParameterError",
    "LiveViewer",
    "MissingDependencyError",
    "NonFiniteError",
    "OutputExistsError",
    "Segment",
    "ShapeError",
    "SimulationDiverged",
    "SoftArm",
    "SoftMPCError",
    "SoftMPCTypeError",
    "SolverError",
    "arc_points",
    "build_urdf",
    "paper_eq1_tip",
    "segment_frames",
    "segment_transform",
    "tip_jacobian",
    "tip_position",
    "write_replay",
]
