"""Rollout sensitivities (softmpc.sim.sensitivity) against central differences of the same
rollout, on the ideal-torque and the pressure-lag arms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.ident.replay import InputReplay
from softmpc.model.actuators import PressureLag, ValveChamber
from softmpc.model.arm import PAPER_ARM
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.sim.sensitivity import rollout_sensitivities, supports

pytest.importorskip("softmpc.model._dynamics_core")

DT = 1e-3
PERIODS = 400
REL = 1e-6
"""The agreement asked of S and the central difference, relative to the column's peak."""

LAG = PressureLag(gain=1e-6, p_min=0.0, p_max=150e3, tau_up=0.03, tau_down=0.05)


def _ideal() -> tuple[Plant, np.ndarray, np.ndarray]:
    t = DT * np.arange(PERIODS)
    u = np.column_stack((0.004 * np.sin(9.0 * t), 0.003 * np.sign(np.sin(5.0 * t + 0.3))))
    x0 = np.array([0.1, -0.2, 0.5, 0.0])
    return Plant(CurvatureDynamics(PAPER_ARM)), u, x0


def _lag() -> tuple[Plant, np.ndarray, np.ndarray]:
    arm = dataclasses.replace(PAPER_ARM, actuator=LAG)
    t = DT * np.arange(PERIODS)
    u = np.column_stack((60e3 + 50e3 * np.sin(7.0 * t), 90e3 * (t > 0.1) + 20e3))
    plant = Plant(CurvatureDynamics(arm))
    x0 = plant.initial_state(np.array([0.05, 0.1]), np.zeros(2))
    x0[4:] = (10e3, 30e3)
    return plant, u, x0


def _rebuilt(plant: Plant, arm: softmpc.SoftArm) -> Plant:
    return Plant(CurvatureDynamics(arm))


def _scaled_segment(arm: softmpc.SoftArm, name: str, i: int, factor: float) -> softmpc.SoftArm:
    segments = list(arm.segments)
    segments[i] = dataclasses.replace(segments[i], **{name: getattr(segments[i], name) * factor})
    return dataclasses.replace(arm, segments=tuple(segments))


def _assert_columns(S: np.ndarray, reference: np.ndarray) -> None:
    """Each column of S matches its reference to REL of the reference's peak."""
    for j in range(S.shape[-1]):
        peak = np.max(np.abs(reference[..., j]))
        assert peak > 0.0
        np.testing.assert_allclose(S[..., j], reference[..., j], rtol=0.0, atol=REL * peak)


@pytest.mark.parametrize("case", [_ideal, _lag], ids=["ideal_torque", "pressure_lag"])
@pytest.mark.parametrize("name", ["stiffness", "damping", "mass"])
def test_segment_parameters_match_central_differences(case, name):
    plant, u, x0 = case()
    result = rollout_sensitivities(plant, u, x0, DT, [name])
    assert result.labels == (f"{name}1", f"{name}2")
    eps = 1e-5
    reference = np.empty_like(result.S)
    for i in range(2):
        value = getattr(plant.arm.segments[i], name)
        x = [
            rollout_sensitivities(
                _rebuilt(plant, _scaled_segment(plant.arm, name, i, f)), u, x0, DT
            ).x
            for f in (1.0 + eps, 1.0 - eps)
        ]
        reference[:, :, i] = (x[0] - x[1]) / (2.0 * eps * value)
    _assert_columns(result.S, reference)


def test_gain_and_offset_of_the_pressure_lag_match_central_differences():
    plant, u, x0 = _lag()
    ones = np.zeros((u.shape[0], 2, 1))
    ones[:, 0, 0] = 1.0  # an offset of the first command [Pa]
    result = rollout_sensitivities(plant, u, x0, DT, ["gain"], du=ones)
    assert result.labels == ("gain1", "gain2", "du1")
    reference = np.empty_like(result.S)
    eps = 1e-5
    for i in range(2):
        gains = [1e-6, 1e-6]
        pair = []
        for f in (1.0 + eps, 1.0 - eps):
            trial = list(gains)
            trial[i] *= f
            arm = dataclasses.replace(
                plant.arm, actuator=dataclasses.replace(LAG, gain=tuple(trial))
            )
            pair.append(rollout_sensitivities(_rebuilt(plant, arm), u, x0, DT).x)
        reference[:, :, i] = (pair[0] - pair[1]) / (2.0 * eps * 1e-6)
    step = 10.0  # Pa
    pair = [rollout_sensitivities(plant, u + s * ones[:, :, 0], x0, DT).x for s in (step, -step)]
    reference[:, :, 2] = (pair[0] - pair[1]) / (2.0 * step)
    _assert_columns(result.S, reference)


