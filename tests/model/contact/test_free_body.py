"""Free rigid objects on fixed primitives (softmpc/model/contact/free_body.py) against
closed forms: sliding on an incline iff tan α > μ with the acceleration g (sin α − μ cos α),
bounded creep below the threshold, rolling at (2/3) g sin α, energy lost at every impact,
the static rest pose; and the pose handling, the 6-DOF and 3-DOF worlds agreeing."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.contact import Box, Cylinder, Plane, RigidObject, Sphere
from softmpc.model.contact.free_body import (
    FreeBodies,
    matrix_to_quaternion,
    quaternion_to_matrix,
    simulate_free_bodies,
)
from softmpc.model.contact.shapes import rotation_about

G = 9.81
MU = 0.5
HALF = np.array([0.02, 0.01, 0.015])  # the box's half extents [m]
MASS = 0.05


def incline(alpha: float, **law: float) -> tuple[Plane, np.ndarray, np.ndarray]:
    """A plane through the origin tilted by α about z (rising towards +x), its normal and
    its downhill direction."""
    normal = np.array([-np.sin(alpha), np.cos(alpha), 0.0])
    downhill = -np.array([np.cos(alpha), np.sin(alpha), 0.0])
    return Plane((0.0, 0.0, 0.0), normal, **law), normal, downhill


def box_on(alpha: float, *, planar: bool = True, friction: float = MU) -> FreeBodies:
    """The box resting (gap 0) on an incline of angle α, its axes along the slope."""
    plane, normal, _ = incline(alpha, friction=friction)
    turn = rotation_about((0.0, 0.0, 1.0), alpha)
    box = Box(HALF[1] * normal, HALF, rotation=turn)
    return FreeBodies([RigidObject(box, mass=MASS)], [plane], planar=planar)


def slope_motion(world: FreeBodies, alpha: float, t_final: float) -> tuple[np.ndarray, ...]:
    run = simulate_free_bodies(world, t_final, sample_dt=2e-3)
    _, _, downhill = incline(alpha)
    travel = (run.position[:, 0] - run.position[0, 0]) @ downhill
    speed = run.velocity[:, 0] @ downhill
    return run.t, travel, speed


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_an_object_slides_on_an_incline_iff_tan_alpha_exceeds_mu(factor: float) -> None:
    """Both sides of the threshold tan α = μ: above it the box accelerates downhill at
    g (sin α − μ cos α) (to 1 %), below it it holds, creeping at v_s r/√(1 − r²)."""
    alpha = float(np.arctan(factor * MU))
    t, travel, speed = slope_motion(box_on(alpha), alpha, 0.4)
    late = t >= 0.2
    if factor > 1.0:
        expected = G * (np.sin(alpha) - MU * np.cos(alpha))
        acceleration = np.polyfit(t[late], speed[late], 1)[0]
        np.testing.assert_allclose(acceleration, expected, rtol=0.01)
        assert travel[-1] > 0.5 * expected * 0.4**2 * 0.95
    else:
        r = factor  # the tangential load over μ f_n on a uniform slope
        creep = 1e-4 * r / np.sqrt(1.0 - r * r)  # the default slip velocity 1e-4 m/s
        rate = np.polyfit(t[late], travel[late], 1)[0]
        assert 0.0 < rate < 1.5 * creep  # the ringing of the first contact has faded by 0.2 s
        assert travel[-1] < 1e-3  # less than a millimetre in 0.4 s


def test_a_disc_rolls_down_an_incline_at_two_thirds_of_g_sin_alpha() -> None:
    """A cylinder (axis z) on a rough incline rolls without slipping: a = g sin α / (1 + I/(m r²))
    with I = m r²/2, and turns at v/r."""
    alpha, radius = np.radians(15.0), 0.02
    plane, normal, downhill = incline(alpha, friction=1.0)
    disc = Cylinder(radius * normal, (0.0, 0.0, 1.0), radius, length=0.01)
    world = FreeBodies([RigidObject(disc, mass=MASS)], [plane], planar=True)
    run = simulate_free_bodies(world, 0.3, sample_dt=2e-3)
    speed = run.velocity[:, 0] @ downhill
    late = run.t >= 0.1
    acceleration = np.polyfit(run.t[late], speed[late], 1)[0]
    np.testing.assert_allclose(acceleration, 2.0 / 3.0 * G * np.sin(alpha), rtol=0.01)
    spin = run.state[:, 5]  # θ̇: rolling downhill (towards −x) turns it counter-clockwise
    np.testing.assert_allclose(spin[late] * radius, speed[late], rtol=0.01)


def test_a_dropped_object_loses_energy_at_each_impact() -> None:
    """A sphere dropped 3 cm onto a floor: the total energy never rises (1e-6 J) and every
    bounce leaves less than it came with; the apexes fall."""
    floor = Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    ball = RigidObject(Sphere((0.0, 0.04, 0.0), 0.01), mass=MASS)
    world = FreeBodies([ball], [floor], planar=True)
    run = simulate_free_bodies(world, 0.4, sample_dt=2e-4)
    assert np.max(np.diff(run.energy)) < 1e-6
    height = run.position[:, 0, 1]
    touching = height < 0.01
    starts = np.flatnonzero(touching[1:] & ~touching[:-1])
    ends = np.flatnonzero(~touching[1:] & touching[:-1])
    assert len(starts) >= 3  # at least three impacts in 0.4 s
    for begin, end in zip(starts, ends, strict=False):
        assert run.energy[end + 1] < run.energy[begin] - 1e-5  # each impact dissipates
    apexes = [height[a:b].max() for a, b in zip(ends, starts[1:], strict=False)]
    assert all(later < earlier for earlier, later in itertools.pairwise(apexes))


def test_a_box_comes_to_rest_at_its_static_penetration() -> None:
    """On a flat floor the four lower corners share the weight: δ = (m g / (4 k))^(2/3)."""
    floor = Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    box = Box((0.0, HALF[1], 0.0), HALF)
    world = FreeBodies([RigidObject(box, mass=MASS)], [floor], planar=False)
    run = simulate_free_bodies(world, 0.3, sample_dt=1e-2)
    depth = (MASS * G / (4 * floor.stiffness)) ** (2 / 3)
    np.testing.assert_allclose(run.position[-1, 0], [0.0, HALF[1] - depth, 0.0], atol=2e-7)
    np.testing.assert_allclose(run.rotation[-1, 0], np.eye(3), atol=1e-6)
    contacts = world.contacts(run.state[-1])
    # the corners carry the weight (to the 0.1 % the last of the ringing leaves)
    np.testing.assert_allclose(
        contacts.force.sum(axis=0), [0.0, MASS * G, 0.0], atol=1e-3 * MASS * G
    )


def test_the_spatial_and_planar_worlds_agree_in_the_plane() -> None:
    alpha = float(np.arctan(1.3 * MU))
    spatial = slope_motion(box_on(alpha, planar=False), alpha, 0.1)
    planar = slope_motion(box_on(alpha, planar=True), alpha, 0.1)
    np.testing.assert_allclose(spatial[1], planar[1], atol=1e-8)


def test_quaternions_round_trip(rng) -> None:
    for _ in range(20):
        R = rotation_about(rng.normal(size=3), rng.uniform(-np.pi, np.pi))
        quat = matrix_to_quaternion(R)
        np.testing.assert_allclose(np.linalg.norm(quat), 1.0, rtol=1e-14)
        np.testing.assert_allclose(quaternion_to_matrix(quat), R, atol=1e-14)
    for R in (np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(R)), R, atol=1e-15)


def test_an_object_may_not_start_inside_an_obstacle() -> None:
    floor = Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    sunk = RigidObject(Box((0.0, 0.005, 0.0), HALF), mass=MASS)
    with pytest.raises(
        InvalidParameterError,
        match=r"objects\[0\] starts inside environment\[0\] \(Plane\): it overlaps it by "
        r"0\.005 m \(at most 1e-06 m is allowed\)",
    ):
        FreeBodies([sunk], [floor])
    inside = RigidObject(Sphere((0.0, 0.0, 0.0), 0.01), mass=MASS)
    with pytest.raises(InvalidParameterError, match=r"starts inside environment\[1\] \(Sphere\)"):
        FreeBodies([inside], [Plane((0, -1, 0), (0, 1, 0)), Sphere((0.0, 0.015, 0.0), 0.01)])


def test_unmodelled_pairs_and_planar_rules_are_refused() -> None:
    box = RigidObject(Box((0.0, 0.1, 0.0), HALF), mass=MASS)
    with pytest.raises(
        InvalidParameterError,
        match=r"objects\[0\] \(Box\) against environment\[0\] \(Sphere\): a box or cylinder "
        r"object's contacts are modelled with planes only",
    ):
        FreeBodies([box], [Sphere((1.0, 0.0, 0.0), 0.1)])
    with pytest.raises(InvalidParameterError, match=r"gravity must lie in the x-y plane"):
        FreeBodies([box], [], gravity=(0.0, 0.0, -9.81), planar=True)
    spinning = RigidObject(Box((0.0, 0.1, 0.0), HALF), mass=MASS, angular_velocity=(1.0, 0, 0))
    with pytest.raises(InvalidParameterError, match=r"objects\[0\] must move in the x-y plane"):
        FreeBodies([spinning], [], planar=True)
    with pytest.raises(SoftMPCTypeError, match=r"objects\[0\] must be a RigidObject, got Box"):
        FreeBodies([Box((0, 0, 0), HALF)], [])  # type: ignore[list-item]
    with pytest.raises(SoftMPCTypeError, match=r"environment\[0\] must be a Plane, Sphere"):
        FreeBodies([box], [box])  # type: ignore[list-item]
    with pytest.raises(InvalidParameterError, match=r"t_final must be > 0 \[s\], got 0\.0"):
        simulate_free_bodies(FreeBodies([box], []), 0.0)
