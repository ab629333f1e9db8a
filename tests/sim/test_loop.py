"""Tests of the sampled-data loop (simulate), its result, and the plant's time scales."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from open_loop import ConstantTorque

import softmpc
from softmpc import (
    PAPER_ARM,
    PID,
    CurvatureDynamics,
    SimulationDiverged,
    SimulationResult,
    SoftArm,
    simulate,
)
from softmpc.errors import ControllerError, InvalidParameterError
from softmpc.references import constant, paper_ramp, paper_sine
from softmpc.sim.integrators.dp5 import DEFAULT_PHYSICS_DT

# The window the 1 µm checks run over. In the full 3 s study (scripts/tools/convergence_study.py,
# docs/control.md) every scenario's largest distance occurs in the first 20 ms, in the
# response to the initial step of the reference from the straight arm (0.1 rad for the
# ramp, 0.52 rad for the sine): a 20 ms run gives the same maxima to three digits. The
# first 0.2 s hold that transient with a wide margin, at a fifteenth of the cost.
CHECK_WINDOW = 0.2

# A plant step for the one-segment arm without gravity: its stability limit is 6.7 ms, so
# 0.25 ms (hλ = -0.12) is accurate to ~1e-10 rad and keeps these tests quick.
SLOW_PLANT_DT = 2.5e-4


@pytest.fixture(scope="module")
def dyn() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


@pytest.fixture(scope="module")
def one_segment() -> CurvatureDynamics:
    """One Table III segment without gravity (eigenvalues about -492 and -25 1/s)."""
    seg = PAPER_ARM.segments[0]
    return CurvatureDynamics(SoftArm(segments=(seg,), gravity=(0.0, 0.0, 0.0)))


class ZeroController:
    """τ = 0 (passive arm)."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.zeros(self.n)

    def reset(self) -> None:
        pass


class BadController:
    """Returns ``bad`` from step ``at`` on, zeros before."""

    def __init__(self, bad: object, at: int) -> None:
        self.bad, self.at, self.k = bad, at, 0

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> object:
        self.k += 1
        return self.bad if self.k > self.at else np.zeros(2)

    def reset(self) -> None:
        self.k = 0


def max_tip_distance(a: SimulationResult, b: SimulationResult) -> float:
    return float(np.max(np.linalg.norm(a.tip - b.tip, axis=1)))


def test_default_physics_step_is_the_study_choice(dyn: CurvatureDynamics) -> None:
    assert softmpc.sim.integrators.dp5.default_physics_step(dyn, 1e-3) == pytest.approx(
        DEFAULT_PHYSICS_DT, rel=1e-12
    )
    # The study's step is well inside the DP5 stability limit of the plant at rest.
    assert DEFAULT_PHYSICS_DT < 0.5 * softmpc.sim.integrators.dp5.max_stable_step(dyn, np.zeros(2))


def test_default_step_shrinks_for_a_faster_plant(dyn: CurvatureDynamics) -> None:
    light = CurvatureDynamics(PAPER_ARM.scaled(mass=0.01))
    h = softmpc.sim.integrators.dp5.default_physics_step(light, 1e-3)
    assert h < DEFAULT_PHYSICS_DT / 10
    assert h <= 0.5 * softmpc.sim.integrators.dp5.max_stable_step(light, np.zeros(2))
    np.testing.assert_allclose(1e-3 / h, round(1e-3 / h), rtol=1e-12)


def _meets_criterion(dyn: CurvatureDynamics, make_controller: object, reference: object) -> None:
    """DP5 at its default step is within 1 µm of DP5 at a 4x finer step (the convergence
    study's criterion), and the default integrator is within 1 µm of DP5 at 1/32 ms."""
    coarse = simulate(dyn, make_controller(), reference, CHECK_WINDOW, integrator="dp5")  # type: ignore[operator]
    assert coarse.physics_dt == pytest.approx(DEFAULT_PHYSICS_DT)
    fine = simulate(
        dyn,
        make_controller(),  # type: ignore[operator]
        reference,
        CHECK_WINDOW,
        integrator="dp5",
        physics_dt=DEFAULT_PHYSICS_DT / 4,
    )
    assert max_tip_distance(coarse, fine) < 1e-6
    converged = simulate(
        dyn,
        make_controller(),  # type: ignore[operator]
        reference,
        CHECK_WINDOW,
        integrator="dp5",
        physics_dt=1e-3 / 32,
    )
    default = simulate(dyn, make_controller(), reference, CHECK_WINDOW)  # type: ignore[operator]
    assert default.integrator == "exprb43"
    assert max_tip_distance(default, converged) < 1e-6