@pytest.mark.parametrize("case", [_ideal, _lag], ids=["ideal_torque", "pressure_lag"])
def test_initial_state_columns_match_central_differences(case):
    plant, u, x0 = case()
    result = rollout_sensitivities(plant, u, x0, DT, initial_state=True)
    nx = x0.shape[0]
    assert result.S.shape == (PERIODS + 1, nx, nx)
    np.testing.assert_allclose(result.S[0], np.eye(nx), rtol=0.0, atol=0.0)
    reference = np.empty_like(result.S)
    for i in range(nx):
        step = 1e-6 * max(1.0, abs(x0[i]))
        trial = [x0.copy(), x0.copy()]
        trial[0][i] += step
        trial[1][i] -= step
        x = [rollout_sensitivities(plant, u, xt, DT).x for xt in trial]
        reference[:, :, i] = (x[0] - x[1]) / (2.0 * step)
    _assert_columns(result.S, reference)


def test_the_rollout_follows_simulate():
    """The midpoint rollout is the plant's motion: within 3e-6 rad of simulate's after the
    first samples."""
    plant, u, x0 = _ideal()
    result = rollout_sensitivities(plant, u, x0, DT)
    reference = softmpc.simulate(
        plant,
        InputReplay(u, DT),
        lambda t: np.zeros(2),
        t_final=PERIODS * DT,
        control_dt=DT,
        q0=x0[:2],
        dq0=x0[2:],
    )
    # The first samples: the stiff mode's start, which h = Δt / 2 does not resolve.
    np.testing.assert_allclose(result.q[:10], reference.q[:10], rtol=0.0, atol=1e-4)
    np.testing.assert_allclose(result.q[10:], reference.q[10:], rtol=0.0, atol=3e-6)


def test_gradient_of_a_tracking_cost_matches_its_central_difference():
    """The docs' example: dJ/dk of J = Σ |q − q_ref|² Δt through the rollout."""
    plant, u, x0 = _ideal()
    q_ref = np.full((PERIODS + 1, 2), 0.2)
    result = rollout_sensitivities(plant, u, x0, DT, ["stiffness"])
    gradient = 2.0 * DT * np.einsum("ki,kij->j", result.q - q_ref, result.dq_dp)

    def cost(arm: softmpc.SoftArm) -> float:
        q = rollout_sensitivities(_rebuilt(plant, arm), u, x0, DT).q
        return float(np.sum((q - q_ref) ** 2) * DT)

    eps = 1e-5
    reference = [
        (
            cost(_scaled_segment(plant.arm, "stiffness", i, 1 + eps))
            - cost(_scaled_segment(plant.arm, "stiffness", i, 1 - eps))
        )
        / (2 * eps * plant.arm.segments[i].stiffness)
        for i in range(2)
    ]
    np.testing.assert_allclose(gradient, reference, rtol=1e-6)


def test_bad_input_is_refused_with_its_name():
    plant, u, x0 = _ideal()
    with pytest.raises(ShapeError, match=r"u must have shape \(N >= 1, 2\)"):
        rollout_sensitivities(plant, u[:, :1], x0, DT)
    with pytest.raises(ShapeError, match=r"x0 must have shape \(4,\)"):
        rollout_sensitivities(plant, u, x0[:3], DT)
    with pytest.raises(InvalidParameterError, match="unknown parameter 'stifness'"):
        rollout_sensitivities(plant, u, x0, DT, ["stifness"])
    with pytest.raises(InvalidParameterError, match="belongs to a PressureLag"):
        rollout_sensitivities(plant, u, x0, DT, ["gain"])
    with pytest.raises(InvalidParameterError, match="segments 1-2, got 3"):
        rollout_sensitivities(plant, u, x0, DT, ["mass3"])
    with pytest.raises(InvalidParameterError, match="dt"):
        rollout_sensitivities(plant, u, x0, 0.0)


def test_unsupported_plants_say_why():
    numpy_plant = Plant(CurvatureDynamics(PAPER_ARM, backend="numpy"))
    assert "compiled core" in str(supports(numpy_plant))
    valve = Plant(CurvatureDynamics(PAPER_ARM), ValveChamber())
    with pytest.raises(SoftMPCTypeError, match="do not support the ValveChamber actuator"):
        rollout_sensitivities(valve, np.zeros((3, 2)), np.zeros(6), DT)
