"""A run of the arm as one self-contained HTML page that plays offline, with no server.

The scene (:class:`~softmpc.viz.scene.ArmScene`) and the animation are meshcat commands,
recorded instead of sent, packed with the msgpack packer meshcat uses (umsgpack) and
embedded in base64 next to meshcat's own JavaScript bundle, inlined: the page loads
nothing from anywhere and plays the motion in real time, looping.

A run among obstacles (``result.contacts``) also shows the obstacles (fixed, and free
objects moving with their recorded poses) and each contact pair's force as an arrow
(:mod:`softmpc.viz.environment`) whose pose, length (a ``.scale`` track) and visibility (a
``.visible`` track) are animated with the arm, and a legend of the arrows' scale.

A run through pressure chambers also animates each segment's colour with its gauge
pressure (:func:`~softmpc.viz.scene.pressure_color`): a ``.material.color`` track (three.js's
ColorKeyframeTrack) on each arm piece's mesh, next to the pieces' pose tracks, and a
legend of the colour scale in the page.
"""

from __future__ import annotations

import base64
import json
import math
import os
from os import PathLike
from pathlib import Path
from typing import Any

import meshcat
import meshcat.animation
import meshcat.visualizer
import numpy as np

from softmpc._atomic import staged_file
from softmpc._validation import positive
from softmpc.errors import InvalidParameterError, MissingDependencyError
from softmpc.model.actuators import Actuator
from softmpc.model.arm import SoftArm
from softmpc.model.hybrid import HybridRobot
from softmpc.viz._commands import Recorder, pack
from softmpc.viz.environment import FORCE_COLOR, ContactDrawing, force_legend, stretched
from softmpc.viz.robot_scene import RobotScene
from softmpc.viz.scene import ArmScene, pressure_color
from softmpc.viz.trajectory import ReplayTrajectory

__all__ = ["DEFAULT_FPS", "replay_html", "write_replay"]

DEFAULT_FPS = 30.0
"""Frame rate of a replay [1/s]: a 3 s run is 91 frames, about 1.4 MB of HTML."""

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
#softmpc-legend {{ position: absolute; left: 8px; bottom: 30px; color: #fff;
  font: 13px sans-serif; text-shadow: 0 0 3px #000; pointer-events: none; }}
#softmpc-legend span.bar {{ display: inline-block; width: 120px; height: 10px;
  margin: 0 6px; vertical-align: middle; border: 1px solid #000; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="softmpc-caption">{caption}</div>{legend}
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


def _replay_commands(
    trajectory: ReplayTrajectory, scene: ArmScene | RobotScene, fps: float
) -> tuple[list[Any], int]:
    """The meshcat commands of a replay (scene, first pose, looping animation), and m frames."""
    times, q, q_ref = trajectory.resampled(fps)
    recorder = Recorder()
    vis = meshcat.Visualizer(window=recorder)
    scene.draw(vis)
    points = scene.motion_points(q, q_ref)
    scene.frame(vis, points)
    scene.draw_traces(vis, trajectory.q, trajectory.q_ref)
    contacts, drawing, moving = trajectory.contacts_at(times), None, None
    if contacts is not None and trajectory.contacts is not None:
        drawing = scene.draw_environment(vis, trajectory.contacts, points)
        moving = trajectory.objects_at(times)
    first_ref = None if q_ref is None else q_ref[0]
    for path, pose in scene.poses(q[0], first_ref):
        vis[path].set_transform(pose)
    load = trajectory.load_at(times)
    if load is not None:
        for path, rgb in scene.piece_colors(load[0]):
            vis[path].set_property("color", [*rgb.tolist(), 1.0])  # meshcat's (r, g, b, a)
    if drawing is not None and contacts is not None:
        _pose_contacts(vis, drawing, contacts, moving, 0, animated=False)
    # Key times are frame numbers; the clip's fps is the true frame rate, so the clip lasts
    # exactly the result's duration and plays in real time.
    frame_rate = (times.shape[0] - 1) / trajectory.duration
    animation = meshcat.animation.Animation(default_framerate=frame_rate)
    for k in range(times.shape[0]):
        frame = animation.at_frame(vis, k)
        for path, pose in scene.poses(q[k], None if q_ref is None else q_ref[k]):
            frame[path].set_transform(pose)
        if load is not None:
            # The colour lives on the piece's mesh, the node "<object>" under its path.
            for path, rgb in scene.piece_colors(load[k]):
                frame[f"{path}/<object>"].set_property("material.color", "color", rgb.tolist())
        if drawing is not None and contacts is not None:
            _pose_contacts(frame, drawing, contacts, moving, k, animated=True)
    # repetitions=inf with three.js's LoopRepeat: loops until the page is closed.
    vis.set_animation(animation, play=True, repetitions=math.inf)
    return recorder.commands, times.shape[0]


