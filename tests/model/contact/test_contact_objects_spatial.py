"""Free objects in a spatial arm's world: their free-flyer model (eqs. (O1)-(O2)) against
the independent Newton–Euler form (F1) of FreeBodies, Euler's equations of a tumbling body
through simulate, the planar world as the spatial one restricted to a plane, and a ball
thrown across the arm: energy, momentum, the record and the viewer's poses."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import softmpc
from softmpc.model.contact.force import contact_potential
from softmpc.model.contact.free_body import FreeBodies, quaternion_to_matrix
from softmpc.model.contact.objects import SpatialObjects
from softmpc.model.contact.shapes import placement, rotation_about
from softmpc.references import constant
from softmpc.sim.result import SimulationResult
from softmpc.viz.environment import ContactDrawing, _obstacle
from softmpc.viz.trajectory import ReplayContacts

SPATIAL = softmpc.SoftArm(
    tuple(dataclasses.replace(s, spatial=True) for s in softmpc.PAPER_ARM.segments),
    gravity=(0.0, 0.0, 0.0),
)
PLANAR = softmpc.SoftArm(softmpc.PAPER_ARM.segments, gravity=(0.0, 0.0, 0.0))
TURN = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""Spatial to planar coordinates: the planar arm's (x, y, z) are the spatial one's (x, z, −y)
when it bends in its x-z plane (by = 0)."""


class Zero:
    def reset(self) -> None:
        pass

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.zeros(q.shape[0])


def _run(arm: softmpc.SoftArm, items: list, t_final: float) -> tuple:
    plant = softmpc.Plant(softmpc.CurvatureDynamics(arm), environment=items)
    result = softmpc.simulate(
        plant, Zero(), constant(np.zeros(plant.n)), t_final=t_final, integrator="dp5"
    )
    return plant, result


def test_the_free_flyer_objects_are_the_newton_euler_objects(rng) -> None:
    """ABA on free-flyer joints gives FreeBodies' spatial rates at random states (tilted
    floor touched or not, a full inertia matrix, a spinning ball), to 1e-12 relative; an
    extra force at a point adds f/m to the centre's acceleration and I_w⁻¹ (r × f) to ω̇."""
    floor = softmpc.Plane((0.0, 0.0, 0.0), (0.1, -0.2, 1.0), friction=0.4)
    inertia = np.array([[2e-6, 3e-7, 0.0], [3e-7, 3e-6, -2e-7], [0.0, -2e-7, 4e-6]])
    box = softmpc.Box(
        (0.05, 0.0, 0.019), (0.02, 0.01, 0.015), rotation=rotation_about((1, 2, 3), 0.7)
    )
    ball = softmpc.Sphere((0.2, 0.02, 0.0085), 0.02)  # both ~2 mm above the floor
    objects = [
        softmpc.RigidObject(box, mass=0.05, inertia=inertia),
        softmpc.RigidObject(ball, mass=0.03, velocity=(0.1, -0.2, 0.3), angular_velocity=(1, 2, 3)),
    ]
    gravity = (0.5, -1.0, -9.81)
    model = SpatialObjects(objects, [floor], gravity)
    reference = FreeBodies(objects, [floor], gravity=gravity)
    scale = np.array([3e-3] * 3 + [0.2] * 4 + [0.2] * 3 + [3.0] * 3)
    touched = 0
    for _ in range(30):
        o = model.initial_state() + rng.standard_normal(26) * np.tile(scale, 2)
        touched += reference.contacts(o).body.size > 0
        none = np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3))
        ours, theirs = model.state_derivative(o, *none), reference.derivative(0.0, o)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12 * np.abs(theirs).max())
    assert touched >= 5
    o = model.initial_state()
    o[13 + 2] += 0.05  # the ball well above the floor
    centre = o[13:16]
    point, force = centre + np.array([0.01, -0.015, 0.005]), np.array([0.1, 0.05, -0.2])
    extra = model.state_derivative(o, np.array([1]), point[None], force[None])
    free = reference.derivative(0.0, o)
    I_w = 0.4 * 0.03 * 0.02**2 * np.eye(3)
    np.testing.assert_allclose(extra[20:23] - free[20:23], force / 0.03, rtol=1e-12)
    spin = np.linalg.solve(I_w, np.cross(point - centre, force))
    np.testing.assert_allclose(extra[23:26] - free[23:26], spin, rtol=1e-10)


