"""A spatial arm restricted to a plane is the planar model.

With by ≡ 0, ḃy ≡ 0, no elongation and gravity in the x-z plane, the spatial chain's
Y-Z-X angles are (bx/2, 0, 0) and it is the planar RPPR chain in the x-z plane: after the
frame change planar (x, y) -> spatial (x, z) (planar z -> spatial −y), M, h, q̈, the
energy, the tip and its frame must equal CurvatureDynamics' to round-off, and the
out-of-plane rows must vanish (the arm is symmetric under y -> −y).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from model_cases import random_arm
from spatial_helpers import spatial_segment

from softmpc import CurvatureDynamics, SoftArm, tip_position
from softmpc.model.kinematics import tip_orientation
from softmpc.model.spatial.kinematics import tip_position as spatial_tip
from softmpc.model.spatial.kinematics import tip_rotation

RTOL = 1e-13
"""Round-off: the two models share no code below Pinocchio, and agree to ~1e-15."""


def twin_arms(rng: np.random.Generator, n: int, inertia: bool) -> tuple[SoftArm, SoftArm]:
    """The same random arm, planar (gravity in x-y) and spatial (gravity in x-z)."""
    planar = random_arm(rng, n, inertia)
    gx, gy, _ = planar.gravity
    spatial = SoftArm(
        segments=tuple(
            spatial_segment(s.length, s.mass, s.stiffness, s.damping, inertia=s.inertia)
            for s in planar.segments
        ),
        gravity=(gx, 0.0, gy),
    )
    return planar, spatial


def in_plane(values: np.ndarray) -> np.ndarray:
    """(q_1, ..., q_n) -> (bx_1, 0, ..., bx_n, 0)."""
    out = np.zeros(2 * values.shape[0])
    out[0::2] = values
    return out


@pytest.mark.parametrize("backend", ["numpy", "auto"])
@pytest.mark.parametrize(("n", "inertia"), [(1, False), (2, True), (3, False), (4, True)])
def test_restricted_spatial_arm_is_the_planar_model(
    rng: np.random.Generator, n: int, inertia: bool, backend: str
) -> None:
    planar, spatial = twin_arms(rng, n, inertia)
    pdyn, sdyn = CurvatureDynamics(planar, backend=backend), CurvatureDynamics(spatial)
    bend = slice(0, 2 * n, 2)
    off = slice(1, 2 * n, 2)
    for q in (np.zeros(n), np.full(n, 1e-9), *rng.uniform(-2.5, 2.5, (4, n))):
        dq = rng.uniform(-3.0, 3.0, n)
        tau = rng.uniform(-0.05, 0.05, n)
        Mp, hp = pdyn.mass_matrix_and_bias(q, dq)
        Ms, hs = sdyn.mass_matrix_and_bias(in_plane(q), in_plane(dq))
        m_size, h_size = np.abs(Mp).max(), np.abs(hp).max() + 1e-3
        np.testing.assert_allclose(Ms[bend, bend], Mp, rtol=RTOL, atol=RTOL * m_size)
        np.testing.assert_allclose(Ms[bend, off], 0.0, rtol=0, atol=RTOL * m_size)
        np.testing.assert_allclose(hs[bend], hp, rtol=RTOL, atol=RTOL * h_size)
        np.testing.assert_allclose(hs[off], 0.0, rtol=0, atol=RTOL * h_size)
        ddq_s = sdyn.forward(in_plane(q), in_plane(dq), in_plane(tau))
        ddq_p = pdyn.forward(q, dq, tau)
        a_size = np.abs(ddq_p).max()
        # A solve with M amplifies round-off by up to its condition number.
        cond = np.linalg.cond(Ms)
        np.testing.assert_allclose(ddq_s[bend], ddq_p, rtol=0, atol=RTOL * cond * a_size)
        np.testing.assert_allclose(ddq_s[off], 0.0, rtol=0, atol=RTOL * cond * a_size)
        ep, es = pdyn.energy(q, dq), sdyn.energy(in_plane(q), in_plane(dq))
        for key in ("kinetic", "gravity", "elastic", "total"):
            np.testing.assert_allclose(es[key], ep[key], rtol=RTOL, atol=1e-17)
        x, y = tip_position(q, planar)
        np.testing.assert_allclose(spatial_tip(in_plane(q), spatial), [x, 0.0, y], atol=1e-16)
        # The planar frame is turned clockwise by φ: the spatial one is Ry(φ).
        phi = tip_orientation(q, planar)
        c, s = math.cos(phi), math.sin(phi)
        rotation_y = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        np.testing.assert_allclose(tip_rotation(in_plane(q), spatial), rotation_y, atol=1e-15)


def test_restricted_derivatives_are_the_planar_ones(rng: np.random.Generator) -> None:
    """The in-plane block of the spatial ∂q̈/∂q and ∂q̈/∂q̇ is the planar one."""
    planar, spatial = twin_arms(rng, 3, True)
    pdyn, sdyn = CurvatureDynamics(planar, backend="numpy"), CurvatureDynamics(spatial)
    bend = slice(0, 6, 2)
    for q in (np.zeros(3), *rng.uniform(-2.0, 2.0, (3, 3))):
        dq, tau = rng.uniform(-3.0, 3.0, 3), rng.uniform(-0.05, 0.05, 3)
        planar_terms = pdyn.forward_derivatives(q, dq, tau)
        spatial_terms = sdyn.forward_derivatives(in_plane(q), in_plane(dq), in_plane(tau))
        for p, s in zip(planar_terms, spatial_terms, strict=True):
            block = s[bend] if p.ndim == 1 else s[bend, bend]
            np.testing.assert_allclose(block, p, rtol=1e-12, atol=1e-12 * np.abs(p).max())
