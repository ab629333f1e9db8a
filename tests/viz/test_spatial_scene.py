"""The meshcat scene of a spatial arm: its pieces along the 3-D arcs, its collars along the
backbone's tangent, and the scene turned so that its gravity points down."""

from __future__ import annotations

import numpy as np

import softmpc
from softmpc.model import kinematics
from softmpc.model.spatial import kinematics as spatial_kinematics
from softmpc.viz.scene import ArmScene, upright


def _arm(gravity: tuple[float, float, float]) -> softmpc.SoftArm:
    segment = softmpc.Segment(0.07, 0.02, 0.07, 0.003, spatial=True, elongation=True)
    return softmpc.SoftArm((segment, segment), gravity=gravity)


def test_pieces_and_collars_follow_the_spatial_arcs() -> None:
    arm = _arm((0.0, 0.0, 9.81))
    scene = ArmScene(arm, show_reference=False, show_trace=False, show_rigid=False)
    assert scene.n == 6
    assert scene.rest().shape == (6,)
    q = np.array([0.5, -0.3, 0.1, -0.4, 0.6, -0.05])
    poses = dict(scene.poses(q, None))
    points = kinematics.arc_points(q, arm, scene.pieces)
    for j, path in enumerate(scene.piece_paths("arm")):
        pose = poses[path]
        np.testing.assert_allclose(pose[:3, 3], 0.5 * (points[j] + points[j + 1]), atol=1e-15)
        chord = points[j + 1] - points[j]
        np.testing.assert_allclose(pose[:3, 1], chord / np.linalg.norm(chord), atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)
    frames = spatial_kinematics.segment_frames(q, arm)
    for frame, path in zip(frames, scene.boundary_paths("arm"), strict=True):
        np.testing.assert_allclose(poses[path][:3, 1], frame[:3, 2], atol=1e-12)  # the tangent
        np.testing.assert_allclose(poses[path][:3, 3], frame[:3, 3], atol=1e-15)


def test_upright_turns_gravity_down() -> None:
    for g in ((0.0, 0.0, 9.81), (0.0, 0.0, -9.81), (3.0, -4.0, 1.0), (0.0, 9.81, 0.0)):
        down = upright(np.asarray(g)) @ np.asarray(g)
        np.testing.assert_allclose(down, [0.0, 0.0, -np.linalg.norm(g)], atol=1e-12)
