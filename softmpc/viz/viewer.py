"""meshcat views of a soft arm: a live viewer on 127.0.0.1 and a self-contained HTML replay.

What is drawn (every size comes from the :class:`~softmpc.model.arm.SoftArm`):

- the soft arm itself: each segment as its constant-curvature arc, a chain of short
  cylinders of the segment's radius laid along :func:`~softmpc.model.kinematics.arc_points`
  (not the RPPR links), in a saturated orange (:data:`ARM_COLOR`);
- the segment boundaries (base, joints between segments, tip) as dark collars at
  :func:`~softmpc.model.kinematics.segment_frames`;
- the reference shape ``q_ref`` as a translucent ghost of the same geometry;
- the tip's trace: the whole path of the tip (and of the reference tip) as lines;
- optionally (``show_rigid=True``) the rigid RPPR equivalent from
  :func:`~softmpc.model.urdf.build_urdf`, loaded and placed by
  ``pinocchio.visualize.MeshcatVisualizer``, drawn just in front of the arc.

The arm lives in the x-y plane with y up (DESIGN.md); meshcat's world is z-up, so the whole
scene hangs under the node ``/softmpc`` whose transform turns arm-y into meshcat-z and puts
the middle of the motion at meshcat's origin, where the orbit camera looks.

A replay (:func:`replay_html`, :func:`write_replay`) needs no server: the scene and the
animation are meshcat commands, packed with the msgpack packer meshcat uses (umsgpack) and
embedded in base64 next to meshcat's own JavaScript bundle, so the file plays offline.
:class:`LiveViewer` starts its own meshcat server process bound to 127.0.0.1 only and ends it
on :meth:`LiveViewer.close` (meshcat 0.3.2's own launcher listens on every interface and
leaves its process behind, so it is not used).
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Iterator
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np
import numpy.typing as npt

from softmpc._atomic import staged_file
from softmpc._validation import as_matrix, as_vector, positive
from softmpc.errors import (
    InvalidParameterError,
    MissingDependencyError,
    SoftMPCError,
    SoftMPCTypeError,
)
from softmpc.model.arm import SoftArm
from softmpc.model.kinematics import arc_points, segment_frames, tip_position
from softmpc.model.mapping import CurvatureMapping
from softmpc.model.urdf import build_urdf

__all__ = [
    "ARM_COLOR",
    "DEFAULT_FPS",
    "LIVE_FPS",
    "LOOPBACK",
    "PIECES_PER_SEGMENT",
    "LiveViewer",
    "ReplayTrajectory",
    "replay_html",
    "write_replay",
]

LOOPBACK = "127.0.0.1"
"""The only address the live viewer's server listens on (web page and zmq socket)."""

DEFAULT_FPS = 30.0
"""Frame rate of a replay [1/s]: a 3 s run is 91 frames, about 1.4 MB of HTML."""

LIVE_FPS = 30.0
"""Frames per second the live viewer sends while playing (each frame is ~60 commands)."""

PIECES_PER_SEGMENT = 12
"""Cylinders per segment along its arc: at most q/12 of bend between two pieces."""

ARM_COLOR = 0xFF7A00
"""The soft arm's colour (saturated orange, RGB 255/122/0): distinct from meshcat's blue sky."""

GHOST_COLOR = 0x9ADCFF
"""The reference ghost's colour (pale blue), drawn with :data:`GHOST_OPACITY`."""

GHOST_OPACITY = 0.3
BOUNDARY_COLOR = 0x262626
"""Segment boundary collars (near black)."""

TRACE_COLOR = 0xFFF04D
"""The tip's path (yellow); the reference tip's path uses :data:`GHOST_COLOR`."""

RIGID_RGBA = (0.22, 0.30, 0.85, 1.0)
"""The rigid RPPR equivalent (blue), so it stands out in front of the orange arc."""

BASE_COLOR = 0x4A4A4A

