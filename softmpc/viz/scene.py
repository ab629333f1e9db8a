"""The meshcat scene of a soft arm: what is drawn, where, and how it is framed.

What is drawn (every size comes from the :class:`~softmpc.model.arm.SoftArm`, the one
source of truth for the geometry):

- the soft arm itself: each segment as its constant-curvature arc, a chain of short
  cylinders of the segment's radius laid along :func:`~softmpc.model.kinematics.arc_points`
  (not the RPPR links), in a saturated orange (:data:`ARM_COLOR`); for a run through
  pressure chambers each segment's colour shows its chamber's gauge pressure
  (:func:`pressure_color`: orange at 0 Pa, red at full scale, violet at full scale the
  other way, for the second chamber of an antagonistic pair);
- the segment boundaries (base, joints between segments, tip) as dark collars at
  :func:`~softmpc.model.kinematics.segment_frames`;
- the reference shape ``q_ref`` as a translucent ghost of the same geometry;
- the tip's trace: the whole path of the tip (and of the reference tip) as lines;
- optionally (``show_rigid=True``) the rigid RPPR equivalent from
  :func:`~softmpc.model.urdf.build_urdf`, loaded and placed by
  ``pinocchio.visualize.MeshcatVisualizer``, drawn just in front of the arc;
- for a run among obstacles, the obstacles and the contact forces as arrows
  (:meth:`ArmScene.draw_environment`, :mod:`softmpc.viz.environment`).

The arm lives in the x-y plane with y up; meshcat's world is z-up, so the whole scene
hangs under the node ``/softmpc`` whose transform turns arm-y into meshcat-z and puts the
middle of the motion at meshcat's origin, where the orbit camera looks.

An :class:`ArmScene` only issues meshcat commands into a ``meshcat.Visualizer``; the
replay (:mod:`softmpc.viz.replay`) records them into a page, the live viewer
(:mod:`softmpc.viz.live`) sends them to its server.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import meshcat.commands
import meshcat.geometry as mg
import meshcat.visualizer
import numpy as np
import numpy.typing as npt

from softmpc.errors import SoftMPCTypeError
from softmpc.model.actuators import Actuator
from softmpc.model.arm import SoftArm
from softmpc.model.kinematics import arc_points, segment_frames, tip_position
from softmpc.model.segments import segment_kind
from softmpc.model.spatial import kinematics as spatial_kinematics
from softmpc.model.urdf import build_urdf
from softmpc.viz._commands import Recorder
from softmpc.viz.environment import ContactDrawing
from softmpc.viz.trajectory import ReplayContacts, ReplayTrajectory

__all__ = [
    "ARM_COLOR",
    "BASE_COLOR",
    "BOUNDARY_COLOR",
    "COUNTER_PRESSURE_COLOR",
    "GHOST_COLOR",
    "GHOST_OPACITY",
    "PIECES_PER_SEGMENT",
    "PRESSURE_COLOR",
    "RIGID_RGBA",
    "TRACE_COLOR",
    "ArmScene",
    "pressure_color",
]

PIECES_PER_SEGMENT = 12
"""Cylinders per segment along its arc: at most q/12 of bend between two pieces."""

ARM_COLOR = 0xFF7A00
"""The soft arm's colour (saturated orange, RGB 255/122/0): distinct from meshcat's blue sky."""

PRESSURE_COLOR = 0xC8102E
"""A segment's colour at full-scale gauge pressure (deep red, RGB 200/16/46)."""

COUNTER_PRESSURE_COLOR = 0x7B1FA2
"""A segment's colour at full-scale net pressure towards negative bending (violet,
RGB 123/31/162): the second chamber of an antagonistic pair."""

GHOST_COLOR = 0x9ADCFF
"""The reference ghost's colour (pale blue), drawn with :data:`GHOST_OPACITY`."""

GHOST_OPACITY = 0.3
"""Opacity of the reference ghost, 0 (invisible) to 1 (opaque), so the arm shows through it."""

