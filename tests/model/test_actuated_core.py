"""The compiled core's actuators against the Python actuator classes, through the seams.

The core advances a plant with an actuator state, x = (q, q̇, z), when the actuator
exports its parameters (``core_parameters()``, :meth:`Plant.compiled`): PressureLag (one-
sided, antagonistic, with g_q, without a lag) and ValveChamber. The Python classes are the
reference: here the core's τ(q, z, u) and ż against theirs, then whole periods and runs of
dp5 and exprb43 on their fast paths against their NumPy paths, (a) on the same dynamics
(the compiled backend without its core, so only the actuator and the period integrator
differ) and (b) against the NumPy backend.
"""

from __future__ import annotations

import numpy as np
import pytest

from softmpc import PAPER_ARM, AnalyticMPC, CurvatureDynamics, InverseActuator
from softmpc import simulate as run_simulation
from softmpc.errors import InvalidParameterError
from softmpc.model.actuators import Actuator, PressureLag, ValveChamber
from softmpc.model.backends import backend_status
from softmpc.model.plant import Plant
from softmpc.references import paper_ramp
from softmpc.sim.integrators import INTEGRATORS
from softmpc.sim.result import SimulationResult

pytestmark = pytest.mark.skipif(
    not backend_status()[0], reason="the compiled core is not built (NumPy backend only)"
)

DT = 1e-3
"""The control period [s]."""

FAST_PATHS = ("dp5", "exprb43")

ACTUATORS: dict[str, Actuator] = {
    "one-sided": PressureLag(),
    "antagonistic": PressureLag(antagonistic=True, p_min=-10e3, tau_up=(0.03, 0.02)),
    "gain_q": PressureLag(gain=(1e-6, 0.8e-6), gain_q=-2e-7, p_min=5e3),
    "instantaneous": PressureLag(tau_up=0.0, tau_down=0.0, gain_q=1e-7),
    "valve": ValveChamber(),
    "valve, volume_slope": ValveChamber(
        volume_slope=(1e-6, -0.5e-6), polytropic_index=1.3, temperature=300.0
    ),
}
"""Every kind of actuator the core drives, and the variants of their formulas."""

PRESSURE = [name for name, a in ACTUATORS.items() if isinstance(a, PressureLag)]
VALVE = [name for name, a in ACTUATORS.items() if isinstance(a, ValveChamber)]


class WithoutCore:
    """The compiled backend behind the seam without its ``core``: the integrators then take
    their NumPy paths on the same M, h, q̈ and derivatives as their fast paths."""

    name = "compiled"

    def __init__(self, inner: object) -> None:
        self.mass_matrix_and_bias = inner.mass_matrix_and_bias  # type: ignore[attr-defined]
        self.forward = inner.forward  # type: ignore[attr-defined]
        self.forward_derivatives = inner.forward_derivatives  # type: ignore[attr-defined]


class ValveWave:
    """An open-loop valve opening u = 0.8 sin(2π 7 t + phase) [1] per chamber: filling and
    venting, choked and not."""

    def __init__(self, n: int) -> None:
        self.phase = np.linspace(0.0, np.pi / 2.0, n)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return 0.8 * np.sin(2.0 * np.pi * 7.0 * t + self.phase)

    def reset(self) -> None:
        pass


def plant_of(name: str, backend: str) -> Plant:
    """The paper's arm with actuator ``name`` on ``backend`` (``"same f"``: the compiled
    backend without its core)."""
    dyn = CurvatureDynamics(PAPER_ARM, backend="numpy" if backend == "numpy" else "compiled")
    if backend == "same f":
        dyn.backend = WithoutCore(dyn.backend)
    return Plant(dyn, ACTUATORS[name])