def _pose_contacts(
    target: Any,
    drawing: ContactDrawing,
    contacts: tuple[np.ndarray, np.ndarray, np.ndarray],
    moving: np.ndarray | None,
    k: int,
    *,
    animated: bool,
) -> None:
    """Pose frame k's force arrows and free objects in ``target``: the visualizer (the
    first frame, before playing) or the animation's frame k (the arrow's length as a
    ``.scale`` track, its visibility as a ``.visible`` track)."""
    for path, pose, length, shown in drawing.arrows(*(c[k] for c in contacts)):
        if animated:
            target[path].set_transform(pose)
            target[path].set_property("scale", "vector3", [1.0, length, 1.0])
            target[path].set_property("visible", "boolean", shown)
        else:
            target[path].set_transform(stretched(pose, length))
            target[path].set_property("visible", shown)
    if moving is not None:
        for path, pose in drawing.object_poses(moving[k]):
            target[path].set_transform(pose)


def _css_color(rgb: Any) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgb)


def _legend(trajectory: ReplayTrajectory) -> str:
    """The colour scale of the pressures and the force arrows' scale, as HTML ("" for a
    run with neither)."""
    lines = []
    if trajectory.full_scale is not None:
        lines.append(_pressure_legend(trajectory.full_scale, trajectory.two_sided))
    if trajectory.contacts is not None:
        arrow = f'<span style="color: #{FORCE_COLOR:06x}">&#x2192;</span>'
        lines.append(f"{arrow} {force_legend()}")
    return f'\n<div id="softmpc-legend">{"<br>".join(lines)}</div>' if lines else ""


def _pressure_legend(full_scale: Any, two_sided: bool) -> str:
    """The colour scale of the pressures, one line of HTML."""
    scales = sorted({round(float(s) / 1e3, 6) for s in full_scale})
    top = " / ".join(f"{s:g}" for s in scales) + " kPa"
    stops = [-1.0, 0.0, 1.0] if two_sided else [0.0, 1.0]
    gradient = ", ".join(_css_color(pressure_color(f)) for f in stops)
    what = "net chamber pressure p₁ − p₂" if two_sided else "chamber pressure"
    low = f"−{top}" if two_sided else "0 kPa"
    return (
        f"segment colour: {what} (gauge) {low}"
        f'<span class="bar" style="background: linear-gradient(to right, {gradient})"></span>'
        f"{top}"
    )