@pytest.fixture(scope="module")
def tumbling() -> tuple:
    """A box far from the arm, weightless, tumbling about no principal axis for 0.1 s."""
    inertia = (1e-6, 2e-6, 2.6e-6)
    box = softmpc.Box((0.3, 0.2, 0.1), (0.01, 0.02, 0.025), rotation=rotation_about((0, 1, 1), 0.5))
    item = softmpc.RigidObject(
        box, mass=0.02, inertia=inertia, velocity=(0.01, -0.02, 0.03), angular_velocity=(3, -5, 8)
    )
    return item, *_run(SPATIAL, [item], 0.1)


def test_a_tumbling_object_keeps_its_momenta_and_energy(tumbling) -> None:
    """Free of contact, the centre moves at its constant velocity, the angular momentum
    I_w ω stays fixed in the world and the kinetic energy constant (Euler's equations,
    integrated with the quaternion rate (O2)): to 1e-9 relative over 0.1 s."""
    item, _, result = tumbling
    o = result.z[:, -13:]
    np.testing.assert_allclose(o[:, 7:10], np.tile(item.velocity, (o.shape[0], 1)), atol=1e-15)
    np.testing.assert_allclose(
        o[:, :3], item.position + result.t[:, None] * item.velocity, atol=1e-12
    )
    body = np.array(item.inertia)
    momentum, energy = [], []
    for row in o:
        R = quaternion_to_matrix(row[3:7])
        I_w = R @ body @ R.T
        momentum.append(I_w @ row[10:13])
        energy.append(0.5 * row[10:13] @ I_w @ row[10:13])
    momentum, energy = np.array(momentum), np.array(energy)
    assert np.ptp(momentum, axis=0).max() < 1e-9 * np.linalg.norm(momentum[0])
    assert np.ptp(energy) < 1e-9 * energy[0]
    assert np.abs(o[-1, 10:13] - o[0, 10:13]).max() > 0.5  # ω itself changes: it tumbles
    np.testing.assert_allclose(np.linalg.norm(o[:, 3:7], axis=1), 1.0, atol=1e-9)
    assert not result.contacts.active.any()


def test_a_spin_about_a_principal_axis_turns_the_object_about_it(rng) -> None:
    """ω along a principal axis stays there: R(t) = R_z(|ω| t) R_0 (an exact solution of
    (O2)), to 1e-9."""
    box = softmpc.Box((0.3, 0.2, 0.1), (0.01, 0.02, 0.025))
    item = softmpc.RigidObject(box, mass=0.02, angular_velocity=(0.0, 0.0, 6.0))
    _, result = _run(SPATIAL, [item], 0.05)
    for k in range(0, result.t.shape[0], 5):
        R = quaternion_to_matrix(result.contacts.objects[k, 0, 3:])
        np.testing.assert_allclose(R, rotation_about((0, 0, 1), 6.0 * result.t[k]), atol=1e-9)


@pytest.fixture(scope="module")
def in_plane() -> tuple:
    """A 5 g ball thrown at 0.3 m/s at the straight, weightless arm, planar and spatial
    (its start and velocity turned alike): 1.5 mm off the arm's tube."""
    start, velocity = np.array([0.0215, 0.11, 0.0]), np.array([-0.3, 0.0, 0.0])
    ball = softmpc.Sphere(start, 0.012, friction=0.3)
    planar = softmpc.RigidObject(ball, mass=0.005, velocity=tuple(velocity))
    spatial = softmpc.RigidObject(
        dataclasses.replace(ball, center=tuple(TURN.T @ start)),
        mass=0.005,
        velocity=tuple(TURN.T @ velocity),
    )
    return _run(PLANAR, [planar], 0.03), _run(SPATIAL, [spatial], 0.03)


