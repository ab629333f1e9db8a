"""softmpc: model-based control of multi-segment soft bending actuators (PCC).

The data flows from :class:`SoftArm` (``model/arm.py``) through the RPPR URDF
(``model/urdf.py``) and Pinocchio to :class:`CurvatureDynamics` (``model/dynamics.py``), an
actuator and the :class:`Plant` (``model/plant.py``), into the controllers
(``controllers/``), the sampled-data loop (``sim/``), and out to metrics and figures
(``analysis/``), files (``io/``) and the meshcat viewer (``viz/``); the environment the
arm can touch (``Plane``, ``Sphere``, ``Cylinder``, ``Box``, ``RigidObject``) is
``model/contact/``. docs/architecture.md maps the layers.

The names below are loaded on first use, so ``import softmpc`` imports neither the
compiled core nor any optional library (dask, pyarrow, matplotlib, meshcat, sympy,
gymnasium, imageio-ffmpeg, pandas);
everything else is reached through its subpackage (``softmpc.model.kinematics``, ...).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_LAZY: dict[str, str] = {
    # errors
    "SoftMPCError": "softmpc.errors",
    "SimulationDiverged": "softmpc.errors",
    # model
    "PAPER_ARM": "softmpc.model.arm",
    "Segment": "softmpc.model.arm",
    "SoftArm": "softmpc.model.arm",
    "tip_position": "softmpc.model.kinematics",
    "paper_eq1_tip": "softmpc.model.kinematics",
    "build_urdf": "softmpc.model.urdf",
    "CurvatureDynamics": "softmpc.model.dynamics",
    "IdealTorque": "softmpc.model.actuators",
    "PressureLag": "softmpc.model.actuators",
    "ValveChamber": "softmpc.model.actuators",
    "Tendons": "softmpc.model.actuators",
    "Plant": "softmpc.model.plant",
    "HybridRobot": "softmpc.model.hybrid",
    # the environment (docs/contact.md)
    "Plane": "softmpc.model.contact",
    "Sphere": "softmpc.model.contact",
    "Cylinder": "softmpc.model.contact",
    "Box": "softmpc.model.contact",
    "RigidObject": "softmpc.model.contact",
    # controllers and references
    "Controller": "softmpc.controllers.base",
    "Reference": "softmpc.controllers.base",
    "AnalyticMPC": "softmpc.controllers.analytic_mpc",
    "PID": "softmpc.controllers.pid",
    "ActuatorMPC": "softmpc.controllers.actuator_mpc",
    "ConstrainedMPC": "softmpc.controllers.constrained_mpc",
    "IntegralMPC": "softmpc.controllers.integral_mpc",
    "ComputedTorque": "softmpc.controllers.computed_torque",
    "NonlinearMPC": "softmpc.controllers.nonlinear_mpc",
    "InverseActuator": "softmpc.controllers.inverse_actuator",
    "paper_ramp": "softmpc.references",
    "paper_sine": "softmpc.references",
    "ramp": "softmpc.references",
    "sine": "softmpc.references",
    "constant": "softmpc.references",
    # simulation, analysis, files, viewer
    "simulate": "softmpc.sim.loop",
    "simulate_batch": "softmpc.sim.batched_loop",
    "rollout_sensitivities": "softmpc.sim.sensitivity",
    "PlantBatch": "softmpc.sim.batch",
    "SimulationResult": "softmpc.sim.result",
    "compute_metrics": "softmpc.analysis.metrics",
    "load_arm": "softmpc.io.arm_file",
    "fit": "softmpc.ident.fit",
    "FitResult": "softmpc.ident.fit",
    "write_replay": "softmpc.viz.replay",
    "write_video": "softmpc.viz.video",
    "LiveViewer": "softmpc.viz.live",
}

__all__ = [
    "PAPER_ARM",
    "PID",
    "ActuatorMPC",
    "AnalyticMPC",
    "Box",
    "ComputedTorque",
    "ConstrainedMPC",
    "Controller",
    "CurvatureDynamics",
    "Cylinder",
    "FitResult",
    "HybridRobot",
    "IdealTorque",
    "IntegralMPC",
    "InverseActuator",
    "LiveViewer",
    "NonlinearMPC",
    "Plane",
    "Plant",
    "PlantBatch",
    "PressureLag",
    "Reference",
    "RigidObject",
    "Segment",
    "SimulationDiverged",
    "SimulationResult",
    "SoftArm",
    "SoftMPCError",
    "Sphere",
    "Tendons",
    "ValveChamber",
    "__version__",
    "build_urdf",
    "compute_metrics",
    "constant",
    "fit",
    "load_arm",
    "paper_eq1_tip",
    "paper_ramp",
    "paper_sine",
    "ramp",
    "rollout_sensitivities",
    "simulate",
    "simulate_batch",
    "sine",
    "tip_position",
    "write_replay",
    "write_video",
]


def __getattr__(name: str) -> Any:
    """Import the module that defines ``name`` on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'softmpc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from softmpc.analysis.metrics import compute_metrics
    from softmpc.controllers.actuator_mpc import ActuatorMPC
    from softmpc.controllers.analytic_mpc import AnalyticMPC
    from softmpc.controllers.base import Controller, Reference
    from softmpc.controllers.computed_torque import ComputedTorque
    from softmpc.controllers.constrained_mpc import ConstrainedMPC
    from softmpc.controllers.integral_mpc import IntegralMPC
    from softmpc.controllers.inverse_actuator import InverseActuator
    from softmpc.controllers.nonlinear_mpc import NonlinearMPC
    from softmpc.controllers.pid import PID
    from softmpc.errors import SimulationDiverged, SoftMPCError
    from softmpc.ident.fit import FitResult, fit
    from softmpc.io.arm_file import load_arm
    from softmpc.model.actuators import IdealTorque, PressureLag, Tendons, ValveChamber
    from softmpc.model.arm import PAPER_ARM, Segment, SoftArm
    from softmpc.model.contact import Box, Cylinder, Plane, RigidObject, Sphere
    from softmpc.model.dynamics import CurvatureDynamics
    from softmpc.model.hybrid import HybridRobot
    from softmpc.model.kinematics import paper_eq1_tip, tip_position
    from softmpc.model.plant import Plant
    from softmpc.model.urdf import build_urdf
    from softmpc.references import constant, paper_ramp, paper_sine, ramp, sine
    from softmpc.sim.batch import PlantBatch
    from softmpc.sim.batched_loop import simulate_batch
    from softmpc.sim.loop import simulate
    from softmpc.sim.result import SimulationResult
    from softmpc.sim.sensitivity import rollout_sensitivities
    from softmpc.viz.live import LiveViewer
    from softmpc.viz.replay import write_replay
    from softmpc.viz.video import write_video