_GHOST_SCALE = 1.2  # the ghost is a little wider than the arm, so it envelops it when they agree
_CAMERA_FOV = 75.0  # [deg] vertical field of view of meshcat's default camera
_CAMERA_ELEVATION = 0.15  # camera height over the arm's plane, per unit of distance
_FRAMING_MARGIN = 1.25  # the view is this much larger than the motion's bounding box
_MAX_TRACE_POINTS = 600  # the tip path is decimated to at most this many vertices
_SERVER_START_TIMEOUT = 30.0  # [s]
_REQUEST_TIMEOUT = 10.0  # [s] for one command to the server
_STOP_TIMEOUT = 5.0  # [s] to wait for the server after SIGTERM before SIGKILL
_PARENT_POLL = 0.5  # [s] the server checks this often that its parent still lives

_REPLAY_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; background: #191970; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#softmpc-caption {{ position: absolute; left: 8px; bottom: 8px; color: #fff;
  font: 13px sans-serif; text-shadow: 0 0 3px #000; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="softmpc-caption">{caption}</div>
<script>
{bundle}
</script>
<script type="application/json" id="softmpc-commands">{commands}</script>
<script>
(function () {{
  "use strict";
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  var commands = JSON.parse(document.getElementById("softmpc-commands").textContent);
  commands.forEach(function (encoded) {{
    var text = atob(encoded);
    var bytes = new Uint8Array(text.length);
    for (var i = 0; i < text.length; i++) {{ bytes[i] = text.charCodeAt(i); }}
    viewer.handle_command_bytearray(bytes);
  }});
  var caption = document.getElementById("softmpc-caption");
  var base = caption.textContent;
  function tick() {{
    caption.textContent = base + "  |  t = " + viewer.animator.time.toFixed(2) + " s";
    requestAnimationFrame(tick);
  }}
  requestAnimationFrame(tick);
  window.softmpcViewer = viewer;
}})();
</script>
</body>
</html>
"""


def _meshcat() -> Any:
    """Import meshcat (and its parts used here), or say how to install it."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.commands
        import meshcat.geometry
        import meshcat.path
        import meshcat.visualizer
        import umsgpack  # noqa: F401  (meshcat's packer, used by _pack)
    except ImportError as exc:
        raise MissingDependencyError(
            "the meshcat viewer needs the meshcat package: pip install meshcat"
        ) from exc
    return meshcat


def _pack(command: Any) -> bytes:
    """A meshcat command as the msgpack bytes its viewer decodes.

    Floats go in single precision: float32 resolves 0.1 m to 1e-8 m, far below a pixel,
    and halves the size of an animation.
    """
    import umsgpack

    return bytes(umsgpack.packb(command.lower(), force_float_precision="single"))


# --- the trajectory a replay shows -------------------------------------------------------


@dataclass(frozen=True)
class ReplayTrajectory:
    """The validated motion of a result: times, bending angles and (optionally) reference.

    Attributes:
        t: sample times, strictly increasing, shape (N+1,), [s].
        q: bending angles, shape (N+1, n), [rad].
        q_ref: reference bending angles, shape (N+1, n), [rad], or None.
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None

    @classmethod
    def from_result(cls, result: Any, arm: SoftArm) -> ReplayTrajectory:
        """Read ``result.t``, ``result.q`` and (if present) ``result.q_ref``.

        Args:
            result: a :class:`~softmpc.sim.loop.SimulationResult` or any object with the
                attributes ``t`` (N+1,) and ``q`` (N+1, n), and optionally ``q_ref``.
            arm: the arm the result belongs to (fixes n).

        Raises:
            SoftMPCTypeError: ``result`` lacks ``t`` or ``q``.
            ShapeError: an array has the wrong shape for the arm.
            InvalidParameterError: fewer than two samples, or ``t`` not strictly increasing.
        """
        for name in ("t", "q"):
            if not hasattr(result, name):
                raise SoftMPCTypeError(
                    f"result must have attribute {name!r} (a SimulationResult), "
                    f"got {type(result).__name__}"
                )
        t = as_vector(result.t, "result.t")
        if t.shape[0] < 2:
            raise InvalidParameterError(
                f"result.t must hold at least 2 samples to replay, got {t.shape[0]}"
            )
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise InvalidParameterError(
                f"result.t must be strictly increasing, got t[{k}]={t[k]!r} and "
                f"t[{k + 1}]={t[k + 1]!r}"
            )
        shape = (t.shape[0], arm.n_segments)
        q = as_matrix(result.q, "result.q", shape)
        q_ref_raw = getattr(result, "q_ref", None)
        q_ref = None if q_ref_raw is None else as_matrix(q_ref_raw, "result.q_ref", shape)
        return cls(t=t, q=q, q_ref=q_ref)

    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0])

    def resampled(self, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Evenly spaced frames spanning the whole result, about ``fps`` per second.

        The frame spacing is duration / (m - 1) with m = ceil(duration·fps) + 1, so the
        first and last frames are the first and last samples and the spacing is at most
        1/fps (exactly 1/fps when duration·fps is an integer).

        Returns:
            (times (m,) [s], q (m, n) [rad], q_ref (m, n) [rad] or None), by linear
            interpolation of the samples.
        """
        m = math.ceil(self.duration * fps - 1e-9) + 1
        times = np.linspace(self.t[0], self.t[-1], max(m, 2))

        def interp(values: np.ndarray) -> np.ndarray:
            return np.column_stack(
                [np.interp(times, self.t, values[:, i]) for i in range(values.shape[1])]
            )

        q_ref = None if self.q_ref is None else interp(self.q_ref)
        return times, interp(self.q), q_ref


