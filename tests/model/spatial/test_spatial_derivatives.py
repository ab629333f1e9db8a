"""The spatial prototype's analytical derivatives of q̈ against central differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from spatial_helpers import ELONGATION, bending, jacobian_by_differences, random_arm, random_state

from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.spatial.half_angle import SQUARE_SERIES_THRESHOLD


@pytest.mark.parametrize("elongation", ELONGATION)
@pytest.mark.parametrize("n", [1, 2, 3])
def test_forward_derivatives_match_central_differences(
    rng: np.random.Generator, n: int, elongation: str
) -> None:
    arm = random_arm(rng, n, elongation)
    dyn = CurvatureDynamics(arm)
    for theta in (0.0, 1e-9, SQUARE_SERIES_THRESHOLD, 2.5):
        q, dq = random_state(rng, arm)
        q[0:2] = bending(theta, rng.uniform(-math.pi, math.pi))
        tau = rng.uniform(-0.02, 0.02, dyn.n)
        ddq, by_q, by_dq, by_tau = dyn.forward_derivatives(q, dq, tau)
        size = np.abs(ddq).max() + 1.0
        np.testing.assert_allclose(ddq, dyn.forward(q, dq, tau), rtol=1e-10, atol=1e-12 * size)
        np.testing.assert_allclose(by_tau, np.linalg.inv(dyn.mass_matrix(q)), rtol=1e-9)
        # Steps of 1e-5 balance truncation and round-off (M's condition number, up to
        # ~1e4 here, amplifies it): the differences are good to ~3e-9 of the size.
        fd_q = jacobian_by_differences(lambda x, dq=dq, tau=tau: dyn.forward(x, dq, tau), q, 1e-5)
        fd_dq = jacobian_by_differences(lambda v, q=q, tau=tau: dyn.forward(q, v, tau), dq, 1e-5)
        np.testing.assert_allclose(by_q, fd_q, rtol=0, atol=1e-7 * np.abs(fd_q).max())
        np.testing.assert_allclose(by_dq, fd_dq, rtol=0, atol=1e-7 * np.abs(fd_dq).max())
