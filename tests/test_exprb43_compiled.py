"""The compiled exprb43 control period (DynamicsCore.advance_exprb43) against the Python path.

simulate(..., integrator="exprb43") without a tip force integrates each control period in
one call of the compiled core; with a tip force, or with CurvatureDynamics(backend="numpy"),
it runs softmpc.sim.loop._advance_exponential in Python. Both must be the same method:
the same step, Jacobian, φ functions, substep doubling and divergence messages.
"""

from __future__ import annotations

import re
from collections.abc import Callable

import numpy as np
import pytest
from open_loop import ConstantTorque

from softmpc import PAPER_ARM, AnalyticMPC, CurvatureDynamics, SimulationDiverged, SoftArm, simulate
from softmpc.model import _dynamics_core
from softmpc.references import constant, paper_ramp
from softmpc.sim import loop as simulation
from softmpc.sim.integrators.exprb43 import (
    exponential_rosenbrock4_step,
    finite_difference_jacobian,
    phi_functions,
)

DT = 1e-3
THREE_SEGMENTS = SoftArm(segments=(*PAPER_ARM.segments, PAPER_ARM.segments[1]))


@pytest.fixture(scope="module", params=["paper", "three"])
def arm(request: pytest.FixtureRequest) -> SoftArm:
    return PAPER_ARM if request.param == "paper" else THREE_SEGMENTS


@pytest.fixture(scope="module")
def compiled(arm: SoftArm) -> CurvatureDynamics:
    return CurvatureDynamics(arm)


@pytest.fixture(scope="module")
def numpy_dyn(arm: SoftArm) -> CurvatureDynamics:
    return CurvatureDynamics(arm, backend="numpy")


RightHandSide = Callable[[float, np.ndarray], np.ndarray]
Jacobian = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


def python_rhs_and_jacobian(
    dyn: CurvatureDynamics, tau: np.ndarray
) -> tuple[RightHandSide, Jacobian]:
    """simulate's Python rhs and Jacobian (kinematic rows exact) without a tip force."""
    n = dyn.n

    def rhs(t: float, state: np.ndarray) -> np.ndarray:
        return np.concatenate((state[n:], dyn._forward_unchecked(state[:n], state[n:], tau)))

    def jacobian(t: float, state: np.ndarray, fx: np.ndarray) -> np.ndarray:
        A = finite_difference_jacobian(rhs, t, state, fx)
        A[:n] = np.eye(n, 2 * n, n)
        return A

    return rhs, jacobian


def python_period(
    dyn: CurvatureDynamics, x: np.ndarray, tau: np.ndarray, substeps: int, t0: float = 0.0
) -> tuple[np.ndarray, int]:
    """simulate's Python exprb43 period (_advance_exponential)."""
    rhs, jacobian = python_rhs_and_jacobian(dyn, tau)
    return simulation._advance_exponential(rhs, jacobian, x, t0, DT, substeps, dyn.n)


def compiled_period(
    dyn: CurvatureDynamics, x: np.ndarray, tau: np.ndarray, substeps: int, t0: float = 0.0
) -> tuple[np.ndarray, int]:
    assert dyn._core is not None
    return simulation._advance_exponential_compiled(dyn._core, x, tau, t0, DT, substeps, dyn.n)


def random_case(
    dyn: CurvatureDynamics, rng: np.random.Generator, dq_scale: float, tau_scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """A random state and an input: the torque holding q at rest plus a random part [N·m]."""
    n = dyn.n
    q = rng.uniform(-1.5, 1.5, n)
    dq = rng.uniform(-dq_scale, dq_scale, n)
    tau = dyn.bias(q, np.zeros(n)) + rng.uniform(-tau_scale, tau_scale, n)
    return np.concatenate((q, dq)), tau


def assert_same_state(actual: np.ndarray, desired: np.ndarray, rtol: float) -> None:
    scale = float(np.abs(desired).max())
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * scale)


# ---- the φ functions ------------------------------------------------------------------

PHI_MATRICES = [
    np.diag([-8000.0, -23.6, -0.01, 0.0]),  # the plant's spread, and φ_k(0) = 1/k!
    np.array([[0.0, 1.0], [-4e4, -60.0]]),  # complex pair
    np.array([[-5.0, 1.0, 0.0], [0.0, -5.0, 0.0], [0.0, 0.0, -1.0]]),  # defective
]