# --- the scene: what is drawn and where ----------------------------------------------------


class _Window(Protocol):
    """What meshcat.Visualizer needs of its window: a way to send one command."""

    def send(self, command: Any) -> None: ...


class _Recorder:
    """A meshcat window that keeps the commands instead of sending them anywhere."""

    def __init__(self) -> None:
        self.commands: list[Any] = []

    def send(self, command: Any) -> None:
        self.commands.append(command)


def _planar_to_4x4(frames: np.ndarray) -> np.ndarray:
    """Planar homogeneous transforms (k, 3, 3) as spatial ones (k, 4, 4) about z."""
    out = np.zeros((frames.shape[0], 4, 4))
    out[:, :2, :2] = frames[:, :2, :2]
    out[:, :2, 3] = frames[:, :2, 2]
    out[:, 2, 2] = 1.0
    out[:, 3, 3] = 1.0
    return out


def _rx90() -> np.ndarray:
    """Rotation by +90° about x: arm-y (up in the arm's plane) becomes meshcat-z."""
    return np.array(
        [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    )


class _ArmScene:
    """The meshcat scene of one arm: objects, their poses for a q, traces and framing."""

    ROOT = "/softmpc"
    """Every node of the scene hangs under this meshcat path."""

    def __init__(
        self,
        arm: SoftArm,
        *,
        show_reference: bool,
        show_trace: bool,
        show_rigid: bool,
        pieces_per_segment: int = PIECES_PER_SEGMENT,
    ) -> None:
        if not isinstance(arm, SoftArm):
            raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
        self.arm = arm
        self.show_reference = bool(show_reference)
        self.show_trace = bool(show_trace)
        self.show_rigid = bool(show_rigid)
        self.pieces = pieces_per_segment
        self.radii = np.array([seg.radius for seg in arm.segments])
        self._rigid: Any = None
        self._rigid_setup: list[Any] = []
        self._rigid_window = _Recorder()
        self._mapping = CurvatureMapping(arm.lengths)

    # Paths of the nodes (absolute meshcat paths).
    def _chain(self, name: str) -> str:
        return f"{self.ROOT}/{name}"

    def piece_paths(self, chain: str) -> list[str]:
        n = self.arm.n_segments * self.pieces
        return [f"{self._chain(chain)}/piece{j:03d}" for j in range(n)]

    def boundary_paths(self, chain: str) -> list[str]:
        return [f"{self._chain(chain)}/boundary{i}" for i in range(self.arm.n_segments + 1)]

    # Geometry.
    def _draw_chain(self, vis: Any, chain: str, material_for: Any) -> None:
        mg = _meshcat().geometry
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
        """Send the static scene: the chains' objects, the base mount, the rigid model."""
        mg = _meshcat().geometry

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
        mount = np.eye(4)
        mount[1, 3] = -0.3 * r_base  # a short disc just below the base, along -y
        vis[self._chain("base")].set_object(
            mg.Cylinder(0.6 * r_base, 1.8 * r_base), mg.MeshPhongMaterial(color=BASE_COLOR)
        )
        vis[self._chain("base")].set_transform(mount)
        if self.show_rigid:
            self._draw_rigid(vis)

    def _rigid_visualizer(self) -> Any:
        """Pinocchio's MeshcatVisualizer of the arm's URDF, drawing into a recorder."""
        if self._rigid is None:
            meshcat = _meshcat()
            try:
                import pinocchio as pin
                from pinocchio.visualize import MeshcatVisualizer
            except ImportError as exc:  # pragma: no cover - pin is a hard dependency
                raise MissingDependencyError(
                    "show_rigid needs Pinocchio's meshcat visualizer: pip install pin"
                ) from exc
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
        import meshcat.commands

        viz = self._rigid_visualizer()
        self._rigid_window.commands.clear()
        viz.display(self._mapping.joint_positions(q))
        for command in self._rigid_window.commands:
            if isinstance(command, meshcat.commands.SetTransform):
                yield command.path.lower(), np.asarray(command.matrix, dtype=float)
        self._rigid_window.commands.clear()

    def poses(self, q: np.ndarray, q_ref: np.ndarray | None) -> list[tuple[str, np.ndarray]]:
        """The pose of every moving node for bending angles q (and reference q_ref)."""
        out = list(self._chain_poses("arm", q))
        if self.show_reference and q_ref is not None:
            out.extend(self._chain_poses("reference", q_ref))
        if self.show_rigid:
            out.extend(self._rigid_poses(q))
        return out

    def set_visible_reference(self, vis: Any, visible: bool) -> None:
        if self.show_reference:
            vis[self._chain("reference")].set_property("visible", bool(visible))

    # Traces.
    def draw_traces(self, vis: Any, q: np.ndarray, q_ref: np.ndarray | None) -> None:
        """The whole path of the tip (and of the reference tip) as lines."""
        if not self.show_trace:
            return
        mg = _meshcat().geometry
        step = max(1, math.ceil(q.shape[0] / _MAX_TRACE_POINTS))
        lines = [("trace/tip", q, TRACE_COLOR)]
        if self.show_reference and q_ref is not None:
            lines.append(("trace/reference", q_ref, GHOST_COLOR))
        for name, angles, color in lines:
            rows = np.unique(np.r_[np.arange(0, angles.shape[0], step), angles.shape[0] - 1])
            tips = np.array([tip_position(angles[k], self.arm) for k in rows])
            position = np.zeros((3, tips.shape[0]), dtype=np.float32)
            position[:2] = tips.T
            vis[self._chain(name)].set_object(
                mg.Line(mg.PointsGeometry(position), mg.LineBasicMaterial(color=color))
            )

    # Framing.
    def frame(self, vis: Any, points: np.ndarray) -> None:
        """Centre the scene on ``points`` (arm plane, (k, 2) [m]) and back the camera off."""
        pad = 2.0 * float(np.max(self.radii))
        low, high = points.min(axis=0) - pad, points.max(axis=0) + pad
        centre = 0.5 * (low + high)
        half = 0.5 * float(np.max(high - low)) * _FRAMING_MARGIN
        distance = half / math.tan(math.radians(_CAMERA_FOV / 2.0))
        root = _rx90()
        root[:3, 3] = -(root[:3, :3] @ np.array([centre[0], centre[1], 0.0]))
        vis[self.ROOT].set_transform(root)
        # The camera's own frame is three.js's y-up one: (x, height, towards the viewer).
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [0.0, _CAMERA_ELEVATION * distance, distance]
        )

    def workspace_points(self) -> np.ndarray:
        """Corners of the square the arm can reach, for framing before any motion is known."""
        reach = self.arm.total_length
        return np.array([[-reach, -0.25 * reach], [reach, reach]])

    def motion_points(self, q: np.ndarray, q_ref: np.ndarray | None) -> np.ndarray:
        """Backbone points of every frame (actual and reference), for framing a replay."""
        sets = [q] if q_ref is None or not self.show_reference else [q, q_ref]
        return np.vstack([arc_points(qk, self.arm, 4) for angles in sets for qk in angles])


