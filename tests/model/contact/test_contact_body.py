"""The arm's contact pairs and their generalized force Q of eq. (C4)
(softmpc/model/contact/body.py): Q is the negative gradient of the contacts' potential
when they neither damp nor rub, its power is the contacts' power, and its Jacobians match
finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import softmpc
from softmpc.errors import ShapeError, SoftMPCTypeError
from softmpc.model.contact import Box, Cylinder, Plane, Sphere
from softmpc.model.contact.body import ArmContactModel, PlanarArmBody
from softmpc.model.contact.force import contact_potential
from softmpc.model.contact.geometry import arc_points, fixed
from softmpc.model.contact.shapes import rotation_about

ARM = softmpc.PAPER_ARM


def scene(**law: float) -> list:
    """Shapes around the paper's arm bent towards +x by q ~ (0.3-0.9) rad."""
    return [
        Plane((0.06, 0.0, 0.0), (-1.0, 0.3, 0.0), **law),
        Sphere((0.05, 0.13, 0.0), 0.02, **law),
        Cylinder((0.09, 0.07, 0.0), (0.0, 0.0, 1.0), 0.02, **law),
        Box((0.02, 0.15, 0.0), (0.02, 0.01, 0.02), rotation=rotation_about((0, 0, 1), 0.3), **law),
    ]


def touching_states(model: ArmContactModel, rng: np.random.Generator, count: int):
    """(q, q̇) with at least one active pair."""
    found = []
    while len(found) < count:
        q = rng.uniform(0.2, 1.0, 2)
        dq = rng.uniform(-1.0, 1.0, 2)
        if np.any(model.contacts(q, dq).active):
            found.append((q, dq))
    return found


def total_potential(model: ArmContactModel, q: np.ndarray) -> float:
    state = model.contacts(q, np.zeros(model.n))
    stiffness = np.repeat([p.stiffness for p in model.environment], model.n_arcs)
    return float(contact_potential(np.minimum(state.gap, 0.0), stiffness).sum())


def test_conservative_contacts_push_along_the_potential_gradient(rng) -> None:
    """Without damping and friction Q(q, 0) = −∂U/∂q, U the sum of eq. (C3) over the pairs:
    the deepest points, their normals and the point Jacobians agree (the envelope theorem)."""
    model = ArmContactModel(ARM, scene(damping=0.0, friction=0.0))
    h = 1e-7
    for q, _ in touching_states(model, rng, 12):
        Q = model.generalized_force(q, np.zeros(2))
        grad = np.array(
            [
                (total_potential(model, q + h * e) - total_potential(model, q - h * e)) / (2 * h)
                for e in np.eye(2)
            ]
        )
        np.testing.assert_allclose(Q, -grad, rtol=1e-5, atol=1e-9 * np.abs(Q).max())
        # and its Jacobian is the negative Hessian of U: symmetric
        _, dQ_dq, _ = model.generalized_force_jacobians(q, np.zeros(2))
        np.testing.assert_allclose(dQ_dq, dQ_dq.T, rtol=1e-4, atol=1e-6 * np.abs(dQ_dq).max())


def test_the_power_of_q_is_the_contacts_power(rng) -> None:
    """Q·q̇ = Σ f·v (eq. (C4)), and friction's part of it is never positive."""
    model = ArmContactModel(ARM, scene())
    for q, dq in touching_states(model, rng, 10):
        state = model.contacts(q, dq)
        Q = model.generalized_force(q, dq)
        power = float(np.einsum("ij,ij->", state.force, state.velocity))
        np.testing.assert_allclose(Q @ dq, power, rtol=1e-12, atol=1e-15)
        normal_part = np.einsum("ij,ij->i", state.force, state.normal)[:, None] * state.normal
        friction = state.force - normal_part
        assert np.all(np.einsum("ij,ij->i", friction, state.velocity) <= 1e-15)


