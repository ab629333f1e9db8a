"""Input limits shared by the controllers (softmpc.controllers.saturation): Saturated."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.controllers import Saturated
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
