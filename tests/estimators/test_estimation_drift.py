"""Drifting plants, and the closed-loop demonstration of issue 30's targets: stiffness
drifting ×1.2 over 1 s during the paper's ramp (docs/estimation.md)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError
from softmpc.estimators import ExtendedKalmanFilter
from softmpc.estimators.drift import Drift, drifted_arm, run_drifting
from softmpc.estimators.feedback import EstimatedFeedback
from softmpc.model.actuators import PressureLag
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.sim.result import SimulationResult

ARM = softmpc.PAPER_ARM


def test_a_drift_parses_and_moves_linearly() -> None:
    drift = Drift.parse("stiffness=1.2@1.0:2.0")
    assert drift == Drift("stiffness", 1.2, 1.0, 2.0)
    assert drift.factor_at(0.5) == 1.0
    assert drift.factor_at(1.5) == pytest.approx(1.1)
    assert drift.factor_at(3.0) == pytest.approx(1.2)
    step = Drift.parse(" damping = 0.5 @ 1 : 1 ")
    assert (step.factor_at(0.999), step.factor_at(1.0), step.factor_at(1.001)) == (1.0, 1.0, 0.5)
    np.testing.assert_allclose(drifted_arm(ARM, [drift], 1.5).stiffness, ARM.stiffness * 1.1)
    lag = PressureLag(gain=(1e-6, 2e-6))
    arm = dataclasses.replace(ARM, actuator=lag)
    gained = drifted_arm(arm, [Drift.parse("gain=0.8@0:1")], 2.0)
    assert isinstance(gained.actuator, PressureLag)
    np.testing.assert_allclose(gained.actuator.gain, (0.8e-6, 1.6e-6))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("stiffness=1.2", r"drift must read NAME=FACTOR@T0:T1 .*got 'stiffness=1.2'"),
        ("stiffness=x@1:2", r"FACTOR, T0 and T1 must be numbers, got 'x'"),
        ("length=1.2@1:2", r"'length' cannot drift \(one of stiffness, damping, mass, gain\)"),
        ("stiffness=-1@1:2", r"drift factor must be > 0"),
        ("stiffness=1.2@2:1", r"drift times must satisfy 0 <= T0 <= T1 \[s\], got T0 = 2.0"),
    ],
)
def test_a_bad_drift_is_refused(text: str, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        Drift.parse(text)


def test_a_gain_drift_needs_chambers() -> None:
    with pytest.raises(InvalidParameterError, match="gain drift needs an arm whose actuator"):
        drifted_arm(ARM, [Drift.parse("gain=1.1@0:1")], 0.5)


def test_without_drift_the_loop_is_simulate() -> None:
    mpc = softmpc.AnalyticMPC(CurvatureDynamics(ARM))
    run = run_drifting(ARM, mpc, softmpc.paper_ramp, [], t_final=0.3)
    result = softmpc.simulate(CurvatureDynamics(ARM), mpc, softmpc.paper_ramp, t_final=0.3)
    np.testing.assert_allclose(run.q, result.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.u[:-1], result.tau[:-1], rtol=0, atol=1e-12)
    assert len(run.arms) == 1


@pytest.mark.timeout(600)
def test_the_ekf_follows_a_drifting_stiffness_and_the_adapted_mpc_tracks_better() -> None:
    """Stiffness ×1.2 over [0.5, 1.5] s, the paper's ramp, samples with 1 mrad noise.

    Targets (issue 30): the EKF's estimate within 5 % of the truth within 2 s of the
    drift's start (from 2.5 s on); the paper's MPC with adaptation has at most half the RMS
    curvature error over [0.5, 3] s of the same MPC without it, here even given the exact
    state (no estimator, no noise: the best the unadapted MPC can do)."""
    drift = [Drift.parse("stiffness=1.2@0.5:1.5")]
    nominal = Plant(CurvatureDynamics(ARM))
    ekf = ExtendedKalmanFilter(nominal, dt=1e-3, noise=1e-3, adapt="stiffness")
    adapted = EstimatedFeedback(softmpc.AnalyticMPC(CurvatureDynamics(ARM)), ekf, noise=1e-3)
    run = run_drifting(ARM, adapted, softmpc.paper_ramp, drift, t_final=3.0)
    history = adapted.history()
    truth = np.array([ARM.stiffness * drift[0].factor_at(t) for t in run.t[:-1]])
    relative = np.abs(history["parameters"] / truth - 1.0).max(axis=1)
    assert relative[run.t[:-1] >= 2.5].max() <= 0.05
    unadapted = run_drifting(
        ARM, softmpc.AnalyticMPC(CurvatureDynamics(ARM)), softmpc.paper_ramp, drift, t_final=3.0
    )

    def rms(q: np.ndarray, q_ref: np.ndarray) -> float:
        window = run.t >= 0.5
        return float(np.sqrt(np.mean((q - q_ref)[window] ** 2)))

    ratio = rms(run.q, run.q_ref) / rms(unadapted.q, unadapted.q_ref)
    assert ratio <= 0.5


def test_simulate_with_an_estimator_gives_the_estimates_of_the_feedback_loop(
    tmp_path: Path,
) -> None:
    """``simulate(..., estimator=...)`` against the other loop (run_drifting) fed by an
    EstimatedFeedback: the plant stiffer by 1.2 than the EKF's and the MPC's model (the
    drift study's end state), 1 mrad noise; the same estimates and the same trajectory."""
    truth = ARM.scaled(stiffness=1.2)

    def ekf() -> ExtendedKalmanFilter:
        return ExtendedKalmanFilter(Plant(CurvatureDynamics(ARM)), dt=1e-3, adapt="stiffness")

    feedback = EstimatedFeedback(softmpc.AnalyticMPC(CurvatureDynamics(ARM)), ekf(), noise=1e-3)
    run = run_drifting(truth, feedback, softmpc.paper_ramp, [], t_final=0.4)
    result = softmpc.simulate(
        CurvatureDynamics(truth),
        softmpc.AnalyticMPC(CurvatureDynamics(ARM)),
        softmpc.paper_ramp,
        t_final=0.4,
        estimator=ekf(),
        sensor_noise=1e-3,
    )
    assert result.estimates is not None
    history = feedback.history()
    np.testing.assert_allclose(result.q, run.q, rtol=0, atol=1e-10)
    for i, column in enumerate(("stiffness1", "stiffness2")):
        np.testing.assert_allclose(
            result.estimates[column][:-1], history["parameters"][:, i], rtol=1e-9
        )
    np.testing.assert_allclose(result.estimates["q_est1"][:-1], history["q"][:, 0], atol=1e-12)
    # the estimate moved from the nominal stiffness towards the truth
    assert result.estimates["stiffness1"][-1] > 1.05 * ARM.stiffness[0]
    assert "sd_stiffness1" in result.to_dataframe().columns
    loaded = SimulationResult.load_npz(result.save_npz(tmp_path / "run.npz"))
    assert loaded.estimates is not None
    assert list(loaded.estimates) == list(result.estimates)
    np.testing.assert_array_equal(loaded.estimates["stiffness2"], result.estimates["stiffness2"])


def test_simulate_refuses_an_estimator_at_another_period() -> None:
    ekf = ExtendedKalmanFilter(Plant(CurvatureDynamics(ARM)), dt=2e-3)
    mpc = softmpc.AnalyticMPC(CurvatureDynamics(ARM))
    with pytest.raises(InvalidParameterError, match=r"estimator.dt must equal control_dt"):
        softmpc.simulate(ARM, mpc, softmpc.paper_ramp, t_final=0.01, estimator=ekf)