# --- headless recording ------------------------------------------------------------------


def _replay_commands(
    trajectory: ReplayTrajectory, scene: _ArmScene, fps: float
) -> tuple[list[Any], int]:
    """The meshcat commands of a replay (scene, first pose, looping animation), and m frames."""
    meshcat = _meshcat()
    times, q, q_ref = trajectory.resampled(fps)
    recorder = _Recorder()
    vis = meshcat.Visualizer(window=recorder)
    scene.draw(vis)
    scene.frame(vis, scene.motion_points(q, q_ref))
    scene.draw_traces(vis, trajectory.q, trajectory.q_ref)
    first_ref = None if q_ref is None else q_ref[0]
    for path, pose in scene.poses(q[0], first_ref):
        vis[path].set_transform(pose)
    # Key times are frame numbers; the clip's fps is the true frame rate, so the clip lasts
    # exactly the result's duration and plays in real time.
    frame_rate = (times.shape[0] - 1) / trajectory.duration
    animation = meshcat.animation.Animation(default_framerate=frame_rate)
    for k in range(times.shape[0]):
        frame = animation.at_frame(vis, k)
        for path, pose in scene.poses(q[k], None if q_ref is None else q_ref[k]):
            frame[path].set_transform(pose)
    # repetitions=inf with three.js's LoopRepeat: loops until the page is closed.
    vis.set_animation(animation, play=True, repetitions=math.inf)
    return recorder.commands, times.shape[0]


