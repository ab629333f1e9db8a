"""NonlinearMPC on a spatial arm: a 3-D tip target, a sphere and a half-space kept clear,
and the refusals of a target or obstacle of the other world's dimension.

The arm is the paper's two segments made spatial, hanging under gravity (0, 0, −9.81); it
runs on the NumPy backend, so the closed loops are short (0.15 s: the tip settles within
0.1 s under the ±0.1 N·m box).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from softmpc import PAPER_ARM, CurvatureDynamics, NonlinearMPC, SoftArm, simulate, tip_position
from softmpc.controllers.nonlinear_mpc import Circle, HalfPlane, Sphere, ocp_constraints
from softmpc.errors import InvalidParameterError, ShapeError
from softmpc.model.kinematics import point_kinematics
from softmpc.references import constant

T_FINAL = 0.15
BOX = 0.1  # the torque box ±BOX [N·m]
FRACTIONS = (0.5, 1.0)  # the constrained points: mid-arc and end of each segment
SPATIAL_ARM = SoftArm(
    tuple(dataclasses.replace(s, spatial=True) for s in PAPER_ARM.segments),
    gravity=(0.0, 0.0, -9.81),
)
TARGET = tip_position([0.3, 0.3, 0.3, 0.35], SPATIAL_ARM)  # off the x-z plane (y ≈ 44 mm)
START = tip_position(np.zeros(4), SPATIAL_ARM)


@pytest.fixture(scope="module")
def dyn() -> CurvatureDynamics:
    return CurvatureDynamics(SPATIAL_ARM)


@pytest.fixture(scope="module")
def free_points(dyn) -> np.ndarray:
    """The constrained points over the run of the unconstrained tip controller, (K, 4, 3)."""
    mpc = NonlinearMPC(dyn, tip_target=TARGET, u_min=-BOX, u_max=BOX)
    result = simulate(dyn, mpc, constant(np.zeros(4)), T_FINAL)
    np.testing.assert_allclose(result.tip[-1], TARGET, rtol=0.0, atol=2e-5)
    assert mpc.fallback_count == 0
    return point_kinematics(result.q, SPATIAL_ARM, FRACTIONS)[0]


def _kept_run(dyn, obstacle):
    mpc = NonlinearMPC(
        dyn,
        tip_target=TARGET,
        u_min=-BOX,
        u_max=BOX,
        obstacles=[obstacle],
        point_fractions=FRACTIONS,
    )
    result = simulate(dyn, mpc, constant(np.zeros(4)), T_FINAL)
    assert mpc.fallback_count == 0
    return mpc, result, point_kinematics(result.q, SPATIAL_ARM, FRACTIONS)[0]


def _sphere_clearance(points: np.ndarray, sphere: Circle) -> float:
    return float((np.linalg.norm(points - sphere.centre, axis=-1) - sphere.radius).min())


def test_the_tip_reaches_a_target_off_the_x_z_plane(free_points) -> None:
    """The tip goes from (0, 0, 144) mm to (41.8, 43.7, 125.6) mm: 4.3 µm off after 0.15 s
    (measured), bound 20 µm; the fixture checks it, the tip's path is 3-D throughout."""
    tips = free_points[:, -1]
    assert TARGET[1] > 0.04  # off the x-z plane
    np.testing.assert_allclose(tips[-1], TARGET, rtol=0.0, atol=2e-5)
    assert np.abs(tips[:, 1]).max() > 0.04  # the run leaves the x-z plane


def test_a_sphere_between_start_and_target_is_kept_clear(dyn, free_points) -> None:
    """The sphere sits across the free tip path (which enters it by 3.9 mm); with it the
    points keep out of it to the inter-node chord: at 5 ms nodes and a tip moving
    1.5 mm/ms the chord between nodes on the surface dips (v h)²/(8 r) ≈ 0.7 mm inside
    (measured −0.75 mm), bound 1 mm; the tip still reaches the target."""
    sphere = Sphere(np.array([0.025, 0.025, 0.142]), 0.010)
    assert _sphere_clearance(free_points, sphere) < -3.5e-3
    mpc, result, points = _kept_run(dyn, sphere)
    assert _sphere_clearance(points, sphere) > -1e-3
    np.testing.assert_allclose(result.tip[-1], TARGET, rtol=0.0, atol=2e-5)
    assert mpc.last_status == "solved"


