"""The integrators' compiled fast paths against their NumPy paths, through the seams.

An integrator with a fast path (its ``fast_path`` property) advances a plant the core can
advance (the ideal torque here; the actuators in tests/model/test_actuated_core.py) on the
compiled backend one control period per call of the C++ core (``advance_dp5``,
``advance_exprb43``); on the NumPy backend, or with an actuator the core does not know, it
steps :meth:`~softmpc.model.plant.Plant.derivative` in Python. Both must be the same method:
the same steps, error control and divergence messages. Everything here goes through
:meth:`Integrator.advance` or :func:`softmpc.simulate`.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from open_loop import ConstantTorque

from softmpc import PAPER_ARM, PID, AnalyticMPC, CurvatureDynamics, SimulationDiverged, SoftArm
from softmpc import simulate as run_simulation
from softmpc.controllers.base import Controller
from softmpc.model.backends import backend_status, make_backend
from softmpc.model.plant import Plant
from softmpc.references import constant, paper_ramp
from softmpc.sim.disturbances import ContactForce
from softmpc.sim.integrators import INTEGRATORS, Integrator
from softmpc.sim.integrators import exprb43 as exprb43_module
from softmpc.sim.integrators.dp5 import DormandPrince5
from softmpc.sim.integrators.exprb43 import Exprb43

pytestmark = pytest.mark.skipif(
    not backend_status()[0], reason="the compiled core is not built (NumPy backend only)"
)

DT = 1e-3
"""The control period [s]."""

FAST_PATHS = tuple(name for name, cls in INTEGRATORS.items() if hasattr(cls, "fast_path"))
"""The integrators with a compiled fast path."""

THREE_SEGMENTS = SoftArm(segments=(*PAPER_ARM.segments, PAPER_ARM.segments[1]))
BACKEND_NAMES = ("compiled", "numpy")

Force = Callable[[float], np.ndarray]


def a_force(t: float) -> np.ndarray:
    """A tip force varying within a period [N] (each stage sees its own value)."""
    return np.array([0.3 * np.sin(900.0 * t), -0.2 + 50.0 * t])


def no_force(t: float) -> np.ndarray:
    """A zero tip force [N]: exprb43 then takes its NumPy path on the same f as its fast path
    (the core adds J_tipᵀ 0 = 0 exactly)."""
    del t
    return np.zeros(2)


def plant_on(arm: SoftArm, backend: str) -> Plant:
    return Plant(CurvatureDynamics(arm, backend=backend))


def integrator(
    name: str, plant: Plant, x: np.ndarray, physics_dt: float | None = None
) -> Integrator:
    """The integrator ``name`` for a run of the plant from x at the control period DT."""
    return INTEGRATORS[name](plant, DT, physics_dt, x)


def with_fast_path(
    name: str, plant: Plant, x: np.ndarray, physics_dt: float | None = None
) -> DormandPrince5 | Exprb43:
    """:func:`integrator` for an integrator with a fast path (its ``fast_path``, ``substeps``)."""
    stepper = integrator(name, plant, x, physics_dt)
    assert isinstance(stepper, DormandPrince5 | Exprb43)
    return stepper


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
    """Equal to ``rtol`` of the state's size (q [rad] and q̇ [rad/s] together)."""
    scale = float(np.abs(desired).max())
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * scale)


@pytest.fixture(scope="module", params=["paper", "three"])
def arm(request: pytest.FixtureRequest) -> SoftArm:
    return PAPER_ARM if request.param == "paper" else THREE_SEGMENTS


@pytest.fixture(scope="module")
def plants(arm: SoftArm) -> dict[str, Plant]:
    return {name: plant_on(arm, name) for name in BACKEND_NAMES}


def test_the_fast_paths_are_dp5_and_exprb43() -> None:
    assert FAST_PATHS == ("dp5", "exprb43")


# ---- which path runs ---------------------------------------------------------------------


