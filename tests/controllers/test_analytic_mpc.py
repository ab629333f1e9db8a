"""The paper's analytic MPC (eqs. 6-29, errata 4-7): closed form, prediction, weights, eq. (48)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

import softmpc
from softmpc.controllers.prediction import TaylorPrediction, acceleration_coefficients
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    NonFiniteError,
    ShapeError,
    SoftMPCTypeError,
)

DT = 1e-3


@pytest.fixture(scope="module")
def dyn() -> softmpc.CurvatureDynamics:
    return softmpc.CurvatureDynamics(softmpc.PAPER_ARM)


def random_state(rng: np.random.Generator, n: int = 2) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-0.6, 0.6, n), rng.uniform(-2.0, 2.0, n)


def random_reference(rng: np.random.Generator, n: int = 2):
    """A smooth reference with random offset, amplitude and frequency, t -> (n,)."""
    offset, amp = rng.uniform(-0.5, 0.5, n), rng.uniform(0.0, 0.3, n)
    omega, phase = rng.uniform(1.0, 20.0, n), rng.uniform(0.0, 2 * np.pi, n)
    return lambda t: offset + amp * np.sin(omega * t + phase)


def objective(mpc: softmpc.AnalyticMPC, q, dq, inputs, desired) -> float:
    """Objective (16) evaluated from the controller's own prediction (eqs. 7, 13)."""
    err = (mpc.predict(q, dq, inputs) - desired).reshape(-1)
    tq, tt = mpc.psi_q @ err, mpc.psi_tau @ np.reshape(inputs, -1)
    return float(tq @ tq + tt @ tt)


def future_references(reference, t: float, p: int) -> np.ndarray:
    return np.array([reference(t + j * DT) for j in range(1, p + 1)])


def random_spd(rng: np.random.Generator, size: int, scale: float) -> np.ndarray:
    root = rng.normal(size=(size, size))
    return scale * (root @ root.T / size + 0.5 * np.eye(size))


def brute_force(mpc: softmpc.AnalyticMPC, q, dq, desired) -> np.ndarray:
    """Minimise objective (16) numerically over T on the controller's prediction model."""
    m, n = mpc.prediction.control_horizon, mpc.n

    def residual(x):
        err = (mpc.predict(q, dq, x.reshape(m, n)) - desired).reshape(-1)
        return np.concatenate([mpc.psi_q @ err, mpc.psi_tau @ x])

    result = least_squares(
        residual, np.zeros(m * n), jac="3-point", x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15
    )
    return result.x.reshape(m, n)


# ---- the closed form against brute-force minimisation of objective (16) ------------------