def test_default_step_within_1um_of_4x_finer_pid_ramp(dyn: CurvatureDynamics) -> None:
    _meets_criterion(dyn, PID, paper_ramp)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("controller", "scenario"), [("PID", "sine"), ("MPC", "ramp"), ("MPC", "sine")]
)
def test_default_step_within_1um_of_4x_finer(
    dyn: CurvatureDynamics, controller: str, scenario: str
) -> None:
    reference = paper_ramp if scenario == "ramp" else paper_sine

    def make() -> object:
        return PID() if controller == "PID" else softmpc.AnalyticMPC(dyn)

    _meets_criterion(dyn, make, reference)


def test_paper_plant_step_raises_diverged(dyn: CurvatureDynamics) -> None:
    with pytest.raises(
        SimulationDiverged,
        match=r"diverged at t = \S+ s with physics_dt = 0.001 s: q = \[.*\] rad, dq = \[.*\] "
        r"rad/s.*Remedy: use a smaller physics_dt, e.g. the default",
    ):
        simulate(dyn, PID(), paper_ramp, 3.0, control_dt=1e-3, physics_dt=1e-3, integrator="dp5")


def test_physics_dt_must_divide_control_dt(dyn: CurvatureDynamics) -> None:
    with pytest.raises(
        InvalidParameterError, match=r"physics_dt = 0.0003 s and control_dt = 0.001 s"
    ):
        simulate(dyn, PID(), paper_ramp, 0.01, physics_dt=3e-4)
    with pytest.raises(InvalidParameterError, match=r"physics_dt = 0.002 s"):
        simulate(dyn, PID(), paper_ramp, 0.01, physics_dt=2e-3)


def test_controller_period_must_match(dyn: CurvatureDynamics) -> None:
    with pytest.raises(
        InvalidParameterError, match=r"controller.dt = 0.002 s and control_dt = 0.001 s"
    ):
        simulate(dyn, PID(dt=2e-3), paper_ramp, 0.01)


def test_t_final_must_be_whole_periods(dyn: CurvatureDynamics) -> None:
    with pytest.raises(InvalidParameterError, match=r"t_final = 0.0105 s"):
        simulate(dyn, PID(), paper_ramp, 0.0105)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.zeros(3), r"controller must return shape \(2,\), got \(3,\) at step 2 \(t = 0.002 s\)"),
        (np.array([np.nan, 0.0]), r"controller returned a non-finite value .* at step 2"),
        ("torque", r"controller must return a float array .* at step 2"),
    ],
)
def test_bad_controller_output(dyn: CurvatureDynamics, bad: object, match: str) -> None:
    with pytest.raises(ControllerError, match=match):
        simulate(dyn, BadController(bad, at=2), paper_ramp, 0.01)


def test_bad_reference(dyn: CurvatureDynamics) -> None:
    with pytest.raises(ControllerError, match=r"reference must return shape \(2,\), got \(\) "):
        simulate(dyn, ZeroController(2), lambda t: 0.0, 0.01)


def test_bad_external_force(dyn: CurvatureDynamics) -> None:
    with pytest.raises(ControllerError, match=r"f_ext\(t\) must return a finite force"):
        simulate(dyn, ZeroController(2), paper_ramp, 0.01, f_ext=lambda t: [0.0, 0.0, 1.0])


def test_unknown_integrator(dyn: CurvatureDynamics) -> None:
    with pytest.raises(InvalidParameterError, match=r"integrator must be one of .* got 'rk4'"):
        simulate(dyn, PID(), paper_ramp, 0.01, integrator="rk4")


def test_proportional_steady_state_is_analytic(one_segment: CurvatureDynamics) -> None:
    # Without gravity, M q̈ + D q̇ + K q = kp (q_d − q) settles at q = kp q_d / (kp + K).
    kp, q_d = 0.05, 0.3
    stiffness = PAPER_ARM.segments[0].stiffness
    result = simulate(
        one_segment, PID(kp=kp, ki=0.0), constant([q_d]), 0.5, physics_dt=SLOW_PLANT_DT
    )
    np.testing.assert_allclose(result.q[-1], [kp * q_d / (kp + stiffness)], rtol=1e-7)
    np.testing.assert_allclose(result.dq[-1], [0.0], atol=1e-6)
    np.testing.assert_allclose(result.tau[-1], kp * (q_d - result.q[-2]), rtol=1e-12)


