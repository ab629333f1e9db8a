"""PlantBatch: B plants advanced together by the compiled core, env by env the same states as
B PlantSessions (the reference), divergence reported per env, and its refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import softmpc
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    NonFiniteError,
    ShapeError,
    SimulationDiverged,
    SoftMPCTypeError,
)
from softmpc.model.actuators import PressureLag, ValveChamber
from softmpc.model.backends.base import PeriodStatus
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.realtime.fixed_step import FixedStep
from softmpc.sim.batch import EXPRB43_SUBSTEPS, PlantBatch, batch_arms
from softmpc.sim.session import PlantSession

B = 5


def sessions_for(plants: list[Plant], batch: PlantBatch) -> list[PlantSession]:
    """One reference session per env: a plant of its own with the batch's integrator and
    step (dp5 by name; exprb43 as FixedStep, Exprb43.advance_fixed's period)."""
    sessions = []
    for p in plants:
        plant = Plant(CurvatureDynamics(p.dynamics.arms[0]), p.actuator)
        if batch.integrator == "dp5":
            sessions.append(PlantSession(plant, "dp5", 1e-3, batch.step_size))
        else:
            fixed = FixedStep(plant, batch.control_dt, batch.substeps)
            sessions.append(PlantSession(plant, fixed, batch.control_dt))
    return sessions


@pytest.mark.parametrize(
    ("threads", "integrator", "substeps"),
    [(1, "dp5", None), (2, "dp5", None), (3, "dp5", None)]
    + [(2, "exprb43", s) for s in (None, 2, 4)]
    + [(1, "exprb43", None)],
)
def test_envs_with_different_parameters_match_plant_sessions(
    threads: int, integrator: str, substeps: int | None
) -> None:
    rng = np.random.default_rng(7)
    arms = batch_arms(
        softmpc.PAPER_ARM,
        B,
        stiffness=rng.uniform(0.04, 0.12, (B, 2)),
        damping=rng.uniform(0.002, 0.005, (B, 2)),
    )
    plants = [Plant(CurvatureDynamics(a)) for a in arms]
    batch = PlantBatch(plants, 1e-3, threads=threads, integrator=integrator, substeps=substeps)
    assert batch.threads == threads
    assert batch.integrator == integrator
    if integrator == "exprb43":
        assert batch.substeps == (substeps or EXPRB43_SUBSTEPS)
        np.testing.assert_allclose(batch.step_size, 1e-3 / batch.substeps, rtol=1e-15)
    reference = sessions_for(plants, batch)
    x0 = np.zeros((B, 4))
    x0[:, :2] = rng.uniform(-0.3, 0.3, (B, 2))
    batch.reset(x0)
    for i, session in enumerate(reference):
        session.reset(x0[i])
    for k in range(200):
        u = rng.uniform(-0.1, 0.1, (B, 2))  # a jump every period
        x = batch.step(u, k * 1e-3)
        for i, session in enumerate(reference):
            np.testing.assert_allclose(x[i], session.step(u[i], k * 1e-3), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(batch.periods, 200)
    assert not batch.diverged.any()
    # the parameters matter: the envs' states differ from each other by far more
    assert np.ptp(x[:, :2], axis=0).max() > 1e-3


@pytest.mark.parametrize("integrator", ["dp5", "exprb43"])
def test_per_env_actuators_delay_lines_and_partial_resets_match_sessions(integrator: str) -> None:
    rng = np.random.default_rng(3)
    actuators = [PressureLag(gain=g, p_max=150e3, delay=3e-3) for g in (1e-6, 2e-6, 0.5e-6)]
    plants = [Plant(CurvatureDynamics(softmpc.PAPER_ARM), a) for a in actuators]
    batch = PlantBatch(plants, 1e-3, threads=2, integrator=integrator)
    reference = sessions_for(plants, batch)
    x0 = np.stack([p.initial_state(np.full(2, 0.1), np.zeros(2)) for p in plants])
    batch.reset(x0)
    for i, session in enumerate(reference):
        session.reset(x0[i])
    again = np.array([False, True, False])
    for k in range(60):
        if k == 25:  # env 1 starts over: its delay line of zeros again, the others go on
            batch.reset(x0, again)
            reference[1].reset(x0[1])
        u = rng.uniform(0.0, 150e3, (3, 2))
        x = batch.step(u, k * 1e-3)
        for i, session in enumerate(reference):
            np.testing.assert_allclose(x[i], session.step(u[i], k * 1e-3), rtol=1e-13, atol=1e-9)
            np.testing.assert_array_equal(batch.applied[i], session.applied)
    np.testing.assert_array_equal(batch.periods, [60, 35, 60])


def test_a_diverged_env_is_reported_alone_and_skipped() -> None:
    arms = batch_arms(softmpc.PAPER_ARM, 3, stiffness=[[0.068, 0.068], [1e3, 1e3], [0.068, 0.068]])
    plants = [Plant(CurvatureDynamics(a)) for a in arms]
    batch = PlantBatch(plants, 1e-3, physics_dt=2.5e-4)  # far beyond env 1's stable step
    reference = sessions_for([plants[0]], batch)[0]
    x0 = np.tile([0.2, -0.1, 0.0, 0.0], (3, 1))
    batch.reset(x0)
    reference.reset(x0[0])
    u = np.full((3, 2), 0.01)
    before = None
    for k in range(30):
        before = batch.x[1].copy() if not batch.diverged[1] else before
        x = batch.step(u, k * 1e-3)
        np.testing.assert_allclose(x[0], reference.step(u[0], k * 1e-3), rtol=0, atol=1e-12)
    assert batch.diverged.tolist() == [False, True, False]
    assert batch.messages[0] is None
    assert batch.messages[1] is not None
    assert "simulation diverged at t = " in batch.messages[1]
    assert "physics_dt = 0.00025 s" in batch.messages[1]
    np.testing.assert_array_equal(batch.x[1], before)  # the state at the failed period's start
    assert batch.periods[1] < 30
    assert batch.periods[0] == 30
    np.testing.assert_array_equal(batch.x[0], batch.x[2])
    # a non-finite command diverges its env too, without touching the others
    u[2] = np.nan
    batch.step(u, 30e-3)
    assert batch.diverged.tolist() == [False, True, True]
    assert np.isfinite(batch.x).all()
    batch.reset(x0, np.array([False, True, True]))
    assert not batch.diverged.any()
    assert batch.messages == [None, None, None]


def test_an_exprb43_env_that_leaves_the_range_is_reported_as_its_session_raises() -> None:
    arms = batch_arms(softmpc.PAPER_ARM, 3, stiffness=[[0.05, 0.05], [0.08, 0.08], [0.1, 0.1]])
    plants = [Plant(CurvatureDynamics(a)) for a in arms]
    batch = PlantBatch(plants, 1e-3, integrator="exprb43", substeps=2, threads=2)
    reference = sessions_for(plants, batch)
    x0 = np.tile([0.2, -0.1, 0.0, 0.0], (3, 1))
    batch.reset(x0)
    for i, session in enumerate(reference):
        session.reset(x0[i])
    u = np.full((3, 2), 0.01)
    u[1] = 50.0  # env 1's torque throws its segments out of the range within a few periods
    raised = None
    for k in range(40):
        x = batch.step(u, k * 1e-3)
        for i in (0, 2):
            np.testing.assert_allclose(x[i], reference[i].step(u[i], k * 1e-3), atol=1e-12)
        if raised is None:
            try:
                reference[1].step(u[1], k * 1e-3)
            except SimulationDiverged as exc:
                raised = str(exc)
                assert batch.diverged.tolist() == [False, True, False]
                assert batch.periods[1] == k
    assert raised is not None
    assert "simulation diverged at t = " in raised
    # the same message (t and state included) as the single run, for env 1 alone
    assert batch.messages == [None, raised, None]
    assert batch.periods[[0, 2]].tolist() == [40, 40]
    assert batch.periods[1] < 40


def test_commands_outside_an_actuators_range_name_the_env() -> None:
    arm = dataclasses.replace(softmpc.PAPER_ARM, actuator=ValveChamber())
    plants = [Plant(CurvatureDynamics(arm)) for _ in range(2)]
    batch = PlantBatch(plants, 1e-3)
    batch.reset(np.stack([p.initial_state(np.zeros(2), np.zeros(2)) for p in plants]))
    start = batch.x.copy()
    with pytest.raises(ControllerError, match=r"env 1: .*at step 0 \(t = 0 s\)"):
        batch.step(np.array([[0.5, 0.5], [0.5, 1.5]]), 0.0)
    np.testing.assert_array_equal(batch.x, start)  # no env advanced


def test_refusals_name_the_quantity() -> None:
    dyn = CurvatureDynamics(softmpc.PAPER_ARM)
    with pytest.raises(InvalidParameterError, match="at least one plant, got 0"):
        PlantBatch([], 1e-3)
    with pytest.raises(
        SoftMPCTypeError, match=r"plants\[0\] must be a Plant, got CurvatureDynamics"
    ):
        PlantBatch([dyn], 1e-3)  # type: ignore[list-item]
    with pytest.raises(InvalidParameterError, match="a dynamics object of its own"):
        PlantBatch([Plant(dyn), Plant(dyn)], 1e-3)
    three = softmpc.SoftArm(segments=softmpc.PAPER_ARM.segments * 2)
    with pytest.raises(InvalidParameterError, match=r"plant 1 has .* plant 0"):
        PlantBatch([Plant(dyn), Plant(CurvatureDynamics(three))], 1e-3)
    numpy = CurvatureDynamics(softmpc.PAPER_ARM, backend="numpy")
    with pytest.raises(InvalidParameterError, match="cannot be advanced by the compiled core"):
        PlantBatch([Plant(numpy)], 1e-3)
    lagged = [
        Plant(CurvatureDynamics(softmpc.PAPER_ARM), PressureLag(gain=1e-6, p_max=1e5, delay=d))
        for d in (0.0, 2e-3)
    ]
    with pytest.raises(InvalidParameterError, match=r"one transport delay, got \[0, 2\]"):
        PlantBatch(lagged, 1e-3)
    with pytest.raises(InvalidParameterError, match="physics_dt must divide control_dt"):
        PlantBatch([Plant(dyn)], 1e-3, physics_dt=3e-4)
    with pytest.raises(InvalidParameterError, match="threads"):
        PlantBatch([Plant(dyn)], 1e-3, threads=0)
    with pytest.raises(InvalidParameterError, match=r"integrator must be one of .*got 'radau'"):
        PlantBatch([Plant(dyn)], 1e-3, integrator="radau")
    with pytest.raises(InvalidParameterError, match="physics_dt or substeps, not both"):
        PlantBatch([Plant(dyn)], 1e-3, physics_dt=5e-4, substeps=2)
    with pytest.raises(InvalidParameterError, match="substeps must be"):
        PlantBatch([Plant(dyn)], 1e-3, integrator="exprb43", substeps=0)
    batch = PlantBatch([Plant(dyn)], 1e-3)
    with pytest.raises(ShapeError, match=r"u must have shape \(1, 2\), got \(2,\)"):
        batch.step(np.zeros(2), 0.0)
    with pytest.raises(ShapeError, match=r"x0 must have shape \(1, 4\)"):
        batch.reset(np.zeros((2, 4)))
    with pytest.raises(ShapeError, match=r"x0 must have shape \(1, 4\), got \(3, 5\)"):
        batch.reset(np.zeros((3, 5)))
    with pytest.raises(NonFiniteError, match="x0"):
        batch.reset(np.full((1, 4), np.nan))
    with pytest.raises(ShapeError, match="envs must be a boolean mask"):
        batch.step(np.zeros((1, 2)), 0.0, envs=np.array([1]))
    with pytest.raises(ShapeError, match=r"stiffness must have shape \(3, 2\)"):
        batch_arms(softmpc.PAPER_ARM, 3, stiffness=np.ones((2, 2)))
    with pytest.raises(InvalidParameterError, match="segment stiffness"):
        batch_arms(softmpc.PAPER_ARM, 1, stiffness=[[-1.0, 0.1]])


@pytest.mark.parametrize("integrator", ["dp5", "exprb43"])
def test_valve_chambers_with_per_env_parameters_match_sessions(integrator: str) -> None:
    rng = np.random.default_rng(11)
    actuators = [ValveChamber(gain=g, volume=v) for g, v in ((1e-6, 2e-5), (2e-6, 1e-5))]
    plants = [Plant(CurvatureDynamics(softmpc.PAPER_ARM), a) for a in actuators]
    batch = PlantBatch(plants, 1e-3, threads=2, integrator=integrator)
    reference = sessions_for(plants, batch)
    x0 = np.stack([p.initial_state(np.zeros(2), np.zeros(2)) for p in plants])
    batch.reset(x0)
    for i, session in enumerate(reference):
        session.reset(x0[i])
    for k in range(50):
        u = rng.uniform(-1.0, 1.0, (2, 2))
        x = batch.step(u, k * 1e-3)
        for i, session in enumerate(reference):
            np.testing.assert_allclose(x[i], session.step(u[i], k * 1e-3), rtol=1e-13, atol=1e-9)
    assert np.ptp(x[:, 4:], axis=0).max() > 1.0  # the two chambers' pressures differ [Pa]


@pytest.mark.parametrize("name", ["advance_dp5_batch", "advance_exprb43_batch"])
def test_the_cores_batched_advances_refuse_bad_arguments(name: str) -> None:
    from softmpc.model import _dynamics_core

    advance = getattr(_dynamics_core, name)
    plants = [Plant(CurvatureDynamics(softmpc.PAPER_ARM)) for _ in range(2)]
    cores = [p.compiled().core for p in plants]  # type: ignore[union-attr]
    none, on = [None, None], np.ones(2, dtype=bool)
    x, u = np.zeros((2, 4)), np.zeros((2, 2))
    with pytest.raises(ValueError, match="a core of its own"):
        advance([cores[0], cores[0]], x, u, 1e-3, 1, 10.0, 10.0, none, none, on)
    with pytest.raises(ValueError, match=r"x must have shape \(2, 4\)"):
        advance(cores, np.zeros((2, 3)), u, 1e-3, 1, 10.0, 10.0, none, none, on)
    with pytest.raises(ValueError, match=r"active must have shape \(2,\)"):
        advance(cores, x, u, 1e-3, 1, 10.0, 10.0, none, none, on[:1])
    if name == "advance_exprb43_batch":
        with pytest.raises(ValueError, match="substeps must be at least 1, got 0"):
            advance(cores, x, u, 1e-3, 0, 10.0, 10.0, none, none, on)
    status, failed = advance(cores, x, u, 1e-3, 1, 10.0, 10.0, none, none, on)
    np.testing.assert_array_equal(status, [PeriodStatus.OK, PeriodStatus.OK])
    np.testing.assert_array_equal(failed, [-1, -1])
    np.testing.assert_array_equal(x, 0.0)  # at rest with no torque: it stays there