BOUNDARY_COLOR = 0x262626
"""Segment boundary collars (near black)."""

TRACE_COLOR = 0xFFF04D
"""The tip's path (yellow); the reference tip's path uses :data:`GHOST_COLOR`."""

RIGID_RGBA = (0.22, 0.30, 0.85, 1.0)
"""The rigid RPPR equivalent (blue), so it stands out in front of the orange arc."""

BASE_COLOR = 0x4A4A4A
"""The base mount, a short disc just below the first segment (dark grey)."""

_GHOST_SCALE = 1.2  # the ghost is a little wider than the arm, so it envelops it when they agree
_CAMERA_FOV = 75.0  # [deg] vertical field of view of meshcat's default camera
_CAMERA_ELEVATION = 0.15  # camera height over the arm's plane, per unit of distance
_FRAMING_MARGIN = 1.25  # the view is this much larger than the motion's bounding box
_SPATIAL_CAMERA = np.array([0.8, 0.45, 1.0])  # a spatial arm's camera direction (three.js)
_MAX_TRACE_POINTS = 600  # the tip path is decimated to at most this many vertices


def _rgb(color: int) -> np.ndarray:
    """0xRRGGBB as (r, g, b) in [0, 1], the components three.js's Color holds."""
    return np.array([(color >> 16) & 0xFF, (color >> 8) & 0xFF, color & 0xFF]) / 255.0


def pressure_color(load: npt.ArrayLike) -> np.ndarray:
    """The colour of a segment whose pressure is ``load`` times its full scale.

    Linear in RGB from :data:`ARM_COLOR` (0: the atmosphere) to :data:`PRESSURE_COLOR`
    (+1) or :data:`COUNTER_PRESSURE_COLOR` (−1); beyond ±1 it stays there.

    Args:
        load: pressure over full scale, any shape (...), [1].

    Returns:
        (r, g, b) in [0, 1], shape (..., 3).
    """
    f = np.clip(np.asarray(load, dtype=float), -1.0, 1.0)[..., None]
    rest = _rgb(ARM_COLOR)
    target = np.where(f >= 0.0, _rgb(PRESSURE_COLOR), _rgb(COUNTER_PRESSURE_COLOR))
    out: np.ndarray = rest + np.abs(f) * (target - rest)
    return out


def _planar_to_4x4(frames: np.ndarray) -> np.ndarray:
    """Planar homogeneous transforms (k, 3, 3) as spatial ones (k, 4, 4) about z."""
    out = np.zeros((frames.shape[0], 4, 4))
    out[:, :2, :2] = frames[:, :2, :2]
    out[:, :2, 3] = frames[:, :2, 2]
    out[:, 2, 2] = 1.0
    out[:, 3, 3] = 1.0
    return out


def upright(gravity: np.ndarray) -> np.ndarray:
    """The rotation taking the world's up (−gravity) to +z (the identity without gravity or
    with gravity along −z; a half turn about x for gravity along +z)."""
    norm = float(np.linalg.norm(gravity))
    if norm == 0.0:
        return np.eye(3)
    up = -gravity / norm
    axis = np.cross(up, (0.0, 0.0, 1.0))
    sin, cos = float(np.linalg.norm(axis)), float(up[2])
    if sin < 1e-12:
        return np.eye(3) if cos > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / sin
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    result: np.ndarray = np.eye(3) + sin * cross + (1.0 - cos) * cross @ cross
    return result


def _y_onto(directions: np.ndarray) -> np.ndarray:
    """Rotations taking +y onto each unit vector of ``directions`` (k, 3), shape (k, 3, 3)
    (the shortest turn; a half turn about z for −y)."""
    out = np.empty((directions.shape[0], 3, 3))
    for j, u in enumerate(directions):
        axis = np.cross((0.0, 1.0, 0.0), u)
        sin, cos = float(np.linalg.norm(axis)), float(u[1])
        if sin < 1e-12:
            out[j] = np.eye(3) if cos > 0 else np.diag([-1.0, -1.0, 1.0])
            continue
        k = axis / sin
        cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        out[j] = np.eye(3) + sin * cross + (1.0 - cos) * cross @ cross
    return out