def test_in_one_plane_the_spatial_world_is_the_planar_world(in_plane) -> None:
    """The 6-DOF object against the spatial arm bending in its x-z plane is the 3-DOF object
    against the planar arm: the curvatures, the ball's centre, velocity and spin (turned)
    and the contact forces agree to 1e-9 of their size; nothing leaves the plane."""
    (_, flat), (_, space) = in_plane
    assert flat.contacts.active.any(axis=1).sum() >= 3
    np.testing.assert_allclose(space.q[:, 0::2], flat.q, atol=1e-9 * np.abs(flat.q).max())
    np.testing.assert_allclose(space.q[:, 1::2], 0.0, atol=1e-15)
    o_flat, o_space = flat.z[:, -6:], space.z[:, -13:]
    position = o_space[:, :3] @ TURN.T
    np.testing.assert_allclose(position[:, :2], o_flat[:, :2], atol=1e-12)
    velocity = o_space[:, 7:10] @ TURN.T
    np.testing.assert_allclose(velocity[:, :2], o_flat[:, 3:5], atol=1e-9 * 0.3)
    spin = o_space[:, 10:13] @ TURN.T
    np.testing.assert_allclose(spin[:, 2], o_flat[:, 5], atol=1e-9 * np.abs(o_flat[:, 5]).max())
    np.testing.assert_allclose(spin[:, :2], 0.0, atol=1e-12)
    assert np.abs(o_flat[-1, 5]) > 0.1  # friction spun the ball
    force = space.contacts.force @ TURN.T
    np.testing.assert_allclose(
        force, flat.contacts.force, atol=1e-9 * np.abs(flat.contacts.force).max()
    )


def _thrown(friction: float) -> tuple:
    """A 5 g ball thrown across the straight, weightless spatial arm, out of every
    coordinate plane, spinning."""
    ball = softmpc.Sphere((0.015, 0.015, 0.1), 0.012, friction=friction)
    item = softmpc.RigidObject(
        ball, mass=0.005, velocity=(-0.2, -0.15, 0.05), angular_velocity=(0.0, 4.0, -3.0)
    )
    plant = softmpc.Plant(softmpc.CurvatureDynamics(SPATIAL), environment=[item])
    result = softmpc.simulate(
        plant, Zero(), constant(np.zeros(4)), t_final=0.03, integrator="dp5", control_dt=2.5e-4
    )
    return plant, result


@pytest.fixture(scope="module")
def thrown() -> tuple:
    """The ball with friction (μ = 0.3)."""
    return _thrown(0.3)


@pytest.fixture(scope="module")
def thrown_frictionless() -> tuple:
    return _thrown(0.0)


@pytest.mark.parametrize("case", ["thrown", "thrown_frictionless"])
def test_a_ball_thrown_across_the_spatial_arm_never_gains_energy(case, request) -> None:
    """The arm's energy, the ball's and the contact's potential (C3) never rise between
    samples (1e-9 J), with friction and without; with friction the impact dissipates; both
    of the arm's bending coordinates move."""
    plant, result = request.getfixturevalue(case)
    contacts, environment = result.contacts, plant.environment
    assert contacts.active.any(axis=1).sum() >= 5
    o = result.z[:, -13:]
    stiffness = np.full(contacts.gap.shape[1], environment.items[0].stiffness)
    gaps = np.where(contacts.active, contacts.gap, 0.0)
    total = np.array([
        plant.dynamics.energy(result.q[k], result.dq[k])["total"]
        + environment.objects.world.energy(o[k])["total"]
        + contact_potential(gaps[k], stiffness).sum()
        for k in range(result.t.shape[0])
    ])  # fmt: skip
    assert np.max(np.diff(total)) < 1e-9
    if case == "thrown":
        assert total[-1] < 0.9 * total[0]
    assert np.abs(result.q[:, 0]).max() > 1e-3
    assert np.abs(result.q[:, 1]).max() > 1e-3


def test_the_frictionless_ball_exchanges_its_momentum_with_the_arm(thrown_frictionless) -> None:
    """The ball's momentum change is the impulse of the arm's reactions (their sum over the
    0.25 ms samples): to 1e-3 of its size. (With friction the regularised Coulomb force
    changes within a sample as the slip settles, and the samples' sum misses that by ~1 %.)"""
    _, result = thrown_frictionless
    contacts = result.contacts
    o = result.z[:, -13:]
    impulse = -contacts.force.sum(axis=1)[:-1].sum(axis=0) * result.control_dt
    change = 0.005 * (o[-1, 7:10] - o[0, 7:10])
    np.testing.assert_allclose(change, impulse, rtol=0, atol=1e-3 * np.linalg.norm(impulse))
    assert np.linalg.norm(impulse) > 1e-3


