"""Scene files (softmpc/io/scene_file.py): the environment read from TOML, and every
problem a ConfigError that names the field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.errors import ConfigError
from softmpc.io.scene_file import environment_from_tables, load_scene

SCENE = """
[[environment]]
type = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 2.0, 0.0]
friction = 0.3

[[environment]]
type = "cylinder"
center = [0.05, 0.1, 0.0]
axis = [0.0, 0.0, 1.0]
radius = 0.01

[[environment]]
type = "box"
center = [-0.05, 0.1, 0.0]
half_extents = [0.01, 0.02, 0.03]
rotation = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
stiffness = 2e5

[[environment]]
type = "object"
mass = 0.05
position = [0.1, 0.02, 0.0]
velocity = [0.1, 0.0, 0.0]
[environment.shape]
type = "sphere"
center = [0.0, 0.0, 0.0]
radius = 0.02
damping = 1.0
"""


def test_a_scene_file_reads_into_the_public_classes(tmp_path: Path) -> None:
    path = tmp_path / "scene.toml"
    path.write_text(SCENE, encoding="utf-8")
    plane, post, box, ball = load_scene(path)
    assert plane == softmpc.Plane((0, 0, 0), (0, 1, 0), friction=0.3)
    assert post == softmpc.Cylinder((0.05, 0.1, 0), (0, 0, 1), 0.01)
    assert post.length is None
    np.testing.assert_allclose(box.axes, [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert box.stiffness == 2e5
    assert isinstance(ball, softmpc.RigidObject)
    assert ball.shape == softmpc.Sphere((0, 0, 0), 0.02, damping=1.0)
    np.testing.assert_allclose(ball.position, [0.1, 0.02, 0.0])
    np.testing.assert_allclose(ball.inertia_matrix, np.eye(3) * 0.4 * 0.05 * 0.02**2)
    assert ball.velocity == (0.1, 0.0, 0.0)


def test_an_object_may_be_given_a_rotation() -> None:
    turn = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    (obj,) = environment_from_tables(
        [
            {
                "type": "object",
                "mass": 0.1,
                "rotation": turn,
                "shape": {"type": "box", "center": [0.0, 0.5, 0.0], "half_extents": [1, 2, 3]},
            }
        ]
    )
    np.testing.assert_allclose(obj.rotation, turn)
    np.testing.assert_allclose(obj.position, [0.0, 0.5, 0.0])


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            {"type": "sphere", "center": [0, 0, 0], "radius": -0.01},
            r"environment\[0\]: Sphere radius must be > 0 \[m\], got -0\.01",
        ),
        (
            {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 0]},
            r"environment\[0\]: Plane normal must be non-zero, got \[0\.0, 0\.0, 0\.0\]",
        ),
        (
            {"type": "spere", "center": [0, 0, 0], "radius": 0.01},
            r"environment\[0\]\.type must be one of 'plane', 'sphere', 'cylinder', 'box', "
            r"'object', got 'spere'; did you mean 'sphere'\?",
        ),
        (
            {"type": "sphere", "center": [0, 0, 0], "radus": 0.01},
            r"unknown key 'environment\[0\]\.radus'; did you mean 'radius'\? \(valid keys: "
            r"type, center, radius, friction, stiffness, damping, slip_velocity\)",
        ),
        (
            {"type": "box", "center": [0, 0, 0]},
            r"environment\[0\] \(box\) is missing half_extents \(SI units\)",
        ),
        (
            {"type": "sphere", "center": [0, 0, 0], "radius": "8 mm"},
            r"environment\[0\]\.radius must be a number in SI units \[m\], got the string "
            r"'8 mm'; write SI floats without units, e\.g\. 0\.008 for 8 mm",
        ),
        (
            {
                "type": "object",
                "mass": 0.0,
                "shape": {"type": "sphere", "center": [0, 0, 0], "radius": 0.01},
            },
            r"environment\[0\]: RigidObject mass must be > 0 \[kg\], got 0\.0",
        ),
        (
            {
                "type": "object",
                "mass": 1.0,
                "shape": {"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0]},
            },
            r"environment\[0\]\.shape\.type must be one of 'sphere', 'box', 'cylinder', got "
            r"'plane'",
        ),
        (
            {"type": "object", "shape": {"type": "sphere", "center": [0, 0, 0], "radius": 1}},
            r"environment\[0\] \(object\) is missing mass",
        ),
    ],
)
def test_every_problem_names_its_field(table: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=f"^{message}$"):
        environment_from_tables([table])


def test_file_problems_name_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "none.toml"
    with pytest.raises(ConfigError, match=r"none\.toml: scene file not found"):
        load_scene(missing)
    bad = tmp_path / "bad.toml"
    bad.write_text("[[environment]\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"bad\.toml: invalid TOML"):
        load_scene(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("enviroment = []\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"wrong\.toml: unknown key 'enviroment'"):
        load_scene(wrong)
    with pytest.raises(ConfigError, match=r"environment must be an array of tables"):
        environment_from_tables({"type": "plane"})
