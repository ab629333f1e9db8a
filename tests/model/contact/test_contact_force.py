"""The contact force law (softmpc/model/contact/force.py, eqs. (C1)-(C3)): its Jacobians
against finite differences, its passivity for every state, its smoothness at first touch,
and the friction's Coulomb limit and creep."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc.model.contact.force import (
    contact_force_jacobians,
    contact_forces,
    contact_potential,
    normal_stiffness,
)
from softmpc.model.contact.shapes import (
    DEFAULT_DAMPING,
    DEFAULT_FRICTION,
    DEFAULT_SLIP_VELOCITY,
    DEFAULT_STIFFNESS,
)


def random_contacts(rng: np.random.Generator, k: int) -> tuple[np.ndarray, ...]:
    """k contacts: penetrating gaps up to 1 mm, unit normals, velocities up to 0.5 m/s
    (slips from far below to far above v_s), parameters around the defaults."""
    gap = -rng.uniform(1e-6, 1e-3, k)
    normal = rng.normal(size=(k, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    velocity = rng.normal(size=(k, 3)) * 10.0 ** rng.uniform(-5, -0.3, (k, 1))
    stiffness = DEFAULT_STIFFNESS * rng.uniform(0.5, 2.0, k)
    damping = rng.uniform(0.0, 5.0, k)
    friction = rng.uniform(0.0, 1.0, k)
    slip = rng.uniform(1e-5, 1e-3, k)
    return gap, normal, velocity, stiffness, damping, friction, slip


def _central(fun, x: np.ndarray, h: np.ndarray) -> np.ndarray:
    """∂fun/∂x per contact by central differences: fun (k, ...) -> (k, 3), x (k, d) -> (k, 3, d)."""
    columns = []
    for j in range(x.shape[1]):
        step = np.zeros_like(x)
        step[:, j] = h
        columns.append((fun(x + step) - fun(x - step)) / (2.0 * h[:, None]))
    return np.stack(columns, axis=-1)


def test_force_jacobians_match_finite_differences(rng: np.random.Generator) -> None:
    gap, normal, velocity, *law = random_contacts(rng, 200)
    # keep away from the clip of (C1), where f is not differentiable
    law[1] = np.where(1.0 + law[1] * -np.einsum("ij,ij->i", normal, velocity) < 0.05, 0.0, law[1])
    jac = contact_force_jacobians(gap, normal, velocity, *law)
    np.testing.assert_allclose(
        jac.force, contact_forces(gap, normal, velocity, *law), rtol=1e-14, atol=0.0
    )
    h_gap = 1e-4 * -gap
    d_gap = (
        contact_forces(gap + h_gap, normal, velocity, *law)
        - contact_forces(gap - h_gap, normal, velocity, *law)
    ) / (2.0 * h_gap[:, None])
    scale = np.abs(jac.d_gap).max(axis=1, keepdims=True)
    np.testing.assert_allclose(jac.d_gap / scale, d_gap / scale, atol=1e-6)
    # the slip velocity sets the scale of the friction's variation in v
    h_v = 1e-4 * np.minimum(law[3], np.linalg.norm(velocity, axis=1) + law[3])
    d_v = _central(lambda v: contact_forces(gap, normal, v, *law), velocity, h_v)
    scale = np.abs(jac.d_velocity).max(axis=(1, 2), keepdims=True)
    np.testing.assert_allclose(jac.d_velocity / scale, d_v / scale, atol=1e-6)
    h_n = np.full(gap.shape, 1e-7)
    d_n = _central(lambda n: contact_forces(gap, n, velocity, *law), normal, h_n)
    scale = np.abs(jac.d_normal).max(axis=(1, 2), keepdims=True)
    np.testing.assert_allclose(jac.d_normal / scale, d_n / scale, atol=1e-5)


def test_contact_never_adds_energy(rng: np.random.Generator) -> None:
    """d(E_bodies + U)/dt = f·v + dU/dt ≤ 0 at every state, clipped or not (docs/contact.md)."""
    gap, normal, velocity, *law = random_contacts(rng, 20000)
    velocity *= 30.0  # up to 15 m/s: reaches the clip of (C1) for every damping
    force = contact_forces(gap, normal, velocity, *law)
    depth = -gap
    rate = -np.einsum("ij,ij->i", normal, velocity)
    potential_rate = law[0] * depth**1.5 * rate  # dU/dt of eq. (C3)
    power = np.einsum("ij,ij->i", force, velocity) + potential_rate
    assert np.any(1.0 + law[1] * rate < 0.0)  # the sample holds clipped contacts
    scale = np.abs(potential_rate) + 1e-30
    assert np.max(power / scale) <= 1e-12


def test_elastic_force_is_the_gradient_of_the_potential() -> None:
    """f_n = −∂U/∂g: the undamped normal force is conservative, U of eq. (C3)."""
    gap = -np.linspace(1e-6, 1e-3, 50)
    k = np.full(50, DEFAULT_STIFFNESS)
    h = 1e-9
    dU = (contact_potential(gap + h, k) - contact_potential(gap - h, k)) / (2 * h)
    normal = np.tile([0.0, 0.0, 1.0], (50, 1))
    f = contact_forces(gap, normal, np.zeros((50, 3)), k, np.zeros(50), np.zeros(50), np.ones(50))
    np.testing.assert_allclose(f[:, 2], -dU, rtol=1e-6)


def test_first_touch_is_smooth() -> None:
    """f and ∂f/∂g vanish as g → 0⁻ and are zero for g ≥ 0 (the force law is C¹ in g)."""
    gap = np.array([-1e-12, -1e-9, 0.0, 1e-6])
    normal = np.tile([0.0, 1.0, 0.0], (4, 1))
    velocity = np.tile([0.01, -0.2, 0.0], (4, 1))
    law = [np.full(4, v) for v in (DEFAULT_STIFFNESS, DEFAULT_DAMPING, 0.5, 1e-4)]
    jac = contact_force_jacobians(gap, normal, velocity, *law)
    assert np.all(jac.force[2:] == 0.0)
    assert np.all(jac.d_gap[2:] == 0.0)
    # |∂f/∂g| = 1.5 k δ^0.5 (1 + d δ̇) |n − μ w| ≤ 1.5 k δ^0.5 (1 + d |v|) (1 + μ)
    speed = np.linalg.norm(velocity[0])
    bound = 1.5 * DEFAULT_STIFFNESS * np.abs(gap[:2]) ** 0.5 * (1 + DEFAULT_DAMPING * speed) * 1.5
    assert np.all(np.linalg.norm(jac.d_gap[:2], axis=1) <= bound)
    assert np.linalg.norm(jac.force[0]) < 1e-12


def test_friction_is_bounded_by_coulomb_and_reaches_it() -> None:
    """|f_t| ≤ μ f_n always, and |f_t| → μ f_n once the slip is many v_s."""
    slip = np.array([1e-6, 1e-4, 1e-3, 1e-2, 1.0])
    velocity = np.stack((slip, np.zeros(5), np.zeros(5)), axis=1)
    normal = np.tile([0.0, 1.0, 0.0], (5, 1))
    law = [np.full(5, v) for v in (DEFAULT_STIFFNESS, 0.0, 0.5, 1e-4)]
    f = contact_forces(np.full(5, -1e-4), normal, velocity, *law)
    f_n = DEFAULT_STIFFNESS * 1e-4**1.5
    np.testing.assert_allclose(f[:, 1], f_n, rtol=1e-14)
    ratio = -f[:, 0] / (0.5 * f_n)
    np.testing.assert_allclose(ratio, slip / np.sqrt(slip**2 + 1e-8), rtol=1e-12)
    assert ratio[-1] > 1.0 - 1e-8


def test_a_tangential_load_below_coulomb_is_held_by_a_bounded_creep() -> None:
    """Under a tangential load r μ f_n (r < 1) the slip that balances (C2) is
    v = v_s r / √(1 − r²): found here by bisection on the force law itself."""
    f_n, mu, v_s = 0.5, DEFAULT_FRICTION, DEFAULT_SLIP_VELOCITY
    depth = (f_n / DEFAULT_STIFFNESS) ** (2 / 3)
    law = [np.array([v]) for v in (DEFAULT_STIFFNESS, 0.0, mu, v_s)]
    normal = np.array([[0.0, 1.0, 0.0]])
    for r in (0.3, 0.7, 0.95):
        lo, hi = 0.0, 1.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            f_t = -contact_forces(np.array([-depth]), normal, np.array([[mid, 0, 0]]), *law)[0, 0]
            lo, hi = (mid, hi) if f_t < r * mu * f_n else (lo, mid)
        np.testing.assert_allclose(lo, v_s * r / np.sqrt(1.0 - r * r), rtol=1e-9)


@pytest.mark.parametrize("force", [0.01, 0.1, 1.0])
def test_default_stiffness_keeps_the_penetration_below_half_a_millimetre(force: float) -> None:
    depth, tangent = normal_stiffness(force, DEFAULT_STIFFNESS)
    assert depth <= 0.5e-3
    np.testing.assert_allclose(DEFAULT_STIFFNESS * depth**1.5, force, rtol=1e-12)
    np.testing.assert_allclose(tangent, 1.5 * DEFAULT_STIFFNESS * depth**0.5, rtol=1e-12)
    assert normal_stiffness(0.0, DEFAULT_STIFFNESS) == (0.0, 0.0)