def test_the_record_holds_the_spatial_poses(thrown, tmp_path) -> None:
    """result.contacts.objects holds (x, y, z, unit quaternion) per sample, saved and read
    back; the replay interpolates them with unit quaternions; the viewer turns the shape's
    canonical form by R to the centre; compute_metrics measures the displacement in 3-D."""
    _, result = thrown
    contacts = result.contacts
    assert contacts.objects.shape == (result.t.shape[0], 1, 7)
    np.testing.assert_allclose(contacts.objects[:, 0, :3], result.z[:, -13:-10])
    np.testing.assert_allclose(np.linalg.norm(contacts.objects[:, 0, 3:], axis=1), 1.0, atol=1e-14)
    again = SimulationResult.load_npz(result.save_npz(tmp_path / "thrown.npz")).contacts
    np.testing.assert_array_equal(again.objects, contacts.objects)
    replay = ReplayContacts.from_record(contacts, result.t.shape[0])
    mid = 0.5 * (result.t[3] + result.t[4])
    pose = replay.objects_at(result.t, np.array([mid]))[0, 0]
    np.testing.assert_allclose(np.linalg.norm(pose[3:]), 1.0, atol=1e-14)
    np.testing.assert_allclose(
        pose[:3], 0.5 * (contacts.objects[3, 0, :3] + contacts.objects[4, 0, :3])
    )
    drawing = ContactDrawing(
        "root", contacts.environment, contacts.force.shape[1], 0.01, n_moving=1
    )
    final = contacts.objects[-1, 0]
    ((_, node),) = drawing.object_poses(contacts.objects[-1])
    ((_, start),) = drawing.object_poses(contacts.objects[0])
    np.testing.assert_allclose(node[:3, 3], final[:3])
    turn = quaternion_to_matrix(final[3:]) @ quaternion_to_matrix(contacts.objects[0, 0, 3:]).T
    np.testing.assert_allclose(node[:3, :3], turn @ start[:3, :3], atol=1e-12)
    np.testing.assert_allclose(start[:3, 3], placement(contacts.environment[-1])[0], atol=1e-15)
    metrics = softmpc.compute_metrics(result)
    moved = np.linalg.norm(contacts.objects[-1, 0, :3] - contacts.objects[0, 0, :3]) * 1e3
    np.testing.assert_allclose(metrics["object_displacement_final_mm"], [moved])


@pytest.mark.parametrize("arm", [PLANAR, SPATIAL], ids=["planar", "spatial"])
def test_an_object_given_a_pose_is_drawn_where_it_starts(arm) -> None:
    """A box and a cylinder whose pose moves and turns them from their shapes' own
    placements: the record's environment holds them at their start (centre, axes), and the
    viewer's first node pose is the one of that shape."""
    turn = rotation_about((0, 0, 1), 0.4) if not arm.is_spatial else rotation_about((1, 1, 0), 0.4)
    box = softmpc.RigidObject(
        softmpc.Box((0.0, 0.0, 0.0), (0.01, 0.005, 0.004)), mass=0.01,
        pose=((0.2, 0.15, 0.02), turn),
    )  # fmt: skip
    can = softmpc.RigidObject(
        softmpc.Cylinder((0.0, 0.0, 0.0), (1, 0, 0), 0.005, length=0.02), mass=0.01,
        pose=((-0.2, 0.1, 0.01), turn),
    )  # fmt: skip
    plant = softmpc.Plant(softmpc.CurvatureDynamics(arm), environment=[box, can])
    environment = plant.environment
    start = environment.items[-2:]
    np.testing.assert_allclose(start[0].position, (0.2, 0.15, 0.02))
    np.testing.assert_allclose(start[0].axes, turn, atol=1e-15)
    np.testing.assert_allclose(start[1].position, (-0.2, 0.1, 0.01))
    np.testing.assert_allclose(start[1].rotation[:, 2], turn[:, 2], atol=1e-15)
    drawing = ContactDrawing("root", environment.items, environment.n_pairs, 0.01, n_moving=2)
    poses = environment.objects.poses(environment.initial_state())
    (_, box_node), (_, can_node) = drawing.object_poses(poses)
    box_start = _obstacle(start[0], np.zeros(3), 1.0)[1]
    np.testing.assert_allclose(box_node, box_start, atol=1e-12)
    np.testing.assert_allclose(box_node[:3, 3], (0.2, 0.15, 0.02), atol=1e-15)
    can_start = _obstacle(start[1], np.zeros(3), 1.0)[1]
    np.testing.assert_allclose(can_node[:3, 3], (-0.2, 0.1, 0.01), atol=1e-15)
    # meshcat's cylinder lies along its node's y; a turn about the axis does not show
    np.testing.assert_allclose(can_node[:3, 1], can_start[:3, 1], atol=1e-12)
    np.testing.assert_allclose(can_node[:3, 1] @ turn[:, 2], 1.0, atol=1e-12)
