"""Energy of the spatial prototype along free motion: conserved without damping, never
rising with it, and the drop equal to the dissipated work (scipy's DOP853, tight tolerance).

The arm: two segments, the second elongating and anisotropic, both with rotational
inertias, under gravity along −z, released bent out of plane in different directions
(twisted) and moving.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from spatial_helpers import spatial_segment

from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.spatial.kinematics import tip_position

T_FINAL = 0.5  # [s]
SAMPLES = np.linspace(0.0, T_FINAL, 201)
RTOL, ATOL = 1e-9, 1e-12  # DOP853's tolerances (relative; absolute on rad, -, rad/s)


def arm(damped: bool) -> SoftArm:
    d = 1.0 if damped else 0.0
    return SoftArm(
        segments=(
            spatial_segment(0.1, 0.05, 0.02, 2e-4 * d, inertia=2e-6, axial_inertia=5e-7),
            spatial_segment(
                0.08,
                0.04,
                0.015,
                1.5e-4 * d,
                stiffness_y=0.025,
                elongation=True,
                axial_stiffness=0.5,
                axial_damping=2e-3 * d,
                inertia=1e-6,
            ),
        ),
        gravity=(0.0, 0.0, -9.81),
    )


# Segment 1 bent 0.63 rad towards φ = 0.32, segment 2 0.80 rad towards φ = 2.3 (out of
# segment 1's bending plane), stretched 10 %; both swinging.
Q0 = np.array([0.6, 0.2, 0.8 * math.cos(2.3), 0.8 * math.sin(2.3), 0.1])
DQ0 = np.array([0.0, 2.0, -1.5, 0.5, 0.3])


def run(dyn: CurvatureDynamics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States at SAMPLES, the energy there [J], and the work done by damping [J]."""
    n, D = dyn.n, dyn.arm.damping

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        q, dq = x[:n], x[n : 2 * n]
        return np.concatenate((dq, dyn.forward(q, dq, np.zeros(n)), [dq @ (D * dq)]))

    sol = solve_ivp(
        rhs,
        (0.0, T_FINAL),
        np.concatenate((Q0, DQ0, [0.0])),
        method="DOP853",
        rtol=RTOL,
        atol=ATOL,
        t_eval=SAMPLES,
    )
    assert sol.status == 0, sol.message
    states = sol.y[: 2 * n].T
    energy = np.array([dyn.energy(x[:n], x[n:])["total"] for x in states])
    return states, energy, sol.y[2 * n]


@pytest.mark.timeout(300)
def test_energy_is_conserved_without_damping() -> None:
    dyn = CurvatureDynamics(arm(damped=False))
    states, energy, work = run(dyn)
    np.testing.assert_allclose(work, 0.0, atol=0.0)
    # DOP853 keeps E (0.087 J) to ~RTOL of it: 3e-11 J measured.
    np.testing.assert_allclose(energy, energy[0], rtol=0, atol=1e-9)  # [J]
    # The motion is large and spatial: the tip travels centimetres, both bending
    # directions and the elongation change.
    tips = np.array([tip_position(x[: dyn.n], dyn.arm) for x in states])
    assert np.ptp(tips, axis=0).min() > 0.01  # [m] along each of x, y, z
    assert np.ptp(states[:, :5], axis=0).min() > 0.05  # bx1, by1, bx2, by2 [rad], e2 [-]


@pytest.mark.timeout(300)
def test_damped_energy_never_rises_and_its_drop_is_the_dissipated_work() -> None:
    dyn = CurvatureDynamics(arm(damped=True))
    _, energy, work = run(dyn)
    assert energy[-1] < energy[0] - 1e-3  # [J]: the damping is felt
    assert np.diff(energy).max() <= 1e-12  # [J]: never rising (integration error aside)
    np.testing.assert_allclose(energy + work, energy[0], rtol=0, atol=1e-8)  # [J]
