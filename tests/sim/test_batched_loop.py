"""simulate_batch (softmpc.sim.batched_loop) against simulate, item by item.

Each item of a batch is the run simulate gives it: the compiled loops run together in the
core (run_closed_loops, threads across the cores), the others one by one; the same
arithmetic, so the states agree to 1e-12 whatever ran where.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest

import softmpc
from softmpc import PAPER_ARM, PID, AnalyticMPC, ComputedTorque, CurvatureDynamics
from softmpc.errors import (
    InvalidParameterError,
    RunTooLongError,
    SimulationDiverged,
    SoftMPCTypeError,
)
from softmpc.model.backends import backend_status
from softmpc.references import paper_ramp, paper_sine
from softmpc.sim import batched_loop
from softmpc.sim.batched_loop import simulate_batch
from softmpc.sim.budget import Projection

pytestmark = pytest.mark.skipif(
    not backend_status()[0], reason="the compiled core is not built (NumPy backend only)"
)

DT = 1e-3


def _batched_calls(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The number of loops in each call of run_closed_loops the test makes."""
    from softmpc.model.backends import compiled

    calls: list[int] = []
    original = compiled.run_closed_loops

    def spy(loops: list[Any], threads: int) -> Any:
        calls.append(len(loops))
        return original(loops, threads)

    monkeypatch.setattr(compiled, "run_closed_loops", spy)
    return calls


def _assert_same(batched: softmpc.SimulationResult, single: softmpc.SimulationResult) -> None:
    """The same run: every recorded array to 1e-12 (the same arithmetic), the same
    integrator and recording."""
    for name in ("t", "q", "dq", "q_ref", "tau", "tip", "tip_ref"):
        np.testing.assert_allclose(
            getattr(batched, name), getattr(single, name), rtol=1e-12, atol=1e-12
        )
    if single.objective is None:
        assert batched.objective is None
    else:
        np.testing.assert_allclose(batched.objective, single.objective, rtol=1e-12, atol=1e-15)
    assert (batched.integrator, batched.physics_dt, batched.record_every) == (
        single.integrator,
        single.physics_dt,
        single.record_every,
    )


def _items() -> list[tuple[Any, Any, str | None]]:
    """(plant, controller, integrator): compiled loops of the three laws on arms of other
    stiffness, exprb43 and DP5, and one the compiled loop does not take."""
    items = []
    for scale, make, integrator in (
        (1.0, lambda dyn: AnalyticMPC(CurvatureDynamics(PAPER_ARM), dt=DT), None),
        (0.8, lambda dyn: PID(dt=DT), "dp5"),
        (1.2, lambda dyn: ComputedTorque(CurvatureDynamics(PAPER_ARM), ki=20.0), None),
        (1.1, lambda dyn: AnalyticMPC(CurvatureDynamics(PAPER_ARM), dt=DT), "dp5"),
        (0.9, lambda dyn: AnalyticMPC(dyn, dt=DT, compiled=False), None),  # Python's loop
    ):
        dyn = CurvatureDynamics(PAPER_ARM.scaled(stiffness=scale))
        items.append((dyn, make(dyn), integrator))
    return items


def test_each_item_is_simulates_run(monkeypatch: pytest.MonkeyPatch) -> None:
    items = _items()
    calls = _batched_calls(monkeypatch)
    results = simulate_batch(
        [plant for plant, _, _ in items],
        [controller for _, controller, _ in items],
        paper_ramp,
        t_final=0.2,
        control_dt=DT,
        integrator=[integrator for _, _, integrator in items],
        record_every=2,
        threads=2,
    )
    assert calls == [4, 4, 4, 4]  # 200 periods in calls of 64: the four compiled loops
    fresh = _items()  # controllers and plants of their own: nothing carried over
    for result, (plant, controller, integrator) in zip(results, fresh, strict=True):
        single = softmpc.simulate(
            plant, controller, paper_ramp, 0.2, DT, integrator, record_every=2
        )
        _assert_same(result, single)


