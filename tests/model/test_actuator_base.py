"""The actuators' shared base (softmpc.model.actuators.base.SegmentActuator): an actuator
used before it is sized for an arm says so and names for_segments, for every actuator."""

from __future__ import annotations

import re

import numpy as np
import pytest

from softmpc import PAPER_ARM, CurvatureDynamics, IdealTorque, Plant, PressureLag, ValveChamber
from softmpc.errors import InvalidParameterError
from softmpc.model.actuators.base import SIZED_METHODS, SegmentActuator

ACTUATORS = (IdealTorque(), PressureLag(), ValveChamber())
Q, DQ, Z, U = np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)
CALLS = {
    "initial_state": (),
    "state_derivative": (Q, DQ, Z, U),
    "torque": (Q, Z, U),
    "jacobians": (Q, DQ, Z, U),
    "check_command": (U,),
    "core_parameters": (),
}


@pytest.mark.parametrize("actuator", ACTUATORS, ids=lambda a: type(a).__name__)
def test_an_unsized_actuator_refuses_its_array_methods_naming_for_segments(
    actuator: SegmentActuator,
) -> None:
    assert isinstance(actuator, SegmentActuator)
    assert actuator.n == 0
    name = type(actuator).__name__
    refused = 0
    for method in SIZED_METHODS:
        if not hasattr(actuator, method):
            continue
        with pytest.raises(
            InvalidParameterError,
            match=re.escape(
                f"{name} is not sized for an arm: n must be an integer >= 1 (segments), got 0; "
                f"size it with {name}(...).for_segments(n) before calling {method}"
            ),
        ):
            getattr(actuator, method)(*CALLS[method])
        refused += 1
    assert refused >= 3
    # Sized (as Plant sizes it), the same calls work and give arrays of the arm's sizes.
    sized = Plant(CurvatureDynamics(PAPER_ARM), actuator).actuator
    assert sized.n == 2
    assert sized.initial_state().shape == (sized.n_states,)
    np.testing.assert_allclose(
        sized.torque(Q, sized.initial_state(), np.zeros(sized.n_inputs)), 0.0
    )
    # What is not an array method still works unsized (sizing itself, the sizes).
    assert actuator.for_segments(3).n == 3
    assert actuator.n_states == 0
