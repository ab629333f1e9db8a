"""ConstrainedMPC: objective (16) as a box-constrained QP (proxsuite), warm-started."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from proxsuite import proxqp
from scipy.optimize import fsolve, minimize

import softmpc
from softmpc.controllers.constrained_mpc import ConstrainedMPC
from softmpc.errors import InvalidParameterError, NonFiniteError, ShapeError, SolverError

DT = 1e-3
PHYSICS_DT = 2.5e-4  # 4 DP5 steps per period: ~60 % of the stable step at q = 0 (0.41 ms)


@pytest.fixture(scope="module")
def dyn() -> softmpc.CurvatureDynamics:
    return softmpc.CurvatureDynamics(softmpc.PAPER_ARM)


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-0.6, 0.6, 2), rng.uniform(-2.0, 2.0, 2)


def random_reference(rng: np.random.Generator):
    offset, amp = rng.uniform(-0.5, 0.5, 2), rng.uniform(0.0, 0.3, 2)
    omega = rng.uniform(1.0, 20.0, 2)
    return lambda t: offset + amp * np.sin(omega * t)


def objective(mpc, q, dq, inputs, reference, t) -> float:
    """Objective (16) from the controller's own prediction (independent of the QP terms)."""
    p, m = mpc.prediction.horizon, mpc.prediction.control_horizon
    desired = np.array([reference(t + j * DT) for j in range(1, p + 1)])
    err = (mpc.predict(q, dq, np.reshape(inputs, (m, 2))) - desired).reshape(-1)
    tq, tt = mpc.psi_q @ err, mpc.psi_tau @ np.reshape(inputs, -1)
    return float(tq @ tq + tt @ tt)


@pytest.mark.parametrize(("p", "m"), [(2, 2), (5, 3)])
def test_wide_limits_equal_the_analytic_law(dyn, rng, p, m):
    weights = {"psi_q": rng.uniform(50.0, 900.0, p), "psi_tau": rng.uniform(0.05, 5.0, m)}
    analytic = softmpc.AnalyticMPC(dyn, dt=DT, horizon=p, control_horizon=m, **weights)
    constrained = ConstrainedMPC(
        dyn, dt=DT, horizon=p, control_horizon=m, tau_min=-1e3, tau_max=1e3, **weights
    )
    for k in range(6):  # successive calls exercise the warm start
        q, dq = random_state(rng)
        reference = random_reference(rng)
        t = 0.01 * k
        expected = analytic(t, q, dq, reference)
        actual = constrained(t, q, dq, reference)
        np.testing.assert_allclose(actual, expected, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(
            constrained.last_objective, analytic.last_objective, rtol=1e-8, atol=1e-12
        )
        assert not constrained.last_active.any()


def test_active_limits_give_the_bounded_minimiser(dyn, rng):
    """Against L-BFGS-B on objective (16) with the same bounds, from the controller's predict."""
    low, high = np.array([-0.1, -0.05]), np.array([0.1, 0.08])
    mpc = ConstrainedMPC(dyn, dt=DT, tau_min=low, tau_max=high)
    active = 0
    for _ in range(5):
        q, dq = random_state(rng)
        reference = random_reference(rng)
        tau = mpc(0.0, q, dq, reference)
        assert np.all(tau >= low)
        assert np.all(tau <= high)
        bounds = list(zip(np.tile(low, 2), np.tile(high, 2), strict=True))
        scale = objective(mpc, q, dq, np.zeros(4), reference, 0.0)
        best = minimize(
            lambda x, *args: objective(mpc, *args[:2], x, *args[2:4]) / args[4],
            np.zeros(4),
            args=(q, dq, reference, 0.0, scale),
            method="L-BFGS-B",
            bounds=bounds,
            options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10_000},
        )
        assert mpc.last_objective <= best.fun * scale * (1.0 + 1e-9)
        np.testing.assert_allclose(tau, best.x[:2], atol=1e-6)
        active += int(mpc.last_active.sum())
    assert active > 0  # the random states do drive the limits


def test_per_segment_limits_are_never_exceeded(dyn, rng):
    low, high = np.array([-0.02, 0.01]), np.array([0.03, 0.015])
    mpc = ConstrainedMPC(dyn, dt=DT, tau_min=low, tau_max=high)
    for _ in range(20):
        q, dq = random_state(rng)
        tau = mpc(0.0, q, dq, random_reference(rng))
        assert np.all((tau >= low) & (tau <= high)), tau
    np.testing.assert_array_equal(mpc.tau_min, low)
    np.testing.assert_array_equal(mpc.tau_max, high)