def _bundle_js() -> str:
    """meshcat's JavaScript viewer bundle, as shipped inside the meshcat package."""
    meshcat = _meshcat()
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MissingDependencyError(
            f"meshcat's viewer bundle {path} is missing; reinstall it: pip install meshcat"
        ) from exc
    # Inline, "</script" would end the script element; it can only occur inside a string
    # literal of the bundle, where "<\/script" means the same.
    return text.replace("</script", "<\\/script")


def _check_fps(fps: float) -> float:
    return positive(fps, "fps", "1/s")


def replay_html(
    result: Any,
    arm: SoftArm,
    *,
    fps: float = DEFAULT_FPS,
    show_reference: bool = True,
    show_trace: bool = True,
    show_rigid: bool = False,
) -> str:
    """One self-contained HTML page that plays ``result`` in real time, looping, offline.

    The page holds meshcat's JavaScript bundle and the scene and animation as base64
    msgpack meshcat commands (``<script id="softmpc-commands">``, a JSON list); it loads
    nothing from anywhere and needs no server. About 0.85 MB is the bundle; the animation
    adds about 0.14 MB per second of motion at 30 fps for the two-segment arm.

    Args:
        result: a :class:`~softmpc.sim.loop.SimulationResult` (or any object with ``t``
            (N+1,) [s], ``q`` (N+1, n) [rad] and optionally ``q_ref`` (N+1, n) [rad]).
        arm: the arm that was simulated; all drawn sizes come from it.
        fps: frames per second of the animation [1/s] (the motion is interpolated).
        show_reference: draw ``q_ref`` as a translucent ghost (if the result has one).
        show_trace: draw the whole path of the tip (and of the reference tip).
        show_rigid: also draw the rigid RPPR equivalent (Pinocchio's MeshcatVisualizer).

    Returns:
        The HTML document.

    Raises:
        MissingDependencyError: meshcat is not installed.
        SoftMPCTypeError, ShapeError, InvalidParameterError: a bad result or argument.
    """
    fps = _check_fps(fps)
    scene = _ArmScene(
        arm, show_reference=show_reference, show_trace=show_trace, show_rigid=show_rigid
    )
    trajectory = ReplayTrajectory.from_result(result, arm)
    commands, frames = _replay_commands(trajectory, scene, fps)
    encoded = [base64.b64encode(_pack(c)).decode("ascii") for c in commands]
    caption = (
        f"softmpc replay: {arm.n_segments}-segment arm, {trajectory.duration:.2f} s, "
        f"{frames} frames, looping"
    )
    return _REPLAY_TEMPLATE.format(
        title="softmpc replay",
        caption=caption,
        bundle=_bundle_js(),
        commands=json.dumps(encoded),
    )


