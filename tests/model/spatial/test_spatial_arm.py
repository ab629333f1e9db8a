"""SpatialSegment and SpatialArm: parameters, validation, and the layout of q."""

from __future__ import annotations

import math

import numpy as np
import pytest
from spatial_helpers import spatial_segment

from softmpc.errors import InvalidParameterError, NonFiniteError, ShapeError, SoftMPCTypeError
from softmpc.model.arm import Segment, SoftArm
from softmpc.model.spatial import MAX_BENDING
from softmpc.model.spatial.arm import coordinate_columns, segment_coordinates, spread


def _segment(**changes: object) -> Segment:
    params: dict[str, object] = {"length": 0.07, "mass": 0.02, "stiffness": 0.07, "damping": 0.003}
    params.update(changes)
    return spatial_segment(**params)  # type: ignore[arg-type]


def test_coordinates_stiffness_and_damping_follow_the_segments() -> None:
    arm = SoftArm(
        (
            _segment(stiffness_y=0.09, damping_y=0.004),
            _segment(elongation=True, axial_stiffness=2.0, axial_damping=0.05),
            _segment(),
        )
    )
    assert arm.n_segments == 3
    assert arm.n_coordinates == 7
    np.testing.assert_array_equal(coordinate_columns(arm), [[0, 1, -1], [2, 3, 4], [5, 6, -1]])
    np.testing.assert_allclose(arm.stiffness, [0.07, 0.09, 0.07, 0.07, 2.0, 0.07, 0.07])
    np.testing.assert_allclose(arm.damping, [0.003, 0.004, 0.003, 0.003, 0.05, 0.003, 0.003])
    np.testing.assert_allclose(arm.gravity, (0.0, 0.0, -9.81))
    q = np.arange(1.0, 8.0) / 10
    np.testing.assert_allclose(
        segment_coordinates(arm, q), [[0.1, 0.2, 0.0], [0.3, 0.4, 0.5], [0.6, 0.7, 0.0]]
    )
    np.testing.assert_allclose(spread(q, coordinate_columns(arm)), segment_coordinates(arm, q))


def test_the_valid_range_is_refused_outside() -> None:
    arm = SoftArm((_segment(), _segment(elongation=True)))
    below = MAX_BENDING * (1 - 1e-12)
    segment_coordinates(arm, [below / math.sqrt(2), below / math.sqrt(2), 0.0, 0.0, -0.99])
    with pytest.raises(
        InvalidParameterError,
        match=r"bending angle \|b\| of segment 1 must be < 2π = 6.283185 \[rad\], got 6.28319 ",
    ):
        segment_coordinates(arm, [MAX_BENDING, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(
        InvalidParameterError,
        match=r"elongation e of segment 2 must be > −1 \(length L \(1 \+ e\) > 0\), got -1.5",
    ):
        segment_coordinates(arm, [0.0, 0.0, 0.0, 0.0, -1.5])
    with pytest.raises(ShapeError, match=r"q must have shape \(5,\), got \(4,\)"):
        segment_coordinates(arm, [0.0] * 4)
    with pytest.raises(NonFiniteError, match="q must be finite"):
        segment_coordinates(arm, [0.0, math.nan, 0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("changes", "error", "message"),
    [
        ({"length": 0.0}, InvalidParameterError, r"segment length must be > 0 \[m\], got 0.0"),
        ({"mass": -1.0}, InvalidParameterError, r"segment mass must be > 0 \[kg\], got -1.0"),
        (
            {"stiffness_y": -0.1},
            InvalidParameterError,
            r"segment stiffness_y must be >= 0 \[N·m/rad\], got -0.1",
        ),
        (
            {"damping_y": "0.1"},
            SoftMPCTypeError,
            "segment damping_y must be a real number in SI units, got str",
        ),
        (
            {"elongation": 1},
            SoftMPCTypeError,
            "segment elongation must be True or False, got 1",
        ),
        (
            {"axial_stiffness": 1.0},
            InvalidParameterError,
            "axial_stiffness and axial_damping act on the elongation e, which a segment has "
            "only with elongation=True; got axial_stiffness=1.0, axial_damping=0.0",
        ),
        (
            {"elongation": True, "axial_damping": -1.0},
            InvalidParameterError,
            r"segment axial_damping must be >= 0 \[N·m·s\], got -1.0",
        ),
        (
            {"axial_inertia": math.inf},
            NonFiniteError,
            "segment axial_inertia must be finite, got inf",
        ),
        ({"radius": 0.0}, InvalidParameterError, r"segment radius must be > 0 \[m\], got 0.0"),
    ],
)
def test_segment_refuses_bad_parameters(changes: dict, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        _segment(**changes)


def test_arm_refuses_bad_segments_and_gravity() -> None:
    with pytest.raises(SoftMPCTypeError, match="segments must be a sequence of Segment"):
        SoftArm(_segment())  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="at least one Segment, got 0"):
        SoftArm(())
    with pytest.raises(SoftMPCTypeError, match=r"segments\[1\] must be a Segment, got dict"):
        SoftArm((_segment(), {}))  # type: ignore[arg-type]
    planar = Segment(length=0.07, mass=0.02, stiffness=0.07, damping=0.003)
    with pytest.raises(
        InvalidParameterError,
        match="segments must be all planar or all spatial, got segment 1 spatial and segment 2 "
        "planar",
    ):
        SoftArm((_segment(), planar))
    with pytest.raises(ShapeError, match=r"gravity must have shape \(3,\), got \(2,\)"):
        SoftArm((_segment(),), gravity=(0.0, -9.81))  # type: ignore[arg-type]
