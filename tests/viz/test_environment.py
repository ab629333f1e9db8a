"""The obstacles and the contact force arrows of the meshcat scene (softmpc.viz.environment).

What the replay and the live viewer make of them is in test_replay.py and test_live.py;
the matplotlib frames' in test_video.py.
"""

from __future__ import annotations

from typing import Any

import meshcat.visualizer
import numpy as np
import pytest
from viz_helpers import WALL_X, contact_environment

from softmpc.errors import SoftMPCTypeError
from softmpc.model.contact.shapes import Box, Cylinder, Plane, Sphere, rotation_about
from softmpc.viz._commands import Recorder
from softmpc.viz.environment import (
    FORCE_CLIP,
    FORCE_SCALE,
    HEAD_FRACTION,
    SLAB_DEPTH,
    SLAB_WIDTH,
    ContactDrawing,
    arrow_length,
    check_obstacles,
    force_legend,
    stretched,
)

ROOT = "/softmpc"
RADIUS = 0.008  # [m] the paper arm's tube
CENTRE = np.array([0.03, 0.07])  # [m] the middle of a view
VIEW = 0.2  # [m] its width


def drawn(environment: tuple[Any, ...], n_pairs: int = 2) -> dict[str, dict[str, Any]]:
    """What ContactDrawing.draw sends, by path: {"object": ..., "matrix": 4x4, "visible"}."""
    recorder = Recorder()
    ContactDrawing(ROOT, environment, n_pairs, RADIUS).draw(
        meshcat.Visualizer(window=recorder), CENTRE, VIEW
    )
    nodes: dict[str, dict[str, Any]] = {}
    for command in recorder.commands:
        data = command.lower()
        node = nodes.setdefault(data["path"], {})
        if data["type"] == "set_object":
            node["object"] = data["object"]
        elif data["type"] == "set_transform":
            node["matrix"] = np.array(data["matrix"]).reshape(4, 4).T  # column-major
        elif data["type"] == "set_property":
            node[data["property"]] = data["value"]
    return nodes


def geometry(node: dict[str, Any]) -> dict[str, Any]:
    (found,) = node["object"]["geometries"]
    return found


def material(node: dict[str, Any]) -> dict[str, Any]:
    (found,) = node["object"]["materials"]
    return found


def test_each_obstacle_is_drawn_where_it_is_with_its_size_and_turn() -> None:
    plane, sphere, cylinder, box = contact_environment()
    nodes = drawn((plane, sphere, cylinder, box))
    paths = [f"{ROOT}/environment/obstacle{j}" for j in range(4)]
    # The plane: a slab of the view's size on its solid side, its top face the plane.
    slab, pose = geometry(nodes[paths[0]]), nodes[paths[0]]["matrix"]
    assert slab["type"] == "BoxGeometry"
    np.testing.assert_allclose(
        [slab["width"], slab["height"]], [SLAB_WIDTH * VIEW, SLAB_DEPTH * VIEW], rtol=1e-12
    )
    thickness = slab["depth"]
    assert 0.0 < thickness < 0.1 * VIEW
    np.testing.assert_allclose(pose[:3, 2], plane.normal, atol=1e-12)  # the slab's z: n
    np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)
    top = pose[:3, 3] + 0.5 * thickness * np.array(plane.normal)
    assert top[0] == pytest.approx(WALL_X, abs=1e-12)  # the top face lies on the plane
    np.testing.assert_allclose(top[1:], [CENTRE[1], 0.0], atol=1e-12)  # in front of the view
    np.testing.assert_allclose(pose[:3, 0], [0.0, -1.0, 0.0], atol=1e-12)  # long in-plane
    # The sphere: at its centre, its radius.
    assert geometry(nodes[paths[1]])["type"] == "SphereGeometry"
    assert geometry(nodes[paths[1]])["radius"] == pytest.approx(sphere.radius)
    np.testing.assert_allclose(nodes[paths[1]]["matrix"][:3, 3], sphere.center, atol=1e-12)
    # The cylinder: meshcat's lies along its own +y, which must be the axis.
    tube, pose = geometry(nodes[paths[2]]), nodes[paths[2]]["matrix"]
    assert tube["type"] == "CylinderGeometry"
    assert (tube["height"], tube["radiusTop"], tube["radiusBottom"]) == pytest.approx(
        (cylinder.length, cylinder.radius, cylinder.radius)
    )
    np.testing.assert_allclose(pose[:3, 1], cylinder.axis, atol=1e-12)
    np.testing.assert_allclose(pose[:3, 3], cylinder.center, atol=1e-12)
    # The box: its full sides, its rotation, its centre.
    block, pose = geometry(nodes[paths[3]]), nodes[paths[3]]["matrix"]
    assert block["type"] == "BoxGeometry"
    np.testing.assert_allclose(
        [block["width"], block["height"], block["depth"]],
        2.0 * np.array(box.half_extents),
        rtol=1e-12,
    )
    np.testing.assert_allclose(pose[:3, :3], box.axes, atol=1e-12)
    np.testing.assert_allclose(pose[:3, 3], box.center, atol=1e-12)
    # All in one neutral translucent colour.
    colours = {material(nodes[p])["color"] for p in paths}
    assert len(colours) == 1
    assert all(material(nodes[p])["opacity"] < 1.0 for p in paths)