@pytest.mark.parametrize(("p", "m"), [(2, 2), (5, 3), (10, 1)])
def test_closed_form_minimises_objective(dyn, rng, p, m):
    psi_q = rng.uniform(50.0, 900.0, p)
    psi_tau = rng.uniform(0.05, 5.0, m)
    mpc = softmpc.AnalyticMPC(
        dyn, dt=DT, horizon=p, control_horizon=m, psi_q=psi_q, psi_tau=psi_tau
    )
    for _ in range(3):
        q, dq = random_state(rng)
        reference = random_reference(rng)
        t = float(rng.uniform(0.0, 3.0))
        tau = mpc(t, q, dq, reference)
        desired = future_references(reference, t, p)

        best = brute_force(mpc, q, dq, desired)
        np.testing.assert_allclose(tau, best[0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(
            mpc.last_objective, objective(mpc, q, dq, best, desired), rtol=1e-9
        )


def test_closed_form_with_full_weight_matrices(dyn, rng):
    p, m = 3, 2
    psi_q, psi_tau = random_spd(rng, 2 * p, 300.0), random_spd(rng, 2 * m, 1.0)
    mpc = softmpc.AnalyticMPC(dyn, horizon=p, control_horizon=m, psi_q=psi_q, psi_tau=psi_tau)
    q, dq = random_state(rng)
    reference = random_reference(rng)
    tau = mpc(0.2, q, dq, reference)
    best = brute_force(mpc, q, dq, future_references(reference, 0.2, p))
    np.testing.assert_allclose(tau, best[0], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("n", [1, 3])
def test_closed_form_for_other_segment_counts(rng, n):
    seg = softmpc.Segment(length=0.05, mass=0.015, stiffness=0.06, damping=0.003)
    model = softmpc.CurvatureDynamics(softmpc.SoftArm(segments=(seg,) * n))
    mpc = softmpc.AnalyticMPC(
        model, horizon=4, control_horizon=2, psi_q=(800, 400, 200, 100), psi_tau=(5, 0.1)
    )
    q, dq = random_state(rng, n)
    reference = random_reference(rng, n)
    tau = mpc(0.0, q, dq, reference)
    best = brute_force(mpc, q, dq, future_references(reference, 0.0, 4))
    assert tau.shape == (n,)
    # 1e-8: the brute force stops within ~2e-9 of the optimum here (M's condition number is
    # ~1e3-1e4 for three segments); the closed form itself is exact to round-off.
    np.testing.assert_allclose(tau, best[0], rtol=1e-8, atol=1e-12)


def test_input_is_gain_times_eq24_error(dyn, rng):
    """τ(k) = k_mpc E(k+1|k) with E = Q_d − I_a q − I_b q̇ + Δt² A𝐌H (eqs. 24, 27-28)."""
    mpc = softmpc.AnalyticMPC(
        dyn, horizon=5, control_horizon=3, psi_q=[800, 400, 300, 200, 100], psi_tau=[5, 1, 0.1]
    )
    q, dq = random_state(rng)
    reference = random_reference(rng)
    tau = mpc(1.0, q, dq, reference)
    M, h = dyn.mass_matrix_and_bias(q, dq)
    pred = mpc.prediction
    big_minv = np.kron(np.eye(3), np.linalg.inv(M))
    error = (
        future_references(reference, 1.0, 5).reshape(-1)
        - pred.position @ q
        - pred.velocity @ dq
        + pred.acceleration @ big_minv @ np.tile(h, 3)
    )
    # The paper's gain, eqs. (21), (26), (28), built literally with the explicit inverse.
    g = mpc.psi_q @ pred.acceleration @ big_minv
    big_p = g.T @ g + mpc.psi_tau.T @ mpc.psi_tau
    literal_gain = np.linalg.solve(big_p, g.T @ mpc.psi_q)[:2]
    np.testing.assert_allclose(mpc.gain(q, dq), literal_gain, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(mpc.last_gain, literal_gain, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(tau, literal_gain @ error, rtol=1e-8, atol=1e-12)


def test_dead_beat_limit_as_input_weight_vanishes(dyn, rng):
    """With Ψ_τ → 0 the first-step prediction q(k+1|k) reaches q_d(k+1) (p = m = 2)."""
    q, dq = random_state(rng)
    reference = random_reference(rng)
    target = reference(DT)
    errors = []
    for scale in [1.0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6]:
        mpc = softmpc.AnalyticMPC(dyn, psi_tau=(5.0 * scale, 0.1 * scale))
        tau = mpc(0.0, q, dq, reference)
        # only τ(k) acts on q(k+1|k); the second block is irrelevant to the first step
        first = mpc.predict(q, dq, np.vstack([tau, np.zeros(2)]))[0]
        errors.append(np.linalg.norm(first - target))
    errors = np.array(errors)
    free = np.linalg.norm(q + DT * dq - target)
    assert np.all(np.diff(errors) < 0.0), errors
    assert errors[0] > 1e-6 * free  # the paper's weights are not dead-beat
    np.testing.assert_allclose(errors[-1], 0.0, atol=1e-9 * free)


def test_paper_weights_leave_a_first_step_error(dyn):
    """The paper's weights leave a first-step predicted error on the ramp's 0.1 rad step."""
    mpc = softmpc.AnalyticMPC(dyn)
    tau = mpc(0.0, np.zeros(2), np.zeros(2), lambda t: np.full(2, 0.1))
    first = mpc.predict(np.zeros(2), np.zeros(2), np.vstack([tau, tau]))[0]
    assert np.all(first > 0.0)
    assert np.all(first < 0.1)


# ---- weights ------------------------------------------------------------------------


def test_full_matrices_equal_per_step_sequences(dyn, rng):
    seq_q, seq_tau = (800.0, 300.0, 100.0), (5.0, 0.1)
    by_sequence = softmpc.AnalyticMPC(
        dyn, horizon=3, control_horizon=2, psi_q=seq_q, psi_tau=seq_tau
    )
    by_matrix = softmpc.AnalyticMPC(
        dyn,
        horizon=3,
        control_horizon=2,
        psi_q=np.diag(np.repeat(seq_q, 2)),
        psi_tau=np.diag(np.repeat(seq_tau, 2)),
    )
    np.testing.assert_array_equal(by_sequence.psi_q, by_matrix.psi_q)
    np.testing.assert_array_equal(by_sequence.psi_tau, by_matrix.psi_tau)
    q, dq = random_state(rng)
    reference = random_reference(rng)
    np.testing.assert_allclose(
        by_sequence(0.1, q, dq, reference), by_matrix(0.1, q, dq, reference), rtol=1e-13
    )
    np.testing.assert_allclose(by_sequence.last_objective, by_matrix.last_objective, rtol=1e-13)


def test_paper_weights_are_eq51(dyn):
    mpc = softmpc.AnalyticMPC(dyn)
    np.testing.assert_array_equal(np.diag(mpc.psi_q), [800.0, 800.0, 100.0, 100.0])
    np.testing.assert_array_equal(np.diag(mpc.psi_tau), [5.0, 5.0, 0.1, 0.1])
    np.testing.assert_array_equal(mpc.psi_q, np.diag(np.diag(mpc.psi_q)))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (
            {"psi_q": (800.0, 100.0, 50.0)},
            ShapeError,
            r"psi_q must have one weight per prediction step \(p\), shape \(2,\), "
            r"or be a \(4, 4\) matrix, got shape \(3,\)",
        ),
        (
            {"psi_tau": (5.0,)},
            ShapeError,
            r"psi_tau .* shape \(2,\), or be a \(4, 4\) matrix, got shape \(1,\)",
        ),
        ({"psi_q": np.eye(3)}, ShapeError, r"psi_q .*got shape \(3, 3\)"),
        (
            {"psi_tau": (5.0, -0.1)},
            InvalidParameterError,
            r"psi_tau entries must be > 0, got \[5.0, -0.1\]",
        ),
        ({"psi_q": (800.0, 0.0)}, InvalidParameterError, r"psi_q entries must be > 0"),
        ({"psi_q": (800.0, np.nan)}, NonFiniteError, r"psi_q must be finite"),
        ({"psi_tau": np.full((4, 4), np.inf)}, NonFiniteError, r"psi_tau must be finite"),
        (
            {"psi_q": np.triu(np.ones((4, 4))) + np.eye(4)},
            InvalidParameterError,
            r"psi_q must be a symmetric matrix",
        ),
        (
            {"psi_tau": np.diag([1.0, 1.0, 1.0, -1.0])},
            InvalidParameterError,
            r"psi_tau must be positive definite, got smallest eigenvalue -1",
        ),
        ({"psi_q": ("high", "low")}, SoftMPCTypeError, r"psi_q must be numeric"),
        (
            {"horizon": 2, "control_horizon": 3, "psi_tau": (5.0, 0.1, 0.1)},
            InvalidParameterError,
            r"control_horizon must be <= horizon \(m <= p\), got m = 3 and p = 2",
        ),
        ({"horizon": 0}, InvalidParameterError, r"horizon must be an integer >= 1, got 0"),
        ({"dt": -1e-3}, InvalidParameterError, r"dt must be > 0 \[s\], got -0.001"),
    ],
)
def test_invalid_parameters_raise(dyn, kwargs, error, match):
    with pytest.raises(error, match=match):
        softmpc.AnalyticMPC(dyn, **kwargs)


def test_invalid_model_and_reference_raise(dyn):
    with pytest.raises(
        SoftMPCTypeError, match=r"dyn must be a CurvatureDynamics .*got PAPER_ARM|got SoftArm"
    ):
        softmpc.AnalyticMPC(softmpc.PAPER_ARM)
    mpc = softmpc.AnalyticMPC(dyn)
    with pytest.raises(
        ControllerError,
        match=r"reference at t = 0.001 s: reference\(t\) must have shape \(2,\), got \(3,\)",
    ):
        mpc(0.0, np.zeros(2), np.zeros(2), lambda t: np.zeros(3))
    with pytest.raises(
        ControllerError, match=r"reference at t = 0.002 s: reference\(t\) must be finite"
    ):
        mpc(
            0.0,
            np.zeros(2),
            np.zeros(2),
            lambda t: np.zeros(2) if t < 0.0015 else np.full(2, np.nan),
        )
    with pytest.raises(ShapeError, match=r"q must have shape \(2,\), got \(3,\)"):
        mpc(0.0, np.zeros(3), np.zeros(2), lambda t: np.zeros(2))
    with pytest.raises(ShapeError, match=r"inputs must have shape \(2, 2\), got \(2,\)"):
        mpc.predict(np.zeros(2), np.zeros(2), np.zeros(2))


def test_non_finite_state_raises(dyn):
    mpc = softmpc.AnalyticMPC(dyn)
    with pytest.raises(NonFiniteError, match=r"dq must be finite"):
        mpc(0.0, np.zeros(2), np.array([0.0, np.nan]), lambda t: np.zeros(2))


def test_reset_and_last_values(dyn):
    mpc = softmpc.AnalyticMPC(dyn)
    assert mpc.last_objective is None
    assert mpc.last_gain is None
    mpc(0.0, np.zeros(2), np.zeros(2), lambda t: np.full(2, 0.1))
    assert isinstance(mpc.last_objective, float)
    assert mpc.last_objective > 0.0
    mpc.reset()
    assert mpc.last_objective is None
    assert mpc.last_gain is None
    assert mpc.model is dyn
    assert mpc.dt == DT


# ---- the prediction model (eqs. 7-12, erratum 4, held last input) -----------------


def stepped_prediction(q, dq, ddq, p: int, dt: float) -> np.ndarray:
    """Exact integration of piecewise-constant accelerations, the last one held (p > m)."""
    out = []
    for j in range(p):
        a = ddq[min(j, len(ddq) - 1)]
        q = q + dt * dq + 0.5 * dt**2 * a
        dq = dq + dt * a
        out.append(q)
    return np.array(out)


@pytest.mark.parametrize(("p", "m"), [(1, 1), (2, 2), (5, 3), (7, 1), (6, 6)])
def test_prediction_matches_direct_taylor_sum(rng, p, m):
    dt = 2e-3
    pred = TaylorPrediction(3, dt, p, m)
    q, dq, ddq = rng.normal(size=3), rng.normal(size=3), 100.0 * rng.normal(size=(m, 3))
    np.testing.assert_allclose(
        pred.predict(q, dq, ddq), stepped_prediction(q, dq, ddq, p, dt), rtol=1e-12, atol=1e-15
    )
    assert pred.position.shape == (3 * p, 3)
    assert pred.velocity.shape == (3 * p, 3)
    assert pred.acceleration.shape == (3 * p, 3 * m)


def test_controller_prediction_is_frozen_model(dyn, rng):
    """predict() uses M⁻¹ and h at the current state for every step (erratum 5)."""
    mpc = softmpc.AnalyticMPC(dyn, horizon=3, control_horizon=2, psi_q=(1, 1, 1), psi_tau=(1, 1))
    q, dq = random_state(rng)
    inputs = rng.normal(scale=0.05, size=(2, 2))
    M, h = dyn.mass_matrix_and_bias(q, dq)
    a0, a1 = np.linalg.solve(M, inputs[0] - h), np.linalg.solve(M, inputs[1] - h)
    q1 = q + DT * dq + 0.5 * DT**2 * a0
    q2 = q1 + DT * (dq + DT * a0) + 0.5 * DT**2 * a1
    q3 = q2 + DT * (dq + DT * (a0 + a1)) + 0.5 * DT**2 * a1  # last input held
    np.testing.assert_allclose(mpc.predict(q, dq, inputs), [q1, q2, q3], rtol=1e-12, atol=1e-15)


def test_coefficients_analytic_form():
    """For p = m: the printed eq. (12); for p > m the last column is (i − m + 1)²/2."""
    p = 6
    square = acceleration_coefficients(p, p)
    i, j = np.meshgrid(np.arange(1, p + 1), np.arange(1, p + 1), indexing="ij")
    printed = np.where(j <= i, (2 * (i - j) + 1) / 2.0, 0.0)  # eq. (12), column j = 1..m
    np.testing.assert_array_equal(square, printed)
    m = 3
    held = acceleration_coefficients(p, m)
    np.testing.assert_array_equal(held[:, : m - 1], printed[:, : m - 1])
    rows = np.arange(1, p + 1)
    np.testing.assert_array_equal(held[:, m - 1], np.maximum(rows - m + 1, 0) ** 2 / 2.0)
    # constant acceleration: every row sums to i²/2 (q = ½ a t²)
    np.testing.assert_array_equal(held.sum(axis=1), rows**2 / 2.0)


# ---- eq. (48) -------------------------------------------------------------------------


def test_stability_eigenvalues_from_symmetric_part(dyn, rng):
    """With general (non-Kronecker) weights M⁻¹ k_mpc I_b is not symmetric: eq. (48) then
    needs the eigenvalues of its symmetric part, which are real."""
    mpc = softmpc.AnalyticMPC(dyn, psi_q=random_spd(rng, 4, 300.0), psi_tau=random_spd(rng, 4, 1.0))
    for _ in range(5):
        q, dq = random_state(rng)
        M, _ = dyn.mass_matrix_and_bias(q, dq)
        x = np.linalg.inv(M) @ mpc.gain(q, dq) @ mpc.prediction.velocity
        assert np.linalg.norm(x - x.T) > 1e-3 * np.linalg.norm(x)
        expected = np.sort(np.linalg.eigvals(0.5 * (x + x.T)).real)
        eig = mpc.stability_eigenvalues(q, dq)
        assert eig.dtype == np.float64
        assert eig.shape == (2,)
        np.testing.assert_allclose(eig, expected, rtol=1e-8)


def test_eq48_matrix_is_symmetric_for_per_step_weights(dyn, rng):
    """With Ψ's of the form diag(ψ) ⊗ I_n (the paper's eq. 51), M⁻¹ k_mpc I_b is a matrix
    function of M, hence symmetric, and eq. (48)'s eigenvalues are its own."""
    mpc = softmpc.AnalyticMPC(
        dyn, horizon=4, control_horizon=3, psi_q=(800, 300, 200, 100), psi_tau=(5, 1, 0.1)
    )
    q, dq = random_state(rng)
    M, _ = dyn.mass_matrix_and_bias(q, dq)
    x = np.linalg.inv(M) @ mpc.gain(q, dq) @ mpc.prediction.velocity
    np.testing.assert_allclose(x, x.T, rtol=1e-8, atol=1e-8 * np.abs(x).max())
    np.testing.assert_allclose(
        mpc.stability_eigenvalues(q, dq), np.sort(np.linalg.eigvals(x).real), rtol=1e-8
    )


# ---- closed loop: the paper's comparison (Sec. IV), asserted as a comparison ---------------


@pytest.fixture(scope="module")
def paper_runs(dyn) -> dict[tuple[str, str], softmpc.SimulationResult]:
    """MPC (eq. 51) and PID (Table II) on the ramp (50) and sine (52) scenarios, 3 s each."""
    references = {"ramp": softmpc.paper_ramp, "sine": softmpc.paper_sine}
    controllers = {"MPC": lambda: softmpc.AnalyticMPC(dyn), "PID": lambda: softmpc.PID()}
    return {
        (scenario, name): softmpc.simulate(dyn, make(), reference, t_final=3.0)
        for scenario, reference in references.items()
        for name, make in controllers.items()
    }


@pytest.mark.slow
def test_ramp_final_tip_error_mpc_below_pid(paper_runs):
    final = {
        name: np.abs(paper_runs["ramp", name].tip[-1] - paper_runs["ramp", name].tip_ref[-1])
        for name in ("MPC", "PID")
    }
    assert final["MPC"][0] < final["PID"][0]  # x
    assert final["MPC"][1] < final["PID"][1]  # y


@pytest.mark.slow
def test_sine_rms_curvature_error_mpc_below_pid(paper_runs):
    rms = {
        name: np.sqrt(
            np.mean((paper_runs["sine", name].q - paper_runs["sine", name].q_ref) ** 2, axis=0)
        )
        for name in ("MPC", "PID")
    }
    assert np.all(rms["MPC"] < rms["PID"]), rms


@pytest.mark.slow
def test_closed_loop_records_objective_and_settles_at_predicted_offset(dyn, paper_runs):
    """The MPC's final state is the loop's equilibrium: the input penalty ‖Ψ_τ T‖² leaves a
    static offset (τ = k_mpc E balances h(q, 0) below q_d), which the run reaches by t = 3 s."""
    run = paper_runs["ramp", "MPC"]
    assert run.objective is not None
    assert np.all(np.isfinite(run.objective))
    mpc = softmpc.AnalyticMPC(dyn)
    q_final, dq_final = run.q[-1], run.dq[-1]
    tau = mpc(run.t[-1], q_final, np.zeros(2), softmpc.paper_ramp)
    # at rest the law balances the model's static load: residual far below the load itself
    static = dyn.bias(q_final, np.zeros(2))
    np.testing.assert_allclose(tau, static, rtol=1e-3)
    assert np.all(q_final < run.q_ref[-1])  # offset is below the reference (effort penalty)
    assert np.max(np.abs(dq_final)) < 1e-6
