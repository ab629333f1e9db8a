"""TOML arm files: the examples load, every malformed input is a ConfigError naming the field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softmpc import PAPER_ARM, SoftArm
from softmpc.errors import ConfigError
from softmpc.io.arm_file import arm_from_mapping, load_arm

MODELS = Path(__file__).resolve().parents[2] / "models"

SEGMENT = {"length": 0.067, "mass": 0.020, "stiffness": 0.068, "damping": 0.0029}


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_paper_arm_file_equals_paper_arm() -> None:
    assert load_arm(MODELS / "paper_arm.toml") == PAPER_ARM


def test_three_segment_file() -> None:
    arm = load_arm(MODELS / "three_segment_arm.toml")
    assert isinstance(arm, SoftArm)
    assert arm.n_segments == 3
    np.testing.assert_allclose(arm.lengths, [0.060, 0.050, 0.040], rtol=0, atol=0)
    np.testing.assert_allclose(arm.masses, [0.020, 0.015, 0.010], rtol=0, atol=0)
    np.testing.assert_allclose([s.radius for s in arm.segments], [0.009, 0.008, 0.007])


def test_gravity_defaults_to_paper_and_optional_fields(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "[[segments]]\nlength = 0.1\nmass = 0.05\nstiffness = 1\ndamping = 0\ninertia = 1e-6\n",
    )
    arm = load_arm(path)
    assert arm.gravity == PAPER_ARM.gravity
    seg = arm.segments[0]
    assert (seg.length, seg.mass, seg.stiffness, seg.damping, seg.inertia) == (
        0.1,
        0.05,
        1.0,
        0.0,
        1e-6,
    )


def test_gravity_given(tmp_path: Path) -> None:
    arm = arm_from_mapping({"gravity": [0, 0, -9.81], "segments": [SEGMENT]})
    assert arm.gravity == (0.0, 0.0, -9.81)


def test_unknown_key_suggests_closest() -> None:
    bad = dict(SEGMENT)
    bad["dampin"] = bad.pop("damping")
    with pytest.raises(
        ConfigError, match=r"unknown key 'segments\[1\]\.dampin'; did you mean 'damping'"
    ):
        arm_from_mapping({"segments": [SEGMENT, bad]})


def test_unknown_top_level_key() -> None:
    with pytest.raises(ConfigError, match=r"unknown key 'gravit'; did you mean 'gravity'"):
        arm_from_mapping({"gravit": [0, -9.81, 0], "segments": [SEGMENT]})


def test_missing_field_named() -> None:
    bad = {k: v for k, v in SEGMENT.items() if k != "mass"}
    with pytest.raises(ConfigError, match=r"segments\[1\] is missing mass"):
        arm_from_mapping({"segments": [SEGMENT, bad]})


@pytest.mark.parametrize(
    ("key", "text", "si"),
    [("length", "67 mm", "0.067"), ("mass", "20 g", "0.02"), ("length", "6.7cm", "0.067")],
)
def test_unit_string_says_si(key: str, text: str, si: str) -> None:
    bad = dict(SEGMENT, **{key: text})
    with pytest.raises(
        ConfigError,
        match=rf"segments\[0\]\.{key} must be a number in SI units .* e\.g\. {si} for ",
    ):
        arm_from_mapping({"segments": [bad]})


def test_wrong_type_named() -> None:
    bad = dict(SEGMENT, stiffness=[1.0])
    with pytest.raises(ConfigError, match=r"segments\[0\]\.stiffness must be a number .* got list"):
        arm_from_mapping({"segments": [bad]})


def test_boolean_is_not_a_number() -> None:
    with pytest.raises(ConfigError, match=r"segments\[0\]\.damping must be a number"):
        arm_from_mapping({"segments": [dict(SEGMENT, damping=True)]})


def test_out_of_range_value_named() -> None:
    with pytest.raises(
        ConfigError, match=r"segments\[0\]: segment mass must be > 0 \[kg\], got -0\.02"
    ):
        arm_from_mapping({"segments": [dict(SEGMENT, mass=-0.02)]})


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({}, r"missing \[\[segments\]\]"),
        ({"segments": []}, r"segments is empty"),
        ({"segments": {"length": 1}}, r"segments must be an array of tables"),
        ({"segments": [SEGMENT], "gravity": [0, -9.81]}, r"gravity must be an array of 3 numbers"),
        ({"segments": [SEGMENT], "gravity": [0, "g", 0]}, r"gravity\[1\] must be a number"),
        (
            {"segments": [SEGMENT], "gravity": [0, float("nan"), 0]},
            r"gravity: gravity must be finite",
        ),
    ],
)
def test_structure_errors(mapping: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        arm_from_mapping(mapping)


def test_bad_toml_syntax_names_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "[[segments]]\nlength = = 0.067\n")
    with pytest.raises(ConfigError, match=r"arm\.toml: invalid TOML: .*line 2"):
        load_arm(path)


def test_file_errors_name_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"missing\.toml: arm file not found"):
        load_arm(tmp_path / "missing.toml")
    path = _write(
        tmp_path, '[[segments]]\nlength = "67 mm"\nmass = 0.02\nstiffness = 0.07\ndamping = 0.003\n'
    )
    with pytest.raises(ConfigError, match=r"arm\.toml: segments\[0\]\.length must be a number"):
        load_arm(path)


def test_config_error_is_value_error() -> None:
    with pytest.raises(ValueError, match="segments is empty"):
        arm_from_mapping({"segments": []})