def write_replay(
    result: Any,
    arm: SoftArm,
    path: str | PathLike[str],
    *,
    fps: float = DEFAULT_FPS,
    show_reference: bool = True,
    show_trace: bool = True,
    show_rigid: bool = False,
) -> Path:
    """Write :func:`replay_html` of ``result`` to ``path`` atomically.

    The page is written to a temporary file in the same folder and moved over ``path``
    (os.replace, by :func:`softmpc._atomic.staged_file`) only once complete and synced, so
    an existing file is replaced whole or not at all.

    Args:
        result, arm, fps, show_reference, show_trace, show_rigid: as :func:`replay_html`.
        path: the HTML file to write (its folder is created if missing).

    Returns:
        The path written.

    Raises:
        InvalidParameterError: ``path`` cannot be written.
        And everything :func:`replay_html` raises (before anything is written).
    """
    html = replay_html(
        result,
        arm,
        fps=fps,
        show_reference=show_reference,
        show_trace=show_trace,
        show_rigid=show_rigid,
    )
    target = Path(path)
    with staged_file(target) as tmp:
        try:
            with tmp.open("w", encoding="utf-8") as handle:
                handle.write(html)
                handle.flush()
                os.fsync(handle.fileno())
        except OSError as exc:
            raise InvalidParameterError(
                f"cannot write replay {target}: {exc.strerror or exc}"
            ) from exc
    return target


# --- live viewing --------------------------------------------------------------------------


def _serve() -> None:
    """Entry point of the server process: meshcat's ZMQ/WebSocket bridge on 127.0.0.1.

    Arguments (sys.argv): the web port (0 picks a free one) and the parent's pid. Prints
    ``zmq_url=...`` and ``web_url=...`` once listening; stops when the parent is gone.
    """
    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    import zmq
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    port, parent = int(sys.argv[1]), int(sys.argv[2])
    bound: list[int] = []

    class LoopbackBridge(ZMQWebSocketBridge):
        def make_app(self) -> Any:
            app = super().make_app()

            def listen(port: int, **kwargs: Any) -> Any:
                # meshcat's bridge calls app.listen(port), which binds every interface.
                sockets = tornado.netutil.bind_sockets(port, address=LOOPBACK)
                server = tornado.httpserver.HTTPServer(app, **kwargs)
                server.add_sockets(sockets)
                bound.append(sockets[0].getsockname()[1])
                return server

            app.listen = listen
            return app

    bridge = LoopbackBridge(zmq_url=f"tcp://{LOOPBACK}:*", host=LOOPBACK, port=port)
    bridge.zmq_url = bridge.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
    bridge.fileserver_port = bound[0]
    bridge.web_url = f"http://{LOOPBACK}:{bound[0]}/static/"
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)

    def orphaned() -> None:
        if os.getppid() != parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(orphaned, _PARENT_POLL * 1000.0).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


def _stop_process(process: subprocess.Popen[bytes], log: IO[bytes]) -> None:
    """Terminate the server and wait for it.

    It is killed if it does not stop in time, or if a second Ctrl-C interrupts the wait:
    this runs once (a finalizer), so it must not return with the server still running.
    """
    try:
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=_STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    except KeyboardInterrupt:
        process.kill()
        process.wait()
        raise
    finally:
        if process.stdout is not None:
            process.stdout.close()
        log.close()


def _read_urls(process: subprocess.Popen[bytes], log: IO[bytes], timeout: float) -> dict[str, str]:
    """Read ``zmq_url=`` and ``web_url=`` from the server's stdout within ``timeout``."""
    stdout = process.stdout
    if stdout is None:  # not reachable: the server is started with stdout=PIPE
        raise SoftMPCError("the meshcat server has no output to read its address from")
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    while len(urls) < 2:
        remaining = deadline - time.monotonic()
        ready = remaining > 0 and select.select([stdout], [], [], remaining)[0]
        line = stdout.readline() if ready else b""
        if not line:
            log.seek(0)
            detail = log.read().decode("utf-8", "replace").strip().splitlines()[-5:]
            state = "exited" if process.poll() is not None else f"did not start in {timeout} s"
            raise SoftMPCError(
                f"the meshcat server {state}: " + (" | ".join(detail) or "no output")
            )
        key, _, value = line.decode("utf-8", "replace").strip().partition("=")
        if key in ("zmq_url", "web_url"):
            urls[key] = value
    return urls