def test_an_infinite_cylinder_is_drawn_long_across_the_view() -> None:
    axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    endless = Cylinder(center=(-0.3, -0.3, 0.0), axis=axis, radius=0.01)  # far down the axis
    node = drawn((endless,))[f"{ROOT}/environment/obstacle0"]
    assert geometry(node)["height"] == pytest.approx(SLAB_WIDTH * VIEW)
    middle = node["matrix"][:3, 3]
    # Centred where the axis passes nearest the view's centre, on the axis.
    nearest = np.array([0.05, 0.05, 0.0])  # ((0.03, 0.07) · axis) axis
    np.testing.assert_allclose(middle, nearest, atol=1e-12)
    np.testing.assert_allclose(node["matrix"][:3, 1], axis, atol=1e-12)


def test_a_plane_parallel_to_the_arms_plane_is_a_slab_behind_it() -> None:
    back = Plane(point=(0.0, 0.0, -0.05), normal=(0.0, 0.0, 1.0))
    pose = drawn((back,))[f"{ROOT}/environment/obstacle0"]["matrix"]
    np.testing.assert_allclose(pose[:3, :3], np.eye(3), atol=1e-12)
    assert pose[2, 3] < -0.05  # on the solid side of z = -0.05
    np.testing.assert_allclose(pose[:2, 3], CENTRE, atol=1e-12)


def test_the_arrows_are_drawn_hidden_until_posed() -> None:
    nodes = drawn((Sphere(center=(0.1, 0.1, 0.0), radius=0.01),), n_pairs=2)
    for p in range(2):
        path = f"{ROOT}/contact/force{p:02d}"
        assert nodes[path]["visible"] is False
        shaft, head = nodes[f"{path}/shaft"], nodes[f"{path}/head"]
        # A unit arrow along +y ending at the node's origin: the shaft from -1, the cone's
        # tip at 0.
        shaft_g, head_g = geometry(shaft), geometry(head)
        low = shaft["matrix"][1, 3] - 0.5 * shaft_g["height"]
        tip = head["matrix"][1, 3] + 0.5 * head_g["height"]
        assert (low, tip) == pytest.approx((-1.0, 0.0))
        assert head_g["height"] == pytest.approx(HEAD_FRACTION)
        assert head_g["radiusTop"] == 0.0 < shaft_g["radiusTop"] < head_g["radiusBottom"]


def test_an_arrow_ends_at_the_point_along_the_force_at_the_stated_scale() -> None:
    drawing = ContactDrawing(ROOT, (), 3, RADIUS)
    force = np.array([[-0.3, 0.4, 0.0], [0.0, -3.0, 0.0], [0.2, 0.0, 0.0]])
    point = np.array([[0.06, 0.12, 0.0], [0.01, 0.02, 0.0], [0.5, 0.5, 0.5]])
    arrows = drawing.arrows(force, point, np.array([True, True, False]))
    assert [a[0] for a in arrows] == drawing.arrow_paths()
    (_, pose0, length0, shown0), (_, pose1, length1, shown1), (_, _, _, shown2) = arrows
    assert (shown0, shown1, shown2) == (True, True, False)
    assert length0 == pytest.approx(FORCE_SCALE * 0.5)  # |f| = 0.5 N
    assert length1 == pytest.approx(FORCE_SCALE * FORCE_CLIP)  # 3 N, clipped
    cases = ((pose0, force[0], point[0], length0), (pose1, force[1], point[1], length1))
    for pose, f, x, length in cases:
        np.testing.assert_allclose(pose[:3, 3], x, atol=1e-15)  # the head at the point
        np.testing.assert_allclose(pose[:3, 1], f / np.linalg.norm(f), atol=1e-12)  # +y along f
        np.testing.assert_allclose(np.linalg.det(pose[:3, :3]), 1.0, atol=1e-12)
        node = stretched(pose, length)
        tail = node @ np.array([0.0, -1.0, 0.0, 1.0])  # the unit arrow's tail
        np.testing.assert_allclose(tail[:3], x - length * f / np.linalg.norm(f), atol=1e-12)


