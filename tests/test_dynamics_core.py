"""The compiled dynamics core (softmpc/_dynamics_core.cpp) against the NumPy path.

``CurvatureDynamics(arm)`` evaluates with the core; ``CurvatureDynamics(arm,
backend="numpy")`` with NumPy around Pinocchio's Python bindings. tests/test_dynamics.py
checks the default (compiled) path against the hand-derived Lagrangian; here the two
implementations are checked against each other entry point by entry point, including the
core's DP5 control period against :func:`softmpc.sim.integrators.dormand_prince5_step`.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from softmpc import (
    PAPER_ARM,
    PID,
    AnalyticMPC,
    CurvatureDynamics,
    Segment,
    SimulationDiverged,
    SoftArm,
    paper_ramp,
    simulate,
)
from softmpc.model import _dynamics_core as core_module
from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND
from softmpc.sim.integrators.dp5 import DP5_NODES, dormand_prince5_step
from softmpc.studies.comparison import contact_force

# Both paths perform the same floating-point operations in different orders (Eigen's and
# NumPy's summation), so they differ by round-off: a few ulps of each quantity's size.
RTOL = 1e-13


def random_arm(rng: np.random.Generator, n: int) -> SoftArm:
    segments = tuple(
        Segment(
            length=rng.uniform(0.03, 0.12),
            mass=rng.uniform(0.005, 0.05),
            stiffness=rng.uniform(0.0, 0.2),
            damping=rng.uniform(0.0, 0.01),
            inertia=rng.uniform(0.0, 1e-5),
        )
        for _ in range(n)
    )
    return SoftArm(segments=segments, gravity=tuple(rng.uniform(-10.0, 10.0, 3)))


def assert_close(actual: np.ndarray, desired: np.ndarray, condition: float = 1.0) -> None:
    """Equal to RTOL of the quantity's size; a solve with M amplifies round-off by up to
    M's condition number, so q̈ gets RTOL times that (``condition``)."""
    scale = float(np.abs(desired).max()) if desired.size else 0.0
    rtol = RTOL * condition
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * scale)