def random_state(
    plant: Plant, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q [rad], q̇ [rad/s], z [Pa], u): z within the actuator's range, u beyond it too (a
    pressure command is clipped) or a valve opening in [−1, 1]."""
    n = plant.n
    q, dq = rng.uniform(-1.5, 1.5, n), rng.uniform(-3.0, 3.0, n)
    z = rng.uniform(-50e3, 200e3, plant.n_z)
    if isinstance(plant.actuator, ValveChamber):
        u = rng.uniform(-1.0, 1.0, plant.n_u)
    else:
        u = rng.uniform(-30e3, 200e3, plant.n_u)
    return q, dq, z, u


@pytest.mark.parametrize("name", ACTUATORS)
def test_core_actuator_evaluates_the_python_formulas(name: str, rng: np.random.Generator) -> None:
    """τ and ż of the core's actuator equal the Python class's to round-off (the same
    operations in the same order; 1e-14 allows a compiler's different rounding of sqrt)."""
    plant = plant_of(name, "compiled")
    compiled = plant.compiled()
    assert compiled is not None
    core_actuator = compiled.actuator
    assert (core_actuator.n_states, core_actuator.n_inputs) == (plant.n_z, plant.n_u)
    for _ in range(20):
        q, dq, z, u = random_state(plant, rng)
        tau = plant.actuator.torque(q, z, u)
        dz = plant.actuator.state_derivative(q, dq, z, u)
        np.testing.assert_allclose(core_actuator.torque(q, z, u), tau, rtol=1e-14, atol=0.0)
        np.testing.assert_allclose(
            core_actuator.state_derivative(q, dq, z, u), dz, rtol=1e-14, atol=1e-300
        )


@pytest.mark.parametrize("name", ACTUATORS)
def test_the_cores_plant_jacobians_are_the_python_ones(name: str, rng: np.random.Generator) -> None:
    """f, A = ∂f/∂x and B = ∂f/∂u of the core's plant (Plant::jacobians, what its exprb43 and
    sensitivity rollout take) against Plant.derivative_jacobians (the Python actuator's
    jacobians and the NumPy pull-back of the same M and h): to 1e-10 of each block's size,
    at random states and at a valve's kink u = 0."""
    plant = plant_of(name, "compiled")
    compiled = plant.compiled()
    assert compiled is not None
    for k in range(6):
        q, dq, z, u = random_state(plant, rng)
        if k == 0 and name in VALVE:
            u[0] = 0.0
        x = np.concatenate((q, dq, z))
        f, A, B = compiled.core.plant_jacobians(x, u, compiled.actuator)
        f_ref, A_ref, B_ref = plant.derivative_jacobians(x, u)
        np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-12 * np.abs(f_ref).max())
        n = plant.n
        rows = {"q̈": slice(n, 2 * n), "ż": slice(2 * n, None)}
        for label, block in rows.items():
            for got, want, what in ((A, A_ref, "A"), (B, B_ref, "B")):
                scale = float(np.abs(want[block]).max()) if want[block].size else 0.0
                message = f"{what}, {label} rows"
                np.testing.assert_allclose(
                    got[block], want[block], rtol=0.0, atol=1e-10 * scale, err_msg=message
                )
        if name == "valve, volume_slope":  # ż depends on q and q̇ through V(q)
            assert np.abs(A[2 * n :, : 2 * n]).max() > 0.0


def test_valve_at_the_side_it_is_open_to_has_no_flow() -> None:
    """p = the supply's pressure with the valve open to it: ṁ = 0 on both sides (the sign
    of the pressure difference is 0, as NumPy's)."""
    plant = plant_of("valve", "compiled")
    compiled = plant.compiled()
    assert compiled is not None
    supply = plant.actuator.supply_pressure  # type: ignore[attr-defined]
    z, u, zero = np.array(supply), np.array([0.7, 0.3]), np.zeros(2)
    np.testing.assert_array_equal(compiled.actuator.state_derivative(zero, zero, z, u), zero)
    np.testing.assert_array_equal(plant.actuator.state_derivative(zero, zero, z, u), zero)


def test_core_actuator_refuses_a_wrong_parameter_block() -> None:
    kind, parameters = ACTUATORS["one-sided"].for_segments(2).core_parameters()  # type: ignore[attr-defined]
    from softmpc.model.backends.compiled import core_actuator

    with pytest.raises(ValueError, match=r"pressure_lag takes 6 or 7 parameter arrays, got 5"):
        core_actuator(kind, 2, parameters[:5])
    with pytest.raises(ValueError, match=r"p_min must have n or 2n entries"):
        core_actuator(kind, 2, [*parameters[:2], np.zeros(3), *parameters[3:]])
    with pytest.raises(ValueError, match=r"actuator kind must be pressure_lag, pressure_source"):
        core_actuator("piston", 2, parameters)
    with pytest.raises(InvalidParameterError, match=r"n must be an integer >= 1"):
        ACTUATORS["valve"].core_parameters()  # type: ignore[attr-defined]  # not sized
    compiled = plant_of("one-sided", "compiled").compiled()
    assert compiled is not None
    three = core_actuator("pressure_lag", 3, PressureLag().for_segments(3).core_parameters()[1])
    x, u = np.zeros(4 + 2), np.zeros(2)
    with pytest.raises(ValueError, match=r"the actuator is for 3 segments, the arm has 2"):
        compiled.core.advance_dp5(x, u, 1e-4, 1, 1.0, 1.0, None, three)
    with pytest.raises(ValueError, match=r"x must have shape \(6,\)"):
        compiled.core.advance_exprb43(x[:4], u, 1e-3, 1, 1e-8, 4, 1.0, 1.0, compiled.actuator)
    with pytest.raises(ValueError, match=r"u must have shape \(2,\)"):
        compiled.core.advance_dp5(x, np.zeros(3), 1e-4, 1, 1.0, 1.0, None, compiled.actuator)


@pytest.mark.parametrize("integrator", FAST_PATHS)
@pytest.mark.parametrize("name", ACTUATORS)
def test_fast_path_for_every_actuator_the_core_knows(integrator: str, name: str) -> None:
    for backend, fast in (("compiled", True), ("numpy", False), ("same f", False)):
        plant = plant_of(name, backend)
        x = plant.initial_state(np.zeros(2), np.zeros(2))
        stepper = INTEGRATORS[integrator](plant, DT, None, x)
        assert stepper.fast_path is fast  # type: ignore[attr-defined]


