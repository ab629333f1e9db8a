"""The arm's meshcat scene (softmpc.viz.scene): every size from the arm, poses on the arcs.

The scene is drawn into a recording window (no server, no page) and the commands decoded
as a browser would receive them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import meshcat
import numpy as np
import pytest
import umsgpack
from viz_helpers import ARM, make_result

from softmpc.errors import SoftMPCTypeError
from softmpc.model.arm import Segment, SoftArm
from softmpc.model.kinematics import arc_points, segment_frames
from softmpc.viz._commands import Recorder, pack
from softmpc.viz.scene import (
    ARM_COLOR,
    COUNTER_PRESSURE_COLOR,
    PIECES_PER_SEGMENT,
    PRESSURE_COLOR,
    ArmScene,
    pressure_color,
)


def scene(arm: SoftArm = ARM, **options: bool) -> ArmScene:
    shown = {"show_reference": True, "show_trace": True, "show_rigid": False} | options
    return ArmScene(arm, **shown)


def recorded(draw: Callable[[Any], None]) -> list[dict[str, Any]]:
    """The commands ``draw(vis)`` sends, decoded from the bytes a browser receives."""
    recorder = Recorder()
    draw(meshcat.Visualizer(window=recorder))
    return [umsgpack.unpackb(pack(c)) for c in recorder.commands]


def test_geometry_comes_from_the_arm() -> None:
    arm = SoftArm(
        segments=(
            Segment(length=0.05, mass=0.01, stiffness=0.1, damping=0.001, radius=0.004),
            Segment(length=0.09, mass=0.02, stiffness=0.1, damping=0.001, radius=0.011),
            Segment(length=0.03, mass=0.01, stiffness=0.1, damping=0.001, radius=0.006),
        )
    )
    commands = recorded(scene(arm).draw)
    cylinders = {
        c["path"]: c["object"]["geometries"][0]
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith("/softmpc/arm/piece")
    }
    pieces = PIECES_PER_SEGMENT
    assert len(cylinders) == 3 * pieces
    for j, geometry in enumerate(cylinders[p] for p in sorted(cylinders)):
        seg = arm.segments[j // pieces]
        assert geometry["type"] == "CylinderGeometry"
        np.testing.assert_allclose(geometry["radiusTop"], seg.radius, rtol=1e-6)
        np.testing.assert_allclose(geometry["height"], seg.length / pieces, rtol=1e-6)
    assert all("/softmpc/arm/boundary" + str(i) in {c["path"] for c in commands} for i in range(4))
    material = next(
        c for c in commands if c["path"] == "/softmpc/arm/piece000" and c["type"] == "set_object"
    )["object"]["materials"][0]
    assert material["color"] == ARM_COLOR


def test_pieces_lie_on_the_arc_and_collars_at_the_segment_frames() -> None:
    q = np.array([0.7, -0.4])
    poses = dict(scene().poses(q, None))
    points = arc_points(q, ARM, PIECES_PER_SEGMENT)
    for j in range(ARM.n_segments * PIECES_PER_SEGMENT):
        pose = poses[f"/softmpc/arm/piece{j:03d}"]
        chord = points[j + 1] - points[j]
        np.testing.assert_allclose(pose[:2, 3], 0.5 * (points[j] + points[j + 1]), atol=1e-12)
        np.testing.assert_allclose(pose[2, 3], 0.0, atol=1e-12)
        # A cylinder lies along its own +y: that axis is turned onto the chord.
        np.testing.assert_allclose(pose[:2, 1], chord / np.linalg.norm(chord), atol=1e-12)
    for i, frame in enumerate(segment_frames(q, ARM)):
        pose = poses[f"/softmpc/arm/boundary{i}"]
        np.testing.assert_allclose(pose[:2, :2], frame[:2, :2], atol=1e-12)
        np.testing.assert_allclose(pose[:2, 3], frame[:2, 2], atol=1e-12)
    assert not any(path.startswith("/softmpc/reference/") for path in poses)  # no q_ref


def test_reference_ghost_follows_q_ref_only_where_shown() -> None:
    q, q_ref = np.array([0.2, 0.1]), np.array([0.5, 0.6])
    poses = dict(scene().poses(q, q_ref))
    tip = segment_frames(q_ref, ARM)[-1]
    n = ARM.n_segments
    np.testing.assert_allclose(
        poses[f"/softmpc/reference/boundary{n}"][:2, 3], tip[:2, 2], atol=1e-12
    )
    hidden = scene(show_reference=False)
    assert not any(p.startswith("/softmpc/reference") for p, _ in hidden.poses(q, q_ref))
    assert not any(c["path"].startswith("/softmpc/reference") for c in recorded(hidden.draw))


def test_trace_is_the_tip_path() -> None:
    result = make_result()
    commands = {
        c["path"]: c
        for c in recorded(lambda vis: scene().draw_traces(vis, result.q, result.q_ref))
        if c["type"] == "set_object"
    }
    line = commands["/softmpc/trace/tip"]["object"]
    assert line["object"]["type"] == "Line"
    packed = line["geometries"][0]["data"]["attributes"]["position"]["array"]
    vertices = np.frombuffer(packed.data, dtype=np.float32).reshape(-1, 3)
    assert vertices.shape[0] <= 600  # 3001 samples, decimated
    np.testing.assert_allclose(vertices[0, :2], result.tip[0], atol=1e-7)
    np.testing.assert_allclose(vertices[-1, :2], result.tip[-1], atol=1e-7)
    middle = vertices.shape[0] // 2
    nearest = np.min(np.linalg.norm(result.tip - vertices[middle, :2], axis=1))
    assert nearest < 1e-7
    assert "/softmpc/trace/reference" in commands
    no_trace = scene(show_trace=False)
    assert recorded(lambda vis: no_trace.draw_traces(vis, result.q, result.q_ref)) == []


def test_framing_puts_the_middle_of_the_motion_at_the_origin() -> None:
    points = np.array([[-0.02, 0.01], [0.08, 0.13]])
    (root,) = [
        c for c in recorded(lambda vis: scene().frame(vis, points)) if c["path"] == "/softmpc"
    ]
    transform = np.array(root["matrix"]).reshape(4, 4).T
    centre = np.array([0.03, 0.07, 0.0, 1.0])
    np.testing.assert_allclose(transform @ centre, [0.0, 0.0, 0.0, 1.0], atol=1e-7)
    # Arm-y (up in the arm's plane) is meshcat's z (up in its world).
    np.testing.assert_allclose(transform[:3, 1], [0.0, 0.0, 1.0], atol=1e-7)


def test_scene_needs_a_soft_arm() -> None:
    with pytest.raises(SoftMPCTypeError, match="arm must be a SoftArm, got str"):
        ArmScene("paper", show_reference=True, show_trace=True, show_rigid=False)


def hex_rgb(color: int) -> np.ndarray:
    return np.array([color >> 16, (color >> 8) & 0xFF, color & 0xFF]) / 255.0


def test_pressure_colour_runs_from_the_rest_colour_to_the_pressure_colours() -> None:
    rest, high, low = hex_rgb(ARM_COLOR), hex_rgb(PRESSURE_COLOR), hex_rgb(COUNTER_PRESSURE_COLOR)
    np.testing.assert_allclose(pressure_color(0.0), rest, atol=1e-15)
    np.testing.assert_allclose(pressure_color([1.0, 3.0]), [high, high], atol=1e-15)
    np.testing.assert_allclose(pressure_color([-1.0, -2.0]), [low, low], atol=1e-15)
    np.testing.assert_allclose(pressure_color(0.25), 0.75 * rest + 0.25 * high, atol=1e-15)
    # Redder with pressure: red over green grows along the positive side.
    rgb = pressure_color(np.linspace(0.0, 1.0, 11))
    assert np.all(np.diff(rgb[:, 0] - rgb[:, 1]) > 0.0)
    assert pressure_color(np.zeros((2, 4))).shape == (2, 4, 3)


def test_piece_colours_follow_their_segment() -> None:
    arm_scene = scene()
    pairs = arm_scene.piece_colors(np.array([1.0, -0.5]))
    assert [path for path, _ in pairs] == arm_scene.piece_paths("arm")
    colours = np.array([rgb for _, rgb in pairs])
    base, tip = colours[:PIECES_PER_SEGMENT], colours[PIECES_PER_SEGMENT:]
    np.testing.assert_allclose(
        base, np.tile(hex_rgb(PRESSURE_COLOR), (PIECES_PER_SEGMENT, 1)), atol=1e-15
    )
    halfway = 0.5 * hex_rgb(ARM_COLOR) + 0.5 * hex_rgb(COUNTER_PRESSURE_COLOR)
    np.testing.assert_allclose(tip, np.tile(halfway, (PIECES_PER_SEGMENT, 1)), atol=1e-15)
