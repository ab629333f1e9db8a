"""The environment's shapes (softmpc/model/contact/shapes.py): the uniform solids' inertias
against a voxel integration, the placements' frames, the pose forms of RigidObject, and
the validation beyond docs/errors.md's table."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.contact.geometry import fixed, signed_distance
from softmpc.model.contact.shapes import (
    DEFAULT_DAMPING,
    DEFAULT_FRICTION,
    DEFAULT_SLIP_VELOCITY,
    DEFAULT_STIFFNESS,
    placement,
    rotation_about,
)


def voxel_inertia(shape, spacing: float) -> np.ndarray:
    """∫ (|r|² I − r rᵀ) dm / m over the voxels inside the shape (its own signed distance)."""
    reach = shape.bounding_radius
    axis = np.arange(-reach, reach + spacing, spacing)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    where = fixed(shape)._replace(position=np.zeros(3), rotation=np.eye(3))
    inside = grid[signed_distance(where, grid)[0] < 0.0]
    r2 = np.einsum("ij,ij->i", inside, inside)
    tensor = np.eye(3) * r2.sum() - inside.T @ inside
    return tensor / inside.shape[0]


@pytest.mark.parametrize(
    "shape",
    [
        softmpc.Sphere((0, 0, 0), 0.02),
        softmpc.Box((0, 0, 0), (0.02, 0.01, 0.015)),
        softmpc.Cylinder((0, 0, 0), (0, 0, 1), 0.01, length=0.05),
    ],
    ids=["sphere", "box", "cylinder"],
)
def test_uniform_inertias_match_a_voxel_integration(shape) -> None:
    obj = softmpc.RigidObject(shape, mass=0.2)
    expected = 0.2 * voxel_inertia(shape, 4e-4)
    np.testing.assert_allclose(obj.inertia_matrix, expected, rtol=0.01, atol=1e-3 * expected.max())


def test_the_placements_turn_z_onto_the_normal_and_the_axis(rng) -> None:
    for _ in range(10):
        direction = rng.normal(size=3)
        for shape in (
            softmpc.Plane(rng.normal(size=3), direction),
            softmpc.Cylinder(rng.normal(size=3), direction, 0.1),
        ):
            _, R = placement(shape)
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
            np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=1e-14)
            np.testing.assert_allclose(R[:, 2], direction / np.linalg.norm(direction), atol=1e-14)
    down = softmpc.Plane((0, 0, 0), (0, 0, -1))
    np.testing.assert_allclose(down.rotation[:, 2], [0, 0, -1], atol=1e-15)


def test_rotation_about_is_a_right_handed_turn() -> None:
    R = rotation_about((0, 0, 2), np.pi / 2)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)


def test_the_contact_law_defaults_are_the_documented_ones() -> None:
    plane = softmpc.Plane((0, 0, 0), (0, 1, 0))
    assert plane.contact_parameters == (
        DEFAULT_STIFFNESS,
        DEFAULT_DAMPING,
        DEFAULT_FRICTION,
        DEFAULT_SLIP_VELOCITY,
    )
    assert (DEFAULT_STIFFNESS, DEFAULT_DAMPING, DEFAULT_FRICTION, DEFAULT_SLIP_VELOCITY) == (
        1e5,
        5.0,
        0.5,
        1e-4,
    )


def test_planar_two_vectors_lie_in_the_x_y_plane() -> None:
    assert softmpc.Plane((0.07, 0.0), (-2.0, 0.0)) == softmpc.Plane((0.07, 0, 0), (-1, 0, 0))
    assert softmpc.Sphere((0.1, 0.2), 0.01).center == (0.1, 0.2, 0.0)
    with pytest.raises(ShapeError, match=r"Sphere center must have shape \(3,\) \(or \(2,\) in"):
        softmpc.Sphere((0.1, 0.2, 0.3, 0.4), 0.01)
    with pytest.raises(ShapeError, match=r"RigidObject angular_velocity must have shape \(3,\)"):
        softmpc.RigidObject(softmpc.Sphere((0, 0), 0.01), mass=1.0, angular_velocity=(0, 1))


def test_the_pose_forms_of_a_rigid_object() -> None:
    box = softmpc.Box((0.1, 0.2, 0.0), (0.01, 0.02, 0.03), rotation=rotation_about((0, 0, 1), 0.3))
    where_drawn = softmpc.RigidObject(box, mass=0.1)
    np.testing.assert_allclose(where_drawn.position, [0.1, 0.2, 0.0])
    np.testing.assert_allclose(where_drawn.rotation, box.axes)
    moved = softmpc.RigidObject(box, mass=0.1, pose=(0.0, 0.5, 0.0))
    np.testing.assert_allclose(moved.position, [0.0, 0.5, 0.0])
    np.testing.assert_allclose(moved.rotation, box.axes)
    turned = softmpc.RigidObject(box, mass=0.1, pose=((0, 0.5, 0), np.eye(3)))
    np.testing.assert_allclose(turned.rotation, np.eye(3))
    assert hash(turned) == hash(softmpc.RigidObject(box, mass=0.1, pose=((0, 0.5, 0), np.eye(3))))


def test_rigid_object_rules() -> None:
    sphere = softmpc.Sphere((0, 0, 0), 0.01)
    with pytest.raises(InvalidParameterError, match=r"a Cylinder object must be finite"):
        softmpc.RigidObject(softmpc.Cylinder((0, 0, 0), (0, 0, 1), 0.01), mass=1.0)
    with pytest.raises(InvalidParameterError, match=r"triangle inequality"):
        softmpc.RigidObject(sphere, mass=1.0, inertia=(1e-6, 1e-6, 5e-6))
    with pytest.raises(ShapeError, match=r"inertia must have shape \(3,\) \(principal moments\)"):
        softmpc.RigidObject(sphere, mass=1.0, inertia=(1e-6, 1e-6))
    with pytest.raises(InvalidParameterError, match=r"symmetric positive definite"):
        softmpc.RigidObject(sphere, mass=1.0, inertia=[[1e-6, 1e-7, 0], [0, 1e-6, 0], [0, 0, 1e-6]])
    with pytest.raises(SoftMPCTypeError, match=r"RigidObject mass must be a real number"):
        softmpc.RigidObject(sphere, mass="50 g")  # type: ignore[arg-type]
    with pytest.raises(
        InvalidParameterError, match=r"RigidObject pose rotation must be a rotation"
    ):
        softmpc.RigidObject(sphere, mass=1.0, pose=((0, 0, 0), 2 * np.eye(3)))


def test_a_shape_table_reads_back_to_an_equal_shape() -> None:
    """shape_table / shape_from_table (a result's obstacles in its NPZ) keep every field,
    and a scene file reads the same table to the same shape."""
    from softmpc.io.scene_file import environment_from_tables
    from softmpc.model.contact.shapes import shape_from_table, shape_table

    items = [
        softmpc.Plane((0.07, 0.0, 0.0), (-1.0, 0.5, 0.0), friction=0.2, stiffness=3e4),
        softmpc.Sphere((0.0, 0.1, 0.02), 0.015, damping=1.0, slip_velocity=1e-3),
        softmpc.Cylinder((0.0, 0.0, 0.0), (0.0, 1.0, 1.0), 0.01),
        softmpc.Cylinder((0.1, 0.0, 0.0), (1.0, 0.0, 0.0), 0.02, length=0.05),
        softmpc.Box((0.1, 0.05, 0.0), (0.02, 0.01, 0.03), rotation=rotation_about((0, 0, 1), 0.3)),
    ]
    tables = [shape_table(item) for item in items]
    assert [t["type"] for t in tables] == ["plane", "sphere", "cylinder", "cylinder", "box"]
    assert "length" not in tables[2]  # an infinite cylinder's None is left out
    for table, back in zip(tables, (shape_from_table(t) for t in tables), strict=True):
        again = shape_table(back)  # a normal or axis renormalised: equal to the last bit or so
        assert again.keys() == table.keys()
        for key in table:
            if key != "type":
                np.testing.assert_allclose(again[key], table[key], rtol=1e-15, atol=1e-16)
    assert shape_from_table(tables[1]) == items[1]  # nothing renormalised: exactly equal
    assert environment_from_tables(tables)[1:] == tuple(shape_from_table(t) for t in tables[1:])
    with pytest.raises(SoftMPCTypeError, match="shape must be a Plane, Sphere, Cylinder or Box"):
        shape_table(softmpc.RigidObject(items[1], mass=0.01))  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="shape type must be one of"):
        shape_from_table({"type": "cone"})
