"""The estimators model an elastic arm: a plant with viscoelastic segments is refused by name
(its branch states are measured by no sensor), while the real-time loop's linear Kalman filter,
which models the arm linearised at rest, still runs on it."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc.errors import InvalidParameterError
from softmpc.estimators import ESTIMATORS
from softmpc.model.arm import PAPER_ARM, Segment, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant


def viscoelastic_plant() -> Plant:
    """The paper's arm with a standard linear solid per segment."""
    arm = SoftArm(
        segments=tuple(
            Segment(s.length, s.mass, s.stiffness, s.damping, viscoelastic=((0.03, 0.3),))
            for s in PAPER_ARM.segments
        )
    )
    return Plant(CurvatureDynamics(arm))


@pytest.mark.parametrize("name", ["ekf", "mhe"])
def test_the_model_based_estimators_refuse_a_viscoelastic_arm(name: str) -> None:
    with pytest.raises(InvalidParameterError, match=r"viscoelastic branches \(2 states"):
        ESTIMATORS.build(name, viscoelastic_plant(), dt=1e-3)


def test_the_linear_kalman_filter_runs_on_a_viscoelastic_arm() -> None:
    estimator = ESTIMATORS.build("kalman", viscoelastic_plant(), dt=1e-3)
    q, dq = estimator.update(np.array([0.1, -0.05]))
    assert np.all(np.isfinite(q))
    assert np.all(np.isfinite(dq))
