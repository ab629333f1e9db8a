"""The estimators behind the seam: the EKF, the MHE, the registry, the feedback wrapper."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.estimators import (
    ESTIMATORS,
    Estimate,
    Estimator,
    ExtendedKalmanFilter,
    MovingHorizonEstimator,
)
from softmpc.estimators.feedback import EstimatedFeedback
from softmpc.model.actuators import PressureLag
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

ARM = softmpc.PAPER_ARM
STIFFER = ARM.scaled(stiffness=1.2)


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(CurvatureDynamics(ARM))


@pytest.fixture(scope="module")
def stiffer() -> CurvatureDynamics:
    return CurvatureDynamics(STIFFER)


def _closed_loop(estimator: Estimator, plant_true: object, t_final: float = 0.6):  # type: ignore[no-untyped-def]
    """The paper's MPC on the nominal arm, fed by ``estimator`` from samples with 1 mrad
    noise, on ``plant_true`` (the ramp)."""
    feedback = EstimatedFeedback(
        softmpc.AnalyticMPC(CurvatureDynamics(ARM)), estimator, noise=1e-3, seed=3
    )
    result = softmpc.simulate(plant_true, feedback, softmpc.paper_ramp, t_final=t_final)
    return result, feedback.history()


def test_the_ekf_filters_the_state(plant: Plant) -> None:
    """On the true model, the EKF's q is closer to the truth than the samples (σ = 1 mrad)
    and its q̇ is good to a few hundredths of a rad/s, less than half the real-time loop's
    linear Kalman filter's (the finite difference, fed 1 mrad noise, drives the paper's MPC
    unstable)."""
    result, history = _closed_loop(ESTIMATORS.build("ekf", plant, dt=1e-3), plant)
    q_error = np.sqrt(np.mean((history["q"] - result.q[:-1])[100:] ** 2))
    dq_error = np.sqrt(np.mean((history["dq"] - result.dq[:-1])[100:] ** 2))
    assert q_error < 0.5e-3
    assert dq_error < 0.05
    base, base_history = _closed_loop(ESTIMATORS.build("kalman", plant, dt=1e-3), plant)
    base_dq = np.sqrt(np.mean((base_history["dq"] - base.dq[:-1])[100:] ** 2))
    assert dq_error < base_dq / 2


@pytest.mark.parametrize("name", ["ekf", "mhe"])
def test_stiffness_is_adapted(plant: Plant, stiffer: CurvatureDynamics, name: str) -> None:
    """The arm is 20 % stiffer than the model: the estimate reaches 5 % of the truth within
    0.3 s and stays there, with a standard deviation that covers its error."""
    estimator = ESTIMATORS.build(name, plant, dt=1e-3, adapt="stiffness")
    assert estimator.labels == ("stiffness1", "stiffness2")
    _, history = _closed_loop(estimator, stiffer)
    truth = STIFFER.stiffness
    relative = np.abs(history["parameters"] / truth - 1.0)
    assert relative[300:].max() <= 0.05
    last = estimator.estimate
    assert isinstance(last, Estimate)
    np.testing.assert_allclose(last.parameters, truth, rtol=0.03)
    assert last.parameter("stiffness2") == last.parameters[1]
    spread = last.std
    assert spread is not None
    assert np.all(spread[-2:] > 0.0)
    assert np.all(np.abs(last.parameters - truth) <= 5 * spread[-2:] + 1e-3 * truth)
    model = estimator.model
    np.testing.assert_allclose(model.arm.stiffness, last.parameters, rtol=1e-12)


def test_a_pressure_plants_state_and_gain(rng: np.random.Generator) -> None:
    """Chambers with a lag and no pressure sensor: the EKF estimates the pressures from q
    and the commands, and adapts a chamber gain that is 25 % off."""
    lag = PressureLag(gain=1e-6, tau_up=0.03, tau_down=0.05)
    arm = dataclasses.replace(ARM, actuator=lag)
    truth = dataclasses.replace(ARM, actuator=dataclasses.replace(lag, gain=1.25e-6))
    plant_true = Plant(CurvatureDynamics(truth))
    ekf = ExtendedKalmanFilter(Plant(CurvatureDynamics(arm)), dt=1e-3, adapt="gain")
    commands = np.where(np.arange(800)[:, None] % 400 < 200, [3e4, 5e4], [6e4, 2e4])

    class Replay:
        def reset(self) -> None:
            self.k = 0

        def __call__(self, t, q, dq, reference):  # type: ignore[no-untyped-def]
            self.k += 1
            return commands[min(self.k - 1, len(commands) - 1)].astype(float)

    feedback = EstimatedFeedback(Replay(), ekf, noise=1e-3, seed=5, adapt=False)
    result = softmpc.simulate(plant_true, feedback, lambda t: np.zeros(2), t_final=0.8)
    history = feedback.history()
    assert result.z is not None
    z_error = np.abs(history["z"] - result.z[:-1])[200:]
    assert z_error.max() <= 0.01 * np.abs(result.z).max()
    np.testing.assert_allclose(history["parameters"][100:], 1.25e-6, rtol=0.03)
    assert ekf.estimate.columns()["gain1"] == history["parameters"][-1][0]


def test_measured_pressures_are_used() -> None:
    lag = PressureLag(gain=1e-6)
    plant = Plant(CurvatureDynamics(dataclasses.replace(ARM, actuator=lag)))
    ekf = ExtendedKalmanFilter(plant, dt=1e-3, pressure_noise=100.0)
    ekf.update([0.0, 0.0], z=[1e4, 2e4])
    np.testing.assert_allclose(ekf.estimate.z, [1e4, 2e4])
    with pytest.raises(InvalidParameterError, match=r"z .* must be given exactly when"):
        ekf.update([0.0, 0.0], [1e4, 2e4])
    with pytest.raises(InvalidParameterError, match="pressure_noise is for a plant whose"):
        ExtendedKalmanFilter(Plant(CurvatureDynamics(ARM)), dt=1e-3, pressure_noise=100.0)


def test_the_ekf_holds_the_commands_of_a_transport_delay() -> None:
    """A chamber whose command arrives 3 periods late: the filter's model receives each
    command 3 samples after it was given."""
    lag = PressureLag(gain=1e-6, delay=3e-3)
    plant = Plant(CurvatureDynamics(dataclasses.replace(ARM, actuator=lag)))
    ekf = ExtendedKalmanFilter(plant, dt=1e-3)
    assert ekf.delay_periods == 3
    ekf.update([0.0, 0.0])
    applied = []
    for k in range(6):
        ekf.update([0.0, 0.0], [1e4 * (k + 1), 0.0])
        applied.append(ekf.applied[0])
    np.testing.assert_allclose(applied, [0.0, 0.0, 0.0, 1e4, 2e4, 3e4])


def test_the_ekf_refuses_bad_input(plant: Plant) -> None:
    ekf = ExtendedKalmanFilter(plant, dt=1e-3)
    ekf.update([0.1, 0.1])  # the first sample needs no command
    with pytest.raises(InvalidParameterError, match="needs the command held over the period"):
        ekf.update([0.1, 0.1])
    with pytest.raises(ShapeError, match="q must have shape"):
        ekf.update([0.1, 0.1, 0.1], [0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="noise must be > 0"):
        ExtendedKalmanFilter(plant, dt=1e-3, noise=0.0)
    with pytest.raises(InvalidParameterError, match="dt must be > 0"):
        ExtendedKalmanFilter(plant, dt=-1e-3)
    with pytest.raises(SoftMPCTypeError, match="plant must be a Plant"):
        ExtendedKalmanFilter(ARM, dt=1e-3)


def test_reset_starts_afresh(plant: Plant) -> None:
    ekf = ExtendedKalmanFilter(plant, dt=1e-3, adapt="damping")
    ekf.update([0.2, 0.3])
    for _ in range(20):
        ekf.update([0.2, 0.3], [0.05, 0.05])
    ekf.reset()
    q, dq = ekf.update([0.1, -0.1])
    np.testing.assert_allclose(q, [0.1, -0.1])
    np.testing.assert_allclose(dq, [0.0, 0.0])
    np.testing.assert_allclose(ekf.estimate.parameters, ARM.damping)


def test_predict_advances_without_a_sample(plant: Plant) -> None:
    """A lost sample: the estimate moves as the plant does over the period and its
    covariance grows."""
    ekf = ExtendedKalmanFilter(plant, dt=1e-3)
    ekf.update([0.0, 0.0])
    for _ in range(50):
        ekf.update([0.0, 0.0], [0.0, 0.0])
    before = ekf.estimate
    q, dq = ekf.predict([0.05, 0.05])

    class Hold:
        def reset(self) -> None: ...

        def __call__(self, t, q, dq, reference):  # type: ignore[no-untyped-def]
            return np.array([0.05, 0.05])

    run = softmpc.simulate(
        plant, Hold(), lambda t: np.zeros(2), t_final=1e-3, q0=before.q, dq0=before.dq
    )
    np.testing.assert_allclose(q, run.q[-1], rtol=0, atol=5e-7)
    np.testing.assert_allclose(dq, run.dq[-1], rtol=0, atol=1e-3)
    assert before.std is not None
    assert ekf.estimate.std is not None
    assert np.all(ekf.estimate.std[:2] > before.std[:2])


def test_the_estimate_as_log_columns(plant: Plant) -> None:
    ekf = ExtendedKalmanFilter(plant, dt=1e-3, adapt="stiffness")
    ekf.update([0.1, 0.2])
    row = ekf.estimate.columns()
    assert list(row)[:6] == ["q_est1", "q_est2", "dq_est1", "dq_est2", "stiffness1", "stiffness2"]
    assert row["stiffness1"] == pytest.approx(0.068)
    assert row["sd_stiffness1"] == pytest.approx(0.2 * 0.068)
    assert row["sd_q_est1"] == pytest.approx(1e-3)
    covariance = ekf.estimate.covariance
    assert covariance is not None
    np.testing.assert_allclose(covariance, covariance.T)


def test_the_registry(plant: Plant) -> None:
    assert set(ESTIMATORS) >= {"ekf", "mhe", "kalman", "finite-difference"}
    for name in ESTIMATORS:
        estimator = ESTIMATORS.build(name, plant, dt=1e-3, noise=1e-3)
        assert isinstance(estimator, Estimator)
        estimator.update([0.1, 0.1], [0.0, 0.0])
        q, dq = estimator.update([0.1, 0.1], [0.0, 0.0])
        assert q.shape == dq.shape == (2,)
        assert isinstance(estimator.estimate, Estimate)
        assert set(estimator.estimate.columns()) >= {"q_est1", "dq_est2"}
    lagging = Plant(CurvatureDynamics(dataclasses.replace(ARM, actuator=PressureLag())))
    for name in ESTIMATORS:
        estimator = ESTIMATORS.build(name, lagging, dt=1e-3)
        estimator.update([0.1, 0.1], [1e4, 1e4])
        estimator.update([0.1, 0.1], [1e4, 1e4])
        assert "q_est2" in estimator.estimate.columns()
    with pytest.raises(InvalidParameterError, match="did you mean 'ekf'"):
        ESTIMATORS.build("ekff", plant, dt=1e-3)
    with pytest.raises(InvalidParameterError, match="'kalman' cannot adapt parameters"):
        ESTIMATORS.build("kalman", plant, dt=1e-3, adapt="stiffness")


def test_the_mhe_refuses_a_short_window(plant: Plant) -> None:
    with pytest.raises(InvalidParameterError, match="window must be >= 3 samples"):
        MovingHorizonEstimator(plant, dt=1e-3, window=2)
    with pytest.raises(InvalidParameterError, match="every must be"):
        MovingHorizonEstimator(plant, dt=1e-3, every=0)


def test_the_feedback_needs_an_updatable_controller(plant: Plant) -> None:
    ekf = ExtendedKalmanFilter(plant, dt=1e-3, adapt="stiffness")
    with pytest.raises(SoftMPCTypeError, match="PID has no update_model"):
        EstimatedFeedback(softmpc.PID(dt=1e-3), ekf)
    EstimatedFeedback(softmpc.PID(dt=1e-3), ekf, adapt=False)  # keeps its own gains
    with pytest.raises(SoftMPCTypeError, match="estimator must implement the Estimator"):
        EstimatedFeedback(softmpc.PID(dt=1e-3), object())  # type: ignore[arg-type]


def test_the_ekf_on_a_robot_carrying_the_arm() -> None:
    """The state filter needs only the plant's Jacobians: a double pendulum carrying the
    arm, released from a bent pose, is followed to better than the samples' noise."""
    robot = softmpc.HybridRobot("double_pendulum", "link2", ARM)
    plant = Plant(robot)
    ekf = ExtendedKalmanFilter(plant, dt=1e-3, acceleration=5.0)

    class Zero:
        def reset(self) -> None: ...

        def __call__(self, t, q, dq, reference):  # type: ignore[no-untyped-def]
            return np.zeros(plant.n_u)

    feedback = EstimatedFeedback(Zero(), ekf, noise=1e-3, seed=4, adapt=False)
    q0 = np.array([0.3, -0.2, 0.1, 0.1])
    result = softmpc.simulate(plant, feedback, lambda t: np.zeros(4), t_final=0.3, q0=q0)
    history = feedback.history()
    error = np.sqrt(np.mean((history["q"] - result.q[:-1])[50:] ** 2))
    assert error < 0.7e-3
    with pytest.raises(InvalidParameterError, match="adaptation needs an arm alone"):
        ExtendedKalmanFilter(plant, dt=1e-3, adapt="stiffness")