def plant_jacobian(dyn: CurvatureDynamics, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
    rhs, jacobian = python_rhs_and_jacobian(dyn, tau)
    return jacobian(0.0, x, rhs(0.0, x))


def assert_same_phi(actual: tuple[np.ndarray, ...], desired: tuple[np.ndarray, ...]) -> None:
    for a, d in zip(actual, desired, strict=True):
        np.testing.assert_allclose(a, d, rtol=1e-10, atol=1e-12 * np.abs(d).max())


@pytest.mark.parametrize("index", range(len(PHI_MATRICES)))
def test_compiled_phi_functions_match_python(index: int) -> None:
    matrix = PHI_MATRICES[index]
    h = 1e-3
    *phis, augmented = _dynamics_core.phi_functions(matrix, h)
    assert augmented == (index == 2)  # the defective matrix takes the augmented route
    assert_same_phi(tuple(phis), phi_functions(matrix, h))
    *forced, augmented = _dynamics_core.phi_functions(matrix, h, augmented=True)
    assert augmented
    assert_same_phi(tuple(forced), phi_functions(matrix, h))


def test_compiled_phi_functions_of_the_plant_jacobian_match_python(
    compiled: CurvatureDynamics, rng: np.random.Generator
) -> None:
    # Both routes, at the control period and at the DP5 default step.
    for _ in range(5):
        x, tau = random_case(compiled, rng, 10.0, 0.1)
        A = plant_jacobian(compiled, x, tau)
        for h in (1e-3, 1.25e-4):
            desired = phi_functions(A, h)
            for augmented in (False, True):
                *phis, used = _dynamics_core.phi_functions(A, h, augmented=augmented)
                assert used == augmented
                assert_same_phi(tuple(phis), desired)


# ---- one step and one control period ---------------------------------------------------


@pytest.mark.parametrize(("dq_scale", "tau_scale"), [(1.0, 0.0), (10.0, 0.1), (0.0, 1.0)])
def test_one_substep_equals_the_python_step(
    compiled: CurvatureDynamics, rng: np.random.Generator, dq_scale: float, tau_scale: float
) -> None:
    # One exprb43 step (no error control: max_substeps 1, infinite tolerance and bounds)
    # against exponential_rosenbrock4_step with simulate's rhs and Jacobian on the same
    # compiled f: the φ functions (Eigen's eigensolver here, LAPACK's dgeev there) and the
    # step agree to round-off.
    assert compiled._core is not None
    inf = float("inf")
    for h in (1e-3, 1.25e-4):
        for _ in range(3):
            x, tau = random_case(compiled, rng, dq_scale, tau_scale)
            y, status, used, _, _ = compiled._core.advance_exprb43(x, tau, h, 1, inf, 1, inf, inf)
            assert (status, used) == (_dynamics_core.OK, 1)

            rhs, jacobian = python_rhs_and_jacobian(compiled, tau)
            y_python, _ = exponential_rosenbrock4_step(rhs, 0.0, x, h, jacobian)
            assert_same_state(y, y_python, rtol=1e-11)


@pytest.mark.parametrize(
    ("dq_scale", "tau_scale", "start"),
    [
        (0.0, 0.0, 1),  # at rest under its holding torque: one substep is enough
        (1.0, 0.0, 1),  # moving
        (10.0, 0.1, 4),  # fast, starting from 4 (simulate's max(substeps, last // 2))
        (0.0, 1.0, 1),  # a torque step ~15x stiffness x 1 rad: needs doubling
    ],
)
def test_compiled_period_equals_the_python_period(
    compiled: CurvatureDynamics,
    numpy_dyn: CurvatureDynamics,
    rng: np.random.Generator,
    dq_scale: float,
    tau_scale: float,
    start: int,
) -> None:
    # The same substeps; states to 1e-8 of their size. Not closer: from the second substep
    # on, the forward-difference Jacobian (step 1.5e-8) turns a 1-ulp difference of the
    # state into ~1e-8 of A, and the Python path itself moves by up to ~2e-9 of the state
    # when its input moves by one ulp (~1e-12 where the period is one substep).
    for _ in range(3):
        x, tau = random_case(compiled, rng, dq_scale, tau_scale)
        y, substeps = compiled_period(compiled, x, tau, start)
        # Against both Python evaluations of the dynamics (the C++ core's and NumPy's).
        for dyn in (compiled, numpy_dyn):
            y_python, substeps_python = python_period(dyn, x, tau, start)
            assert substeps == substeps_python
            assert_same_state(y, y_python, rtol=1e-8)
        if dq_scale == 0.0 and tau_scale == 0.0:
            assert substeps == 1
        if tau_scale >= 1.0:
            assert substeps >= 4


def test_compiled_period_does_not_modify_its_input(compiled: CurvatureDynamics) -> None:
    x = np.concatenate((np.full(compiled.n, 0.3), np.full(compiled.n, 2.0)))
    before = x.copy()
    tau = np.full(compiled.n, 0.05)
    compiled_period(compiled, x, tau, 1)
    np.testing.assert_array_equal(x, before)


def test_simulate_with_compiled_and_numpy_dynamics_agree_on_the_mpc_ramp() -> None:
    def run(dyn: CurvatureDynamics) -> np.ndarray:
        controller = AnalyticMPC(CurvatureDynamics(PAPER_ARM))
        return simulate(dyn, controller, paper_ramp, 0.2, integrator="exprb43").tip

    tip_compiled = run(CurvatureDynamics(PAPER_ARM))
    tip_python = run(CurvatureDynamics(PAPER_ARM, backend="numpy"))
    distance = np.linalg.norm(tip_compiled - tip_python, axis=1)
    assert float(distance.max()) < 1e-9  # [m]


def test_simulate_uses_the_compiled_period_only_without_tip_force(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = {"compiled": 0, "python": 0}

    def counting(name: str, fn: Callable[..., tuple[np.ndarray, int]]) -> Callable[..., object]:
        def wrapper(*args: object) -> tuple[np.ndarray, int]:
            calls[name] += 1
            return fn(*args)

        return wrapper

    monkeypatch.setattr(
        simulation,
        "_advance_exponential_compiled",
        counting("compiled", simulation._advance_exponential_compiled),
    )
    monkeypatch.setattr(
        simulation, "_advance_exponential", counting("python", simulation._advance_exponential)
    )
    dyn = CurvatureDynamics(PAPER_ARM)
    hold = ConstantTorque(dyn.bias([0.1, 0.1], [0.0, 0.0]))
    reference = constant([0.1, 0.1])
    simulate(dyn, hold, reference, 0.005, integrator="exprb43")
    assert calls == {"compiled": 5, "python": 0}
    simulate(dyn, hold, reference, 0.005, integrator="exprb43", f_ext=[0.0, -0.01])
    assert calls == {"compiled": 5, "python": 5}
    simulate(
        CurvatureDynamics(PAPER_ARM, backend="numpy"), hold, reference, 0.005, integrator="exprb43"
    )
    assert calls == {"compiled": 5, "python": 10}


# ---- divergence: the same SimulationDiverged from both paths ----------------------------

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


def numbers(message: str) -> list[float]:
    return [float(value) for value in _NUMBER.findall(message)]


def assert_same_message(compiled_message: str, python_message: str, rtol: float) -> None:
    """Equal text with the numbers masked, and the numbers (times, states) close."""
    assert _NUMBER.sub("#", compiled_message) == _NUMBER.sub("#", python_message)
    np.testing.assert_allclose(
        numbers(compiled_message), numbers(python_message), rtol=rtol, atol=1e-9
    )


def diverged_message(run: Callable[[], object]) -> str:
    with pytest.raises(SimulationDiverged, match="simulation diverged at t = ") as info:
        run()
    return str(info.value)


def test_huge_torque_diverges_with_the_same_message() -> None:
    # Both blow up in the first period (to states that differ, being ~1e40 rad: only the
    # message's wording, time and step are compared, not its state).
    def run(compiled_core: bool) -> str:
        dyn = CurvatureDynamics(PAPER_ARM, compiled=compiled_core)
        return diverged_message(
            lambda: simulate(
                dyn, ConstantTorque([1e6, 1e6]), constant([0.0, 0.0]), 0.01, integrator="exprb43"
            )
        )

    compiled_message, python_message = run(True), run(False)
    assert _NUMBER.sub("#", compiled_message) == _NUMBER.sub("#", python_message)
    assert compiled_message.split(": q = ")[0] == python_message.split(": q = ")[0]
    assert (
        compiled_message.split("rad/s left the range")[1]
        == (python_message.split("rad/s left the range")[1])
    )


def test_leaving_the_range_diverges_with_the_same_message_and_state() -> None:
    # q0 just inside 4π, spinning outwards: out of range in the first substep. Through
    # simulate with both dynamics (the state after that one inaccurate 1 ms step differs
    # by ~1e-5 relative: the two f's round differently and the forward-difference Jacobian
    # magnifies that) and, on the same f, through the period functions (to round-off).
    q0, dq0 = [12.5, 0.0], [200.0, 0.0]

    def run(compiled_core: bool) -> str:
        dyn = CurvatureDynamics(PAPER_ARM, compiled=compiled_core)
        zero = ConstantTorque([0.0, 0.0])
        return diverged_message(
            lambda: simulate(
                dyn, zero, constant([0.0, 0.0]), 0.01, q0=q0, dq0=dq0, integrator="exprb43"
            )
        )

    compiled_message, python_message = run(True), run(False)
    assert compiled_message.startswith(
        "simulation diverged at t = 0.001 s with physics_dt = 0.001 s: q = ["
    )
    assert "left the range (finite, |q| <= 4π rad, |dq| <= 10000 rad/s). Remedy" in (
        compiled_message
    )
    assert_same_message(compiled_message, python_message, rtol=1e-4)

    dyn = CurvatureDynamics(PAPER_ARM)
    x, tau = np.array([*q0, *dq0]), np.zeros(2)
    compiled_message = diverged_message(lambda: compiled_period(dyn, x, tau, 1, t0=0.25))
    python_message = diverged_message(lambda: python_period(dyn, x, tau, 1, t0=0.25))
    assert compiled_message.startswith("simulation diverged at t = 0.251 s with physics_dt")
    assert_same_message(compiled_message, python_message, rtol=1e-12)


def test_running_out_of_substeps_reports_the_error_estimate(
    compiled: CurvatureDynamics, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A state that needs >= 16 substeps, with the cap lowered to 4: the same message, naming
    # the tolerance and the 4 substeps, at the end of the period, from both paths.
    q = np.full(compiled.n, 0.3)
    x, tau = np.concatenate((q, 0.0 * q)), compiled.bias(q, 0.0 * q) + 0.1
    assert compiled_period(compiled, x, tau, 1)[1] >= 16
    monkeypatch.setattr(simulation, "_MAX_EXPRB_SUBSTEPS", 4)
    compiled_message = diverged_message(lambda: compiled_period(compiled, x, tau, 1, t0=0.5))
    python_message = diverged_message(lambda: python_period(compiled, x, tau, 1, t0=0.5))
    assert compiled_message.startswith("simulation diverged at t = 0.501 s with physics_dt = ")
    assert compiled_message.endswith(
        f"(exprb43 error estimate above {simulation.EXPRB_TOLERANCE:g} rad "
        "with 4 substeps per period)"
    )
    assert_same_message(compiled_message, python_message, rtol=1e-9)


class _FailingCore:
    """A stand-in core reporting M(q) not positive definite in substep 2 of 4."""

    def __init__(self, state: np.ndarray, stage_q: np.ndarray) -> None:
        self.state, self.stage_q = state, stage_q

    def advance_exprb43(self, *args: object) -> tuple[np.ndarray, int, int, int, np.ndarray]:
        return self.state, _dynamics_core.NOT_POSITIVE_DEFINITE, 4, 2, self.stage_q


def test_not_positive_definite_names_the_stage_as_the_python_path() -> None:
    # M(q) = Jᵀ B J is positive definite for any real arm, so the status is injected; the
    # Python path's message for the same failure comes from _forward_unchecked's LinAlgError.
    n = 2
    state = np.array([0.1, 0.2, 3.0, 4.0])
    stage_q = np.array([0.15, 0.25])

    def failing_rhs(t: float, x: np.ndarray) -> np.ndarray:
        if t > 0.0:  # substeps 0 and 1 do nothing; substep 2's midpoint stage fails
            raise np.linalg.LinAlgError(f"M(q) is not positive definite, at q = {stage_q.tolist()}")
        return np.zeros(2 * n)

    def jacobian(t: float, x: np.ndarray, fx: np.ndarray) -> np.ndarray:
        return np.zeros((2 * n, 2 * n))

    t0 = -0.5e-3  # substep j covers [t0 + j h, t0 + (j + 1) h] with h = 0.25 ms
    compiled_message = diverged_message(
        lambda: simulation._advance_exponential_compiled(
            _FailingCore(state, stage_q),  # type: ignore[arg-type]
            state,
            np.zeros(n),
            t0,
            DT,
            4,
            n,
        )
    )
    python_message = diverged_message(
        lambda: simulation._advance_exponential(failing_rhs, jacobian, state, t0, DT, 4, n)
    )
    assert "(M(q) is not positive definite, at q = [0.15, 0.25])" in compiled_message
    assert compiled_message == python_message