def test_shared_cores_and_controllers_run_one_after_another(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Two items on one plant (one core) or with one controller cannot share threads: the
    later one runs as simulate runs it, after the batch, with the same result."""
    dyn = CurvatureDynamics(PAPER_ARM)
    pid = PID(dt=DT)
    calls = _batched_calls(monkeypatch)
    q0 = [np.array([0.1, -0.1]), None, np.array([0.0, 0.2])]
    results = simulate_batch(
        [dyn, dyn, CurvatureDynamics(PAPER_ARM)], [pid, PID(dt=DT), pid], paper_sine,
        t_final=0.1, q0=q0,
    )  # fmt: skip
    assert calls == [1, 1]  # the first item batched; the others share its core or its PID
    for result, start in zip(results, q0, strict=True):
        single = softmpc.simulate(
            CurvatureDynamics(PAPER_ARM), PID(dt=DT), paper_sine, 0.1, q0=start
        )
        _assert_same(result, single)


def test_a_failing_item_fails_alone_with_simulates_error() -> None:
    wild = lambda: PID(kp=1e6, kd=1e3, dt=DT)  # noqa: E731  # diverges within 1 s
    plants = [CurvatureDynamics(PAPER_ARM) for _ in range(3)]
    controllers = [PID(dt=DT), wild(), PID(dt=DT)]
    outcomes = simulate_batch(
        plants, controllers, paper_ramp, t_final=0.3, integrator="dp5", errors="return"
    )
    with pytest.raises(SimulationDiverged, match="the period started at t = ") as info:
        softmpc.simulate(CurvatureDynamics(PAPER_ARM), wild(), paper_ramp, 0.3, DT, "dp5")
    assert isinstance(outcomes[1], SimulationDiverged)
    assert str(outcomes[1]) == str(info.value)
    single = softmpc.simulate(CurvatureDynamics(PAPER_ARM), PID(dt=DT), paper_ramp, 0.3, DT, "dp5")
    for outcome in (outcomes[0], outcomes[2]):
        assert isinstance(outcome, softmpc.SimulationResult)
        _assert_same(outcome, single)
    with pytest.raises(SimulationDiverged, match="the period started at t = "):
        simulate_batch(plants, [PID(dt=DT), wild(), PID(dt=DT)], paper_ramp, t_final=0.3,
                       integrator="dp5")  # fmt: skip


def test_an_item_refused_up_front_is_simulates_refusal() -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    outcomes = simulate_batch(
        [dyn, CurvatureDynamics(PAPER_ARM)], [PID(dt=DT), PID(dt=2 * DT)], paper_ramp,
        t_final=0.01, errors="return",
    )  # fmt: skip
    assert isinstance(outcomes[0], softmpc.SimulationResult)
    assert isinstance(outcomes[1], InvalidParameterError)
    assert "controller.dt must equal control_dt" in str(outcomes[1])


def test_the_wall_time_budget_is_watched_in_the_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(Projection, "MIN_ELAPSED", 0.0)
    monkeypatch.setattr("softmpc.sim.loop.check_run_cost", lambda *args: None)  # not up front
    calls = _batched_calls(monkeypatch)
    outcomes = simulate_batch(
        [CurvatureDynamics(PAPER_ARM) for _ in range(2)], [PID(dt=DT), PID(dt=DT)], paper_ramp,
        t_final=3.0, max_wall_time=1e-6, errors="return",
    )  # fmt: skip
    assert calls == [2]  # stopped after the first 64 periods, in the batch
    for outcome in outcomes:
        assert isinstance(outcome, RunTooLongError)
        assert re.search(r"stopped at t = 0\.064 s", str(outcome))


def test_the_root_exposes_simulate_batch() -> None:
    assert softmpc.simulate_batch is simulate_batch


ONE_EACH = r"must have one entry per plant \(2\), got"
"""The message of a sequence whose length is not the batch's."""


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"plants": []}, InvalidParameterError, "plants must hold at least one plant"),
        ({"plants": "arm"}, SoftMPCTypeError, "plants must be a sequence"),
        ({"controllers": [None]}, InvalidParameterError, f"controllers {ONE_EACH} 1"),
        ({"t_final": 0.0}, InvalidParameterError, r"t_final must be > 0 \[s\], got 0.0"),
        ({"control_dt": -1e-3}, InvalidParameterError, r"control_dt must be > 0 \[s\], got -0.001"),
        ({"threads": 0}, InvalidParameterError, "threads must be"),
        ({"errors": "ignore"}, InvalidParameterError, "errors must be one of raise, return"),
        ({"reference": [paper_ramp]}, InvalidParameterError, f"reference {ONE_EACH} 1"),
        ({"integrator": ["dp5"]}, InvalidParameterError, f"integrator {ONE_EACH} 1"),
        ({"q0": np.zeros((3, 2))}, InvalidParameterError, f"q0 {ONE_EACH} 3"),
        ({"physics_dt": {"a": 1}}, SoftMPCTypeError, "physics_dt must be one value for every"),
    ],
)
def test_bad_input_is_refused_with_the_quantity_named(
    kwargs: dict[str, Any], error: type[Exception], match: str
) -> None:
    arguments: dict[str, Any] = {
        "plants": [CurvatureDynamics(PAPER_ARM), CurvatureDynamics(PAPER_ARM)],
        "controllers": [PID(dt=DT), PID(dt=DT)],
        "reference": paper_ramp,
        "t_final": 0.01,
    }
    arguments.update(kwargs)
    plants, controllers, reference = (
        arguments.pop(k) for k in ("plants", "controllers", "reference")
    )
    with pytest.raises(error, match=match):
        simulate_batch(plants, controllers, reference, **arguments)


def test_the_core_refuses_loops_that_share_a_core() -> None:
    """run_closed_loops itself: two loops on one core would race; a malformed loop is named."""
    from softmpc.model.backends.compiled import run_closed_loops
    from softmpc.sim.loop import prepare_run

    dyn = CurvatureDynamics(PAPER_ARM)
    runs = [prepare_run(dyn, PID(dt=DT), paper_ramp, 0.01, DT) for _ in range(2)]
    compiled = []
    for run in runs:
        run.controller.reset()
        made = batched_loop.CompiledRun.of(
            run.plant, run.controller, run.reference, run.session, run.log, run.periods
        )
        assert made is not None
        compiled.append(made)
    with pytest.raises(ValueError, match="loop 1 shares its core or its law with an earlier loop"):
        run_closed_loops([c.arguments(0, 10) for c in compiled], 2)
    with pytest.raises(
        ValueError, match="loop 0 must be a tuple of run_closed_loop's 22 arguments, got 3"
    ):
        run_closed_loops([(1, 2, 3)], 1)
    arguments = list(compiled[0].arguments(0, 10))
    arguments[6] = arguments[6].astype(np.float32)  # q: a copy would lose the recording
    with pytest.raises(ValueError, match="loop 0: q must be a float64 array in C order"):
        run_closed_loops([tuple(arguments)], 1)