def test_a_hidden_arrow_keeps_its_last_pose_so_it_shrinks_in_place() -> None:
    drawing = ContactDrawing(ROOT, (), 1, RADIUS)
    force, point = np.array([[0.0, 0.5, 0.0]]), np.array([[0.02, 0.03, 0.0]])
    ((_, shown_pose, _, _),) = drawing.arrows(force, point, np.array([True]))
    ((_, hidden_pose, length, shown),) = drawing.arrows(
        np.zeros((1, 3)), np.full((1, 3), 9.0), np.array([False])
    )
    assert shown is False
    assert 0.0 < length <= 1e-6
    np.testing.assert_allclose(hidden_pose, shown_pose, atol=0.0)
    # A pair marked active with no force has no direction to point along: hidden too.
    ((_, _, _, shown),) = drawing.arrows(np.zeros((1, 3)), point, np.array([True]))
    assert shown is False


def test_arrow_length_is_the_scale_times_the_clipped_force() -> None:
    f = np.array([[0.0, 0.0, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 10.0]])
    np.testing.assert_allclose(
        arrow_length(f), [0.0, FORCE_SCALE, FORCE_SCALE * FORCE_CLIP], rtol=1e-12
    )
    assert f"{FORCE_SCALE * 100:g} cm per N" in force_legend()
    assert f"{FORCE_CLIP:g} N" in force_legend()


@pytest.mark.parametrize(
    ("environment", "match"),
    [
        ((Sphere(center=(0, 0, 0), radius=0.1), "wall"), r"environment\[1\] must be a Plane.*str"),
        (42, r"environment must be a sequence of obstacles, got int"),
        ("plane", r"environment must be a sequence of obstacles, got str"),
    ],
)
def test_what_is_not_an_obstacle_is_refused(environment: Any, match: str) -> None:
    with pytest.raises(SoftMPCTypeError, match=match):
        check_obstacles(environment, "environment")
    with pytest.raises(SoftMPCTypeError, match=match):
        ContactDrawing(ROOT, environment, 1, RADIUS)


def test_the_drawing_deletes_what_it_drew() -> None:
    recorder = Recorder()
    ContactDrawing(ROOT, contact_environment(), 2, RADIUS).delete(
        meshcat.Visualizer(window=recorder)
    )
    deleted = {c.lower()["path"] for c in recorder.commands if c.lower()["type"] == "delete"}
    assert deleted == {f"{ROOT}/environment", f"{ROOT}/contact"}


def test_a_free_object_is_drawn_turned_about_its_centre_and_moved() -> None:
    box = Box(
        center=(0.05, 0.02, 0.003),
        half_extents=(0.01, 0.02, 0.01),
        rotation=rotation_about((0.0, 0.0, 1.0), 0.4),
    )
    tube = Cylinder(center=(-0.04, 0.05, 0.0), axis=(1.0, 0.0, 0.0), radius=0.01, length=0.03)
    drawing = ContactDrawing(ROOT, (contact_environment()[0], box, tube), 2, RADIUS, n_moving=2)
    nodes = drawn((contact_environment()[0], box, tube))
    poses = np.array([[0.07, 0.03, 0.5], [-0.04, 0.08, -1.0]])
    moved = dict(drawing.object_poses(poses))
    assert set(moved) == {f"{ROOT}/environment/obstacle1", f"{ROOT}/environment/obstacle2"}
    for j, (x, y, theta) in zip((1, 2), poses, strict=True):
        start = nodes[f"{ROOT}/environment/obstacle{j}"]["matrix"]
        pose = moved[f"{ROOT}/environment/obstacle{j}"]
        np.testing.assert_allclose(pose[:3, 3], [x, y, start[2, 3]], atol=1e-15)  # z kept
        turn = rotation_about((0.0, 0.0, 1.0), theta)
        np.testing.assert_allclose(pose[:3, :3], turn @ start[:3, :3], atol=1e-12)
    # The box's own axes turned by 0.4 + 0.5 rad about z in all.
    np.testing.assert_allclose(
        moved[f"{ROOT}/environment/obstacle1"][:3, :3],
        rotation_about((0.0, 0.0, 1.0), 0.9),
        atol=1e-12,
    )
