"""The EKF's compiled update (softmpc/model/_core/ekf.hpp) against its NumPy steps: the same
filter on the estimation study's 3000 samples, for every subset of the adaptations it takes,
and the same errors."""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError, NonFiniteError, ShapeError, SolverError
from softmpc.estimators import ExtendedKalmanFilter
from softmpc.model.actuators import PressureLag
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

pytest.importorskip("softmpc.model._dynamics_core")

ARM = softmpc.PAPER_ARM
NOISE = 1e-3
ADAPTATIONS = ("stiffness", "damping", "offset")
SUBSETS = [
    ",".join(c) for r in range(len(ADAPTATIONS) + 1) for c in itertools.combinations(ADAPTATIONS, r)
]


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(CurvatureDynamics(ARM, backend="compiled"))


@pytest.fixture(scope="module")
def ramp() -> tuple[np.ndarray, np.ndarray]:
    """The study's samples: the paper's MPC on the ramp, the arm 1.2 × stiffer than the model,
    3 s at 1 kHz, q sampled with σ = 1 mrad noise; (samples (3000, n), commands (3000, n))."""
    run = softmpc.simulate(
        CurvatureDynamics(ARM.scaled(stiffness=1.2)),
        softmpc.AnalyticMPC(CurvatureDynamics(ARM), dt=1e-3),
        softmpc.paper_ramp,
        t_final=3.0,
        control_dt=1e-3,
    )
    rng = np.random.default_rng(1)
    samples = run.q[:-1] + rng.normal(0.0, NOISE, run.q[:-1].shape)
    return samples, run.tau


def _replay(ekf: ExtendedKalmanFilter, samples: np.ndarray, tau: np.ndarray) -> dict[str, Any]:
    q, dq, values = [], [], []
    ekf.update(samples[0])
    for k in range(1, samples.shape[0]):
        qk, dqk = ekf.update(samples[k], tau[k - 1])
        q.append(qk)
        dq.append(dqk)
        values.append(ekf.estimate.parameters)
    return {
        "q": np.array(q),
        "dq": np.array(dq),
        "values": np.array(values),
        "covariance": ekf.estimate.covariance,
    }


def _assert_same(fast: dict[str, Any], reference: dict[str, Any]) -> None:
    """Every estimate equal to 1e-10 of its quantity's size over the run."""
    for name, expected in reference.items():
        assert fast[name].shape == expected.shape, name
        if expected.size == 0:
            continue
        size = max(float(np.max(np.abs(expected))), 1e-300)
        np.testing.assert_allclose(
            fast[name], expected, rtol=1e-10, atol=1e-10 * size, err_msg=name
        )


@pytest.mark.parametrize("adapt", SUBSETS)
def test_the_compiled_update_is_the_numpy_filter(
    plant: Plant, ramp: tuple[np.ndarray, np.ndarray], adapt: str
) -> None:
    """Over the 3000 samples, q̂, q̇̂, the adapted values and the final covariance of the
    compiled update equal the NumPy steps' to 1e-10, adapting any subset of the stiffness,
    damping and offset, or nothing."""
    samples, tau = ramp
    fast = ExtendedKalmanFilter(plant, dt=1e-3, noise=NOISE, adapt=adapt)
    reference = ExtendedKalmanFilter(plant, dt=1e-3, noise=NOISE, adapt=adapt, compiled=False)
    assert fast.fast_path
    assert not reference.fast_path
    result = _replay(fast, samples, tau)
    _assert_same(result, _replay(reference, samples, tau))
    if adapt:  # the model handed to a controller holds the values the update reached
        np.testing.assert_allclose(
            fast.model.values, reference.model.values, rtol=1e-10, atol=1e-10
        )
        assert np.ptp(result["values"], axis=0).max() > 0  # the values did move


