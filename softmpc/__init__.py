"""softmpc: model-based control of multi-segment soft bending actuators (PCC).

The data flows from :class:`SoftArm` (arm.py) through the RPPR URDF (urdf.py) and
Pinocchio to :class:`CurvatureDynamics` (dynamics.py), into the controllers
(controllers/), the stepping loop (simulation.py), and out to metrics, plots and the
meshcat viewer. See DESIGN in docs/ for the map.
"""

try:  # the compiled dynamics core (softmpc/_dynamics_core.cpp), built by pip install
    from softmpc import _dynamics_core  # noqa: F401  (checked here, used by dynamics.py)
except ImportError as _exc:  # pragma: no cover - depends on how softmpc was installed
    raise ImportError(
        f"softmpc's compiled dynamics core is missing from {__path__[0]}: this is a source "
        "tree that was not built (e.g. `python -m pytest` or `python -c` run in a clone "
        "after a non-editable `pip install .`, which imports the clone instead of the "
        "installed package). Run the installed package from another folder or with the "
        "`pytest` command, or build in place with `pip install -e .`"
    ) from _exc

from softmpc.arm import PAPER_ARM, Segment, SoftArm
from softmpc.comparison import ContactForce, contact_force, run_comparison
from softmpc.config import arm_from_mapping, load_arm
from softmpc.controllers import PID, AnalyticMPC, ComputedTorque, ConstrainedMPC, IntegralMPC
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
    tip_positions,
)
from softmpc.mapping import CurvatureMapping
from softmpc.metrics import compute_metrics
from softmpc.simulation import (
    DEFAULT_PHYSICS_DT,
    SimulationResult,
    default_physics_step,
    fastest_time_constant,
    max_stable_step,
    plant_eigenvalues,
    simulate,
)
from softmpc.trajectories import constant, interpolated, paper_ramp, paper_sine, ramp, sine
from softmpc.urdf import build_urdf
from softmpc.viewer import LiveViewer, write_replay

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_PHYSICS_DT",
    "PAPER_ARM",
    "PID",
    "AnalyticMPC",
    "ComputedTorque",
    "ConfigError",
    "ConstrainedMPC",
    "ContactForce",
    "ControllerError",
    "CurvatureDynamics",
    "CurvatureMapping",
    "IntegralMPC",
    "InvalidParameterError",
    "LiveViewer",
    "MissingDependencyError",
    "NonFiniteError",
    "OutputExistsError",
    "Segment",
    "ShapeError",
    "SimulationDiverged",
    "SimulationResult",
    "SoftArm",
    "SoftMPCError",
    "SoftMPCTypeError",
    "SolverError",
    "arc_points",
    "arm_from_mapping",
    "build_urdf",
    "compute_metrics",
    "constant",
    "contact_force",
    "default_physics_step",
    "fastest_time_constant",
    "interpolated",
    "load_arm",
    "max_stable_step",
    "paper_eq1_tip",
    "paper_ramp",
    "paper_sine",
    "plant_eigenvalues",
    "ramp",
    "run_comparison",
    "segment_frames",
    "segment_transform",
    "simulate",
    "sine",
    "tip_jacobian",
    "tip_position",
    "tip_positions",
    "write_replay",
]
