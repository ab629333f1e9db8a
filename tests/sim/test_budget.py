"""What a run costs, checked before and while it runs (softmpc.sim.budget, simulate).

The regressions of a stiff or a very long run: a recording that cannot fit, a plant whose
mass matrix cannot be integrated, a run that would take hours. Each is refused with the
numbers and a remedy, quickly, instead of hanging or failing with MemoryError.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from softmpc import PAPER_ARM, PID, CurvatureDynamics, Segment, SoftArm, constant, paper_ramp
from softmpc.cli import main
from softmpc.errors import InvalidParameterError, RunTooLongError
from softmpc.sim import budget
from softmpc.sim.loop import simulate


class SlowController:
    """Zero torque, after sleeping ``delay`` seconds (a controller slower than its period)."""

    def __init__(self, n: int, delay: float) -> None:
        self.n, self.delay = n, delay

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        time.sleep(self.delay)
        return np.zeros(self.n)

    def reset(self) -> None:
        pass


def _forty_segments(inertia: float = 0.0) -> CurvatureDynamics:
    segment = Segment(length=0.010, mass=0.002, stiffness=0.05, damping=0.001, inertia=inertia)
    return CurvatureDynamics(SoftArm(segments=(segment,) * 40))


def test_a_recording_that_cannot_fit_is_refused_up_front() -> None:
    """t_final = 1e7 s at 1 ms: 1e10 samples (TiB) are refused before anything is allocated."""
    dyn = CurvatureDynamics(PAPER_ARM)
    start = time.perf_counter()
    with pytest.raises(
        InvalidParameterError,
        match=r"the recording would need [0-9.]+ TiB \(10000000001 samples of 17 floats\) but "
        r".* of memory is available; .*record every k-th period \(record_every=k",
    ):
        simulate(dyn, PID(), paper_ramp, 1e7, max_wall_time=None)
    assert time.perf_counter() - start < 5.0


def test_record_every_keeps_every_kth_sample() -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    full = simulate(dyn, PID(), paper_ramp, 0.1)
    sparse = simulate(dyn, PID(), paper_ramp, 0.1, record_every=10)
    assert sparse.q.shape == (11, 2)
    assert sparse.record_every == 10
    np.testing.assert_allclose(sparse.t, full.t[::10], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sparse.q, full.q[::10], rtol=0, atol=0)
    np.testing.assert_allclose(sparse.tau[:-1], full.tau[:-1:10], rtol=0, atol=0)


def test_cli_refuses_a_run_that_cannot_fit_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """`softmpc run --t-final 1e7` was 'internal error: MemoryError'; now one line, exit 2."""
    assert main(["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "1e7"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("softmpc: error: the recording would need "), err[0]
    assert "internal error" not in err[0]


def test_forty_stiff_segments_are_refused_up_front() -> None:
    """The 40-segment arm (10 mm, 2 g) has cond(M) ~ 1e13: refused at once with the remedy."""
    dyn = _forty_segments()
    start = time.perf_counter()
    with pytest.raises(
        InvalidParameterError,
        match=r"condition number 1\.1e\+13, expected <= 1e\+12: its lightest mode \(time "
        r"constant [0-9.e-]+ s\).*Remedy: give the segments rotational inertia",
    ):
        simulate(dyn, PID(), constant(np.full(40, 0.1)), 0.01)
    assert time.perf_counter() - start < 10.0


def test_dp5_on_a_stiff_arm_is_refused_with_its_cost() -> None:
    """DP5 needs ~1e-10 s steps on a stiff 20-segment arm: refused with the estimate."""
    segment = Segment(length=0.010, mass=0.002, stiffness=0.05, damping=0.001)
    dyn = CurvatureDynamics(SoftArm(segments=(segment,) * 20))
    with pytest.raises(
        RunTooLongError,
        match=r"the run would take about [0-9.]+ (h|days) of wall time \(more than "
        r"max_wall_time = 60 min\): 50 control periods x about [0-9.e+]+ evaluations of the "
        r"plant each \(dp5 at physics_dt = [0-9.e-]+ s\)",
    ):
        simulate(dyn, PID(), constant(np.full(20, 0.1)), 0.05, integrator="dp5")


def test_a_run_slower_than_its_budget_is_stopped_on_the_way(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A controller taking 2 ms per 1 ms period: 20 s for 10 s simulated, over a 5 s budget."""
    monkeypatch.setattr(budget.Projection, "MIN_ELAPSED", 0.3)
    dyn = CurvatureDynamics(PAPER_ARM)
    start = time.perf_counter()
    with pytest.raises(
        RunTooLongError,
        match=r"stopped at t = [0-9.]+ s after [0-9.]+ s: at this rate the run would take about "
        r"[0-9.]+ s of wall time \(more than max_wall_time = 5 s\)",
    ):
        simulate(dyn, SlowController(2, 2e-3), paper_ramp, 10.0, max_wall_time=5.0)
    assert time.perf_counter() - start < 3.0


