"""Free objects in the plant: their Pinocchio model (eq. (O1)) against the independent
Newton–Euler form (F1) of FreeBodies, and through simulate a ball thrown at the arm: the
energy balance, the momentum the contacts exchange and the record of the objects."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError
from softmpc.model.contact.force import contact_potential
from softmpc.model.contact.free_body import FreeBodies
from softmpc.model.contact.objects import PlanarObjects
from softmpc.model.contact.shapes import rotation_about
from softmpc.references import constant
from softmpc.sim.result import SimulationResult

FLOOR = softmpc.Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
WEIGHTLESS = softmpc.SoftArm(softmpc.PAPER_ARM.segments, gravity=(0.0, 0.0, 0.0))


class Zero:
    def reset(self) -> None:
        pass

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.zeros(q.shape[0])


def _objects() -> list[softmpc.RigidObject]:
    box = softmpc.Box(
        (0.05, 0.0125, 0.0), (0.02, 0.01, 0.015), rotation=rotation_about((0, 0, 1), 0.1)
    )
    ball = softmpc.Sphere((0.2, 0.02, 0.01), 0.02)
    return [
        softmpc.RigidObject(box, mass=0.05),
        softmpc.RigidObject(ball, mass=0.03, velocity=(0.1, -0.2, 0.0), angular_velocity=(0, 0, 3)),
    ]


def test_the_pinocchio_objects_are_the_newton_euler_objects(rng) -> None:
    """ABA on the objects' chains (x, y prismatic, z revolute) gives FreeBodies' planar
    accelerations at random states, touching the floor or not, to 1e-12 relative; an extra
    force at a point adds f/m and the moment over I_zz."""
    objects = _objects()
    model = PlanarObjects(objects, [FLOOR], (0.0, -9.81, 0.0))
    reference = FreeBodies(objects, [FLOOR], gravity=(0.0, -9.81, 0.0), planar=True)
    touched = 0
    for _ in range(20):
        scale = np.array([1e-3, 1e-3, 0.05, 0.1, 0.1, 1.0] * 2)
        o = model.initial_state() + rng.standard_normal(12) * scale
        touched += reference.contacts(o).body.size > 0
        ours = model.state_derivative(o, np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3)))
        theirs = reference.derivative(0.0, o)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12 * np.abs(theirs).max())
    assert touched >= 5
    o = model.initial_state()
    o[7] += 0.01  # the ball lifted off the floor
    centre = np.array([0.2, 0.03, 0.01])
    point, force = centre + np.array([0.02, 0.0, 0.0]), np.array([0.1, 0.05, 0.0])
    extra = model.state_derivative(o, np.array([1]), point[None], force[None])
    free = reference.derivative(0.0, o)
    inertia = 0.4 * 0.03 * 0.02**2  # a uniform ball's I_zz
    np.testing.assert_allclose(extra[9:11] - free[9:11], force[:2] / 0.03, rtol=1e-12)
    np.testing.assert_allclose(extra[11] - free[11], 0.02 * 0.05 / inertia, rtol=1e-12)


@pytest.fixture(scope="module")
def thrown() -> tuple[softmpc.Plant, SimulationResult]:
    """A 5 g ball thrown at 0.3 m/s at the straight, weightless paper arm."""
    ball = softmpc.RigidObject(
        softmpc.Sphere((0.04, 0.11, 0.0), 0.012), mass=0.005, velocity=(-0.3, 0.0, 0.0)
    )
    plant = softmpc.Plant(softmpc.CurvatureDynamics(WEIGHTLESS), environment=[ball])
    return plant, softmpc.simulate(plant, Zero(), constant((0.0, 0.0)), t_final=0.2)


def test_a_ball_thrown_at_the_arm_bounces_off_without_gaining_energy(thrown) -> None:
    """The arm's energy, the ball's and the contact's potential (C3) never rise between
    samples (1e-9 J), the impact dissipates, and the ball comes back with less speed."""
    plant, result = thrown
    contacts, environment = result.contacts, plant.environment
    assert contacts is not None
    assert environment is not None
    assert environment.objects is not None
    touching = np.flatnonzero(contacts.active.any(axis=1))
    assert 2 <= touching.size < 30
    o = result.z[:, -6:]
    stiffness = np.full(contacts.gap.shape[1], environment.items[0].stiffness)
    gaps = np.where(contacts.active, contacts.gap, 0.0)
    total = np.array([
        plant.dynamics.energy(result.q[k], result.dq[k])["total"]
        + environment.objects.world.energy(o[k])["total"]
        + contact_potential(gaps[k], stiffness).sum()
        for k in range(result.t.shape[0])
    ])  # fmt: skip
    assert np.max(np.diff(total)) < 1e-9
    assert total[-1] < 0.5 * total[0]
    assert 0.0 < o[-1, 3] < 0.3  # it bounced back, slower
    assert np.abs(result.q[touching[-1] + 5]).max() > 1e-3  # and it moved the arm


def test_the_contacts_exchange_momentum(thrown) -> None:
    """The ball's momentum change is the impulse of the reactions of the arm's contact
    forces (their sum over the samples, 1 ms each: to the sampling's 1 %)."""
    _, result = thrown
    contacts = result.contacts
    assert contacts is not None
    impulse = -contacts.force.sum(axis=1)[:-1].sum(axis=0) * result.control_dt
    o = result.z[:, -6:]
    np.testing.assert_allclose(0.005 * (o[-1, 3:5] - o[0, 3:5]), impulse[:2], rtol=0.01, atol=1e-6)
    assert impulse[0] > 0.001


def test_the_record_holds_the_objects_poses(thrown, tmp_path) -> None:
    _, result = thrown
    contacts = result.contacts
    assert contacts is not None
    assert contacts.objects is not None
    assert contacts.objects.shape == (result.t.shape[0], 1, 3)
    np.testing.assert_allclose(contacts.objects[:, 0, :2], result.z[:, -6:-4])
    again = SimulationResult.load_npz(result.save_npz(tmp_path / "thrown.npz")).contacts
    assert again is not None
    np.testing.assert_array_equal(again.objects, contacts.objects)
    assert again.environment == contacts.environment


def test_an_arm_starting_inside_an_object_is_refused() -> None:
    ball = softmpc.RigidObject(softmpc.Sphere((0.0, 0.1, 0.0), 0.01), mass=0.01)
    with pytest.raises(
        InvalidParameterError, match=r"the arm starts inside free object 0 \(Sphere\)"
    ):
        softmpc.simulate(
            softmpc.CurvatureDynamics(WEIGHTLESS), Zero(), constant((0.0, 0.0)), t_final=0.01,
            environment=[ball],
        )  # fmt: skip


def test_a_plant_with_objects_differentiates_its_derivative(thrown) -> None:
    """derivative_jacobians of a plant with a free object: f is derivative's, A and B its
    central differences (checked here with another step)."""
    plant, result = thrown
    k = int(np.flatnonzero(result.contacts.active.any(axis=1))[0])
    x = np.concatenate((result.q[k], result.dq[k], result.z[k]))
    u = np.zeros(2)
    f, A, B = plant.derivative_jacobians(x, u)
    np.testing.assert_allclose(f, plant.derivative(x, u))
    step = 3e-7
    for j in (0, 3, 4, 5):  # q1, q̇2, the ball's x and y
        e = np.zeros_like(x)
        e[j] = step
        column = (plant.derivative(x + e, u) - plant.derivative(x - e, u)) / (2 * step)
        np.testing.assert_allclose(A[:, j], column, rtol=1e-4, atol=1e-4 * np.abs(column).max())
    assert np.abs(A[7:9, 0]).max() > 0  # the arm pushes the ball: its acceleration depends on q
    assert B.shape == (x.shape[0], 2)
