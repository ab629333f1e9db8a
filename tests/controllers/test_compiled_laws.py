"""The control laws of the compiled core against their NumPy references, step by step.

The paper's MPC, the PID and computed torque each have a law in the compiled core
(``softmpc/model/_core/controllers.hpp``); the classes' NumPy steps are the references. A
compiled and a NumPy controller are stepped along the same closed-loop trajectory (a
NumPy controller's run in simulate) and must agree to round-off
(1e-12 relative to the torque's size), for 1, 2 and 3 segments and with model mismatch.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from softmpc import (
    PAPER_ARM,
    PID,
    AnalyticMPC,
    ComputedTorque,
    CurvatureDynamics,
    SoftArm,
    simulate,
)
from softmpc.errors import ControllerError, ShapeError, SolverError
from softmpc.model.backends import backend_status
from softmpc.references import paper_ramp

pytestmark = pytest.mark.skipif(
    not backend_status()[0], reason="the compiled core is not built (NumPy backend only)"
)

DT = 1e-3
STEPS = 300  # 0.3 s of the ramp: its initial step, the ramp and the corner at 0.1 s
RTOL = 1e-12

ONE_SEGMENT = SoftArm(segments=PAPER_ARM.segments[:1], gravity=PAPER_ARM.gravity)
THREE_SEGMENTS = SoftArm(segments=(*PAPER_ARM.segments, PAPER_ARM.segments[1]))
# the controller's model, not the plant: 10 % heavier, 10 % softer, 20 % more damped
MISMATCHED = SoftArm(
    segments=tuple(
        dataclasses.replace(
            s, mass=1.1 * s.mass, stiffness=0.9 * s.stiffness, damping=1.2 * s.damping
        )
        for s in PAPER_ARM.segments
    ),
    gravity=PAPER_ARM.gravity,
)


def _ramp(n: int) -> Any:
    """The paper's ramp on every segment of an n-segment arm."""
    return lambda t: np.full(n, float(paper_ramp(t)[0]))


def _builders(model: CurvatureDynamics) -> dict[str, Any]:
    return {
        "mpc": lambda compiled: AnalyticMPC(model, dt=DT, compiled=compiled),
        "mpc p=4 m=2": lambda compiled: AnalyticMPC(
            model,
            dt=DT,
            horizon=4,
            control_horizon=2,
            psi_q=(800.0, 400.0, 200.0, 100.0),
            compiled=compiled,
        ),
        "computed torque": lambda compiled: ComputedTorque(model, ki=50.0, compiled=compiled),
        "computed torque, limits": lambda compiled: ComputedTorque(
            model, ki=50.0, tau_min=-0.02, tau_max=0.02, compiled=compiled
        ),
    }


def _compare_along_trajectory(
    plant: CurvatureDynamics, build: Any, reference: Any
) -> tuple[float, int]:
    """Step a compiled and a NumPy controller along the closed loop of a third (NumPy) one
    on the plant; the largest relative difference of τ and the number of steps."""
    run = simulate(plant, build(False), reference, STEPS * DT, DT)
    fast, slow = build(True), build(False)
    assert fast.fast_path
    assert not slow.fast_path
    worst = 0.0
    for k in range(STEPS):
        t, q, dq = k * DT, run.q[k], run.dq[k]
        tau_slow = slow(t, q, dq, reference)
        tau_fast = fast(t, q, dq, reference)
        scale = np.abs(tau_slow).max()
        np.testing.assert_allclose(tau_fast, tau_slow, rtol=RTOL, atol=RTOL * scale)
        worst = max(worst, float(np.abs(tau_fast - tau_slow).max() / scale))
        if slow.last_objective is not None:
            np.testing.assert_allclose(fast.last_objective, slow.last_objective, rtol=1e-10)
    return worst, STEPS


@pytest.mark.parametrize("arm", [ONE_SEGMENT, PAPER_ARM, THREE_SEGMENTS], ids=["1", "2", "3"])
@pytest.mark.parametrize("name", list(_builders(CurvatureDynamics(PAPER_ARM))))
def test_compiled_law_matches_numpy_step(arm: SoftArm, name: str) -> None:
    plant = CurvatureDynamics(arm)
    worst, steps = _compare_along_trajectory(plant, _builders(plant)[name], _ramp(plant.n))
    assert steps == STEPS
    assert worst < RTOL


