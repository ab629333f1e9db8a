"""NonlinearMPC: its converged RTI against a brute-force minimisation, constraints, fallback,
closed loops (drop-in ramp, tip target, obstacle, pressure lag) and bad input."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from scipy.optimize import minimize

from softmpc import (
    PAPER_ARM,
    AnalyticMPC,
    CurvatureDynamics,
    NonlinearMPC,
    Plant,
    PressureLag,
    SoftArm,
    load_arm,
    simulate,
)
from softmpc.controllers import CONTROLLERS, plant_controller
from softmpc.controllers.nonlinear_mpc import (
    Circle,
    HalfPlane,
    discrete_step,
    ocp_constraints,
    ocp_cost,
    rollout,
)
from softmpc.controllers.nonlinear_mpc.problem import node_jacobians, shooting_sensitivities
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    ShapeError,
    SoftMPCTypeError,
)
from softmpc.model._dynamics_core import condense
from softmpc.model.kinematics import point_positions, tip_position
from softmpc.references import constant, paper_ramp

DT = 1e-3
MODELS = __import__("pathlib").Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def dyn() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


def _brute_force(ocp, bounds=None) -> tuple[np.ndarray, float]:
    """argmin over U of ocp_cost with X the rollout of U: SLSQP on finite differences,
    knowing nothing of the SQP (no sensitivities, no condensing, no QP)."""
    N, nu = ocp.N, ocp.u_prev.shape[0]

    def cost(flat: np.ndarray) -> float:
        U = flat.reshape(N, nu)
        return ocp_cost(ocp, rollout(ocp, U), U)

    result = minimize(
        cost,
        np.tile(ocp.u_prev, N),
        method="SLSQP",
        jac="3-point",
        bounds=bounds,
        options={"maxiter": 2000, "ftol": 1e-16},
    )
    return result.x.reshape(N, nu), float(result.fun)


def test_the_converged_rti_is_the_minimiser_of_the_cost(dyn) -> None:
    """Repeated SQP iterations on a frozen problem converge to the U that minimises
    ocp_cost over the rollout (N = 5), found here by SLSQP without any of the solver."""
    mpc = NonlinearMPC(dyn, horizon=5)
    ocp = mpc.ocp(0.0, [0.1, 0.05], [0.2, -0.1], constant([0.3, 0.4]))
    solution = mpc.solve_converged(ocp, max_iter=50, tol=1e-10)
    assert solution.status == "converged"
    U, cost = _brute_force(ocp)
    np.testing.assert_allclose(solution.U, U, rtol=0.0, atol=1e-6 * np.abs(U).max())
    np.testing.assert_allclose(solution.cost, cost, rtol=1e-9)
    # At convergence the nodes are the rollout of U (the gaps are closed).
    np.testing.assert_allclose(solution.X, rollout(ocp, solution.U), rtol=0, atol=1e-10)


def test_the_converged_rti_in_tip_mode_with_an_active_box(dyn) -> None:
    target = tip_position([0.4, 0.3], PAPER_ARM)
    mpc = NonlinearMPC(dyn, horizon=5, tip_target=target, u_min=-0.05, u_max=0.05)
    ocp = mpc.ocp(0.0, [0.0, 0.0], [0.0, 0.0])
    solution = mpc.solve_converged(ocp)
    assert solution.status == "converged"
    U, cost = _brute_force(ocp, bounds=[(-0.05, 0.05)] * 10)
    assert np.isclose(np.abs(solution.U).max(), 0.05)  # the box is active
    np.testing.assert_allclose(solution.U, U, rtol=0.0, atol=1e-6 * 0.05)
    np.testing.assert_allclose(solution.cost, cost, rtol=1e-8)


@pytest.mark.parametrize("plant_kind", ["torque", "pressure"])
def test_the_shooting_sensitivities_are_the_derivatives_of_the_step(dyn, rng, plant_kind) -> None:
    plant = Plant(dyn) if plant_kind == "torque" else Plant(dyn, PressureLag())
    mpc = NonlinearMPC(plant, horizon=3)
    nx, nu = 2 * plant.n + plant.n_z, plant.n_u
    x = np.concatenate((rng.uniform(-0.5, 0.5, 2), rng.uniform(-1, 1, 2), rng.uniform(0, 9e4, 2)))
    x = x[:nx]
    u = rng.uniform(0.0, 0.05, 2) if plant_kind == "torque" else rng.uniform(1e4, 1e5, 2)
    ocp = mpc.ocp(0.0, x[:2], x[2:4], constant([0.1, 0.1]), z=x[4:] if nx > 4 else None)
    F, Fx, Fu = shooting_sensitivities(plant, ocp.step_matrix, x[None, :], u[None, :])
    np.testing.assert_allclose(F[0], discrete_step(ocp, x, u), rtol=1e-13, atol=1e-13)
    for target, base, size, of in ((Fx[0], x, nx, "x"), (Fu[0], u, nu, "u")):
        for i in range(size):
            step = 1e-6 * max(1.0, abs(base[i]))
            up, down = base.copy(), base.copy()
            up[i] += step
            down[i] -= step
            if of == "x":
                column = (discrete_step(ocp, up, u) - discrete_step(ocp, down, u)) / (2 * step)
            else:
                column = (discrete_step(ocp, x, up) - discrete_step(ocp, x, down)) / (2 * step)
            np.testing.assert_allclose(
                target[:, i], column, rtol=1e-5, atol=1e-6 * np.abs(column).max()
            )


@pytest.mark.parametrize("segments", [1, 2, 3])
def test_the_compiled_node_jacobians_are_the_per_node_derivatives(rng, segments) -> None:
    arm = SoftArm(segments=[PAPER_ARM.segments[i % 2] for i in range(segments)])
    compiled = Plant(CurvatureDynamics(arm, backend="compiled"))
    reference = Plant(CurvatureDynamics(arm, backend="numpy"))
    n = segments
    X = np.hstack((rng.uniform(-0.6, 0.6, (7, n)), rng.uniform(-2.0, 2.0, (7, n))))
    U = rng.uniform(-0.05, 0.05, (7, n))
    fast = node_jacobians(compiled, X, U)
    for k in range(X.shape[0]):
        f, A, B = reference.derivative_jacobians(X[k], U[k])
        for value, expected in zip(fast, (f, A, B), strict=True):
            np.testing.assert_allclose(value[k], expected, rtol=1e-9, atol=1e-9)


def test_the_compiled_node_jacobians_refuse_a_mass_matrix_that_fails(dyn) -> None:
    plant = Plant(CurvatureDynamics(PAPER_ARM, backend="compiled"))
    X = np.array([[0.1, 0.1, 0.0, 0.0], [np.inf, 0.1, 0.0, 0.0]])
    f, A, _ = node_jacobians(plant, X, np.zeros((2, 2)))
    assert np.isfinite(f[0]).all()
    assert np.isnan(A[1, 2:]).all()  # NaN in, NaN out
    with pytest.raises(ValueError, match=r"X must have shape \(N, 4\)"):
        plant.dynamics.backend.core.node_jacobians(X[:, :3], np.zeros((2, 2)))


def test_the_compiled_condensing_is_the_recursion(rng) -> None:
    N, nx, nu = 6, 4, 2
    Fx = np.eye(nx) + 0.1 * rng.standard_normal((N, nx, nx))
    Fu, gaps = rng.standard_normal((N, nx, nu)), rng.standard_normal((N, nx))
    c0 = rng.standard_normal(nx)
    expected = np.zeros((N + 1, nx, 1 + N * nu))
    expected[0, :, 0] = c0
    for k in range(N):  # written out: Δx_{k+1} = Fx Δx_k + Fu Δu_k + d_k
        expected[k + 1] = Fx[k] @ expected[k]
        expected[k + 1, :, 0] += gaps[k]
        expected[k + 1, :, 1 + k * nu : 1 + (k + 1) * nu] += Fu[k]
    np.testing.assert_allclose(condense(Fx, Fu, gaps, c0), expected, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("tip", [False, True], ids=["curvature", "tip"])
def test_the_step_is_the_same_on_the_compiled_and_the_numpy_backend(tip) -> None:
    """The compiled node Jacobians and condensing against the NumPy backend's per-node
    derivatives and the NumPy recursion, through the controller."""
    commands = []
    for backend in ("compiled", "numpy"):
        dyn = CurvatureDynamics(PAPER_ARM, backend=backend)
        settings = {"tip_target": tip_position([0.3, 0.4], PAPER_ARM)} if tip else {}
        mpc = NonlinearMPC(dyn, dt=DT, **settings)
        result = simulate(dyn, mpc, paper_ramp, 0.05)
        commands.append(result.tau)
    np.testing.assert_allclose(commands[0], commands[1], rtol=1e-8, atol=1e-10)


def test_the_discretisation_follows_the_plant_over_the_horizon(dyn) -> None:
    """The rollout of a held command against the plant's own integrator: 100 ms, 20 steps
    of 5 ms; within 1 mrad (docs/control.md gives the measured error)."""
    mpc = NonlinearMPC(dyn)
    ocp = mpc.ocp(0.0, [0.2, 0.1], [0.0, 0.0], constant([0.2, 0.1]))
    U = np.tile([0.02, 0.01], (20, 1))
    X = rollout(ocp, U)

    class Held:
        def __call__(self, t, q, dq, reference):
            return np.array([0.02, 0.01])

        def reset(self) -> None:
            pass

    result = simulate(dyn, Held(), constant([0, 0]), 0.1, q0=[0.2, 0.1], dq0=[0.0, 0.0])
    np.testing.assert_allclose(X[-1, :2], result.q[-1], rtol=0.0, atol=1e-3)


def test_the_box_holds_exactly_and_the_tip_reaches_its_target(dyn) -> None:
    target = tip_position([0.5, 0.5], PAPER_ARM)
    mpc = NonlinearMPC(dyn, tip_target=target, u_min=-0.1, u_max=0.1)
    result = simulate(dyn, mpc, constant([0.0, 0.0]), 0.2)
    assert result.tau.max() <= 0.1
    assert result.tau.min() >= -0.1
    assert result.tau.max() == 0.1  # the box is used
    np.testing.assert_allclose(result.tip[-1], target, rtol=0.0, atol=1e-5)
    assert mpc.last_status == "solved"
    assert mpc.fallback_count == 0


def test_the_arm_keeps_out_of_an_obstacle_between_start_and_target(dyn) -> None:
    """Without the obstacle the straight path's segment ends cross the circle; with it they
    keep out of it to a tolerance (constraints at the 5 ms nodes, linearised) and the tip
    still reaches the target."""
    target = tip_position([0.5, 0.5], PAPER_ARM)
    centre, radius = np.array([0.04, 0.134]), 0.006  # on the free path of the tip

    def clearance(result) -> float:
        ends = np.array([point_positions(q, PAPER_ARM) for q in result.q])
        return float((np.hypot(*(ends - centre).transpose(2, 0, 1)) - radius).min())

    free = NonlinearMPC(dyn, tip_target=target, u_min=-0.1, u_max=0.1)
    assert clearance(simulate(dyn, free, constant([0, 0]), 0.15)) < -0.005
    kept = NonlinearMPC(
        dyn, tip_target=target, u_min=-0.1, u_max=0.1, obstacles=[Circle(centre, radius)]
    )
    result = simulate(dyn, kept, constant([0, 0]), 0.25)
    assert clearance(result) > -5e-4
    np.testing.assert_allclose(result.tip[-1], target, rtol=0.0, atol=1e-4)
    assert kept.fallback_count == 0


def test_a_half_plane_and_curvature_bounds_hold(dyn) -> None:
    mpc = NonlinearMPC(dyn, q_max=[0.25, 0.3], obstacles=[HalfPlane(np.array([-1.0, 0.0]), -0.03)])
    result = simulate(dyn, mpc, constant([0.6, 0.6]), 0.3)
    assert result.q[:, 0].max() <= 0.25 + 2e-3
    assert result.q[:, 1].max() <= 0.3 + 2e-3
    ends = np.array([point_positions(q, PAPER_ARM) for q in result.q])
    assert ends[..., 0].max() <= 0.03 + 5e-4
    values = ocp_constraints(
        mpc.ocp(0.3, result.q[-1], result.dq[-1], constant([0.6, 0.6])), mpc.last_states
    )
    assert values.shape == (20, 2 + 2)
    assert values.min() > -1e-3


def test_an_infeasible_state_constraint_is_relaxed_and_reported(dyn, caplog) -> None:
    """The state starts beyond q_max: the slack keeps the QP feasible, the loop goes on,
    the status says so and the arm is brought back inside."""
    mpc = NonlinearMPC(dyn, q_max=0.1)
    with caplog.at_level(logging.INFO, logger="softmpc.controllers.nonlinear_mpc.controller"):
        result = simulate(dyn, mpc, constant([0.0, 0.0]), 0.1, q0=[0.3, 0.3], dq0=[0.0, 0.0])
    assert "a state constraint is relaxed" in caplog.text
    assert mpc.slack_count > 0
    assert mpc.fallback_count == 0
    assert result.q[-1].max() <= 0.1 + 1e-3


def test_a_failed_qp_falls_back_to_the_previous_plan_shifted(dyn, caplog) -> None:
    mpc = NonlinearMPC(dyn, u_min=-0.1, u_max=0.1)
    q, dq = np.array([0.1, 0.1]), np.zeros(2)
    mpc(0.0, q, dq, paper_ramp)
    plan = mpc.last_plan.copy()
    assert mpc.last_status == "solved"
    mpc.solver.qp_max_iter = 1  # the next QP cannot be solved in one iteration
    mpc.solver.reset()
    with caplog.at_level(logging.WARNING, logger="softmpc.controllers.nonlinear_mpc.controller"):
        command = mpc(DT, q, dq, paper_ramp)
    assert mpc.last_status == "fallback"
    assert mpc.fallback_count == 1
    assert "the previous plan applies" in caplog.text
    shift = DT / mpc.h  # the plan resampled one control period on
    np.testing.assert_allclose(command, (1 - shift) * plan[0] + shift * plan[1], rtol=1e-12)
    mpc.solver.qp_max_iter = 200
    mpc(2 * DT, q, dq, paper_ramp)
    assert mpc.last_status == "solved"


@pytest.mark.slow
def test_the_drop_in_tracks_the_paper_ramp_like_the_paper_s_mpc(dyn) -> None:
    """NonlinearMPC(dyn, dt=1e-3) in place of AnalyticMPC on the paper's ramp (3 s): its RMS
    curvature error within twice the paper's MPC's, with a far smaller peak input."""

    def rms(controller) -> tuple[float, float]:
        result = simulate(dyn, controller, paper_ramp, 3.0)
        error = result.q - result.q_ref
        return float(np.sqrt(np.mean(error**2))), float(np.abs(result.tau).max())

    paper_error, paper_peak = rms(AnalyticMPC(dyn))
    nmpc_error, nmpc_peak = rms(NonlinearMPC(dyn, dt=1e-3))
    assert nmpc_error <= 2.0 * paper_error
    assert nmpc_peak <= 0.2 * paper_peak


@pytest.mark.parametrize("delay", [0.0, 2e-3])
def test_the_pressure_lag_plant_runs_and_keeps_its_box(dyn, delay) -> None:
    """The issue's lag plant: chambers with T = 20 ms (and a transport delay); the
    controller commands pressures within [p_min, p_max] and tracks the ramp."""
    plant = Plant(dyn, PressureLag(tau_up=0.02, tau_down=0.02, delay=delay))
    mpc = NonlinearMPC(plant)
    assert mpc.uses_actuator_state
    result = simulate(plant, mpc, paper_ramp, 0.5)
    assert result.u is not None
    assert result.u.min() >= 0.0
    assert result.u.max() <= 150e3
    error = result.q[-100:] - result.q_ref[-100:]
    assert np.abs(error).max() < 0.02
    assert mpc.fallback_count == 0


def test_the_finger_file_through_the_registry_and_plant_controller(dyn) -> None:
    plant = Plant(CurvatureDynamics(load_arm(MODELS / "pneumatic_finger.toml")))
    mpc = plant_controller("nonlinear-mpc", plant, dt=DT)
    assert isinstance(mpc, NonlinearMPC)
    result = simulate(plant, mpc, paper_ramp, 0.05)
    assert np.all(np.isfinite(result.q))
    assert mpc.last_status == "solved"
    with pytest.raises(InvalidParameterError, match="torque limits do not apply"):
        CONTROLLERS.build("nonlinear-mpc", plant, dt=DT, tau_min=-1.0, tau_max=1.0)
    torque = CONTROLLERS.build("nonlinear-mpc", dyn, dt=DT, tau_min=-0.2, tau_max=0.2)
    np.testing.assert_array_equal(torque.solver.u_max, [0.2, 0.2])


# ---- bad input ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"horizon": 0}, InvalidParameterError, r"horizon must be an integer >= 1, got 0"),
        ({"horizon": 5000}, InvalidParameterError, r"horizon must be an integer in \[1, 1000\]"),
        ({"horizon": 2.5}, SoftMPCTypeError, r"horizon must be an integer >= 1, got 2.5"),
        ({"interval": 0.0}, InvalidParameterError, r"interval must be > 0 \[s\], got 0.0"),
        ({"tracking_weight": -1.0}, InvalidParameterError, r"tracking_weight must be > 0"),
        ({"effort_weight": -1.0}, InvalidParameterError, r"effort_weight must be >= 0"),
        (
            {"effort_weight": 0.0, "rate_weight": 0.0},
            InvalidParameterError,
            r"effort_weight \+ rate_weight must be > 0",
        ),
        (
            {"tip_target": [0.1, 0.1, 0.0]},
            InvalidParameterError,
            r"tip_target must be 2-D \(x, y\) on a planar arm \(its world is 2-D\), got 3-D: "
            r"\[0.1, 0.1, 0.0\] m",
        ),
        (
            {"tip_target": [0.1, 0.1, 0.0, 0.0]},
            ShapeError,
            r"tip_target must have shape \(2,\) or \(3,\), got \(4,\)",
        ),
        (
            {"obstacles": [("sphere", (0.05, 0.1, 0.0), 0.01)]},
            InvalidParameterError,
            r"obstacles\[0\] \(Sphere\) must be 2-D \(x, y\) on a planar arm \(its world is "
            r"2-D\), got 3-D: centre \[0.05, 0.1, 0.0\]",
        ),
        (
            {"obstacles": [("circle", (0.05, 0.1), 0.01), HalfPlane((0.0, 0.0, -1.0), -0.2)]},
            InvalidParameterError,
            r"obstacles\[1\] \(HalfPlane\) must be 2-D \(x, y\) on a planar arm",
        ),
        (
            {"obstacles": [("sphere", (0.05, 0.1), 0.01)]},
            ShapeError,
            r"obstacle centre must have shape \(3,\), got \(2,\)",
        ),
        ({"u_min": [0.0, 0.0, 0.0]}, ShapeError, r"u_min must be a scalar or have shape \(2,\)"),
        ({"u_min": 0.1, "u_max": 0.1}, InvalidParameterError, r"u_min must be < u_max"),
        ({"q_min": 0.5, "q_max": 0.1}, InvalidParameterError, r"q_min must be < q_max"),
        (
            {"obstacles": [("circle", (0.0, 0.01), 0.02)]},
            InvalidParameterError,
            r"must leave the arm's base \(the origin\) outside, got centre = \[0.0, 0.01\]",
        ),
        (
            {"obstacles": [("half-plane", (0.0, 1.0), 0.01)]},
            InvalidParameterError,
            r"must leave the arm's base \(the origin\) in the allowed side",
        ),
        ({"obstacles": ["wall"]}, SoftMPCTypeError, r"an obstacle must be a Circle"),
        ({"point_fractions": [0.0]}, InvalidParameterError, r"point_fractions must hold"),
    ],
)
def test_bad_settings_are_refused(dyn, kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        NonlinearMPC(dyn, **kwargs)


def test_bad_calls_are_refused(dyn) -> None:
    mpc = NonlinearMPC(dyn)
    with pytest.raises(ControllerError, match="needs a reference"):
        mpc(0.0, [0.0, 0.0], [0.0, 0.0], None)
    with pytest.raises(ShapeError, match=r"q must have shape \(2,\), got \(3,\)"):
        mpc(0.0, [0.0, 0.0, 0.0], [0.0, 0.0], paper_ramp)
    with pytest.raises(ControllerError, match=r"reference at t = 0 s"):
        mpc(0.0, [0.0, 0.0], [0.0, 0.0], lambda t: [0.0])
    with pytest.raises(SoftMPCTypeError, match="plant must be a Plant, a CurvatureDynamics"):
        NonlinearMPC("arm")
    ocp = mpc.ocp(0.0, [0.0, 0.0], [0.0, 0.0], paper_ramp)
    with pytest.raises(ShapeError, match=r"U must have shape \(20, 2\), got \(19, 2\)"):
        ocp_cost(ocp, np.zeros((21, 4)), np.zeros((19, 2)))
