"""Segment and SoftArm: validation rules, the paper's Table III in SI, scaled()."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from softmpc import PAPER_ARM, Segment, SoftArm, SoftMPCError
from softmpc.errors import InvalidParameterError, NonFiniteError, ShapeError, SoftMPCTypeError
from softmpc.model.arm import MAX_GRAVITY, SEGMENT_RANGES

GOOD = {"length": 0.067, "mass": 0.02, "stiffness": 0.068, "damping": 0.0029}


@pytest.mark.parametrize(
    ("field", "value", "error", "match"),
    [
        ("length", 0.0, InvalidParameterError, r"segment length must be > 0 \[m\], got 0.0"),
        ("length", -0.1, InvalidParameterError, r"segment length must be > 0 \[m\], got -0.1"),
        ("mass", 0.0, InvalidParameterError, r"segment mass must be > 0 \[kg\], got 0.0"),
        ("stiffness", -1.0, InvalidParameterError, r"segment stiffness must be >= 0 \[N·m/rad\]"),
        ("damping", -1e-3, InvalidParameterError, r"segment damping must be >= 0 \[N·m·s/rad\]"),
        ("inertia", -1e-9, InvalidParameterError, r"segment inertia must be >= 0 \[kg·m²\]"),
        ("radius", 0.0, InvalidParameterError, r"segment radius must be > 0 \[m\], got 0.0"),
        ("length", math.nan, NonFiniteError, r"segment length must be finite, got nan"),
        ("mass", math.inf, NonFiniteError, r"segment mass must be finite, got inf"),
        ("length", "67 mm", SoftMPCTypeError, r"segment length must be a real number in SI"),
        ("damping", True, SoftMPCTypeError, r"segment damping must be a real number"),
        ("stiffness", None, SoftMPCTypeError, r"segment stiffness must be a real number"),
    ],
)
def test_segment_validation(field: str, value: object, error: type, match: str) -> None:
    with pytest.raises(error, match=match) as info:
        Segment(**{**GOOD, field: value})  # type: ignore[arg-type]
    assert isinstance(info.value, SoftMPCError)


@pytest.mark.parametrize("field", sorted(SEGMENT_RANGES))
def test_segment_fields_within_the_range_of_a_soft_segment(field: str) -> None:
    """Far outside a soft actuator (a unit mistake), and where the plant's forces and its
    linearisation would overflow or be singular: each bound is accepted, beyond refused."""
    low, high = SEGMENT_RANGES[field]
    unit = {"length": "m", "mass": "kg", "stiffness": "N·m/rad", "damping": "N·m·s/rad",
            "inertia": "kg·m²", "radius": "m"}[field]  # fmt: skip
    for value in (low, high):
        assert getattr(Segment(**{**GOOD, field: value}), field) == value
    beyond = [high * 10.0] + ([low / 10.0] if low > 0.0 else [])
    for value in beyond:
        expected = (
            f"segment {field} must be in [{low:g}, {high:g}] [{unit}] (a soft bending segment, "
            f"in SI units), got {value!r}"
        )
        with pytest.raises(InvalidParameterError, match=re.escape(expected)):
            Segment(**{**GOOD, field: value})


def test_gravity_within_a_hundred_g() -> None:
    seg = Segment(**GOOD)
    assert SoftArm(segments=(seg,), gravity=(0.0, -MAX_GRAVITY, 0.0)).gravity[1] == -MAX_GRAVITY
    for gravity in ((0.0, 0.0, 1e300), (0.0, -9810.0, 0.0), (900.0, 900.0, 0.0)):
        with pytest.raises(
            InvalidParameterError, match=r"gravity must have a magnitude <= 1000 \[m/s²\], got"
        ):
            SoftArm(segments=(seg,), gravity=gravity)


def test_segment_accepts_zero_stiffness_damping_inertia_and_numpy_scalars() -> None:
    seg = Segment(length=np.float64(0.05), mass=0.01, stiffness=0.0, damping=0.0, inertia=0.0)
    assert type(seg.length) is float
    assert seg.length == 0.05
    assert (seg.stiffness, seg.damping, seg.inertia, seg.radius) == (0.0, 0.0, 0.0, 0.008)


def test_segment_is_frozen() -> None:
    seg = Segment(**GOOD)
    with pytest.raises(AttributeError, match="cannot assign"):
        seg.mass = 1.0  # type: ignore[misc]


def test_softarm_validation() -> None:
    seg = Segment(**GOOD)
    with pytest.raises(
        SoftMPCTypeError, match="segments must be a sequence of Segment, got Segment"
    ):
        SoftArm(segments=seg)  # type: ignore[arg-type]
    with pytest.raises(
        InvalidParameterError, match="segments must hold at least one Segment, got 0"
    ):
        SoftArm(segments=())
    with pytest.raises(SoftMPCTypeError, match=r"segments\[1\] must be a Segment, got float"):
        SoftArm(segments=(seg, 0.5))  # type: ignore[arg-type]
    with pytest.raises(ShapeError, match=r"gravity must have shape \(3,\), got \(2,\)"):
        SoftArm(segments=(seg,), gravity=(0.0, -9.81))  # type: ignore[arg-type]
    with pytest.raises(NonFiniteError, match="gravity must be finite"):
        SoftArm(segments=(seg,), gravity=(0.0, math.nan, 0.0))


def test_softarm_accepts_a_list_and_stores_tuples() -> None:
    seg = Segment(**GOOD)
    arm = SoftArm(segments=[seg, seg], gravity=np.array([0.0, -1.62, 0.0]))  # type: ignore[arg-type]
    assert arm.segments == (seg, seg)
    assert arm.gravity == (0.0, -1.62, 0.0)
    assert all(type(g) is float for g in arm.gravity)
    assert arm.n_segments == 2


def test_paper_arm_is_table_iii_in_si() -> None:
    """Table III: L = 67, 77 mm; m = 20, 25.1 g; K = 0.068, 0.07 N·m/rad; D = 0.0029 N·m·s/rad."""
    mm, g = 1e-3, 1e-3
    np.testing.assert_allclose(PAPER_ARM.lengths, [67 * mm, 77 * mm], rtol=1e-15)
    np.testing.assert_allclose(PAPER_ARM.masses, [20 * g, 25.1 * g], rtol=1e-15)
    np.testing.assert_allclose(PAPER_ARM.stiffness, [0.068, 0.07], rtol=1e-15)
    np.testing.assert_allclose(PAPER_ARM.damping, [0.0029, 0.0029], rtol=1e-15)
    np.testing.assert_allclose(PAPER_ARM.inertias, [0.0, 0.0], atol=0)
    assert PAPER_ARM.gravity == (0.0, -9.81, 0.0)  # docs/paper-notes.md, item 10
    assert PAPER_ARM.n_segments == 2
    np.testing.assert_allclose(PAPER_ARM.total_length, 0.144, rtol=1e-15)


def test_scaled_multiplies_each_quantity() -> None:
    base = SoftArm(
        segments=(Segment(**GOOD, inertia=2e-6), Segment(0.077, 0.0251, 0.07, 0.0029)),
        gravity=(0.0, -9.81, 0.0),
    )
    arm = base.scaled(mass=1.2, stiffness=0.5, damping=3.0)
    np.testing.assert_allclose(arm.masses, 1.2 * base.masses, rtol=1e-15)
    np.testing.assert_allclose(arm.inertias, 1.2 * base.inertias, rtol=1e-15)
    np.testing.assert_allclose(arm.stiffness, 0.5 * base.stiffness, rtol=1e-15)
    np.testing.assert_allclose(arm.damping, 3.0 * base.damping, rtol=1e-15)
    np.testing.assert_allclose(arm.lengths, base.lengths, rtol=0)
    assert arm.gravity == base.gravity
    assert [s.radius for s in arm.segments] == [s.radius for s in base.segments]
    assert base.scaled() == base


@pytest.mark.parametrize("field", ["mass", "stiffness", "damping"])
def test_scaled_rejects_non_positive_factors(field: str) -> None:
    with pytest.raises(InvalidParameterError, match=f"{field} scale must be > 0, got 0.0"):
        PAPER_ARM.scaled(**{field: 0.0})
    with pytest.raises(NonFiniteError, match=f"{field} scale must be finite"):
        PAPER_ARM.scaled(**{field: math.inf})
