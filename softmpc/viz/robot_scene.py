"""The meshcat scene of a rigid robot carrying a soft arm: the robot's meshes, the arm on its mount.

What is drawn:

- the rigid robot with its own meshes (the URDF's visual meshes, e.g. example-robot-data's
  Collada files with their materials, or its collision meshes, far smaller), loaded and
  placed by Pinocchio's ``pinocchio.visualize.MeshcatVisualizer``, whose commands are
  recorded (:class:`~softmpc.viz._commands.Recorder`): the meshes once into the scene,
  and for each pose the ``set_transform`` of every mesh, which go into the replay's
  animation as the arm's pieces do;
- the soft arm drawn as an arm alone is (:class:`~softmpc.viz.scene.ArmScene`: its arcs,
  collars, reference ghost and pressure colours) in its own base frame, under a node
  whose transform is that frame's placement in the world at each pose (the mount frame ∘
  the placement, :meth:`~softmpc.model.hybrid.HybridRobot.base_placements`), so the
  finger's plane is carried and tilted with the hand;
- the tip's path in the world (and the reference's: the tip at q_ref, the rigid joints'
  reference included) as lines.

The robot's world is z-up, as meshcat's is: the scene's root only moves the middle of the
motion to meshcat's origin, where the orbit camera looks, and the camera looks at the
finger's plane obliquely.
"""

from __future__ import annotations

import math
from typing import Any

import meshcat.commands
import meshcat.geometry as mg
import meshcat.visualizer
import numpy as np
import pinocchio as pin

from softmpc.errors import InvalidParameterError, MissingDependencyError, SoftMPCTypeError
from softmpc.model.actuators import Actuator
from softmpc.model.hybrid import HybridRobot
from softmpc.model.kinematics import arc_points
from softmpc.viz._commands import Recorder
from softmpc.viz.environment import ContactDrawing
from softmpc.viz.scene import GHOST_COLOR, TRACE_COLOR, ArmScene, upright
from softmpc.viz.trajectory import ReplayTrajectory

__all__ = ["MESHES", "RobotScene", "robot_scene"]

MESHES = ("visual", "collision")
"""Which of the robot's meshes a scene draws: the URDF's visual or collision geometry."""

_CAMERA_FOV = 75.0  # [deg] meshcat's default camera
_CAMERA_DIRECTION = np.array([0.45, 0.35, 1.0])  # (x, height, towards the viewer), three.js
_FRAMING_MARGIN = 1.1
_MAX_TRACE_POINTS = 600


