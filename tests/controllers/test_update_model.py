"""Model-holding controllers updated through one method, update_model: the updated
controller is the controller rebuilt on the new arm, to round-off."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.errors import ShapeError, SoftMPCTypeError
from softmpc.estimators import AdaptedModel, adaptation
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

ARM = softmpc.PAPER_ARM
NEW_ARM = ARM.scaled(stiffness=1.2, damping=0.7)

BUILDERS = {
    "mpc": lambda model: softmpc.AnalyticMPC(model, dt=1e-3),
    "constrained-mpc": lambda model: softmpc.ConstrainedMPC(
        model, dt=1e-3, tau_min=-0.05, tau_max=0.05
    ),
    "integral-mpc": lambda model: softmpc.IntegralMPC(model, dt=1e-3),
    "computed-torque": lambda model: softmpc.ComputedTorque(model, dt=1e-3, ki=50.0),
    "saturated-mpc": lambda model: softmpc.controllers.Saturated(
        softmpc.AnalyticMPC(model, dt=1e-3), tau_min=-0.05, tau_max=0.05
    ),
}


def _adapted() -> AdaptedModel:
    plant = Plant(CurvatureDynamics(ARM))
    a = adaptation(plant, "stiffness,damping")
    values = np.concatenate((NEW_ARM.stiffness, NEW_ARM.damping))
    return AdaptedModel(plant, a, values)


@pytest.mark.parametrize("name", list(BUILDERS))
@pytest.mark.parametrize("new_model", ["rebuilt dynamics", "adapted model"])
def test_the_updated_controller_is_the_rebuilt_one(name: str, new_model: str) -> None:
    """Ten periods on a trajectory after update_model give the commands of a controller
    built on the new arm (the error integrals of both run on from the same start)."""
    build = BUILDERS[name]
    updated = build(CurvatureDynamics(ARM))
    reference = build(CurvatureDynamics(NEW_ARM))
    model = CurvatureDynamics(NEW_ARM) if new_model == "rebuilt dynamics" else _adapted()
    updated.update_model(model)
    for k in range(10):
        t = k * 1e-3
        q = np.array([0.1 + 0.01 * k, 0.2 - 0.005 * k])
        dq = np.array([0.3, -0.2 + 0.05 * k])
        expected = reference(t, q, dq, softmpc.paper_ramp)
        np.testing.assert_allclose(
            updated(t, q, dq, softmpc.paper_ramp), expected, rtol=1e-10, atol=1e-14
        )


def test_update_model_changes_the_command() -> None:
    """The model matters: the same state gives another command after the update."""
    mpc = softmpc.AnalyticMPC(CurvatureDynamics(ARM))
    q, dq = np.array([0.3, 0.4]), np.zeros(2)
    before = mpc(0.0, q, dq, softmpc.paper_ramp)
    mpc.update_model(_adapted())
    after = mpc(0.0, q, dq, softmpc.paper_ramp)
    assert np.abs(after - before).max() > 1e-3


@pytest.mark.parametrize("name", list(BUILDERS))
def test_update_model_refuses_another_model(name: str) -> None:
    controller = BUILDERS[name](CurvatureDynamics(ARM))
    three = softmpc.SoftArm(segments=ARM.segments + ARM.segments[:1])
    with pytest.raises(ShapeError, match="model must have the controller's 2 coordinates"):
        controller.update_model(CurvatureDynamics(three))
    with pytest.raises(SoftMPCTypeError, match="model must be a CurvatureDynamics"):
        controller.update_model(ARM)


def test_a_saturated_controller_without_a_model() -> None:
    saturated = softmpc.controllers.Saturated(softmpc.PID(dt=1e-3), tau_min=-1.0, tau_max=1.0)
    with pytest.raises(SoftMPCTypeError, match="PID has no update_model: it holds no model"):
        saturated.update_model(CurvatureDynamics(ARM))


def test_the_inverse_actuator_takes_the_adapted_chambers() -> None:
    """InverseActuator forwards the model to its torque controller and inverts the adapted
    arm's chambers from then on: its commands are those of one built on the new arm."""
    import dataclasses

    from softmpc.controllers import InverseActuator
    from softmpc.model.actuators import PressureLag

    arm = dataclasses.replace(ARM, actuator=PressureLag(gain=1e-6))
    plant = Plant(CurvatureDynamics(arm))
    values = np.array([0.8e-6, 0.8e-6])  # each chamber's gain, 0.8 of the model's
    model = AdaptedModel(plant, adaptation(plant, "gain"), values)
    new_arm = dataclasses.replace(arm, actuator=PressureLag(gain=(0.8e-6, 0.8e-6)))
    updated = InverseActuator(softmpc.AnalyticMPC(CurvatureDynamics(arm), dt=1e-3), plant)
    updated.update_model(model)
    rebuilt = InverseActuator(
        softmpc.AnalyticMPC(CurvatureDynamics(new_arm), dt=1e-3), Plant(CurvatureDynamics(new_arm))
    )
    q, dq = np.array([0.05, 0.02]), np.array([0.1, -0.1])
    np.testing.assert_allclose(
        updated(0.0, q, dq, softmpc.paper_ramp),
        rebuilt(0.0, q, dq, softmpc.paper_ramp),
        rtol=1e-10,
    )
    assert updated.controller.model is model
    with pytest.raises(SoftMPCTypeError, match="PID has no update_model: it holds no model"):
        InverseActuator(softmpc.PID(dt=1e-3), plant).update_model(model)
