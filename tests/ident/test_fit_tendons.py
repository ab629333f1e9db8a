"""softmpc.fit on an arm with tendons: the tendons' gains and their capstan friction."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.controllers import plant_controller
from softmpc.errors import InvalidParameterError
from softmpc.io.arm_file import load_arm
from softmpc.model.actuators.tendons import Tendons
from softmpc.references import paper_sine

FINGER = load_arm(Path(__file__).parents[2] / "models" / "tendon_finger.toml")


def _with(tendons: Tendons) -> softmpc.SoftArm:
    return softmpc.SoftArm(FINGER.segments, gravity=FINGER.gravity, actuator=tendons)


@pytest.mark.timeout(300)
def test_the_gains_and_the_friction_are_recovered_from_a_record() -> None:
    """A 2 s record of the finger under the PID (the paper's sine) through tendons whose
    offsets are 1.1 × the file's and μ = 0.2; fitted from the file's (gains 1, μ = 0.1):
    both to 1e-5 (measured 8e-8 and 2e-7), the held-out stretch to 1e-5 NRMSE."""
    offsets = np.asarray(FINGER.actuator.offsets)
    truth = _with(Tendons(offsets * 1.1, friction=0.2, tension_max=20.0))
    plant = softmpc.Plant(softmpc.CurvatureDynamics(truth))
    record = softmpc.simulate(plant, plant_controller("pid", plant, dt=1e-3), paper_sine, 2.0)
    with pytest.warns(softmpc.errors.ConsistencyWarning):  # the sine's start in the residual
        result = softmpc.fit(record, FINGER, ["tendon_gain:shared", "friction:shared"])
    assert result.values["tendon_gain:shared"] == pytest.approx(1.1, abs=1e-5)
    assert result.values["friction:shared"] == pytest.approx(0.2, abs=1e-5)
    assert max(result.nrmse["validation"]) < 1e-5
    fitted = result.arm.actuator
    assert isinstance(fitted, Tendons)
    np.testing.assert_allclose(np.asarray(fitted.offsets), offsets * 1.1, rtol=1e-5)


def test_tendon_parameters_are_refused_where_they_cannot_be_fitted() -> None:
    with pytest.raises(InvalidParameterError, match="belongs to Tendons, but the arm has"):
        softmpc.fit(np.zeros(1), softmpc.PAPER_ARM, ["friction"])
    frictionless = _with(Tendons(FINGER.actuator.offsets, friction=0.0, tension_max=20.0))
    with pytest.raises(InvalidParameterError, match="a tendon with μ = 0 has no friction state"):
        softmpc.fit(np.zeros(1), frictionless, ["friction:shared"])
    with pytest.raises(InvalidParameterError, match="bounds of friction must keep μ >= 0"):
        softmpc.fit(np.zeros(1), FINGER, ["friction"], bounds={"friction": (-1.0, 0.5)})