def _bundle_js() -> str:
    """meshcat's JavaScript viewer bundle, as shipped inside the meshcat package."""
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
    arm: SoftArm | HybridRobot,
    *,
    fps: float = DEFAULT_FPS,
    show_reference: bool = True,
    show_trace: bool = True,
    show_rigid: bool = False,
    actuator: Actuator | None = None,
    meshes: str = "visual",
) -> str:
    """One self-contained HTML page that plays ``result`` in real time, looping, offline.

    The page holds meshcat's JavaScript bundle and the scene and animation as base64
    msgpack meshcat commands (``<script id="softmpc-commands">``, a JSON list); it loads
    nothing from anywhere and needs no server. About 0.85 MB is the bundle; the animation
    adds about 0.14 MB per second of motion at 30 fps for the two-segment arm.

    Args:
        result: a :class:`~softmpc.sim.result.SimulationResult` (or any object with ``t``
            (N+1,) [s], ``q`` (N+1, n) [rad] and optionally ``q_ref`` (N+1, n) [rad]).
        arm: the arm that was simulated; all drawn sizes come from it. Or the
            :class:`~softmpc.model.hybrid.HybridRobot` that carried it (a result of that
            robot, q = (q_rigid, q_soft)): the robot is drawn with its own meshes and the
            arm on its mount (:class:`~softmpc.viz.robot_scene.RobotScene`; ``show_rigid``
            does not apply).
        fps: frames per second of the animation [1/s] (the motion is interpolated).
        show_reference: draw ``q_ref`` as a translucent ghost (if the result has one).
        show_trace: draw the whole path of the tip (and of the reference tip).
        show_rigid: also draw the rigid RPPR equivalent (Pinocchio's MeshcatVisualizer).
        actuator: the actuator the run was driven through (None: ``arm.actuator``); for
            pressure chambers each segment's colour follows its gauge pressure
            (:class:`~softmpc.viz.trajectory.ReplayTrajectory`, from ``result.z`` or
            ``result.u``) and the page has a legend; an ideal torque input draws the arm
            in its one colour.
        meshes: a robot's ``"visual"`` meshes (example-robot-data's Panda: about 15 MB of
            page) or its ``"collision"`` meshes (far smaller).

    Returns:
        The HTML document.

    Raises:
        MissingDependencyError: meshcat's viewer bundle is missing (a broken install).
        SoftMPCTypeError, ShapeError, InvalidParameterError: a bad result or argument.
    """
    fps = _check_fps(fps)
    scene: ArmScene | RobotScene
    if isinstance(arm, HybridRobot):
        scene = RobotScene(arm, show_reference=show_reference, show_trace=show_trace, meshes=meshes)
        what = f"{arm.robot.name} carrying a {arm.arms[0].n_segments}-segment arm"
    else:
        scene = ArmScene(
            arm, show_reference=show_reference, show_trace=show_trace, show_rigid=show_rigid
        )
        what = f"{arm.n_segments}-segment arm"
    trajectory = scene.trajectory(result, actuator)
    commands, frames = _replay_commands(trajectory, scene, fps)
    encoded = [base64.b64encode(pack(c)).decode("ascii") for c in commands]
    caption = f"softmpc replay: {what}, {trajectory.duration:.2f} s, {frames} frames, looping"
    return _REPLAY_TEMPLATE.format(
        title="softmpc replay",
        caption=caption,
        legend=_legend(trajectory),
        bundle=_bundle_js(),
        commands=json.dumps(encoded),
    )


def write_replay(
    result: Any,
    arm: SoftArm | HybridRobot,
    path: str | PathLike[str],
    *,
    fps: float = DEFAULT_FPS,
    show_reference: bool = True,
    show_trace: bool = True,
    show_rigid: bool = False,
    actuator: Actuator | None = None,
    meshes: str = "visual",
) -> Path:
    """Write :func:`replay_html` of ``result`` to ``path`` atomically.

    The page is written to a temporary file in the same folder and moved over ``path``
    (os.replace, by :func:`softmpc._atomic.staged_file`) only once complete and synced, so
    an existing file is replaced whole or not at all.

    Args:
        result: as :func:`replay_html`.
        arm: as :func:`replay_html`.
        fps: as :func:`replay_html`.
        show_reference: as :func:`replay_html`.
        show_trace: as :func:`replay_html`.
        show_rigid: as :func:`replay_html`.
        actuator: as :func:`replay_html`.
        meshes: as :func:`replay_html`.
        path: the HTML file to write (its folder is created if missing).

    Returns:
        The path written.

    Raises:
        InvalidParameterError: ``path`` cannot be written.
        MissingDependencyError, SoftMPCTypeError, ShapeError, InvalidParameterError: as
            :func:`replay_html` (before anything is written).
    """
    html = replay_html(
        result,
        arm,
        fps=fps,
        show_reference=show_reference,
        show_trace=show_trace,
        show_rigid=show_rigid,
        actuator=actuator,
        meshes=meshes,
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