def assert_same_state(actual: np.ndarray, desired: np.ndarray, n: int, rtol: float) -> None:
    """q and q̇ to ``rtol`` of their size, z [Pa] to ``rtol`` of its own."""
    for part in (slice(0, 2 * n), slice(2 * n, None)):
        if desired[part].size:
            scale = float(np.abs(desired[part]).max())
            np.testing.assert_allclose(actual[part], desired[part], rtol=rtol, atol=rtol * scale)


@pytest.mark.parametrize("integrator", FAST_PATHS)
@pytest.mark.parametrize("name", ACTUATORS)
def test_a_period_agrees_with_the_numpy_path(
    integrator: str, name: str, rng: np.random.Generator
) -> None:
    """One period from random states, on the same f: dp5 to round-off; exprb43 to 1e-10 of
    the state (φ matrices by eigendecomposition here, SciPy's expm there, each to ~1e-13,
    through its substeps) and the same substeps."""
    fast_plant, numpy_plant = plant_of(name, "compiled"), plant_of(name, "same f")
    n = fast_plant.n
    for _ in range(4):
        q, dq, z, u = random_state(fast_plant, rng)
        x = np.concatenate((q, dq, z))
        fast = INTEGRATORS[integrator](fast_plant, DT, None, x)
        python = INTEGRATORS[integrator](numpy_plant, DT, None, x)
        y_fast, y_python = fast.advance(x, u, 0.0, None), python.advance(x, u, 0.0, None)
        assert_same_state(y_fast, y_python, n, 1e-12 if integrator == "dp5" else 1e-10)
        if integrator == "exprb43":
            assert fast.substeps == python.substeps  # type: ignore[attr-defined]


def closed_loop(name: str, backend: str, integrator: str, t_final: float) -> SimulationResult:
    """The paper's MPC through the inverse map on the ramp (chambers), or the open-loop
    valve wave (valves)."""
    plant = plant_of(name, backend)
    if name in VALVE:
        controller: object = ValveWave(plant.n)
    else:
        controller = InverseActuator(AnalyticMPC(plant.dynamics, dt=DT), plant)
    return run_simulation(plant, controller, paper_ramp, t_final, integrator=integrator)


def assert_same_run(actual: SimulationResult, desired: SimulationResult, rtol: float) -> None:
    """q [rad], tip [m], τ [N·m] and z [Pa] to ``rtol`` of each one's largest value."""
    for field in ("q", "tip", "tau", "z"):
        a, d = getattr(actual, field), getattr(desired, field)
        if d is not None and d.size:  # z is None without an actuator state
            np.testing.assert_allclose(
                a, d, rtol=0.0, atol=rtol * float(np.abs(d).max()), err_msg=field
            )


RUN_RTOL = {"dp5": 1e-12, "exprb43": 1e-8}
"""How closely a 0.3 s run on the fast path follows the NumPy path on the same dynamics,
relative to each logged quantity's size. DP5 evaluates the same operations in the same
order on both (runs agree to ~1e-15; the loop amplifies that to ~4e-13 in τ for the ideal
pressure source). exprb43's φ matrices come from an eigendecomposition in the core and from
SciPy's expm in Python, ~1e-13 apart per period; the MPC through the inverse map feeds that
back each period, to ~1e-12 of the state for a lagged chamber and 3e-9 of τ for the ideal
pressure source, whose loop is the stiffest (no lag between the MPC's torque and the arm)."""


@pytest.mark.parametrize("integrator", FAST_PATHS)
@pytest.mark.parametrize("name", ACTUATORS)
def test_a_run_agrees_with_the_numpy_path(integrator: str, name: str) -> None:
    """0.3 s closed loop, fast path against the NumPy path on the same dynamics."""
    fast, python = (closed_loop(name, b, integrator, 0.3) for b in ("compiled", "same f"))
    assert fast.integrator == python.integrator == integrator
    assert_same_run(fast, python, RUN_RTOL[integrator])
    if name in ("one-sided", *VALVE):  # a lagged or valve-fed chamber: far tighter
        assert_same_run(fast, python, 1e3 * RUN_RTOL["dp5"])


@pytest.mark.parametrize("integrator", FAST_PATHS)
@pytest.mark.parametrize("name", ["antagonistic", "valve, volume_slope"])
def test_a_run_agrees_with_the_numpy_backend(integrator: str, name: str) -> None:
    """The same closed loop against the all-NumPy plant: f differs by its round-off, which
    exprb43's forward-difference Jacobian turns into ~1e-8 of A (tests/sim/
    test_integrator_backends.py), so 1e-8 over 0.2 s."""
    fast, python = (closed_loop(name, b, integrator, 0.2) for b in ("compiled", "numpy"))
    assert_same_run(fast, python, 1e-8)