def test_open_loop_step_response_matches_linear_solution(one_segment: CurvatureDynamics) -> None:
    # A constant τ₀ from rest at q = 0: while q stays tiny the arm is the linear system
    # M₀ q̈ + D q̇ + K q = τ₀ (M varies as O(q²), Coriolis as O(q̇²)), whose response is
    # q(t) = τ₀/K · [1 − (r₂ e^{r₁t} − r₁ e^{r₂t}) / (r₂ − r₁)] with r₁, r₂ the roots of
    # M₀ s² + D s + K.
    tau0 = 1e-6
    seg = PAPER_ARM.segments[0]
    M0 = float(one_segment.mass_matrix([0.0])[0, 0])
    r1, r2 = np.roots([M0, seg.damping, seg.stiffness])
    assert np.isreal(r1)
    assert np.isreal(r2)
    result = simulate(
        one_segment, ConstantTorque([tau0]), constant([0.0]), 0.2, physics_dt=SLOW_PLANT_DT
    )
    t = result.t
    expected = (
        tau0 / seg.stiffness * (1.0 - (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1))
    )
    np.testing.assert_allclose(result.q[:, 0], expected.real, rtol=1e-6, atol=1e-13)


def test_constant_tip_force_reaches_static_equilibrium(one_segment: CurvatureDynamics) -> None:
    # Passive arm without gravity: at rest K q = J_tipᵀ(q) f. After 0.6 s the slow mode
    # (-24.6 1/s) has decayed to e^(-14.8) ≈ 4e-7 of its start.
    force = np.array([0.05, 0.0])
    result = simulate(
        one_segment, ZeroController(1), constant([0.0]), 0.6, physics_dt=SLOW_PLANT_DT, f_ext=force
    )
    q_end = result.q[-1]
    stiffness = PAPER_ARM.segments[0].stiffness
    np.testing.assert_allclose(
        stiffness * q_end, one_segment.external_torque(q_end, force), rtol=2e-6
    )
    assert q_end[0] > 0.01  # a +x force bends the arm towards +x (positive angle)
    # The same force given as a function of time gives the same run.
    again = simulate(
        one_segment,
        ZeroController(1),
        constant([0.0]),
        0.02,
        physics_dt=SLOW_PLANT_DT,
        f_ext=lambda t: force,
    )
    np.testing.assert_allclose(again.q, result.q[:21], rtol=0.0, atol=0.0)


def test_radau_reference_agrees_with_dp5(dyn: CurvatureDynamics) -> None:
    dp5 = simulate(dyn, PID(), paper_ramp, 0.003)
    radau = simulate(dyn, PID(), paper_ramp, 0.003, integrator="radau")
    assert radau.physics_dt is None
    assert radau.integrator == "radau"
    # DP5 at the default step is itself ~5e-8 m from the exact solution (the study).
    assert max_tip_distance(dp5, radau) < 1e-7


def test_result_layout(dyn: CurvatureDynamics) -> None:
    q0, dq0 = np.array([0.05, -0.02]), np.array([0.1, 0.0])
    result = simulate(dyn, PID(), paper_ramp, 0.01, q0=q0, dq0=dq0, physics_dt=2.5e-4)
    n_samples = 11
    assert result.n == 2
    assert result.t.shape == (n_samples,)
    for name in ("q", "dq", "q_ref", "tau"):
        assert getattr(result, name).shape == (n_samples, 2), name
    assert result.tip.shape == result.tip_ref.shape == (n_samples, 2)
    assert result.controller_time.shape == (n_samples - 1,)
    assert np.all(result.controller_time > 0.0)
    assert result.objective is None
    assert result.control_dt == 1e-3
    assert result.physics_dt == 2.5e-4
    np.testing.assert_allclose(result.t, np.arange(n_samples) * 1e-3, rtol=0.0, atol=1e-18)
    np.testing.assert_allclose(result.q[0], q0, rtol=0.0, atol=0.0)
    np.testing.assert_allclose(result.dq[0], dq0, rtol=0.0, atol=0.0)
    np.testing.assert_allclose(result.q_ref[5], paper_ramp(0.005), rtol=0.0, atol=0.0)
    np.testing.assert_allclose(result.tau[-1], result.tau[-2], rtol=0.0, atol=0.0)
    # The first τ is the PID of the initial state: kp e + ki e dt.
    e0 = paper_ramp(0.0) - q0
    np.testing.assert_allclose(result.tau[0], 4.0 * e0 + 1.0 * e0 * 1e-3, rtol=1e-14)
    np.testing.assert_allclose(
        result.tip_ref[7], softmpc.tip_position(result.q_ref[7], PAPER_ARM), rtol=1e-14
    )
    np.testing.assert_allclose(
        result.tip[9], softmpc.tip_position(result.q[9], PAPER_ARM), rtol=1e-14
    )