def test_info_says_when_simulate_would_refuse_the_arm(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    segment = "[[segments]]\nlength = 0.010\nmass = 0.002\nstiffness = 0.05\ndamping = 0.001\n"
    path = tmp_path / "forty.toml"
    path.write_text(segment * 40, encoding="utf-8")
    assert main(["--arm", str(path), "info"]) == 0
    out = capsys.readouterr().out
    assert "condition number of M(q = 0): 1.1e+13, above 1e+12: softmpc.simulate refuses" in out
    assert "default integrator of softmpc.simulate: exprb43" in out


def test_a_control_period_longer_than_a_second_is_refused_up_front() -> None:
    """Ctrl-C is served between control periods (the core advances one in a single call):
    a physics step that makes one period take seconds is refused with the estimate."""
    dyn = CurvatureDynamics(PAPER_ARM)
    start = time.perf_counter()
    with pytest.raises(
        RunTooLongError,
        match=r"one control period would take about [0-9.]+ (s|min) of wall time \(more than "
        r"1 s: Ctrl-C is served between periods\): 10 control periods x about 6e\+06 "
        r"evaluations of the plant each \(dp5 at physics_dt = 1e-09 s\) x [0-9.]+ µs per "
        r"evaluation\. Remedy: a larger physics_dt",
    ):
        simulate(dyn, PID(), paper_ramp, 0.01, integrator="dp5", physics_dt=1e-9)
    assert time.perf_counter() - start < 5.0
    # Without a budget the caller asked to run anyway: the estimate is not made.
    assert budget.MAX_PERIOD_TIME == 1.0


def test_control_periods_of_an_infinite_ratio_are_refused() -> None:
    with pytest.raises(
        InvalidParameterError, match=r"t_final must be a whole number of control periods"
    ):
        budget.control_periods(1e308, 1e-300)
    assert budget.control_periods(3.0, 1e-3) == 3000


def test_dynamics_whose_pinocchio_data_cannot_fit_are_refused_up_front(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Pinocchio's data grows as nv³ (four nv x nv x nv tensors): 500 segments need ~0.5 TiB;
    `softmpc info` of a 200-segment arm was killed by the kernel after growing to ~23 GB."""
    segment = Segment(length=0.010, mass=0.002, stiffness=0.05, damping=0.001)
    start = time.perf_counter()
    with pytest.raises(
        InvalidParameterError,
        match=r"the dynamics of a 500-segment arm \(2000 rigid joints\) would need [0-9.]+ [GT]iB "
        r"but [0-9.]+ [GT]iB of memory is available \(at most 50% of it may be used\)\. Remedy: "
        r"fewer segments",
    ):
        CurvatureDynamics(SoftArm(segments=(segment,) * 500))
    assert time.perf_counter() - start < 10.0
    text = "[[segments]]\nlength = 0.010\nmass = 0.002\nstiffness = 0.05\ndamping = 0.001\n"
    path = tmp_path / "long.toml"
    path.write_text(text * 500, encoding="utf-8")
    assert main(["info", "--arm", str(path)]) == 2
    assert "the dynamics of a 500-segment arm" in capsys.readouterr().err


def test_info_reports_an_arm_whose_modes_cannot_be_resolved(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A near-massless segment beside the paper's: M is singular in double precision; info
    said 'internal error: LinAlgError', it now says so, and simulate refuses the arm."""
    path = tmp_path / "light.toml"
    path.write_text(
        "[[segments]]\nlength = 1e-6\nmass = 1e-9\nstiffness = 0.068\ndamping = 0.0029\n"
        "[[segments]]\nlength = 0.077\nmass = 0.0251\nstiffness = 0.07\ndamping = 0.0029\n",
        encoding="utf-8",
    )
    assert main(["info", "--arm", str(path)]) == 0
    out = capsys.readouterr().out
    assert (
        "softmpc.simulate refuses this arm, and its time constants and stable steps cannot " in out
    )
    argv = ["run", "--arm", str(path), "--scenario", "ramp", "--controller", "pid"]
    assert main([*argv, "--t-final", "0.01"]) == 2
    assert capsys.readouterr().err.startswith(
        "softmpc: error: the arm's mass matrix M(q0) has condition number "
    )
