"""Loading the rigid robot a soft arm is mounted on: a name, a URDF file or a Pinocchio model.

Names are those of example-robot-data (``"panda"``, ``"ur5"``, ``"double_pendulum"``,
...), looked up in its installed data folder (``cmeel.prefix/share/example-robot-data``)
through :mod:`importlib.metadata`, so the package's Python loader is not needed. Mesh paths
``package://...`` of the visual model resolve against that data folder and the folders a
caller adds.

The hybrid model's rigid joints must each have one coordinate: revolute (bounded) or
prismatic. A continuous joint (Pinocchio's unbounded revolute, two coordinates cos, sin)
and any other joint type are refused with the joint's name and type.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import pinocchio as pin

from softmpc.errors import InvalidParameterError, MissingDependencyError, SoftMPCTypeError

__all__ = [
    "ROBOTS",
    "SUPPORTED_JOINTS",
    "LoadedRobot",
    "available_robots",
    "check_joints",
    "example_robot_data_share",
    "load_robot",
]

ROBOTS: dict[str, str] = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "ur3_gripper": "ur_description/urdf/ur3_gripper.urdf",
    "ur5_gripper": "ur_description/urdf/ur5_gripper.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_simple": "double_pendulum_description/urdf/double_pendulum_simple.urdf",
    "double_pendulum_continuous": (
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf"
    ),
    "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "finger_edu": "finger_edu_description/robots/finger_edu.urdf",
    "talos_left_arm": "talos_data/robots/talos_left_arm.urdf",
}
"""Robot name -> URDF path inside example-robot-data's ``robots`` folder (fixed-base arms;
the names of example-robot-data's own loaders)."""

SUPPORTED_JOINTS = frozenset(
    {
        "JointModelRX",
        "JointModelRY",
        "JointModelRZ",
        "JointModelRevoluteUnaligned",
        "JointModelPX",
        "JointModelPY",
        "JointModelPZ",
        "JointModelPrismaticUnaligned",
    }
)
"""Pinocchio joint types a rigid joint may have (one coordinate each); the compiled core
rebuilds exactly these."""