class LaggedTorque:
    """τ = z with ż = (u − z) / 5 ms: an actuator with state that does not export its
    parameters to the core (no ``core_parameters``), so no compiled fast path."""

    def __init__(self, n: int = 0) -> None:
        self.n_states: int = n
        self.n_inputs: int = n

    def for_segments(self, n: int) -> LaggedTorque:
        return LaggedTorque(n)

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n_states)

    def state_derivative(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        return (u - z) / 5e-3

    def torque(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        return z


class CountingBackend:
    """The compiled backend behind the seam, counting the evaluations made through it (the
    fast path calls its ``core`` directly)."""

    name = "compiled"

    def __init__(self, inner: object) -> None:
        self.inner = inner
        self.core = inner.core  # type: ignore[attr-defined]  # a CompiledBackend
        self.calls = 0

    def mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.calls += 1
        return self.inner.mass_matrix_and_bias(q, dq)  # type: ignore[attr-defined]

    def forward(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, f_ext: np.ndarray | None = None
    ) -> np.ndarray:
        self.calls += 1
        return self.inner.forward(q, dq, tau, f_ext)  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", FAST_PATHS)
def test_fast_path_only_for_a_plant_the_core_knows_on_the_compiled_backend(name: str) -> None:
    x = np.zeros(4)
    assert with_fast_path(name, plant_on(PAPER_ARM, "compiled"), x).fast_path
    assert not with_fast_path(name, plant_on(PAPER_ARM, "numpy"), x).fast_path
    lagged = Plant(CurvatureDynamics(PAPER_ARM, backend="compiled"), LaggedTorque())
    assert not with_fast_path(name, lagged, np.zeros(6)).fast_path


@pytest.mark.parametrize(("name", "python_with_force"), [("dp5", False), ("exprb43", True)])
def test_fast_path_evaluates_nothing_through_the_seam(name: str, python_with_force: bool) -> None:
    """The fast path calls the core only; exprb43 takes its NumPy path for a tip force."""
    dyn = CurvatureDynamics(PAPER_ARM, backend="compiled")
    counting = CountingBackend(dyn.backend)
    dyn.backend = counting
    x = np.array([0.1, 0.1, 0.0, 0.0])
    tau = dyn.bias(x[:2], x[2:])
    stepper = integrator(name, Plant(dyn), x)
    counting.calls = 0
    stepper.advance(x, tau, 0.0, None)
    assert counting.calls == 0
    stepper.advance(x, tau, 0.0, a_force)
    assert (counting.calls > 0) is python_with_force


# ---- one control period ------------------------------------------------------------------


@pytest.mark.parametrize("force", [None, a_force], ids=["no force", "tip force"])
def test_dp5_period_agrees_between_the_backends(
    plants: dict[str, Plant], rng: np.random.Generator, force: Force | None
) -> None:
    """The same tableau and substeps on both backends: the periods differ by the round-off
    of f (1e-13 of |q̈| times M's condition, tests/model/test_backends.py), over its substeps."""
    n = plants["compiled"].n
    for _ in range(4):
        x = np.concatenate((rng.uniform(-2.0, 2.0, n), rng.uniform(-5.0, 5.0, n)))
        tau = rng.uniform(-0.2, 0.2, n)
        t0 = float(rng.uniform(0.0, 1.0))
        fast = integrator("dp5", plants["compiled"], x)
        python = integrator("dp5", plants["numpy"], x)
        assert fast.step == python.step
        assert_same_state(fast.advance(x, tau, t0, force), python.advance(x, tau, t0, force), 1e-12)


@pytest.mark.parametrize(
    ("dq_scale", "tau_scale", "coarse"),
    [
        (0.0, 0.0, 1),  # at rest under its holding torque: one substep is enough
        (1.0, 0.0, 1),  # moving
        (10.0, 0.1, 4),  # fast, from 4 substeps (physics_dt = control_dt / 4)
        (0.0, 1.0, 1),  # a torque step ~15x stiffness x 1 rad: needs doubling
    ],
)
def test_exprb43_period_agrees_between_the_paths(
    plants: dict[str, Plant],
    rng: np.random.Generator,
    dq_scale: float,
    tau_scale: float,
    coarse: int,
) -> None:
    """The fast path against the NumPy path on the same f (a zero tip force) and on the NumPy
    backend: the same substeps, and states to

    - 1e-11 of their size on the same f where one substep is taken: the φ matrices come from
      an eigendecomposition there and from SciPy's expm here (each to ~1e-13, and an error
      δφ moves the state by ~δφ times the step's increment);
    - 1e-8 of their size otherwise: from the second substep on, the forward-difference
      Jacobian (step 1.5e-8) turns a 1-ulp difference of the state, or of f between the
      backends, into ~1e-8 of A, and the step depends on A to first order in its remainders.
    """
    compiled = plants["compiled"]
    dyn = compiled.dynamics
    for _ in range(3):
        x, tau = random_case(dyn, rng, dq_scale, tau_scale)
        t0 = float(rng.uniform(0.0, 1.0))
        fast = with_fast_path("exprb43", compiled, x, DT / coarse)
        assert fast.fast_path
        y = fast.advance(x, tau, t0, None)
        substeps = fast.substeps
        same_f = with_fast_path("exprb43", compiled, x, DT / coarse)
        y_same_f = same_f.advance(x, tau, t0, no_force)
        numpy_path = with_fast_path("exprb43", plants["numpy"], x, DT / coarse)
        y_numpy = numpy_path.advance(x, tau, t0, None)
        assert same_f.substeps == numpy_path.substeps == substeps
        assert_same_state(y, y_same_f, 1e-11 if substeps == 1 else 1e-8)
        assert_same_state(y, y_numpy, 1e-8)
        if dq_scale == 0.0 and tau_scale == 0.0:
            assert substeps == 1
        if tau_scale >= 1.0:
            assert substeps >= 4


def test_exprb43_period_with_a_tip_force_agrees_between_the_backends(
    plants: dict[str, Plant], rng: np.random.Generator
) -> None:
    """With a tip force both backends take the NumPy path: only f differs (see above)."""
    for _ in range(3):
        x, tau = random_case(plants["compiled"].dynamics, rng, 1.0, 0.05)
        results = []
        for name in BACKEND_NAMES:
            stepper = with_fast_path("exprb43", plants[name], x)
            results.append((stepper.advance(x, tau, 0.1, a_force), stepper.substeps))
        (y_compiled, substeps_compiled), (y_numpy, substeps_numpy) = results
        assert substeps_compiled == substeps_numpy
        assert_same_state(y_compiled, y_numpy, 1e-8)


@pytest.mark.parametrize("name", FAST_PATHS)
@pytest.mark.parametrize("backend", BACKEND_NAMES)
@pytest.mark.parametrize("force", [None, a_force], ids=["no force", "tip force"])
def test_a_period_does_not_modify_its_inputs(name: str, backend: str, force: Force | None) -> None:
    plant = plant_on(PAPER_ARM, backend)
    x = np.array([0.3, -0.2, 2.0, -1.0])
    u = np.array([0.05, -0.02])
    x_before, u_before = x.copy(), u.copy()
    y = integrator(name, plant, x).advance(x, u, 0.0, force)
    np.testing.assert_array_equal(x, x_before)
    np.testing.assert_array_equal(u, u_before)
    assert not np.shares_memory(y, x)


# ---- whole runs --------------------------------------------------------------------------


RUN_RTOL = {"dp5": 1e-12, "exprb43": 1e-9, "radau": 1e-10}
"""How closely two runs on the two backends agree, relative to each logged quantity's size.

DP5 carries f's round-off only (1e-13 of |q̈| times M's condition per evaluation,
tests/model/test_backends.py), which the stable closed loop damps. exprb43's forward-difference
Jacobian turns a 1-ulp difference of f into ~1e-8 of A, which moves a period of several
substeps by up to ~1e-8 of its state (the period tests above); most periods of a run take
one substep. Radau's error control at rtol 1e-12 may choose other steps when f's round-off
moves its estimate across a threshold, each choice within its tolerances."""


def assert_same_run(actual: object, desired: object, rtol: float) -> None:
    """Tip [m], q [rad] and τ [N·m] of two runs equal to ``rtol`` of each one's largest value."""
    for field in ("tip", "q", "tau"):
        a, d = getattr(actual, field), getattr(desired, field)
        np.testing.assert_allclose(
            a, d, rtol=0.0, atol=rtol * float(np.abs(d).max()), err_msg=field
        )


@pytest.mark.parametrize(("name", "t_final"), [("dp5", 0.3), ("exprb43", 0.2), ("radau", 0.003)])
def test_mpc_ramp_agrees_between_the_backends(name: str, t_final: float) -> None:
    """The closed loop of the paper's MPC on the ramp, plant and controller model on one
    backend against both on the other (Radau, slow at its tolerances, for a few periods)."""
    runs = []
    for backend in BACKEND_NAMES:
        dyn = CurvatureDynamics(PAPER_ARM, backend=backend)
        runs.append(run_simulation(dyn, AnalyticMPC(dyn), paper_ramp, t_final, integrator=name))
    fast, reference = runs
    assert fast.integrator == reference.integrator == name
    assert_same_run(fast, reference, RUN_RTOL[name])


def test_spatial_mpc_agrees_between_the_backends() -> None:
    """The paper's MPC on a two-segment spatial arm whose reference turns the bending
    vectors, b_i(t) = 0.6 (cos ωt, sin ωt): the compiled core (its closed loop) against
    the NumPy backend, plant and controller model on each."""
    from softmpc import Segment
    from softmpc.controllers.registry import CONTROLLERS

    segment = Segment(length=0.067, mass=0.020, stiffness=0.068, damping=0.0029, spatial=True)
    arm = SoftArm(segments=(segment, segment))
    omega = 2.0  # [rad/s]

    def turning(t: float) -> np.ndarray:
        b = 0.6 * np.array([np.cos(omega * t), np.sin(omega * t)])
        return np.concatenate([b, b])

    runs = []
    for backend in BACKEND_NAMES:
        dyn = CurvatureDynamics(arm, backend=backend)
        controller = CONTROLLERS.build("mpc", dyn, dt=1e-3)
        runs.append(run_simulation(dyn, controller, turning, 0.1, control_dt=1e-3))
    fast, reference = runs
    assert fast.q.shape == (101, 4)
    assert_same_run(fast, reference, 1e-9)


CONTACT = ContactForce(force=(-0.1, 0.0), t_on=0.0, rise=0.1)
"""The comparison's grasp contact (0.1 N along −x, raised over 0.1 s), from t = 0."""


@pytest.mark.parametrize(("name", "t_final"), [("dp5", 0.15), ("exprb43", 0.02)])
def test_run_with_a_tip_force_agrees_between_the_backends(name: str, t_final: float) -> None:
    """DP5 passes the force at each stage to the core; exprb43 takes its NumPy path on both.
    DP5's 0.15 s hold the contact's rise (each stage its own force) and 50 ms of it held."""
    runs = []
    for backend in BACKEND_NAMES:
        dyn = CurvatureDynamics(PAPER_ARM, backend=backend)
        runs.append(run_simulation(dyn, PID(), paper_ramp, t_final, integrator=name, f_ext=CONTACT))
    fast, reference = runs
    assert_same_run(fast, reference, RUN_RTOL[name])


# ---- divergence: the same SimulationDiverged from both paths -----------------------------

_NUMBER = re.compile(r"[-+]?(?:nan|inf|\d+(?:\.\d*)?(?:e[-+]?\d+)?)")


def numbers(message: str) -> list[float]:
    return [float(value) for value in _NUMBER.findall(message)]


def masked(message: str) -> str:
    return _NUMBER.sub("#", message)


def assert_same_message(actual: str, desired: str, rtol: float) -> None:
    """Equal text with the numbers masked, and the numbers (times, states) close."""
    assert masked(actual) == masked(desired)
    np.testing.assert_allclose(numbers(actual), numbers(desired), rtol=rtol, atol=1e-9)


def assert_same_time_and_step(actual: str, desired: str) -> None:
    """The same wording; the same time, step and period start (the text before the state),
    and the same remedy; the diverged states themselves follow round-off."""
    assert masked(actual) == masked(desired)
    assert actual.split(": q = ")[0] == desired.split(": q = ")[0]
    assert actual.split("the period started at")[1] == desired.split("the period started at")[1]


def diverged_message(run: Callable[[], object]) -> str:
    with pytest.raises(SimulationDiverged, match=r"^simulation (diverged|stopped) at t = ") as info:
        run()
    return str(info.value)


def simulate_message(backend: str, name: str, controller: Controller, **kwargs: Any) -> str:
    """The divergence message of a 10 ms run holding q = 0 as the reference."""
    dyn = CurvatureDynamics(PAPER_ARM, backend=backend)
    return diverged_message(
        lambda: run_simulation(
            dyn, controller, constant([0.0, 0.0]), 0.01, integrator=name, **kwargs
        )
    )


@pytest.mark.parametrize("name", FAST_PATHS)
def test_huge_torque_diverges_with_the_same_message(name: str) -> None:
    # Both blow up in the first substep, to states ~1e40 rad that differ: the wording, the
    # time, the step and the remedy are compared, not the state. exprb43 refines the period
    # to its finest step first (its error estimate is never within the tolerance), where a
    # state out of range is divergence.
    compiled, python = (
        simulate_message(backend, name, ConstantTorque([1e6, 1e6])) for backend in BACKEND_NAMES
    )
    assert_same_time_and_step(compiled, python)
    step = "0.000125" if name == "dp5" else f"{DT / exprb43_module.MAX_SUBSTEPS:.6g}"
    assert compiled.startswith(
        f"simulation diverged at t = {step} s with physics_dt = {step} s: q = ["
    )
    assert "left the range (finite, |q| <= 4π rad, |dq| <= 10000 rad/s)" in compiled


NAN_FORCE = [1e308, 0.0]
"""A finite tip force [N] that overflows q̈ and turns the state to NaN in the first substep."""


@pytest.mark.parametrize("name", FAST_PATHS)
def test_a_nan_state_is_reported_on_the_compiled_backend(name: str) -> None:
    """The range check fails on NaN (NaN <= bound is False), in the core's DP5 period too
    (dp5 passes the stage forces to the core); exprb43, whose error estimate is NaN as well,
    refines to its finest step and reports the state there."""
    message = simulate_message("compiled", name, ConstantTorque([0.0, 0.0]), f_ext=NAN_FORCE)
    assert ": q = [nan, nan] rad, dq = [nan, nan] rad/s left the range" in message


@pytest.mark.parametrize("name", FAST_PATHS)
def test_a_nan_state_gives_the_same_message_on_both_backends(name: str) -> None:
    compiled, python = (
        simulate_message(backend, name, ConstantTorque([0.0, 0.0]), f_ext=NAN_FORCE)
        for backend in BACKEND_NAMES
    )
    assert_same_time_and_step(compiled, python)


def test_dp5_unstable_step_diverges_with_the_same_message() -> None:
    # physics_dt = 1 ms is beyond DP5's stable step (0.41 ms) on the paper's arm.
    compiled, python = (
        diverged_message(
            functools.partial(
                run_simulation,
                CurvatureDynamics(PAPER_ARM, backend=backend),
                PID(),
                paper_ramp,
                0.05,
                integrator="dp5",
                physics_dt=1e-3,
            )
        )
        for backend in BACKEND_NAMES
    )
    assert_same_time_and_step(compiled, python)
    assert "physics_dt = 0.001 s" in compiled
    assert "the largest stable DP5 step is" in compiled


@pytest.mark.parametrize("name", FAST_PATHS)
def test_leaving_the_range_diverges_with_the_same_message_and_state(name: str) -> None:
    # q0 just inside 4π, spinning outwards: out of range within the first period, on both
    # backends at the same substep, with states equal to f's round-off (DP5) or to 1e-8 of
    # their size (exprb43, whose periods here take many substeps).
    q0, dq0 = [12.5, 0.0], [200.0, 0.0]
    zero = ConstantTorque([0.0, 0.0])
    compiled, python = (
        simulate_message(backend, name, zero, q0=q0, dq0=dq0) for backend in BACKEND_NAMES
    )
    assert "left the range (finite, |q| <= 4π rad, |dq| <= 10000 rad/s)" in compiled
    assert numbers(compiled)[0] < DT  # the time, within the first period
    assert_same_message(compiled, python, rtol=1e-12 if name == "dp5" else 1e-8)
    if name == "exprb43":
        # On the same f (the NumPy path with a zero tip force) to round-off, from t0 = 0.25 s.
        plant = plant_on(PAPER_ARM, "compiled")
        x, u = np.array([*q0, *dq0]), np.zeros(2)
        fast, same_f = (
            diverged_message(functools.partial(integrator(name, plant, x).advance, x, u, 0.25, f))
            for f in (None, no_force)
        )
        assert fast.startswith("simulation diverged at t = 0.25")
        assert_same_message(fast, same_f, rtol=1e-12)


def test_exprb43_running_out_of_substeps_reports_the_error_estimate(
    plants: dict[str, Plant], monkeypatch: pytest.MonkeyPatch
) -> None:
    # A state that needs >= 16 substeps, with the cap lowered to 4: the same message, naming
    # the tolerance and the 4 substeps, from the fast path and the NumPy paths.
    dyn = plants["compiled"].dynamics
    n = dyn.n
    q = np.full(n, 0.3)
    x, tau = np.concatenate((q, 0.0 * q)), dyn.bias(q, 0.0 * q) + 0.1
    probe = with_fast_path("exprb43", plants["compiled"], x)
    probe.advance(x, tau, 0.0, None)
    assert probe.substeps >= 16
    monkeypatch.setattr(exprb43_module, "MAX_SUBSTEPS", 4)
    expected = (
        "simulation stopped at t = 0.5 s: exprb43 could not keep its error estimate within "
        f"{exprb43_module.TOLERANCE:g} rad over the control period even with 4 substeps "
        "(physics_dt = 0.00025 s)"
    )
    for plant, force in (
        (plants["compiled"], None),
        (plants["compiled"], no_force),
        (plants["numpy"], None),
    ):
        stepper = integrator("exprb43", plant, x)
        with pytest.raises(SimulationDiverged) as info:
            stepper.advance(x, tau, 0.5, force)
        assert str(info.value) == expected


def mass_matrix_failure(name: str, backend: str) -> str:
    """The divergence of one period from t0 = 0.5 s of a plant whose M(q) is not positive
    definite: M(q) = Jᵀ B J is positive definite for any real arm, so the backend is rebuilt
    on a massless Pinocchio model of the same chain (M = 0). It fails at the first stage of
    the first of 4 substeps."""
    dyn = CurvatureDynamics(PAPER_ARM, backend=backend)
    massless = dyn.model.copy()
    for i in range(massless.njoints):
        massless.inertias[i] = massless.inertias[i].Zero()
    dyn.backend = make_backend(backend, massless, dyn.layout)
    x = np.array([0.1, 0.2, 3.0, 4.0])
    stepper = integrator(name, Plant(dyn), x, DT / 4)
    return diverged_message(lambda: stepper.advance(x, np.zeros(2), 0.5, None))


@pytest.mark.parametrize("name", FAST_PATHS)
@pytest.mark.parametrize("backend", BACKEND_NAMES)
def test_mass_matrix_not_positive_definite_diverges(name: str, backend: str) -> None:
    """At the end of the failing substep, with the state before it (the last good one)."""
    message = mass_matrix_failure(name, backend)
    assert message.startswith(
        "simulation diverged at t = 0.50025 s with physics_dt = 0.00025 s: "
        "q = [0.1, 0.2] rad, dq = [3.0, 4.0] rad/s left the range (finite, |q| <= 4π rad, "
        "|dq| <= 10000 rad/s) (M(q) is not positive definite"
    )


@pytest.mark.parametrize("name", FAST_PATHS)
def test_mass_matrix_not_positive_definite_gives_the_same_message(name: str) -> None:
    compiled, python = (mass_matrix_failure(name, backend) for backend in BACKEND_NAMES)
    assert compiled == python