class _Connection:
    """A meshcat window that sends each command to the server over zmq (REQ/REP)."""

    def __init__(self, zmq_url: str, timeout: float) -> None:
        import zmq

        self._zmq = zmq
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.REQ)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))
        self._socket.setsockopt(zmq.SNDTIMEO, int(timeout * 1000))
        self._socket.connect(zmq_url)
        self._timeout = timeout

    def send(self, command: Any) -> None:
        data = command.lower()
        try:
            self._socket.send_multipart(
                [data["type"].encode("utf-8"), data["path"].encode("utf-8"), _pack(command)]
            )
            self._socket.recv()
        except self._zmq.Again as exc:
            raise SoftMPCError(
                f"the meshcat server did not answer within {self._timeout} s"
            ) from exc

    def close(self) -> None:
        self._socket.close(linger=0)
        self._context.term()


class LiveViewer:
    """A meshcat viewer in the browser, served from 127.0.0.1 by a process this object owns.

    Use it as a context manager, which ends the server on leaving (also on an exception or
    Ctrl-C)::

        with LiveViewer(arm) as viewer:
            print(viewer.url)          # open it in a browser on this machine
            viewer.play(result, loop=True)

    Args:
        arm: the arm to draw; all sizes come from it.
        port: the web port on 127.0.0.1, or None for a free one.
        show_reference: draw the reference as a translucent ghost.
        show_trace: draw the whole tip path of a played result.
        show_rigid: also draw the rigid RPPR equivalent (Pinocchio's MeshcatVisualizer).

    Attributes:
        url: the viewer's web address, ``http://127.0.0.1:PORT/static/``.
        process: the server process (None once closed).

    Raises:
        MissingDependencyError: meshcat is not installed.
        SoftMPCError: the server did not start.
    """

    def __init__(
        self,
        arm: SoftArm,
        *,
        port: int | None = None,
        show_reference: bool = True,
        show_trace: bool = True,
        show_rigid: bool = False,
    ) -> None:
        meshcat = _meshcat()
        self._scene = _ArmScene(
            arm, show_reference=show_reference, show_trace=show_trace, show_rigid=show_rigid
        )
        web_port = 0 if port is None else _check_port(port)
        self._stop = threading.Event()
        self._connection: _Connection | None = None
        log = tempfile.TemporaryFile()
        self.process: subprocess.Popen[bytes] | None = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "from softmpc.viz.viewer import _serve; _serve()",
                str(web_port),
                str(os.getpid()),
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            bufsize=0,  # unbuffered: select() below must see every line still unread
            stderr=log,
            start_new_session=True,  # Ctrl-C reaches this process, which then ends the server
            # `python -c` puts its working folder first on sys.path: run it where this very
            # softmpc package lives, so the server imports it (and not, say, the unbuilt
            # softmpc/ of a clone the user happens to be in).
            cwd=Path(__file__).resolve().parents[1],
        )
        self._finalizer = weakref.finalize(self, _stop_process, self.process, log)
        try:
            urls = _read_urls(self.process, log, _SERVER_START_TIMEOUT)
            self.url: str = urls["web_url"]
            self._connection = _Connection(urls["zmq_url"], _REQUEST_TIMEOUT)
            self._vis = meshcat.Visualizer(window=self._connection)
            self._scene.draw(self._vis)
            self._scene.frame(self._vis, self._scene.workspace_points())
            self.show(np.zeros(arm.n_segments))
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has ended the server."""
        return self.process is None

    def _require_open(self) -> Any:
        if self.closed:
            raise SoftMPCError("the LiveViewer is closed")
        return self._vis

    def show(self, q: npt.ArrayLike, q_ref: npt.ArrayLike | None = None) -> None:
        """Draw the arm at bending angles q, and the reference ghost at q_ref if given.

        Args:
            q: bending angles, shape (n,), [rad].
            q_ref: reference bending angles, shape (n,), [rad], or None to hide the ghost.
        """
        vis = self._require_open()
        n = self._scene.arm.n_segments
        qv = as_vector(q, "q", n)
        qr = None if q_ref is None else as_vector(q_ref, "q_ref", n)
        for path, pose in self._scene.poses(qv, qr):
            vis[path].set_transform(pose)
        self._scene.set_visible_reference(vis, qr is not None)

    def play(self, result: Any, speed: float = 1.0, loop: bool = False) -> None:
        """Play ``result`` at ``speed`` times real time, :data:`LIVE_FPS` frames a second.

        Returns when the motion has played once (``loop=False``), or when :meth:`stop` is
        called from another thread. Ctrl-C raises KeyboardInterrupt out of it, also in a
        process that started with SIGINT ignored (as a shell's background job does); the
        previous SIGINT handler is back when it returns.

        Args:
            result: a SimulationResult or any object with ``t``, ``q`` (and ``q_ref``).
            speed: playback speed, 1 for real time.
            loop: start over at the end, until stopped.
        """
        vis = self._require_open()
        rate = positive(speed, "speed")
        trajectory = ReplayTrajectory.from_result(result, self._scene.arm)
        self._scene.draw_traces(vis, trajectory.q, trajectory.q_ref)
        self._stop.clear()
        with _ctrl_c_raises():
            while True:
                self._play_once(trajectory, rate)
                if not loop or self._stop.is_set():
                    return

    def _play_once(self, trajectory: ReplayTrajectory, rate: float) -> None:
        """Show, about LIVE_FPS times a second, the sample due at the current time."""
        t, q, q_ref = trajectory.t - trajectory.t[0], trajectory.q, trajectory.q_ref
        start = time.monotonic()
        while not self._stop.is_set():
            frame_start = time.monotonic()
            elapsed = (frame_start - start) * rate
            if elapsed >= t[-1]:
                break
            k = int(np.searchsorted(t, elapsed, side="right")) - 1
            self.show(q[k], None if q_ref is None else q_ref[k])
            self._stop.wait(max(0.0, frame_start + 1.0 / LIVE_FPS - time.monotonic()))
        if not self._stop.is_set():
            self.show(q[-1], None if q_ref is None else q_ref[-1])

    def stop(self) -> None:
        """Make a running :meth:`play` return (safe to call from another thread)."""
        self._stop.set()

    def close(self) -> None:
        """End the server process and wait for it; idempotent."""
        self._stop.set()
        if self._connection is not None:
            self._connection.close()
            self._connection = None
        if self.process is not None:
            self.process = None
            self._finalizer()


@contextlib.contextmanager
def _ctrl_c_raises() -> Iterator[None]:
    """Within the block, Ctrl-C (SIGINT) raises KeyboardInterrupt; the handler is put back after.

    Python raises KeyboardInterrupt only while SIGINT's handler is its own. A process can
    start with SIGINT ignored (a POSIX shell starts a background job ``cmd &`` so, when it
    has no job control, and Python keeps it) or earlier code may have set it to be ignored
    or to the system default: a looping :meth:`LiveViewer.play` would then never end on
    Ctrl-C, or the process would die without ending its server. So for these two
    dispositions Python's handler is installed for the block and the previous one restored
    on leaving it, whatever happens inside. A handler installed from Python (someone's own
    choice of what Ctrl-C means) is left alone, and so is everything outside the main
    thread, where handlers cannot be set (:meth:`LiveViewer.stop` ends a play from there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous not in (signal.SIG_IGN, signal.SIG_DFL):
        yield
        return
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _check_port(port: int) -> int:
    if isinstance(port, bool) or not isinstance(port, int | np.integer):
        raise SoftMPCTypeError(f"port must be an integer, got {type(port).__name__} {port!r}")
    if not 1 <= int(port) <= 65535:
        raise InvalidParameterError(f"port must be in [1, 65535], got {port}")
    return int(port)