@lru_cache(maxsize=1)
def example_robot_data_share() -> Path:
    """The ``share`` folder holding ``example-robot-data/robots`` (the package:// root).

    Raises:
        MissingDependencyError: example-robot-data is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise MissingDependencyError(
            "robot names need the example-robot-data package (pip install example-robot-data)"
        ) from None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if (share / "example-robot-data" / "robots").is_dir():
        return share
    for file in dist.files or []:  # another layout: find the robots folder in its file list
        parts = Path(str(file)).parts
        if "example-robot-data" in parts:
            index = parts.index("example-robot-data")
            candidate = Path(str(dist.locate_file(Path(*parts[:index]))))
            if (candidate / "example-robot-data" / "robots").is_dir():
                return candidate
    raise MissingDependencyError(
        f"example-robot-data {dist.version} is installed but its robots folder was not found"
    )


def available_robots() -> list[str]:
    """The robot names whose URDF is present in the installed example-robot-data."""
    robots = example_robot_data_share() / "example-robot-data" / "robots"
    return sorted(name for name, path in ROBOTS.items() if (robots / path).is_file())


@dataclass
class LoadedRobot:
    """A rigid robot ready to carry soft arms.

    Attributes:
        model: its Pinocchio model (fixed base).
        name: a short name (the example-robot-data name, the URDF file's stem, or the
            model's own name).
        urdf_path: the URDF file it came from (None for a model or a text given directly).
        package_dirs: folders that ``package://`` mesh paths resolve against.
        urdf_text: the URDF text it came from, when given as text (else None).
    """

    model: Any
    name: str
    urdf_path: Path | None = None
    package_dirs: list[str] = field(default_factory=list)
    urdf_text: str | None = None

    def urdf(self) -> str | None:
        """Its URDF text (read from its file), or None for a model given directly."""
        if self.urdf_text is not None:
            return self.urdf_text
        return None if self.urdf_path is None else self.urdf_path.read_text(encoding="utf-8")

    def geometry(self, kind: str) -> Any | None:
        """Its ``"visual"`` or ``"collision"`` GeometryModel, or None without a URDF.

        Raises:
            MissingDependencyError: a mesh file cannot be found.
        """
        geometry_type = pin.GeometryType.VISUAL if kind == "visual" else pin.GeometryType.COLLISION
        if self.urdf_text is None and self.urdf_path is None:
            return None
        try:
            if self.urdf_text is not None:
                return pin.buildGeomFromUrdfString(
                    self.model, self.urdf_text, geometry_type, package_dirs=self.package_dirs
                )
            return pin.buildGeomFromUrdf(
                self.model, str(self.urdf_path), geometry_type, package_dirs=self.package_dirs
            )
        except ValueError as exc:
            where = self.urdf_path if self.urdf_path is not None else "the robot's URDF text"
            raise MissingDependencyError(
                f"the {kind} meshes of {where} could not be loaded ({exc}); pass the "
                "folder that package:// paths refer to as package_dirs"
            ) from None


def _share_dirs() -> list[str]:
    try:
        return [str(example_robot_data_share())]
    except MissingDependencyError:
        return []


def load_robot(robot: Any, package_dirs: list[str] | None = None) -> LoadedRobot:
    """The rigid robot of ``robot``: a Pinocchio model, a URDF path, or a robot name.

    Args:
        robot: a ``pinocchio.Model``, a path to a ``.urdf`` file, a URDF text (a string
            starting with ``<``), or a name of :data:`ROBOTS` (example-robot-data).
        package_dirs: extra folders for ``package://`` mesh paths.

    Raises:
        InvalidParameterError: an unknown name (the message lists the available ones), a
            URDF file that does not exist or does not parse, or an unsupported joint.
        SoftMPCTypeError: ``robot`` is none of the three.
    """
    dirs = [*(package_dirs or []), *_share_dirs()]
    if isinstance(robot, pin.Model):
        loaded = LoadedRobot(robot.copy(), robot.name or "robot", None, dirs)
    elif isinstance(robot, str) and robot.lstrip().startswith("<"):
        try:
            model = pin.buildModelFromXML(robot)
        except (ValueError, RuntimeError) as exc:
            raise InvalidParameterError(f"robot URDF text does not parse: {exc}") from None
        loaded = LoadedRobot(model, model.name or "robot", None, dirs, urdf_text=robot)
    elif isinstance(robot, (str, Path)):
        path = Path(robot)
        if path.suffix.lower() == ".urdf" or path.is_file():
            if not path.is_file():
                raise InvalidParameterError(f"robot URDF file {str(path)!r} does not exist")
            loaded = _from_urdf(path, path.stem, [str(path.parent), *dirs])
        else:
            name = str(robot)
            if name not in ROBOTS or name not in available_robots():
                raise InvalidParameterError(
                    f"robot must be a URDF path, a pinocchio.Model or one of "
                    f"{available_robots()}, got {name!r}"
                )
            share = example_robot_data_share()
            loaded = _from_urdf(share / "example-robot-data" / "robots" / ROBOTS[name], name, dirs)
    else:
        raise SoftMPCTypeError(
            f"robot must be a pinocchio.Model, a URDF path or a robot name, got "
            f"{type(robot).__name__}"
        )
    check_joints(loaded.model, loaded.name)
    return loaded


def _from_urdf(path: Path, name: str, dirs: list[str]) -> LoadedRobot:
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as exc:
        raise InvalidParameterError(f"robot URDF {str(path)!r} does not parse: {exc}") from None
    return LoadedRobot(model, name, path, dirs)


def check_joints(model: Any, name: str = "robot") -> None:
    """Refuse every joint that is not a one-coordinate revolute or prismatic joint.

    Raises:
        InvalidParameterError: the first unsupported joint, by name and Pinocchio type.
    """
    for i in range(1, model.njoints):
        kind = model.joints[i].shortname()
        if kind in SUPPORTED_JOINTS:
            continue
        detail = (
            " (a continuous joint: give it limits, type revolute, to make it one coordinate)"
            if "RevoluteUnbounded" in kind or kind.startswith("JointModelRUB")
            else ""
        )
        raise InvalidParameterError(
            f"joint {model.names[i]!r} of {name} must be revolute or prismatic with one "
            f"coordinate, got {kind} with nq={model.joints[i].nq}{detail}"
        )