def test_a_half_space_between_start_and_target_is_kept_clear(dyn, free_points) -> None:
    """The boundary contains the horizontal normal to the start-target chord and lies 1 mm
    above the chord; the free tip bulges 1.8 mm past it, the constrained one 0.08 mm
    (measured), bound 0.3 mm; the predicted nodes meet it too."""
    chord = TARGET - START
    normal = np.cross(chord, [-chord[1], chord[0], 0.0])
    normal = -normal / np.linalg.norm(normal) * np.sign(normal[2])  # pointing down
    wall = HalfPlane(normal, float(normal @ START) - 1e-3)
    assert float((free_points @ wall.normal - wall.offset).min()) < -1.5e-3
    mpc, result, points = _kept_run(dyn, wall)
    assert float((points @ wall.normal - wall.offset).min()) > -3e-4
    np.testing.assert_allclose(result.tip[-1], TARGET, rtol=0.0, atol=3e-5)
    ocp = mpc.ocp(T_FINAL, result.q[-1], result.dq[-1])
    values = ocp_constraints(ocp, mpc.last_states)
    assert values.shape == (20, 2 * len(FRACTIONS))
    assert values.min() > -1e-4


@pytest.mark.parametrize(
    ("arm", "kwargs", "error", "match"),
    [
        (
            SPATIAL_ARM,
            {"tip_target": (0.04, 0.12)},
            InvalidParameterError,
            r"tip_target must be 3-D \(x, y, z\) on a spatial arm \(its world is 3-D\), got 2-D: "
            r"\[0.04, 0.12\] m",
        ),
        (
            PAPER_ARM,
            {"tip_target": (0.04, 0.04, 0.12)},
            InvalidParameterError,
            r"tip_target must be 2-D \(x, y\) on a planar arm \(its world is 2-D\), got 3-D",
        ),
        (
            SPATIAL_ARM,
            {"obstacles": [Circle(np.array([0.03, 0.1]), 0.01)]},
            InvalidParameterError,
            r"obstacles\[0\] \(Circle\) must be 3-D \(x, y, z\) on a spatial arm \(its world is "
            r"3-D\), got 2-D: centre \[0.03, 0.1\]",
        ),
        (
            SPATIAL_ARM,
            {"obstacles": [("half-plane", (-1.0, 0.0), -0.03)]},
            InvalidParameterError,
            r"obstacles\[0\] \(HalfPlane\) must be 3-D \(x, y, z\) on a spatial arm",
        ),
        (
            SPATIAL_ARM,
            {"obstacles": [("sphere", (0.0, 0.0, 0.005), 0.01)]},
            InvalidParameterError,
            r"a spherical obstacle must leave the arm's base \(the origin\) outside, got centre = "
            r"\[0.0, 0.0, 0.005\] m and radius = 0.01 m",
        ),
        (
            SPATIAL_ARM,
            {"obstacles": [("half-plane", (0.0, 0.0, -1.0), 0.0)]},
            InvalidParameterError,
            r"a half-space obstacle must leave the arm's base \(the origin\) in the allowed side",
        ),
        (
            SPATIAL_ARM,
            {"obstacles": [("sphere", (0.03, 0.1), 0.01)]},
            ShapeError,
            r"obstacle centre must have shape \(3,\), got \(2,\)",
        ),
    ],
)
def test_a_target_or_obstacle_outside_the_arms_world_is_refused(arm, kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        NonlinearMPC(CurvatureDynamics(arm), **kwargs)


def test_a_sphere_given_as_a_circle_with_three_entries_is_the_same_obstacle() -> None:
    circle, sphere = Circle(np.array([0.03, 0.0, 0.1]), 0.01), Sphere((0.03, 0.0, 0.1), 0.01)
    assert circle.dimension == sphere.dimension == 3
    np.testing.assert_array_equal(circle.centre, sphere.centre)
    assert HalfPlane((0.0, 0.0, -2.0), -0.2).dimension == 3
    np.testing.assert_allclose(HalfPlane((0.0, 0.0, -2.0), -0.2).offset, -0.1, rtol=1e-15)