@pytest.mark.slow
def test_ramp_with_limits(dyn):
    """±0.1 N·m on the ramp (eq. 50): no τ beyond the limits, and the final state is the
    analytic law's own fixed point (its input-penalty offset), because the hold needs only
    h(q_d, 0) ≈ (0.016, 0.029) N·m, well inside the limits. That fixed point puts the tip
    0.028 mm from the target, so the bound asserted is 0.05 mm (the paper reports
    0.071, 0.038 mm for its unconstrained MPC).
    """
    limit = 0.1
    mpc = ConstrainedMPC(dyn, dt=DT, tau_min=-limit, tau_max=limit)
    res = softmpc.simulate(dyn, mpc, softmpc.paper_ramp, 3.0, physics_dt=PHYSICS_DT)
    assert np.max(np.abs(res.tau)) <= limit
    assert np.max(np.abs(res.tau[:5])) == limit  # the 0.1 rad step at t = 0 saturates
    tip_error_mm = np.linalg.norm(res.tip[-1] - res.tip_ref[-1]) * 1e3
    assert tip_error_mm < 0.05

    q_d = softmpc.paper_ramp(3.0)
    analytic = softmpc.AnalyticMPC(dyn, dt=DT)

    def residual(q):
        return analytic(3.0, q, np.zeros(2), lambda t: q_d) - dyn.bias(q, np.zeros(2))

    fixed_point = fsolve(residual, q_d, xtol=1e-12)
    np.testing.assert_allclose(res.q[-1], fixed_point, atol=1e-7)


def test_warm_start_is_the_shifted_solution(dyn, rng):
    weights = {"psi_q": (800.0, 100.0, 50.0), "psi_tau": (5.0, 0.1, 0.1)}
    mpc = ConstrainedMPC(
        dyn, dt=DT, horizon=3, control_horizon=3, tau_min=-0.1, tau_max=0.1, **weights
    )
    q, dq = random_state(rng)
    mpc(0.0, q, dq, random_reference(rng))
    planned = mpc.last_inputs
    assert planned.shape == (3, 2)
    np.testing.assert_array_equal(mpc._warm, np.concatenate((planned[1:], planned[-1:])).ravel())
    np.testing.assert_allclose(planned.ravel(), mpc._box.qp.results.x, atol=1e-6)  # solver's own
    mpc.reset()
    assert mpc._warm is None
    assert mpc.last_objective is None


def _fake_solver(status, x):
    class FakeQP:
        def __init__(self, *args):
            self.settings = SimpleNamespace()
            info = SimpleNamespace(status=status, iter=7, pri_res=1.5, dua_res=2.5)
            self.results = SimpleNamespace(info=info, x=np.asarray(x), z=np.zeros(4))

        def init(self, *args, **kwargs):
            pass

        def update(self, *args, **kwargs):
            pass

        def solve(self, *args):
            pass

    return SimpleNamespace(
        dense=SimpleNamespace(QP=FakeQP),
        InitialGuess=proxqp.InitialGuess,
        QPSolverOutput=proxqp.QPSolverOutput,
    )


def test_solver_failure_raises(dyn, monkeypatch):
    mpc = ConstrainedMPC(dyn, dt=DT, tau_min=-0.1, tau_max=0.1)
    status = proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED
    monkeypatch.setattr(mpc._box, "_proxqp", _fake_solver(status, np.zeros(4)))
    with pytest.raises(SolverError, match="PROXQP_MAX_ITER_REACHED after 7 iterations"):
        mpc(0.0, np.zeros(2), np.zeros(2), lambda t: np.full(2, 0.1))


def test_answer_outside_the_limits_raises(dyn, monkeypatch):
    """A 'solved' answer 0.05 N·m beyond the limit, at an interior optimum, is refused."""
    mpc = ConstrainedMPC(dyn, dt=DT, tau_min=-1.0, tau_max=1.0)
    status = proxqp.QPSolverOutput.PROXQP_SOLVED
    monkeypatch.setattr(mpc._box, "_proxqp", _fake_solver(status, [1.05, 0.0, 0.0, 0.0]))
    with pytest.raises(SolverError, match=r"input 0 = 1\.05 N·m is 0\.05 N·m outside"):
        mpc(0.0, np.zeros(2), np.zeros(2), lambda t: np.zeros(2))


def test_validation(dyn):
    with pytest.raises(InvalidParameterError, match=r"tau_min must be < tau_max .*\[0\.1, 0\.1\]"):
        ConstrainedMPC(dyn, tau_min=0.1, tau_max=0.1)
    with pytest.raises(ShapeError, match=r"tau_max must be a scalar or have shape \(2,\).*\(3,\)"):
        ConstrainedMPC(dyn, tau_min=-0.1, tau_max=(0.1, 0.1, 0.1))
    with pytest.raises(NonFiniteError, match="tau_min must be finite"):
        ConstrainedMPC(dyn, tau_min=-np.inf, tau_max=0.1)
    with pytest.raises(InvalidParameterError, match="eps_abs must be > 0"):
        ConstrainedMPC(dyn, tau_min=-0.1, tau_max=0.1, eps_abs=0.0)
    with pytest.raises(TypeError, match="tau_min"):
        ConstrainedMPC(dyn)  # type: ignore[call-arg]
    mpc = ConstrainedMPC(dyn, tau_min=-0.1, tau_max=(0.1, 0.2))
    assert "tau_max=[0.1, 0.2]" in repr(mpc)