def test_shared_stiffness_and_the_prior_keep_the_same_filter(
    plant: Plant, ramp: tuple[np.ndarray, np.ndarray]
) -> None:
    """A shared factor takes the fast path too; a filter that keeps its prior (the MHE's)
    takes the NumPy steps sample by sample, switching between them keeps one filter, and
    a reset starts it over."""
    samples, tau = ramp[0][:600], ramp[1][:600]
    adapt = "stiffness:shared,offset"
    reference = _replay(
        ExtendedKalmanFilter(plant, dt=1e-3, adapt=adapt, compiled=False), samples, tau
    )
    fast = ExtendedKalmanFilter(plant, dt=1e-3, adapt=adapt)
    _assert_same(_replay(fast, samples, tau), reference)
    fast.reset()
    fast.update(samples[0])
    for k in range(1, 600):
        fast.keep_prior = k % 3 == 0  # every third sample by the NumPy steps
        fast.update(samples[k], tau[k - 1])
    _assert_same({"values": fast.estimate.parameters}, {"values": reference["values"][-1]})


def test_where_the_fast_path_applies(plant: Plant) -> None:
    """The fast path is the compiled core's, for the ideal torque without pressures or gain."""
    numpy_plant = Plant(CurvatureDynamics(ARM, backend="numpy"))
    assert not ExtendedKalmanFilter(numpy_plant, dt=1e-3).fast_path
    assert ExtendedKalmanFilter(plant, dt=1e-3, adapt="stiffness,damping,offset").fast_path
    arm = dataclasses.replace(ARM, actuator=PressureLag(gain=1e-6))
    lag = Plant(CurvatureDynamics(arm, backend="compiled"))
    assert not ExtendedKalmanFilter(lag, dt=1e-3).fast_path
    assert not ExtendedKalmanFilter(lag, dt=1e-3, adapt="gain").fast_path


def test_the_compiled_update_checks_its_inputs(plant: Plant) -> None:
    """A malformed sample or command gets the NumPy path's errors; a failed update leaves
    the estimate as it was."""
    ekf = ExtendedKalmanFilter(plant, dt=1e-3, adapt="stiffness")
    ekf.update(np.array([0.1, 0.1]))
    before = ekf.scaled_state()
    with pytest.raises(NonFiniteError, match="q must be finite"):
        ekf.update(np.array([np.nan, 0.1]), np.zeros(2))
    with pytest.raises(NonFiniteError, match="command must be finite"):
        ekf.update(np.array([0.1, 0.1]), np.array([0.0, np.inf]))
    with pytest.raises(ShapeError, match=r"q must have shape \(2,\)"):
        ekf.update(np.zeros(3), np.zeros(2))
    with pytest.raises(ShapeError, match=r"command must have shape \(2,\)"):
        ekf.update(np.zeros(2), np.zeros(3))
    with pytest.raises(InvalidParameterError, match="needs the command"):
        ekf.update(np.zeros(2))
    with pytest.raises(
        InvalidParameterError, match=r"z \(the measured pressures\) must be given exactly"
    ):
        ekf.update(np.zeros(2), np.zeros(2), z=np.zeros(2))
    for got, kept in zip(ekf.scaled_state(), before, strict=True):
        np.testing.assert_array_equal(got, kept)
    q, dq = ekf.update([0.1, 0.1], [0.0, 0.0])  # lists take the full checks
    assert np.isfinite(q).all()
    assert np.isfinite(dq).all()


def test_a_diverging_estimate_is_a_solver_error(plant: Plant) -> None:
    """A command so large that the model's rate is not finite is the NumPy path's
    SolverError, naming the estimate, and leaves the estimate as it was."""
    for compiled in (True, False):
        ekf = ExtendedKalmanFilter(plant, dt=1e-3, compiled=compiled)
        ekf.update(np.zeros(2))
        before = ekf.scaled_state()
        with pytest.raises(SolverError, match=r"model is not finite at q = \[0\.0, 0\.0\] rad"):
            ekf.update(np.zeros(2), np.array([1e300, 1e300]))
        np.testing.assert_array_equal(ekf.scaled_state()[0], before[0])