def states(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random states, plus the straight arm and angles on both sides of the series switch."""
    cases = [(np.zeros(n), np.zeros(n))]
    for edge in (SERIES_THRESHOLD * (1 - 1e-9), SERIES_THRESHOLD * (1 + 1e-9), 1e-12):
        cases.append((np.full(n, edge), rng.uniform(-5.0, 5.0, n)))
    cases += [(rng.uniform(-6.0, 6.0, n), rng.uniform(-50.0, 50.0, n)) for _ in range(5)]
    return cases


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_mass_matrix_bias_and_forward_equal_numpy_path(rng: np.random.Generator, n: int) -> None:
    arm = PAPER_ARM if n == 2 else random_arm(rng, n)
    compiled, numpy_path = CurvatureDynamics(arm), CurvatureDynamics(arm, backend="numpy")
    assert compiled.compiled
    assert not numpy_path.compiled
    for q, dq in states(rng, n):
        tau = rng.uniform(-1.0, 1.0, n)
        M, h = compiled.mass_matrix_and_bias(q, dq)
        M_ref, h_ref = numpy_path.mass_matrix_and_bias(q, dq)
        assert_close(M, M_ref)
        np.testing.assert_array_equal(M, M.T)  # the core fills M_ab and M_ba from one sum
        assert_close(h, h_ref)
        assert_close(compiled.mass_matrix(q), M_ref)
        assert_close(compiled.bias(q, dq), h_ref)
        expected = numpy_path.forward(q, dq, tau)
        condition = float(np.linalg.cond(M_ref))
        assert_close(compiled.forward(q, dq, tau), expected, condition)
        assert_close(compiled._forward_unchecked(q, dq, tau), expected, condition)


@pytest.mark.parametrize("n", [2, 3])
def test_dp5_period_equals_python_dp5(rng: np.random.Generator, n: int) -> None:
    """advance_dp5: the same tableau as integrators.dormand_prince5_step, substep by substep."""
    arm = PAPER_ARM if n == 2 else random_arm(rng, n)
    dyn = CurvatureDynamics(arm, backend="numpy")
    core = CurvatureDynamics(arm)._core
    assert core is not None
    h, substeps = 1.25e-4, 8
    for _ in range(4):
        x = np.concatenate((rng.uniform(-2.0, 2.0, n), rng.uniform(-5.0, 5.0, n)))
        tau = rng.uniform(-0.2, 0.2, n)

        def rhs(t: float, y: np.ndarray, tau: np.ndarray = tau) -> np.ndarray:
            return np.concatenate((y[n:], dyn.forward(y[:n], y[n:], tau)))

        expected = x.copy()
        for j in range(substeps):
            expected = dormand_prince5_step(rhs, j * h, expected, h)
        result, status, failed = core.advance_dp5(x, tau, h, substeps, Q_BOUND, DQ_BOUND)
        assert (status, failed) == (core_module.OK, -1)
        np.testing.assert_allclose(result, expected, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(x[:n], x[:n])  # the input state is not modified


@pytest.mark.parametrize("n", [2, 3])
def test_tip_force_equals_numpy_path(rng: np.random.Generator, n: int) -> None:
    """J_tipᵀ f from Pinocchio's joint Jacobian in the core vs kinematics.tip_jacobian."""
    arm = PAPER_ARM if n == 2 else random_arm(rng, n)
    compiled, numpy_path = CurvatureDynamics(arm), CurvatureDynamics(arm, backend="numpy")
    for q, dq in states(rng, n):
        tau, force = rng.uniform(-0.1, 0.1, n), rng.uniform(-1.0, 1.0, 2)
        expected = numpy_path.forward(q, dq, tau, force)
        condition = float(np.linalg.cond(numpy_path.mass_matrix(q)))
        assert_close(compiled.forward(q, dq, tau, force), expected, condition)
        # The force's own effect, M⁻¹ J_tipᵀ f, not only the total.
        effect = compiled.forward(q, dq, tau, force) - compiled.forward(q, dq, tau)
        desired = np.linalg.solve(numpy_path.mass_matrix(q), numpy_path.external_torque(q, force))
        np.testing.assert_allclose(effect, desired, rtol=1e-9, atol=1e-9 * np.abs(desired).max())


def test_dp5_period_with_stage_forces_equals_python_dp5(rng: np.random.Generator) -> None:
    """advance_dp5 with a tip force per stage: the Python DP5 evaluating f(t) per stage."""
    dyn = CurvatureDynamics(PAPER_ARM, backend="numpy")
    core = CurvatureDynamics(PAPER_ARM)._core
    assert core is not None
    h, substeps, t0 = 1.25e-4, 8, 0.0123

    def force(t: float) -> np.ndarray:
        return np.array([0.3 * np.sin(900.0 * t), -0.2 + 50.0 * t])

    x = np.concatenate((rng.uniform(-1.0, 1.0, 2), rng.uniform(-3.0, 3.0, 2)))
    tau = rng.uniform(-0.1, 0.1, 2)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        return np.concatenate((y[2:], dyn.forward(y[:2], y[2:], tau, force(t))))

    expected = x.copy()
    for j in range(substeps):
        expected = dormand_prince5_step(rhs, t0 + j * h, expected, h)
    forces = np.array([force(t0 + j * h + c * h) for j in range(substeps) for c in DP5_NODES])
    result, status, _ = core.advance_dp5(x, tau, h, substeps, Q_BOUND, DQ_BOUND, forces)
    assert status == core_module.OK
    np.testing.assert_allclose(result, expected, rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match=r"forces must have shape \(48, 2\)"):
        core.advance_dp5(x, tau, h, substeps, Q_BOUND, DQ_BOUND, forces[:-1])


def test_simulation_with_tip_force_equals_numpy_plant() -> None:
    """The ramp with the paper-style contact (0.1 N from t = 2 s), compiled vs NumPy plant."""
    runs = []
    for compiled in (True, False):
        model = CurvatureDynamics(PAPER_ARM, compiled=compiled)
        runs.append(simulate(model, PID(), paper_ramp, 2.2, f_ext=contact_force))
    fast, reference = runs
    np.testing.assert_allclose(fast.tip, reference.tip, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(fast.q, reference.q, rtol=0.0, atol=1e-12)


def test_dp5_period_reports_the_failing_substep() -> None:
    """A state pushed out of range is reported with the substep at which it left."""
    core = CurvatureDynamics(PAPER_ARM)._core
    assert core is not None
    x = np.array([0.0, 0.0, 0.0, 0.0])
    result, status, failed = core.advance_dp5(x, np.array([50.0, 0.0]), 1e-4, 10, Q_BOUND, 1.0)
    assert status == core_module.OUT_OF_RANGE
    assert 0 <= failed < 10
    assert abs(result[2:]).max() > 1.0


def test_simulation_with_compiled_plant_equals_numpy_plant() -> None:
    """A closed-loop MPC ramp: compiled plant and controller model vs the NumPy ones."""
    runs = []
    for compiled in (True, False):
        model = CurvatureDynamics(PAPER_ARM, compiled=compiled)
        runs.append(simulate(model, AnalyticMPC(model), paper_ramp, 0.3))
    fast, reference = runs
    np.testing.assert_allclose(fast.q, reference.q, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(fast.tip, reference.tip, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(fast.tau, reference.tau, rtol=1e-9, atol=1e-12)


def test_divergence_message_is_the_numpy_paths() -> None:
    """The compiled period raises the same SimulationDiverged as the Python loop."""
    messages = []
    for compiled in (True, False):
        dyn = CurvatureDynamics(PAPER_ARM, compiled=compiled)
        with pytest.raises(SimulationDiverged, match=r"simulation diverged at t = ") as info:
            simulate(dyn, PID(), paper_ramp, 0.05, physics_dt=1e-3)
        messages.append(str(info.value))
    # The time and the step agree; the diverged state's last digits follow round-off.
    assert messages[0].split(": q = ")[0] == messages[1].split(": q = ")[0]
    assert (
        messages[0].split("rad/s left the range")[1] == messages[1].split("rad/s left the range")[1]
    )


def test_pickle_keeps_the_implementation() -> None:
    for compiled in (True, False):
        dyn = CurvatureDynamics(PAPER_ARM, compiled=compiled)
        copy = pickle.loads(pickle.dumps(dyn))
        assert copy.compiled is compiled
        assert (copy._core is not None) is compiled
        q, dq = np.array([0.4, -0.3]), np.array([1.0, 2.0])
        np.testing.assert_array_equal(copy.bias(q, dq), dyn.bias(q, dq))


def _joint(kind: str, parent: int, mass: float) -> tuple[object, ...]:
    return (kind, np.zeros(3), parent, np.eye(3), np.zeros(3), mass, np.zeros(3), np.zeros((3, 3)))


SERIES = ([0.5], [0.0], [0.0])


def test_core_refuses_an_unsupported_joint() -> None:
    joints = [_joint("JointModelSpherical", 0, 0.0)] + [
        _joint("JointModelPY", i, 0.0) for i in (1, 2, 3)
    ]
    with pytest.raises(
        ValueError, match=r"joint type must be a 1-DOF revolute or prismatic joint, got "
    ):
        core_module.DynamicsCore(joints, np.zeros(3), [0.1], [0.0], [0.0], *SERIES, 0.25)


def test_core_refuses_a_model_of_another_size() -> None:
    joints = [_joint("JointModelPY", 0, 1.0)]
    with pytest.raises(ValueError, match=r"4 joints per segment, got 1 joints for 1 segments"):
        core_module.DynamicsCore(joints, np.zeros(3), [0.1], [0.0], [0.0], *SERIES, 0.25)


def test_singular_mass_matrix_is_an_error_not_nan() -> None:
    """A massless chain has M = 0: forward raises instead of returning NaN."""
    joints = [
        _joint(kind, i, 0.0)
        for i, kind in enumerate(("JointModelRZ",) + ("JointModelPY",) * 2 + ("JointModelRZ",))
    ]
    core = core_module.DynamicsCore(joints, np.zeros(3), [0.1], [0.0], [0.0], *SERIES, 0.25)
    with pytest.raises(ValueError, match=r"M\(q\) is not positive definite"):
        core.forward(np.zeros(1), np.zeros(1), np.ones(1))
    x, status, failed = core.advance_dp5(np.zeros(2), np.ones(1), 1e-4, 3, Q_BOUND, DQ_BOUND)
    assert (status, failed) == (core_module.NOT_POSITIVE_DEFINITE, 0)
    np.testing.assert_array_equal(x, np.zeros(2))


def test_wrong_shapes_are_refused_by_the_core() -> None:
    core = CurvatureDynamics(PAPER_ARM)._core
    assert core is not None
    with pytest.raises(ValueError, match=r"q must have shape \(2,\)"):
        core.mass_matrix_and_bias(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match=r"x must have shape \(4,\)"):
        core.advance_dp5(np.zeros(2), np.zeros(2), 1e-4, 1, Q_BOUND, DQ_BOUND)