@pytest.mark.parametrize("name", list(_builders(CurvatureDynamics(PAPER_ARM))))
def test_compiled_law_with_model_mismatch(name: str) -> None:
    plant = CurvatureDynamics(PAPER_ARM)
    build = _builders(CurvatureDynamics(MISMATCHED))[name]
    worst, _ = _compare_along_trajectory(plant, build, _ramp(2))
    assert worst < RTOL


def test_mpc_after_its_step_is_the_numpy_one() -> None:
    """The gain, the stability eigenvalues and the objective after a compiled step."""
    dyn = CurvatureDynamics(PAPER_ARM)
    fast, slow = AnalyticMPC(dyn), AnalyticMPC(dyn, compiled=False)
    q, dq = np.array([0.1, -0.05]), np.array([0.3, 0.2])
    for c in (fast, slow):
        c(0.05, q, dq, paper_ramp)
    np.testing.assert_allclose(fast.last_gain, slow.last_gain, rtol=1e-12)
    np.testing.assert_allclose(fast.last_objective, slow.last_objective, rtol=1e-12)


def test_numpy_backend_has_no_fast_path() -> None:
    dyn = CurvatureDynamics(PAPER_ARM, backend="numpy")
    assert not AnalyticMPC(dyn).fast_path
    assert not ComputedTorque(dyn).fast_path


def test_update_model_keeps_the_fast_path_on_the_new_model() -> None:
    plant = CurvatureDynamics(PAPER_ARM)
    other = CurvatureDynamics(MISMATCHED)
    fast, slow = AnalyticMPC(plant), AnalyticMPC(plant, compiled=False)
    for c in (fast, slow):
        c.update_model(other)
    assert fast.fast_path
    q, dq = np.array([0.2, 0.1]), np.zeros(2)
    np.testing.assert_allclose(
        fast(0.1, q, dq, paper_ramp), slow(0.1, q, dq, paper_ramp), rtol=1e-12
    )
    fast.update_model(CurvatureDynamics(MISMATCHED, backend="numpy"))
    assert not fast.fast_path


@pytest.mark.parametrize("compiled", [True, False])
def test_compiled_step_raises_the_numpy_errors(compiled: bool) -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    for controller in (AnalyticMPC(dyn, compiled=compiled), ComputedTorque(dyn, compiled=compiled)):
        with pytest.raises(ShapeError, match=r"q must have shape \(2,\), got \(3,\)"):
            controller(0.0, np.zeros(3), np.zeros(2), paper_ramp)
        with pytest.raises(ControllerError, match="reference"):
            controller(0.0, np.zeros(2), np.zeros(2), lambda t: np.array([np.nan, 0.0]))


def test_compiled_mpc_with_a_hessian_that_fails_raises_the_numpy_error() -> None:
    """A law that cannot step hands over to the NumPy step, which raises SolverError."""
    dyn = CurvatureDynamics(PAPER_ARM)
    fast = AnalyticMPC(dyn)

    class Failing:
        def step(self, q: np.ndarray, dq: np.ndarray, row: np.ndarray) -> tuple[int, Any, float]:
            return 1, None, 0.0

    fast._law = Failing()
    fast._tracking_hessian = -np.eye(4)  # P' indefinite: the NumPy step's Cholesky fails
    fast._input_hessian = np.zeros((4, 4))
    with pytest.raises(SolverError, match="must be positive definite, Cholesky failed"):
        fast(0.0, np.zeros(2), np.zeros(2), paper_ramp)


@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"kp": [4.0, 2.0], "ki": 1.0, "kd": [0.1, 0.0]},
        {"tau_min": -0.01, "tau_max": 0.01, "ki": 20.0},
        {"tau_max": 0.005, "ki": 20.0},
    ],
    ids=["table II", "per segment", "limits", "upper limit only"],
)
def test_pid_law_matches_numpy_pid(settings: dict[str, Any]) -> None:
    """The PID's law, stepped through its binding, against PID's NumPy step."""
    slow = PID(dt=DT, **settings)
    times = np.arange(STEPS) * DT
    reference = _ramp(2)
    loop = PID(dt=DT, **settings).loop_law(reference, times, 2)
    assert loop is not None
    rng = np.random.default_rng(7)
    for k, t in enumerate(times):
        q, dq = rng.uniform(-0.2, 0.3, 2), rng.uniform(-1.0, 1.0, 2)
        tau_slow = slow(float(t), q, dq, reference)
        status, tau_fast, _ = loop.law.step(q, dq, loop.rows[k])
        assert status == 0
        np.testing.assert_allclose(tau_fast, tau_slow, rtol=RTOL, atol=1e-15)
    np.testing.assert_allclose(loop.law.integral, slow.integral, rtol=RTOL)