def test_objective_is_recorded(dyn: CurvatureDynamics) -> None:
    mpc = softmpc.AnalyticMPC(dyn)
    result = simulate(dyn, mpc, paper_ramp, 0.005)
    assert result.objective is not None
    assert result.objective.shape == (6,)
    np.testing.assert_allclose(result.objective[4], mpc.last_objective, rtol=1e-15)
    np.testing.assert_allclose(result.objective[5], result.objective[4], rtol=0.0)


def test_save_and_load_npz(dyn: CurvatureDynamics, tmp_path: Path) -> None:
    result = simulate(dyn, softmpc.AnalyticMPC(dyn), paper_ramp, 0.005)
    path = result.save_npz(tmp_path / "run.npz")
    assert path == tmp_path / "run.npz"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]  # no temp file left
    loaded = SimulationResult.load_npz(path)
    for name in ("t", "q", "dq", "q_ref", "tau", "tip", "tip_ref", "objective"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name), err_msg=name)
    np.testing.assert_array_equal(loaded.controller_time, result.controller_time)
    assert (loaded.control_dt, loaded.physics_dt, loaded.integrator) == (
        result.control_dt,
        result.physics_dt,
        result.integrator,
    )
    radau = dataclasses.replace(result, objective=None, physics_dt=None, integrator="radau")
    back = SimulationResult.load_npz(radau.save_npz(tmp_path / "radau.npz"))
    assert back.objective is None
    assert back.physics_dt is None


def test_save_csv(dyn: CurvatureDynamics, tmp_path: Path) -> None:
    result = simulate(dyn, PID(), paper_ramp, 0.005)
    path = result.save_csv(tmp_path / "run.csv")
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == [
        "t", "q1", "q2", "dq1", "dq2", "q_ref1", "q_ref2", "tau1", "tau2",
        "tip_x", "tip_y", "tip_ref_x", "tip_ref_y", "controller_time",
    ]  # fmt: skip
    assert len(rows) == 1 + 6
    table = np.array([[float(v) for v in row[:-1]] for row in rows[1:]])
    np.testing.assert_array_equal(table[:, 1:3], result.q)
    np.testing.assert_array_equal(table[:, 9:11], result.tip)
    assert rows[-1][-1] == ""
    np.testing.assert_array_equal([float(r[-1]) for r in rows[1:-1]], result.controller_time)


def test_controller_gets_copies_of_the_state(dyn: CurvatureDynamics) -> None:
    class Meddler(ZeroController):
        def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, ref: object) -> np.ndarray:
            q[:] = 99.0
            dq[:] = 99.0
            return np.zeros(self.n)

    meddled = simulate(dyn, Meddler(2), paper_ramp, 0.003)
    plain = simulate(dyn, ZeroController(2), paper_ramp, 0.003)
    np.testing.assert_array_equal(meddled.q, plain.q)


def test_plant_eigenvalues_of_one_segment_are_analytic(one_segment: CurvatureDynamics) -> None:
    # Without gravity, at rest at q = 0: M₀ s² + D s + K = 0.
    seg = PAPER_ARM.segments[0]
    M0 = float(one_segment.mass_matrix([0.0])[0, 0])
    expected = np.sort(np.roots([M0, seg.damping, seg.stiffness]).real)
    actual = softmpc.model.linearisation.plant_eigenvalues(one_segment, [0.0])
    np.testing.assert_allclose(np.sort(actual.real), expected, rtol=1e-6)
    np.testing.assert_allclose(
        softmpc.model.linearisation.fastest_time_constant(one_segment, [0.0]),
        1.0 / np.max(np.abs(expected)),
        rtol=1e-6,
    )
    np.testing.assert_allclose(
        softmpc.sim.integrators.dp5.max_stable_step(one_segment, [0.0]) * np.max(np.abs(expected)),
        3.3066,
        rtol=1e-4,
    )


