"""Input limits shared by the controllers (softmpc.controllers.saturation): Saturated and
the conditional integration of anti-windup."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.controllers import Saturated
from softmpc.controllers.saturation import integrate_within, winding
from softmpc.errors import InvalidParameterError


def test_saturated_clips_the_inner_controller(rng):
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    inner = softmpc.AnalyticMPC(dyn)
    clipped = Saturated(softmpc.AnalyticMPC(dyn), tau_min=-0.1, tau_max=0.1)
    q, dq = rng.uniform(-0.5, 0.5, 2), rng.uniform(-1.0, 1.0, 2)
    expected = np.clip(inner(0.0, q, dq, softmpc.paper_ramp), -0.1, 0.1)
    np.testing.assert_array_equal(clipped(0.0, q, dq, softmpc.paper_ramp), expected)
    assert clipped.last_objective == pytest.approx(inner.last_objective, rel=1e-12)
    assert clipped.dt == inner.dt
    assert clipped.n == 2


def test_saturated_checks_its_limits():
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    with pytest.raises(InvalidParameterError, match=r"tau_min must be < tau_max for every"):
        Saturated(softmpc.AnalyticMPC(dyn), tau_min=0.1, tau_max=-0.1)
    with pytest.raises(TypeError, match=r"positional"):
        Saturated(softmpc.AnalyticMPC(dyn), -0.1, 0.1)  # type: ignore[misc]


def test_integrate_within_holds_the_integral_only_where_the_law_winds_up():
    """Segment 0 is beyond the upper limit with e > 0 (holds), segment 1 beyond it with
    e < 0 (integrates: the error pulls it back), segment 2 inside the box (integrates),
    segment 3 exactly at the lower limit with e < 0 (holds: at or beyond)."""
    before = np.array([1.0, 1.0, 0.0, -1.0])
    error = np.array([0.5, -0.5, 0.1, -0.5])
    after = before + error * 0.1
    gain = np.array([1.0, 1.0, 1.0, 1.0])
    low, high = np.array([-1.0, -1.0, -1.0, -1.05]), np.array([0.5, 0.5, 0.5, 0.5])

    def law(integral: np.ndarray) -> np.ndarray:
        return gain * integral

    tau, kept = integrate_within(law, before, after, error, low, high)
    np.testing.assert_array_equal(kept, [before[0], after[1], after[2], before[3]])
    np.testing.assert_allclose(kept, [1.0, 0.95, 0.01, -1.0], rtol=1e-15)
    np.testing.assert_array_equal(tau, [0.5, 0.5, after[2], -1.0])
    np.testing.assert_array_equal(winding(law(after), error, low, high), [True, False, False, True])


def test_integrate_within_takes_one_sided_limits():
    tau, kept = integrate_within(
        lambda i: 10.0 * i, np.array([1.0]), np.array([2.0]), np.array([1.0]), -np.inf, 5.0
    )
    np.testing.assert_array_equal(kept, [1.0])
    np.testing.assert_array_equal(tau, [5.0])