class RobotScene:
    """The meshcat scene of a robot carrying soft arms, posed by q = (q_rigid, q_arm0, ...).

    It offers what :class:`~softmpc.viz.scene.ArmScene` offers (``draw``, ``frame``,
    ``poses``, ``piece_colors``, ``draw_traces``, ...), so the replay and the live viewer
    play either.

    Args:
        robot: the robot (each of its arms drawn on its mount).
        show_reference: draw each arm's reference as a translucent ghost on its mount.
        show_trace: draw the world tip's path.
        meshes: ``"visual"`` or ``"collision"`` (:data:`MESHES`).

    Raises:
        SoftMPCTypeError: ``robot`` is not a HybridRobot.
        InvalidParameterError: an unknown ``meshes``.
        MissingDependencyError: the robot's meshes cannot be loaded.
    """

    ROOT = "/softmpc"
    """Every node of the scene hangs under this meshcat path."""

    def __init__(
        self,
        robot: HybridRobot,
        *,
        show_reference: bool = True,
        show_trace: bool = True,
        meshes: str = "visual",
    ) -> None:
        if not isinstance(robot, HybridRobot):
            raise SoftMPCTypeError(f"robot must be a HybridRobot, got {type(robot).__name__}")
        if meshes not in MESHES:
            raise InvalidParameterError(f"meshes must be one of {list(MESHES)}, got {meshes!r}")
        self.robot = robot
        self.arm = robot.arms[0]
        self.meshes = meshes
        self.show_reference = bool(show_reference)
        self.show_trace = bool(show_trace)
        self.n_rigid = robot.n_rigid
        self.fingers = [
            ArmScene(
                mount.arm,
                show_reference=show_reference,
                show_trace=False,
                show_rigid=False,
                root=f"{self.ROOT}/mount{'' if k == 0 else k}",
            )
            for k, mount in enumerate(robot.mounts)
        ]
        self.finger = self.fingers[0]
        self._slices = [block.q_slice for block in robot.layout.blocks]
        self._model = robot.robot.model
        self._data = self._model.createData()
        self._mounts = [(int(self._model.getFrameId(m.frame)), m.placement) for m in robot.mounts]
        self._window = Recorder()
        self._viz: Any = None
        self._setup: list[Any] = []

    @property
    def n(self) -> int:
        """Number of coordinates a pose takes (n_rigid + the arm's segments)."""
        return int(self.robot.n)

    def rest(self) -> np.ndarray:
        """The pose drawn before any motion: the robot's neutral pose, the arm straight."""
        result: np.ndarray = self.robot.neutral()
        return result

    def trajectory(self, result: Any, actuator: Actuator | None = None) -> ReplayTrajectory:
        """``result`` (a robot's run) as the trajectory this scene plays: q = (q_rigid,
        q_soft), and the arm's pressures from its part (``result.soft()``).

        Raises:
            SoftMPCTypeError: ``result`` is not a robot's run (no ``soft()``).
            ShapeError, InvalidParameterError: as :meth:`ReplayTrajectory.from_result`.
        """
        if not callable(getattr(result, "soft", None)) or getattr(result, "n_rigid", 0) != (
            self.n_rigid
        ):
            raise SoftMPCTypeError(
                f"result must be a run of this robot ({self.n_rigid} rigid joints), got "
                f"{type(result).__name__} with n_rigid = {getattr(result, 'n_rigid', None)}"
            )
        arm_part = ReplayTrajectory.from_result(_first_arm(result.soft(), self), self.arm, actuator)
        q_ref = getattr(result, "q_ref", None)
        return ReplayTrajectory(
            t=arm_part.t,
            q=np.asarray(result.q, dtype=float),
            q_ref=None if q_ref is None else np.asarray(q_ref, dtype=float),
            pressure=arm_part.pressure,
            full_scale=arm_part.full_scale,
            two_sided=arm_part.two_sided,
            contacts=arm_part.contacts,
        )

    # The robot's meshes, through Pinocchio's visualizer into a recorder.
    def _visualizer(self) -> Any:
        if self._viz is None:
            from pinocchio.visualize import MeshcatVisualizer

            geometry = self.robot.robot.geometry(self.meshes)
            if geometry is None:
                raise MissingDependencyError(
                    f"{self.robot.robot.name} was given as a model without a URDF: it has no "
                    "meshes to draw"
                )
            viz = MeshcatVisualizer(self._model, None, geometry)
            viz.initViewer(viewer=meshcat.Visualizer(window=self._window)[f"{self.ROOT}/robot"])
            viz.loadViewerModel(rootNodeName=self.robot.robot.name)
            self._setup = list(self._window.commands)
            self._window.commands.clear()
            self._viz = viz
        return self._viz

    def draw(self, vis: Any) -> None:
        """Send the static scene: the robot's meshes and the arm's objects."""
        self._visualizer()
        for command in self._setup:
            vis.window.send(command)
        for finger in self.fingers:
            finger.draw(vis)

    def _rigid(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q[: self.n_rigid], dtype=float)

    def base_pose(self, q: np.ndarray, arm: int = 0) -> np.ndarray:
        """Arm ``arm``'s base frame in the world at q, a 4x4 homogeneous transform [m]."""
        pin.framesForwardKinematics(self._model, self._data, self._rigid(q))
        mount, placement = self._mounts[arm]
        result: np.ndarray = (self._data.oMf[mount] * placement).homogeneous
        return result

    def _mesh_poses(self, q: np.ndarray) -> list[tuple[str, np.ndarray]]:
        viz = self._visualizer()
        self._window.commands.clear()
        viz.display(self._rigid(q))
        out = [
            (command.path.lower(), np.asarray(command.matrix, dtype=float))
            for command in self._window.commands
            if isinstance(command, meshcat.commands.SetTransform)
        ]
        self._window.commands.clear()
        return out

    def poses(self, q: np.ndarray, q_ref: np.ndarray | None) -> list[tuple[str, np.ndarray]]:
        """The pose of every moving node at q = (q_rigid, q_soft) (and the ghost at q_ref).

        Returns:
            (meshcat path, 4x4 pose) pairs: the meshes' in the world, the mount node's
            (the arm's base frame in the world), the arm's pieces in that frame.
        """
        out = self._mesh_poses(q)
        for k, (finger, own) in enumerate(zip(self.fingers, self._slices, strict=True)):
            out.append((finger.ROOT, self.base_pose(q, k)))
            out.extend(finger.poses(q[own], None if q_ref is None else q_ref[own]))
        return out

    def piece_colors(self, load: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """The arm's pieces' colours for its segments' pressures (as ArmScene's)."""
        return self.finger.piece_colors(load)

    def set_visible_reference(self, vis: Any, visible: bool) -> None:
        """Show or hide the arms' reference ghosts."""
        for finger in self.fingers:
            finger.set_visible_reference(vis, visible)

    def _world_points(self, q: np.ndarray) -> np.ndarray:
        """The arms' backbones in the world at q, shape (k, 3), [m]."""
        parts = []
        for k, (finger, own) in enumerate(zip(self.fingers, self._slices, strict=True)):
            points = arc_points(q[own], finger.arm, 4)  # (k, 2) planar, (k, 3) spatial
            local = np.zeros((points.shape[0], 4))
            local[:, : points.shape[1]], local[:, 3] = points, 1.0
            parts.append((self.base_pose(q, k) @ local.T).T[:, :3])
        return np.vstack(parts)

    def draw_traces(self, vis: Any, q: np.ndarray, q_ref: np.ndarray | None) -> None:
        """The world tip's path (and the reference's) as lines, for every sample of q."""
        if not self.show_trace:
            return
        step = max(1, math.ceil(q.shape[0] / _MAX_TRACE_POINTS))
        lines = [("trace/tip", q, TRACE_COLOR)]
        if self.show_reference and q_ref is not None:
            lines.append(("trace/reference", q_ref, GHOST_COLOR))
        for name, angles, color in lines:
            rows = np.unique(np.r_[np.arange(0, angles.shape[0], step), angles.shape[0] - 1])
            tips = np.array([self.robot.tip_position(angles[k]) for k in rows])
            vis[f"{self.ROOT}/{name}"].set_object(
                mg.Line(
                    mg.PointsGeometry(tips.T.astype(np.float32)),
                    mg.LineBasicMaterial(color=color),
                )
            )

    def motion_points(self, q: np.ndarray, q_ref: np.ndarray | None) -> np.ndarray:
        """Points framing the motion: the robot's base and joints, the arm's backbone."""
        del q_ref
        points = [np.zeros((1, 3))]
        for qk in q:
            pin.forwardKinematics(self._model, self._data, self._rigid(qk))
            points.append(np.array([m.translation for m in self._data.oMi]))
            points.append(self._world_points(qk))
        return np.vstack(points)

    def workspace_points(self) -> np.ndarray:
        """The points framing the robot at rest (before any motion is known)."""
        return self.motion_points(self.rest()[None, :], None)

    def draw_environment(self, vis: Any, contacts: Any, points: np.ndarray) -> ContactDrawing:
        """Send the obstacles of ``contacts`` (a :class:`~softmpc.viz.trajectory.
        ReplayContacts`, in the world frame) and its force arrows, hidden until posed, as
        :meth:`ArmScene.draw_environment` does; ``points`` (k, 3) [m] frame the view that
        sizes a plane's slab."""
        radius = max(float(np.max(f.radii)) for f in self.fingers)
        drawing = ContactDrawing(
            self.ROOT, contacts.environment, contacts.n_pairs, radius, contacts.n_moving
        )
        low, high = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
        drawing.draw(vis, 0.5 * (low + high), float(np.max(high - low)) * _FRAMING_MARGIN)
        return drawing

    def frame(self, vis: Any, points: np.ndarray) -> None:
        """Centre the scene on ``points`` (world, (k, 3) [m]), turn it so that the world's
        gravity points down (meshcat's −z: no turn for a z-up robot), and back the camera
        off."""
        low, high = points.min(axis=0), points.max(axis=0)
        centre = 0.5 * (low + high)
        half = 0.5 * float(np.max(high - low)) * _FRAMING_MARGIN
        distance = half / math.tan(math.radians(_CAMERA_FOV / 2.0)) + half
        root = np.eye(4)
        root[:3, :3] = upright(np.asarray(self.robot.gravity, dtype=float))
        root[:3, 3] = -(root[:3, :3] @ centre)
        vis[self.ROOT].set_transform(root)
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        direction = _CAMERA_DIRECTION / np.linalg.norm(_CAMERA_DIRECTION)
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", (distance * direction).tolist()
        )


def robot_scene(
    robot: HybridRobot, *, show_reference: bool, show_trace: bool, meshes: str = "visual"
) -> RobotScene:
    """A :class:`RobotScene` (the live viewer's and the replay's way to one)."""
    return RobotScene(robot, show_reference=show_reference, show_trace=show_trace, meshes=meshes)


def _first_arm(result: Any, scene: RobotScene) -> Any:
    """The first arm's part of a robot's soft part ``result`` (``result.soft()``: no
    rigid columns), for the pressures of its pieces."""
    first = scene._slices[0]
    own = slice(first.start - scene.n_rigid, first.stop - scene.n_rigid)
    if own.start == 0 and own.stop == result.q.shape[1]:
        return result
    import dataclasses

    u = None if result.u is None else result.u[:, own]
    return dataclasses.replace(
        result, q=result.q[:, own], dq=result.dq[:, own], q_ref=result.q_ref[:, own],
        tau=result.tau[:, own], u=u,
    )  # fmt: skip