def test_paper_plant_is_too_fast_for_1ms_steps(dyn: CurvatureDynamics) -> None:
    # docs/paper-notes.md, item 8: the fastest mode needs steps well under 1 ms.
    assert softmpc.model.linearisation.fastest_time_constant(dyn, np.zeros(2)) < 2e-4
    assert softmpc.sim.integrators.dp5.max_stable_step(dyn, np.zeros(2)) < 1e-3


def test_simulate_rejects_non_controllers(dyn: CurvatureDynamics) -> None:
    with pytest.raises(softmpc.errors.SoftMPCTypeError, match=r"controller must be callable"):
        simulate(dyn, lambda t, q, dq, ref: np.zeros(2), paper_ramp, 0.01)  # type: ignore[arg-type]
    with pytest.raises(softmpc.errors.SoftMPCTypeError, match=r"reference must be a callable"):
        simulate(dyn, PID(), [0.1, 0.1], 0.01)  # type: ignore[arg-type]


def test_model_mismatch_is_one_line(dyn: CurvatureDynamics) -> None:
    # The controller's model differs from the plant: a heavier arm in the MPC.
    heavy = CurvatureDynamics(PAPER_ARM.scaled(mass=1.5))
    matched = simulate(dyn, softmpc.AnalyticMPC(dyn), paper_ramp, 0.01)
    mismatched = simulate(dyn, softmpc.AnalyticMPC(heavy), paper_ramp, 0.01)
    assert np.max(np.abs(matched.tau - mismatched.tau)) > 1e-4 * np.max(np.abs(matched.tau))
    # The plant (and so the tip map) is the same arm in both runs.
    np.testing.assert_allclose(mismatched.tip_ref, matched.tip_ref, rtol=0.0, atol=0.0)


# ---- the exponential Rosenbrock integrator (integrator="exprb43") -----------------------


def test_exprb43_open_loop_step_response_is_the_linear_solution(
    one_segment: CurvatureDynamics,
) -> None:
    # As the DP5 test above, at one substep per 1 ms period (hλ ≈ -0.5 on the fast root).
    tau0 = 1e-6
    seg = PAPER_ARM.segments[0]
    M0 = float(one_segment.mass_matrix([0.0])[0, 0])
    r1, r2 = np.roots([M0, seg.damping, seg.stiffness])
    result = simulate(
        one_segment, ConstantTorque([tau0]), constant([0.0]), 0.2, integrator="exprb43"
    )
    assert result.physics_dt == pytest.approx(1e-3)
    assert result.integrator == "exprb43"
    t = result.t
    expected = (
        tau0 / seg.stiffness * (1.0 - (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1))
    )
    np.testing.assert_allclose(result.q[:, 0], expected.real, rtol=1e-6, atol=1e-13)


@pytest.mark.parametrize("controller", ["PID", "MPC"])
def test_exprb43_within_1um_of_dp5_and_of_its_4x_finer_run(
    dyn: CurvatureDynamics, controller: str
) -> None:
    def make() -> object:
        return PID() if controller == "PID" else softmpc.AnalyticMPC(dyn)

    def run(**options: object) -> SimulationResult:
        return simulate(dyn, make(), paper_ramp, CHECK_WINDOW, **options)  # type: ignore[arg-type]

    coarse = run(integrator="exprb43")
    assert max_tip_distance(coarse, run(integrator="exprb43", physics_dt=2.5e-4)) < 1e-6
    assert max_tip_distance(coarse, run(integrator="dp5")) < 1e-6  # the paper's DP5


def test_exprb43_reports_divergence(dyn: CurvatureDynamics) -> None:
    with pytest.raises(SimulationDiverged, match="simulation diverged at t = "):
        simulate(dyn, ConstantTorque([1e6, 1e6]), constant([0.0, 0.0]), 0.01, integrator="exprb43")


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["PID", "MPC"])
def test_exprb43_within_1um_of_its_4x_finer_run_on_the_sine(
    dyn: CurvatureDynamics, controller: str
) -> None:
    # The sine's 0.52 rad initial step is the most violent transient (q̇ ~ 400 rad/s under
    # the MPC): the error control subdivides there.
    def run(**options: object) -> SimulationResult:
        made = PID() if controller == "PID" else softmpc.AnalyticMPC(dyn)
        return simulate(dyn, made, paper_sine, CHECK_WINDOW, integrator="exprb43", **options)  # type: ignore[arg-type]

    assert max_tip_distance(run(), run(physics_dt=2.5e-4)) < 1e-6