def test_generalized_force_jacobians_match_finite_differences(rng) -> None:
    model = ArmContactModel(ARM, scene(damping=2.0))
    for q, dq in touching_states(model, rng, 8):
        Q, dQ_dq, dQ_ddq = model.generalized_force_jacobians(q, dq)
        np.testing.assert_allclose(Q, model.generalized_force(q, dq), rtol=1e-13)
        h = 1e-5
        columns = []
        for e in np.eye(2):
            plus = model.generalized_force(q, dq + h * e)
            minus = model.generalized_force(q, dq - h * e)
            columns.append((plus - minus) / (2 * h))
        fd = np.column_stack(columns)
        np.testing.assert_allclose(dQ_ddq, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())
        h = 1e-6  # ten times the method's own step: the two differ by O(h²) only
        fd = np.column_stack(
            [
                (model.generalized_force(q + h * e, dq) - model.generalized_force(q - h * e, dq))
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        np.testing.assert_allclose(dQ_dq, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())


def test_the_material_point_jacobians(rng) -> None:
    """J_c q̇ is the backbone point's velocity at a fixed fraction, and J_ω q̇ turns its
    tangent: ṫ = ω × t (finite differences in time)."""
    body = PlanarArmBody(ARM)
    segments = np.array([0, 1, 1, 0])
    fractions = np.array([0.3, 0.0, 0.75, 1.0])
    for _ in range(5):
        q, dq = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        J_c, J_w = body.jacobians(q, segments, fractions)
        h = 1e-6

        def at(qq):
            arcs = body.arcs(qq)
            return arc_points(arcs, segments, fractions * arcs.length[segments])

        (p1, t1), (p0, t0) = at(q + h * dq), at(q - h * dq)
        np.testing.assert_allclose(J_c @ dq, (p1 - p0) / (2 * h), atol=1e-8)
        _, t = at(q)
        np.testing.assert_allclose(np.cross(J_w @ dq, t), (t1 - t0) / (2 * h), atol=1e-8)


def test_a_far_environment_gives_no_force() -> None:
    model = ArmContactModel(ARM, [Sphere((1.0, 0.0, 0.0), 0.1)])
    Q, dQ_dq, dQ_ddq = model.generalized_force_jacobians(np.array([0.3, 0.3]), np.ones(2))
    assert np.all(Q == 0.0)
    assert np.all(dQ_dq == 0.0)
    assert np.all(dQ_ddq == 0.0)
    assert ArmContactModel(ARM, []).generalized_force(np.zeros(2), np.zeros(2)).tolist() == [0, 0]


def test_the_pairs_are_primitive_major() -> None:
    model = ArmContactModel(ARM, scene())
    state = model.contacts(np.array([0.6, 0.6]), np.zeros(2))
    assert model.n_pairs == 8
    assert state.segment.tolist() == [0, 1] * 4
    assert state.force.shape == (8, 3)


@pytest.mark.parametrize("item", ["a plane", 3.0])
def test_the_environment_must_hold_primitives(item) -> None:
    with pytest.raises(SoftMPCTypeError, match=r"environment\[1\] must be a Plane, Sphere"):
        ArmContactModel(ARM, [Plane((0, 0, 0), (0, 1, 0)), item])


@pytest.mark.slow
def test_an_arm_released_onto_a_wall_never_gains_energy() -> None:
    """The paper's arm released bent, no input, swings onto a wall (default contact law,
    friction included): its mechanical energy plus the contacts' potential (C3) never rises
    (1e-6 J) through the impact, integrated with scipy's LSODA on q̈ = M⁻¹ (Q − h)."""
    dyn = softmpc.CurvatureDynamics(ARM)
    wall = Plane((-0.0115, 0.0, 0.0), (1.0, 0.0, 0.0))
    model = ArmContactModel(ARM, [wall])

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        q, dq = x[:2], x[2:]
        return np.concatenate((dq, dyn.forward(q, dq, model.generalized_force(q, dq))))

    def energy(x: np.ndarray) -> float:
        state = model.contacts(x[:2], np.zeros(2))
        gaps = np.where(state.active, state.gap, 0.0)
        stored = float(contact_potential(gaps, np.full(2, wall.stiffness)).sum())
        return dyn.energy(x[:2], x[2:])["total"] + stored

    times = np.linspace(0.0, 0.2, 1001)
    run = solve_ivp(
        rhs,
        (0.0, 0.2),
        [0.9, 0.9, 0.0, 0.0],
        method="LSODA",
        rtol=1e-9,
        atol=1e-12,
        max_step=5e-4,
        t_eval=times,
    )
    assert run.success
    touching = [bool(model.contacts(x[:2], x[2:]).active.any()) for x in run.y.T]
    assert 3 <= sum(touching) < len(times) // 2  # it hits the wall and comes off again
    total = np.array([energy(x) for x in run.y.T])
    assert np.max(np.diff(total)) < 1e-6
    assert total[-1] < total[0] - 0.01  # the arm's damping and the impact dissipated


def test_a_moving_shape_takes_part_through_its_placement(rng) -> None:
    """An object's sphere at its current pose and twist: the arm's force and the reaction
    −f at x balance the power, Q·q̇ − Σ f·v_object(x) = Σ f·v (v relative)."""
    ball = Sphere((0.0, 0.0, 0.0), 0.02)
    model = ArmContactModel(ARM, [ball])
    q, dq = np.array([0.6, 0.6]), np.array([0.3, -0.2])
    tip = softmpc.tip_position(q, ARM)
    where = fixed(ball)._replace(
        position=np.array([tip[0] + 0.027, tip[1], 0.0]),
        velocity=np.array([-0.05, 0.02, 0.0]),
        angular_velocity=np.array([0.0, 0.0, 3.0]),
    )
    state = model.contacts(q, dq, [where])
    assert state.active.sum() == 1
    Q = model.generalized_force(q, dq, [where])
    on_object = where.velocity_at(state.point[state.active])
    power = float(np.einsum("ij,ij->", state.force, state.velocity))
    np.testing.assert_allclose(
        Q @ dq - float(np.einsum("ij,ij->", state.force[state.active], on_object)),
        power,
        rtol=1e-12,
    )
    at_rest = model.contacts(
        q, dq, [where._replace(velocity=np.zeros(3), angular_velocity=np.zeros(3))]
    )
    assert not np.allclose(at_rest.force, state.force)  # the object's motion matters
    with pytest.raises(ShapeError, match=r"placements must hold one Placement per environment"):
        model.contacts(q, dq, [])
