"""simulate's compiled loop (softmpc.sim.compiled_loop) against its Python loop.

The same run twice: once with the controller's compiled law (the loop in the core, no call
into Python per period), once with ``compiled=False`` (the loop calling the controller each
period). States to 1e-10, the same metrics, recording, objective and integrator.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from softmpc import PAPER_ARM, PID, AnalyticMPC, ComputedTorque, CurvatureDynamics, SoftArm
from softmpc import simulate as run_simulation
from softmpc.analysis.metrics import compute_metrics
from softmpc.errors import RunTooLongError, SimulationDiverged
from softmpc.model.backends import backend_status
from softmpc.references import constant, paper_ramp
from softmpc.sim import compiled_loop
from softmpc.sim.budget import Projection

pytestmark = pytest.mark.skipif(
    not backend_status()[0], reason="the compiled core is not built (NumPy backend only)"
)

DT = 1e-3
THREE_SEGMENTS = SoftArm(segments=(*PAPER_ARM.segments, PAPER_ARM.segments[1]))
CONTROLLERS: dict[str, Any] = {
    "mpc": lambda dyn, compiled: AnalyticMPC(dyn, dt=DT, compiled=compiled),
    "pid": lambda dyn, compiled: PID(dt=DT, compiled=compiled),
    "computed torque": lambda dyn, compiled: ComputedTorque(dyn, ki=20.0, compiled=compiled),
}


def _taken(monkeypatch: pytest.MonkeyPatch) -> list[bool]:
    """Whether each simulate() of the test ran the compiled loop (in call order)."""
    taken: list[bool] = []
    original = compiled_loop.run_compiled

    def spy(*args: Any) -> Any:
        result = original(*args)
        taken.append(result is not None)
        return result

    monkeypatch.setattr("softmpc.sim.loop.run_compiled", spy)
    return taken


def _assert_same(fast: Any, slow: Any) -> None:
    """The same run: q and the tips to 1e-9 (rad, m), q̇ and τ to 1e-7 of their largest
    value, the same recording and metrics. The laws' round-off (Eigen's sums against
    LAPACK's, ~1e-16) is amplified by exprb43's finite-difference Jacobian (its relative
    step 1.5e-8) and by stiff closed loops (docs/performance.md gives the default ramp's
    differences)."""
    for name in ("t", "q", "q_ref", "tip", "tip_ref"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0, atol=1e-9)
    for name in ("dq", "tau"):
        scale = np.abs(getattr(slow, name)).max()
        np.testing.assert_allclose(
            getattr(fast, name), getattr(slow, name), rtol=0, atol=1e-7 * scale
        )
    if slow.objective is None:
        assert fast.objective is None
    else:
        np.testing.assert_allclose(fast.objective, slow.objective, rtol=1e-6, atol=1e-15)
    assert (fast.integrator, fast.physics_dt, fast.record_every) == (
        slow.integrator,
        slow.physics_dt,
        slow.record_every,
    )
    assert fast.controller_time.shape == slow.controller_time.shape
    assert np.all(fast.controller_time > 0.0)
    fast_metrics, slow_metrics = compute_metrics(fast), compute_metrics(slow)
    assert fast_metrics.keys() == slow_metrics.keys()
    for metric, value in slow_metrics.items():
        if metric.startswith("controller_time"):  # the law's time in the core, not Python's
            assert fast_metrics[metric] > 0.0
        elif value is None or (isinstance(value, list) and None in value):
            assert fast_metrics[metric] == value
        else:
            np.testing.assert_allclose(fast_metrics[metric], value, rtol=1e-6, atol=1e-12)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_default_ramp_compiled_loop_equals_python_loop(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    taken = _taken(monkeypatch)
    fast = run_simulation(dyn, CONTROLLERS[name](dyn, True), paper_ramp, 3.0, DT)
    slow = run_simulation(dyn, CONTROLLERS[name](dyn, False), paper_ramp, 3.0, DT)
    assert taken == [True, False]
    _assert_same(fast, slow)


@pytest.mark.parametrize("integrator", ["exprb43", "dp5"])
@pytest.mark.parametrize("arm", [PAPER_ARM, THREE_SEGMENTS], ids=["2", "3"])
def test_compiled_loop_recording_and_integrators(
    arm: SoftArm, integrator: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    dyn = CurvatureDynamics(arm)
    n = dyn.n
    reference = constant(np.full(n, 0.2))
    taken = _taken(monkeypatch)
    controllers = [AnalyticMPC(dyn, compiled=c) for c in (True, False)]
    runs = [
        run_simulation(dyn, c, reference, 0.2, DT, integrator, q0=np.full(n, 0.05), record_every=4)
        for c in controllers
    ]
    assert taken == [True, False]
    _assert_same(*runs)
    fast, slow = controllers
    np.testing.assert_allclose(fast.last_objective, slow.last_objective, rtol=1e-9)
    np.testing.assert_allclose(fast.last_gain, slow.last_gain, rtol=1e-9)


def test_pid_state_after_the_compiled_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    taken = _taken(monkeypatch)
    controllers = [PID(dt=DT, tau_min=-0.02, tau_max=0.02, compiled=c) for c in (True, False)]
    runs = [run_simulation(dyn, c, paper_ramp, 0.5, DT) for c in controllers]
    assert taken == [True, False]
    _assert_same(*runs)
    np.testing.assert_allclose(controllers[0].integral, controllers[1].integral, rtol=1e-10)


def test_model_mismatch_in_the_compiled_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    plant = CurvatureDynamics(PAPER_ARM)
    model = CurvatureDynamics(SoftArm(segments=PAPER_ARM.segments, gravity=(0.0, -8.0, 0.0)))
    taken = _taken(monkeypatch)
    runs = [
        run_simulation(plant, ComputedTorque(model, compiled=c), paper_ramp, 0.5, DT)
        for c in (True, False)
    ]
    assert taken == [True, False]
    _assert_same(*runs)


def test_what_the_compiled_loop_does_not_take_runs_in_python(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    taken = _taken(monkeypatch)
    run_simulation(dyn, AnalyticMPC(dyn), paper_ramp, 0.05, DT, f_ext=(0.0, -0.01))
    run_simulation(
        dyn, AnalyticMPC(CurvatureDynamics(PAPER_ARM, backend="numpy")), paper_ramp, 0.05
    )
    run_simulation(CurvatureDynamics(PAPER_ARM, backend="numpy"), PID(), paper_ramp, 0.05)
    run_simulation(dyn, PID(), paper_ramp, 0.05, DT, "radau")
    assert taken == [False, False, False]  # (the tip force's run is not even offered it)


def test_divergence_in_the_compiled_loop_raises_the_python_loops_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A period that fails in the core hands the run to the Python loop, whose error it is."""
    dyn = CurvatureDynamics(PAPER_ARM)
    taken = _taken(monkeypatch)
    messages = []
    for compiled in (True, False):
        wild = PID(kp=1e6, kd=1e3, dt=DT, compiled=compiled)
        with pytest.raises(SimulationDiverged, match="the period started at t = ") as info:
            run_simulation(dyn, wild, paper_ramp, 1.0, DT, "dp5")
        messages.append(str(info.value))
    assert taken == [False, False]  # the compiled attempt failed, then the Python loop ran
    assert messages[0] == messages[1]


def test_wall_time_budget_is_watched_in_the_compiled_loop(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(Projection, "MIN_ELAPSED", 0.0)
    monkeypatch.setattr("softmpc.sim.loop.check_run_cost", lambda *args: None)  # not up front
    dyn = CurvatureDynamics(PAPER_ARM)
    taken = _taken(monkeypatch)
    with pytest.raises(RunTooLongError, match=r"stopped at t = 0\.064 s"):
        run_simulation(dyn, AnalyticMPC(dyn), paper_ramp, 3.0, DT, max_wall_time=1e-6)
    assert taken == []  # raised from inside the compiled loop