def test_an_input_offset_is_adapted(plant: Plant) -> None:
    """The plant receives every command plus 5 mN·m on segment 1 (a bias the controller
    does not know): the EKF adapting ``offset`` finds it within a tenth of it in 0.3 s."""
    bias = np.array([0.005, 0.0])
    ekf = ExtendedKalmanFilter(plant, dt=1e-3, adapt="offset")
    assert ekf.labels == ("offset1", "offset2")
    feedback = EstimatedFeedback(
        softmpc.AnalyticMPC(CurvatureDynamics(ARM)), ekf, noise=1e-3, seed=6, adapt=False
    )

    class Biased:
        dt = 1e-3
        uses_actuator_state = True

        def reset(self) -> None:
            feedback.reset()

        def __call__(self, t, q, dq, reference, z=None):  # type: ignore[no-untyped-def]
            return feedback(t, q, dq, reference, z=z) + bias

    softmpc.simulate(plant, Biased(), softmpc.paper_ramp, t_final=0.6)
    offsets = feedback.history()["parameters"]
    # within 0.5 mN·m (a tenth of the bias) from 0.3 s on
    np.testing.assert_allclose(offsets[300:], np.broadcast_to(bias, offsets[300:].shape), atol=5e-4)
    np.testing.assert_allclose(ekf.model.offset, ekf.estimate.parameters, rtol=1e-12)