def _rx90() -> np.ndarray:
    """Rotation by +90° about x: arm-y (up in the arm's plane) becomes meshcat-z."""
    return np.array(
        [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    )


class ArmScene:
    """The meshcat scene of one arm: its objects, their poses for a q, traces and framing.

    A planar arm is drawn in its x-y plane, turned so that its +y is up; a spatial arm in
    3-D, turned so that its gravity points down.

    Args:
        arm: the arm to draw; every size comes from it.
        show_reference: draw the reference as a translucent ghost.
        show_trace: draw the tip's path (:meth:`draw_traces`).
        show_rigid: also draw the rigid RPPR equivalent (Pinocchio's MeshcatVisualizer).
        pieces_per_segment: cylinders along each segment's arc.
        root: the meshcat path the scene hangs under (a robot's scene,
            :class:`~softmpc.viz.robot_scene.RobotScene`, hangs the arm under its mount).

    Raises:
        SoftMPCTypeError: ``arm`` is not a SoftArm.
    """

    ROOT = "/softmpc"
    """Every node of the scene hangs under this meshcat path (by default)."""

    def __init__(
        self,
        arm: SoftArm,
        *,
        show_reference: bool,
        show_trace: bool,
        show_rigid: bool,
        pieces_per_segment: int = PIECES_PER_SEGMENT,
        root: str = ROOT,
    ) -> None:
        if not isinstance(arm, SoftArm):
            raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
        self.ROOT = root
        self.arm = arm
        self.show_reference = bool(show_reference)
        self.show_trace = bool(show_trace)
        self.show_rigid = bool(show_rigid)
        self.pieces = pieces_per_segment
        self.radii = np.array([seg.radius for seg in arm.segments])
        self._rigid: Any = None
        self._rigid_setup: list[Any] = []
        self._rigid_window = Recorder()
        self._mapping = segment_kind(arm).mapping(arm)
        self.spatial = arm.is_spatial

    @property
    def n(self) -> int:
        """Number of coordinates a pose takes (the arm's: its segments, if planar)."""
        return self.arm.n_coordinates

    def rest(self) -> np.ndarray:
        """The pose drawn before any motion: straight, shape (n,)."""
        return np.zeros(self.n)

    def trajectory(self, result: Any, actuator: Actuator | None = None) -> ReplayTrajectory:
        """``result`` as the trajectory this scene plays (:meth:`ReplayTrajectory.from_result`)."""
        return ReplayTrajectory.from_result(result, self.arm, actuator)

    # Paths of the nodes (absolute meshcat paths).
    def _chain(self, name: str) -> str:
        return f"{self.ROOT}/{name}"

    def piece_paths(self, chain: str) -> list[str]:
        """Paths of the cylinders of ``chain`` ("arm" or "reference"), base to tip."""
        n = self.arm.n_segments * self.pieces
        return [f"{self._chain(chain)}/piece{j:03d}" for j in range(n)]

    def boundary_paths(self, chain: str) -> list[str]:
        """Paths of the collars of ``chain``: base, joints between segments, tip."""
        return [f"{self._chain(chain)}/boundary{i}" for i in range(self.arm.n_segments + 1)]

    # Geometry.
    def _draw_chain(self, vis: Any, chain: str, material_for: Callable[..., Any]) -> None:
        for j, path in enumerate(self.piece_paths(chain)):
            i = j // self.pieces
            seg = self.arm.segments[i]
            # A piece is as long as its sub-arc, a little longer than its chord, so the
            # pieces overlap on the inside of the bend and leave no gap on the outside.
            radius = seg.radius * (_GHOST_SCALE if chain == "reference" else 1.0)
            vis[path].set_object(mg.Cylinder(seg.length / self.pieces, radius), material_for())
        for i, path in enumerate(self.boundary_paths(chain)):
            # Boundary i joins segments i-1 and i: a collar around the wider of the two.
            r = float(np.max(self.radii[max(i - 1, 0) : i + 1]))
            vis[path].set_object(mg.Cylinder(0.3 * r, 1.3 * r), material_for(boundary=True))

    def draw(self, vis: Any) -> None:
        """Send the static scene: the chains' objects, the base mount, the rigid model.

        Args:
            vis: the ``meshcat.Visualizer`` to draw into.
        """

        def arm_material(boundary: bool = False) -> Any:
            return mg.MeshPhongMaterial(color=BOUNDARY_COLOR if boundary else ARM_COLOR)

        def ghost_material(boundary: bool = False) -> Any:  # collars as translucent as the rest
            # Front faces only (side=0, three.js FrontSide) and no depth writes: each piece
            # tints what is behind it once, however the translucent pieces are sorted.
            return mg.MeshPhongMaterial(
                color=GHOST_COLOR, opacity=GHOST_OPACITY, depthWrite=False, side=0
            )

        # meshcat's floor grid and axes sit at the world origin, which the framing moves to
        # the middle of the motion: they would cut through the arm, so they start hidden.
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        self._draw_chain(vis, "arm", arm_material)
        if self.show_reference:
            self._draw_chain(vis, "reference", ghost_material)
        r_base = float(self.radii[0])
        # A short disc just behind the base, along the backbone's -y (planar) or -z.
        mount = _rx90() if self.spatial else np.eye(4)
        mount[1 + self.spatial, 3] = -0.3 * r_base
        vis[self._chain("base")].set_object(
            mg.Cylinder(0.6 * r_base, 1.8 * r_base), mg.MeshPhongMaterial(color=BASE_COLOR)
        )
        vis[self._chain("base")].set_transform(mount)
        if self.show_rigid:
            self._draw_rigid(vis)

    def _rigid_visualizer(self) -> Any:
        """Pinocchio's MeshcatVisualizer of the arm's URDF, drawing into a recorder."""
        if self._rigid is None:
            import pinocchio as pin
            from pinocchio.visualize import MeshcatVisualizer

            urdf = build_urdf(self.arm)
            model = pin.buildModelFromXML(urdf)
            visual = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.VISUAL)
            viz = MeshcatVisualizer(model, None, visual)
            recorder_vis = meshcat.Visualizer(window=self._rigid_window)[self._chain("rigid")]
            viz.initViewer(viewer=recorder_vis)
            viz.loadViewerModel(rootNodeName="rppr", visual_color=list(RIGID_RGBA))
            self._rigid_setup = list(self._rigid_window.commands)
            self._rigid_window.commands.clear()
            self._rigid = viz
        return self._rigid

    def _draw_rigid(self, vis: Any) -> None:
        self._rigid_visualizer()
        for command in self._rigid_setup:
            vis.window.send(command)
        # In front of the arc (towards the camera, arm +z), so the links are not hidden in
        # the tube they stand for.
        offset = np.eye(4)
        offset[2, 3] = 2.0 * float(np.max(self.radii))
        vis[self._chain("rigid")].set_transform(offset)

    # Poses.
    def _chain_poses(self, chain: str, q: np.ndarray) -> Iterator[tuple[str, np.ndarray]]:
        points = arc_points(q, self.arm, self.pieces)
        chord = points[1:] - points[:-1]
        middle = 0.5 * (points[1:] + points[:-1])
        if self.spatial:
            # Each cylinder lies along +y in its own frame: turn +y onto the chord; a
            # boundary's collar onto the backbone's tangent (+z of its frame).
            turns = _y_onto(chord / np.linalg.norm(chord, axis=1, keepdims=True))
            for j, path in enumerate(self.piece_paths(chain)):
                pose = np.eye(4)
                pose[:3, :3], pose[:3, 3] = turns[j], middle[j]
                yield path, pose
            frames = spatial_kinematics.segment_frames(q, self.arm) @ _rx90()
            yield from zip(self.boundary_paths(chain), frames, strict=True)
            return
        # Each cylinder lies along +y in its own frame: turn +y onto the chord.
        angle = np.arctan2(-chord[:, 0], chord[:, 1])
        c, s = np.cos(angle), np.sin(angle)
        for j, path in enumerate(self.piece_paths(chain)):
            pose = np.eye(4)
            pose[:2, :2] = [[c[j], -s[j]], [s[j], c[j]]]
            pose[:2, 3] = middle[j]
            yield path, pose
        frames = _planar_to_4x4(segment_frames(q, self.arm))
        yield from zip(self.boundary_paths(chain), frames, strict=True)

    def _rigid_poses(self, q: np.ndarray) -> Iterator[tuple[str, np.ndarray]]:
        viz = self._rigid_visualizer()
        self._rigid_window.commands.clear()
        viz.display(self._mapping.dense_terms(q, np.zeros_like(q))[0])
        for command in self._rigid_window.commands:
            if isinstance(command, meshcat.commands.SetTransform):
                yield command.path.lower(), np.asarray(command.matrix, dtype=float)
        self._rigid_window.commands.clear()

    def poses(self, q: np.ndarray, q_ref: np.ndarray | None) -> list[tuple[str, np.ndarray]]:
        """The pose of every moving node for bending angles q (and reference q_ref).

        Args:
            q: bending angles, shape (n,), [rad].
            q_ref: reference bending angles, shape (n,), [rad], or None (no ghost).

        Returns:
            (meshcat path, pose) pairs, each pose a 4x4 homogeneous transform in the
            arm's frame (translation [m]).
        """
        out = list(self._chain_poses("arm", q))
        if self.show_reference and q_ref is not None:
            out.extend(self._chain_poses("reference", q_ref))
        if self.show_rigid:
            out.extend(self._rigid_poses(q))
        return out

    def piece_colors(self, load: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """The colour of every piece of the arm for its segments' pressures.

        Args:
            load: each segment's pressure over its full scale, shape (n,), [1].

        Returns:
            (meshcat path, (r, g, b) in [0, 1]) pairs, one per arm piece, base to tip.
        """
        rgb = pressure_color(np.repeat(load, self.pieces))
        return list(zip(self.piece_paths("arm"), rgb, strict=True))

    def set_visible_reference(self, vis: Any, visible: bool) -> None:
        """Show or hide the reference ghost (where the scene has one)."""
        if self.show_reference:
            vis[self._chain("reference")].set_property("visible", bool(visible))

    # Traces.
    def draw_traces(self, vis: Any, q: np.ndarray, q_ref: np.ndarray | None) -> None:
        """The whole path of the tip (and of the reference tip) as lines.

        Args:
            vis: the ``meshcat.Visualizer`` to draw into.
            q: bending angles of every sample, shape (N+1, n), [rad].
            q_ref: reference bending angles, shape (N+1, n), [rad], or None.
        """
        if not self.show_trace:
            return
        step = max(1, math.ceil(q.shape[0] / _MAX_TRACE_POINTS))
        lines = [("trace/tip", q, TRACE_COLOR)]
        if self.show_reference and q_ref is not None:
            lines.append(("trace/reference", q_ref, GHOST_COLOR))
        for name, angles, color in lines:
            rows = np.unique(np.r_[np.arange(0, angles.shape[0], step), angles.shape[0] - 1])
            tips = np.array([tip_position(angles[k], self.arm) for k in rows])
            position = np.zeros((3, tips.shape[0]), dtype=np.float32)
            position[: tips.shape[1]] = tips.T
            vis[self._chain(name)].set_object(
                mg.Line(mg.PointsGeometry(position), mg.LineBasicMaterial(color=color))
            )

    # Framing.
    def _view(self, points: np.ndarray) -> tuple[np.ndarray, float]:
        """(centre (2,) [m], half width [m]) of the view that frames ``points`` (k, 2) [m]."""
        pad = 2.0 * float(np.max(self.radii))
        low, high = points.min(axis=0) - pad, points.max(axis=0) + pad
        return 0.5 * (low + high), 0.5 * float(np.max(high - low)) * _FRAMING_MARGIN

    def frame(self, vis: Any, points: np.ndarray) -> None:
        """Centre the scene on ``points`` (arm plane, (k, 2) [m]; a spatial arm's (k, 3))
        and back the camera off."""
        if self.spatial:
            self._frame_spatial(vis, points)
            return
        centre, half = self._view(points)
        distance = half / math.tan(math.radians(_CAMERA_FOV / 2.0))
        root = _rx90()
        root[:3, 3] = -(root[:3, :3] @ np.array([centre[0], centre[1], 0.0]))
        vis[self.ROOT].set_transform(root)
        # The camera's own frame is three.js's y-up one: (x, height, towards the viewer).
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [0.0, _CAMERA_ELEVATION * distance, distance]
        )

    def _frame_spatial(self, vis: Any, points: np.ndarray) -> None:
        """Centre a spatial arm's scene on ``points`` (k, 3) [m], turned so that its gravity
        points down, the camera backed off along a diagonal."""
        pad = 2.0 * float(np.max(self.radii))
        low, high = points.min(axis=0) - pad, points.max(axis=0) + pad
        centre = 0.5 * (low + high)
        half = 0.5 * float(np.max(high - low)) * _FRAMING_MARGIN
        distance = half / math.tan(math.radians(_CAMERA_FOV / 2.0))
        root = np.eye(4)
        root[:3, :3] = upright(np.asarray(self.arm.gravity, dtype=float))
        root[:3, 3] = -(root[:3, :3] @ centre)
        vis[self.ROOT].set_transform(root)
        direction = _SPATIAL_CAMERA / np.linalg.norm(_SPATIAL_CAMERA)
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", (distance * direction).tolist()
        )

    # Obstacles and contact forces.
    def draw_environment(
        self, vis: Any, contacts: ReplayContacts, points: np.ndarray
    ) -> ContactDrawing:
        """Send the obstacles of ``contacts`` and its force arrows (hidden until posed).

        Args:
            vis: the ``meshcat.Visualizer`` to draw into.
            contacts: the run's obstacles and contact pairs.
            points: the points the scene is framed on (:meth:`frame`), (k, 2) [m]; a
                plane's slab is sized from that view.

        Returns:
            The drawing, whose :meth:`~softmpc.viz.environment.ContactDrawing.arrows` poses
            the arrows at each instant.
        """
        drawing = ContactDrawing(
            self.ROOT,
            contacts.environment,
            contacts.n_pairs,
            float(np.max(self.radii)),
            contacts.n_moving,
        )
        centre, half = self._view(points)
        drawing.draw(vis, centre, 2.0 * half)
        return drawing

    def workspace_points(self) -> np.ndarray:
        """Corners of the square the arm can reach, for framing before any motion is known."""
        reach = self.arm.total_length
        if self.spatial:
            return np.array([[-reach, -reach, -0.25 * reach], [reach, reach, reach]])
        return np.array([[-reach, -0.25 * reach], [reach, reach]])

    def motion_points(self, q: np.ndarray, q_ref: np.ndarray | None) -> np.ndarray:
        """Backbone points of every frame (actual and reference), for framing a replay."""
        sets = [q] if q_ref is None or not self.show_reference else [q, q_ref]
        return np.vstack([arc_points(qk, self.arm, 4) for angles in sets for qk in angles])
