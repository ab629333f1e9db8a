"""The paper's arm pushed by constant torques against a frictionless plane: softmpc's
contact geometry, force law and generalized force at rest (eq. (S1),
softmpc/model/contact/statics.py) against the independent oracles of
tests/support/contact_statics.py: the rigid constrained equilibrium (SLSQP, the force from its
multiplier) and the same energy with the compliant plane's potential."""

from __future__ import annotations

import numpy as np
import pytest
from contact_statics import ArmData, compliant_equilibrium, constrained_equilibrium

import softmpc
from softmpc.errors import NonFiniteError, ShapeError
from softmpc.model.contact import Plane
from softmpc.model.contact.body import ArmContactModel
from softmpc.model.contact.shapes import DEFAULT_STIFFNESS
from softmpc.model.contact.statics import pressed_eigenvalues, pressed_equilibrium

ARM = softmpc.PAPER_ARM
DATA = ArmData(ARM.lengths, ARM.masses, ARM.stiffness, ARM.segments[0].radius, 9.81)

CASES = {
    # name: (a point of the plane, its normal towards the arm, the held torques [N·m])
    "wall": ((0.07, 0.0), (-1.0, 0.0), (0.06, 0.04)),
    "slanted wall": ((0.09, 0.0), (-1.0, -0.4), (0.07, 0.05)),
    "tip under a ceiling": ((0.0, 0.14), (-0.3, -1.0), (0.04, 0.03)),
}


@pytest.fixture(scope="module")
def dyn() -> softmpc.CurvatureDynamics:
    return softmpc.CurvatureDynamics(ARM)


def pressed(dyn, name: str, **law: float):
    point, normal, tau = (np.array(v, dtype=float) for v in CASES[name])
    normal /= np.linalg.norm(normal)
    plane = Plane((*point, 0.0), (*normal, 0.0), friction=0.0, **law)
    q, state = pressed_equilibrium(dyn, ArmContactModel(ARM, [plane]), tau)
    return q, float(np.linalg.norm(state.force.sum(axis=0))), (point, normal, tau)


@pytest.mark.parametrize("name", ["wall", "slanted wall"])
def test_the_settled_arm_is_the_constrained_equilibrium(dyn, name: str) -> None:
    """With the default stiffness (0.46 mm at 1 N) q is within 1 % and the force within 2 %
    of the rigid plane's."""
    q, force, (point, normal, tau) = pressed(dyn, name)
    oracle = constrained_equilibrium(tau, DATA, point, normal, np.zeros(2))
    assert np.linalg.norm(q - oracle.q) < 0.01 * np.linalg.norm(oracle.q)
    np.testing.assert_allclose(force, oracle.normal_force, rtol=0.02)
    assert 0.3 < force < 1.0  # the finger's typical force


@pytest.mark.parametrize("name", CASES)
def test_a_stiffer_plane_converges_to_the_constrained_equilibrium(dyn, name: str) -> None:
    """k × 100 (the penetration / 21.5): every case within 0.3 % in q and 0.5 % in force."""
    q, force, (point, normal, tau) = pressed(dyn, name, stiffness=100 * DEFAULT_STIFFNESS)
    oracle = constrained_equilibrium(tau, DATA, point, normal, np.zeros(2))
    assert np.linalg.norm(q - oracle.q) < 0.003 * np.linalg.norm(oracle.q)
    np.testing.assert_allclose(force, oracle.normal_force, rtol=0.005)


@pytest.mark.parametrize("name", CASES)
def test_the_settled_arm_minimises_the_energy_with_the_compliant_plane(dyn, name: str) -> None:
    """The least V − τᵀq + Σ U(δ_i) over 4000 points per segment (an independent geometry)
    is softmpc's rest, and k δ^{3/2} there its force (to the samples' resolution)."""
    q, force, (point, normal, tau) = pressed(dyn, name)
    start = constrained_equilibrium(tau, DATA, point, normal, np.zeros(2)).q
    oracle = compliant_equilibrium(tau, DATA, point, normal, DEFAULT_STIFFNESS, start)
    np.testing.assert_allclose(q, oracle.q, rtol=0, atol=1e-5 * np.linalg.norm(q))
    np.testing.assert_allclose(force, oracle.normal_force, rtol=1e-5)


def test_the_pressed_plant_keeps_the_arm_time_scales_without_friction(dyn) -> None:
    """Frictionless, the contact adds a spring mode (~400 rad/s) and leaves the fast mode
    within 5 % of the free arm's; friction (μ = 0.5, v_s = 1e-4 m/s) makes it ~200 times
    faster, the friction's own time constant m v_s/(μ f_n) (docs/contact.md)."""
    _, _, (point, normal, tau) = pressed(dyn, "wall")
    rates = {}
    for friction in (0.0, 0.5):
        plane = Plane((*point, 0.0), (*normal, 0.0), friction=friction)
        model = ArmContactModel(ARM, [plane])
        q, _ = pressed_equilibrium(dyn, model, tau)
        rates[friction] = pressed_eigenvalues(dyn, model, tau, q)
    free = pressed_eigenvalues(dyn, ArmContactModel(ARM, []), tau, q)
    assert np.all(rates[0.0].real < 0.0)
    assert np.all(rates[0.5].real < 0.0)
    np.testing.assert_allclose(abs(rates[0.0][0]), abs(free[0]), rtol=0.05)
    spring = rates[0.0][1]
    assert 200.0 < abs(spring.imag) < 800.0
    assert abs(rates[0.5][0]) > 100.0 * abs(free[0])


def test_the_torques_and_start_are_checked(dyn) -> None:
    model = ArmContactModel(ARM, [Plane((0.07, 0.0, 0.0), (-1.0, 0.0, 0.0))])
    with pytest.raises(ShapeError, match=r"tau must have shape \(2,\), got \(3,\)"):
        pressed_equilibrium(dyn, model, np.ones(3))
    with pytest.raises(NonFiniteError, match=r"q0 must be finite, got \[nan, 0.0\]"):
        pressed_equilibrium(dyn, model, np.ones(2), q0=[np.nan, 0.0])
