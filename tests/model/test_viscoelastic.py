"""Viscoelastic segments (softmpc/model/viscoelastic.py): the Maxwell branches against the
standard linear solid's closed form, their energy, their Jacobians, and the compiled core's
branches against the Python reference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from softmpc import simulate
from softmpc.analysis.viscoelastic import creep
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import PAPER_ARM, Segment, SoftArm
from softmpc.model.backends import backend_status
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

COMPILED = backend_status()[0]
BACKENDS = ["numpy", *(["compiled"] if COMPILED else [])]

K, D = 0.068, 0.0029
"""The paper's first segment's spring [N·m/rad] and damper [N·m·s/rad]."""


class Held:
    """A "controller" holding one command."""

    def __init__(self, u: object) -> None:
        self.u = np.asarray(u, dtype=float)

    def reset(self) -> None:
        """No state."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return self.u


def one_segment(branches: tuple[tuple[float, float], ...], damping: float = D) -> SoftArm:
    """One segment of the paper's arm with ``branches``, in zero gravity."""
    seg = Segment(0.067, 0.020, K, damping, viscoelastic=branches)
    return SoftArm(segments=(seg,), gravity=(0.0, 0.0, 0.0))


def two_segments(actuator: object = None) -> SoftArm:
    """The paper's arm with an SLS on segment 1 and a two-branch Prony series on segment 2."""
    first, second = PAPER_ARM.segments
    return SoftArm(
        segments=(
            Segment(
                first.length,
                first.mass,
                first.stiffness,
                first.damping,
                viscoelastic=((0.03, 0.2),),
            ),
            Segment(
                second.length,
                second.mass,
                second.stiffness,
                second.damping,
                viscoelastic=((0.02, 0.05), (0.01, 1.0)),
            ),
        ),
        actuator=actuator,  # type: ignore[arg-type]
    )


# ---- the segment's field ------------------------------------------------------------------


def test_a_segment_takes_branches_as_pairs_and_arrays() -> None:
    seg = Segment(0.067, 0.02, K, D, viscoelastic=np.array([[0.03, 0.2], [0.01, 2.0]]))
    assert seg.viscoelastic == ((0.03, 0.2), (0.01, 2.0))
    assert Segment(0.067, 0.02, K, D).viscoelastic == ()
    assert not PAPER_ARM.is_viscoelastic
    assert two_segments().is_viscoelastic


@pytest.mark.parametrize(
    ("branches", "error", "match"),
    [
        ("0.1", SoftMPCTypeError, r"sequence of \(stiffness, time_constant\) pairs, got str"),
        ([(0.03,)], SoftMPCTypeError, r"viscoelastic\[0\] must be a \(stiffness"),
        ([(0.0, 0.2)], InvalidParameterError, r"viscoelastic\[0\] stiffness must be > 0"),
        ([(0.03, -1.0)], InvalidParameterError, r"time_constant must be > 0 \[s\], got -1"),
        ([(0.03, 1e9)], InvalidParameterError, r"time_constant must be in \[1e-06, 1e\+06\]"),
        ([(0.03, float("nan"))], Exception, r"time_constant"),
    ],
)
def test_a_bad_branch_is_refused_by_name(branches: object, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        Segment(0.067, 0.02, K, D, viscoelastic=branches)  # type: ignore[arg-type]


def test_scaling_the_stiffness_scales_the_branches_too() -> None:
    scaled = two_segments().scaled(stiffness=2.0)
    assert scaled.segments[1].viscoelastic == ((0.04, 0.05), (0.02, 1.0))


# ---- the plant ----------------------------------------------------------------------------


def test_an_elastic_arm_has_no_branch_states() -> None:
    plant = Plant(CurvatureDynamics(PAPER_ARM))
    assert plant.viscoelastic is None
    assert plant.n_z == plant.n_za == 0
    lag = Plant(CurvatureDynamics(PAPER_ARM), PressureLag())
    assert lag.n_z == lag.n_za == 2


def test_the_branch_states_follow_the_actuators_and_start_relaxed() -> None:
    plant = Plant(CurvatureDynamics(two_segments(PressureLag())))
    assert (plant.n_za, plant.n_z) == (2, 5)
    assert plant.viscoelastic is not None
    assert plant.viscoelastic.labels == ["w1", "w2_1", "w2_2"]
    x0 = plant.initial_state(np.array([0.3, -0.2]), np.zeros(2))
    np.testing.assert_array_equal(x0[4:6], 0.0)  # the chambers at the atmosphere
    np.testing.assert_array_equal(x0[6:], [0.3, -0.2, -0.2])  # relaxed: w = q
    f = plant.derivative(x0, np.zeros(2))
    np.testing.assert_array_equal(f[6:], 0.0)  # a relaxed branch does not move


@pytest.mark.parametrize("backend", BACKENDS)
def test_held_bending_relaxes_as_the_standard_linear_solid(backend: str) -> None:
    """Held at q0 from a relaxed rest at 0 (w = 0), the torque that holds the segment is
    (K + k e^(−t/τ)) q0: through the plant's own equations (its q̈ at the held state with no
    input gives the holding torque, its ẇ the branch), integrated to 1e-12."""
    k, tau, q0 = 0.04, 0.3, 0.4
    plant = Plant(CurvatureDynamics(one_segment(((k, tau),)), backend=backend))
    dynamics = plant.dynamics
    mass = dynamics.mass_matrix(np.array([q0]))[0, 0]

    def held(w: np.ndarray) -> np.ndarray:
        return np.array([q0, 0.0, w[0]])

    solution = solve_ivp(
        lambda t, w: plant.derivative(held(w), np.zeros(1))[2:],
        (0.0, 2.0),
        [0.0],
        rtol=1e-12,
        atol=1e-14,
        dense_output=True,
    )
    t = np.linspace(0.0, 2.0, 41)
    holding = np.array([-mass * plant.derivative(held(solution.sol(s)), np.zeros(1))[1] for s in t])
    closed_form = (K + k * np.exp(-t / tau)) * q0
    np.testing.assert_allclose(holding, closed_form, rtol=1e-6)


def test_a_prony_series_relaxes_as_its_sum() -> None:
    branches = ((0.02, 0.05), (0.01, 1.0), (0.005, 10.0))
    q0 = -0.25
    plant = Plant(CurvatureDynamics(one_segment(branches)))
    mass = plant.dynamics.mass_matrix(np.array([q0]))[0, 0]

    def rhs(t: float, w: np.ndarray) -> np.ndarray:
        return plant.derivative(np.concatenate(([q0, 0.0], w)), np.zeros(1))[2:]

    solution = solve_ivp(rhs, (0.0, 5.0), np.zeros(3), rtol=1e-12, atol=1e-14, dense_output=True)
    for s in (0.0, 0.03, 0.5, 2.0, 5.0):
        x = np.concatenate(([q0, 0.0], solution.sol(s)))
        holding = -mass * plant.derivative(x, np.zeros(1))[1]
        expected = (K + sum(k * np.exp(-s / tau) for k, tau in branches)) * q0
        np.testing.assert_allclose(holding, expected, rtol=1e-6)


def test_creep_under_a_held_torque_follows_the_linear_model() -> None:
    """A step of torque held: after the inertial transient the curvature creeps as the
    inertia-free linear model K q + D q̇ + k (q − w) = τ0, k τ ẇ = k (q − w) (eq. (V2)),
    solved exactly by its matrix exponential; the elastic arm settles at τ0 / K at once."""
    k, tau, torque = 0.04, 0.3, 0.02
    run = creep(one_segment(((k, tau),)), [torque], t_final=3.0)
    A = np.array([[-(K + k) / D, k / D], [1.0 / tau, -1.0 / tau]])
    steady = np.full(2, torque / K)
    late = run.t >= 0.5
    linear = np.array([(steady + expm(A * s) @ (-steady))[0] for s in run.t[late]])
    np.testing.assert_allclose(run.q[late, 0], linear, atol=2e-4 * torque / K)
    assert run.q[late, 0][0] < 0.97 * torque / K  # still creeping at 0.5 s
    np.testing.assert_allclose(run.q[-1, 0], torque / K, rtol=2e-3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_branches_dissipate_energy_never_create_it(backend: str) -> None:
    """Free motion (no input, no gravity, no damper D: the branches are the only loss) from
    a bent, moving state: the energy ½ q̇ᵀ M q̇ + ½ K q² + Σ ½ k (q − w)² never grows, and
    what it loses is the dampers' dissipation ∫ Σ k (q − w)² / τ dt (eq. (V3))."""
    arm = SoftArm(
        segments=tuple(
            Segment(s.length, s.mass, s.stiffness, 0.0, viscoelastic=b)
            for s, b in zip(
                PAPER_ARM.segments, (((0.03, 0.2),), ((0.02, 0.05), (0.01, 1.0))), strict=True
            )
        ),
        gravity=(0.0, 0.0, 0.0),
    )
    plant = Plant(CurvatureDynamics(arm, backend=backend))
    run = simulate(
        plant,
        Held(np.zeros(2)),
        lambda t: np.zeros(2),
        t_final=1.0,
        q0=[0.5, -0.4],
        dq0=[2.0, 1.0],
        integrator="dp5",
        physics_dt=5e-4,  # DP5's error in the balance: 4e-5 of the dissipated work
    )
    branches = plant.viscoelastic
    assert branches is not None
    assert run.z is not None
    energy = np.array(
        [
            0.5 * dq @ plant.dynamics.mass_matrix(q) @ dq
            + 0.5 * arm.stiffness @ (q * q)
            + branches.energy(q, w)
            for q, dq, w in zip(run.q, run.dq, run.z, strict=True)
        ]
    )
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    assert energy[-1] < 0.5 * energy[0]
    power = np.array([branches.dissipation(q, w) for q, w in zip(run.q, run.z, strict=True)])
    dissipated = np.trapezoid(power, run.t)
    np.testing.assert_allclose(energy[0] - energy[-1], dissipated, rtol=1e-3)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("actuator", [None, PressureLag()], ids=["torque", "pressure-lag"])
def test_the_plant_jacobians_hold_with_branches(backend: str, actuator: object) -> None:
    plant = Plant(CurvatureDynamics(two_segments(actuator), backend=backend))
    rng = np.random.default_rng(3)
    x = plant.initial_state(np.array([0.4, -0.3]), np.array([0.5, -1.0]))
    x[2 * plant.n :] += (
        rng.normal(0.0, 0.05, plant.n_z) * np.r_[np.full(plant.n_za, 1e5), np.ones(3)]
    )
    u = np.array([0.01, -0.02]) if actuator is None else np.array([40e3, 60e3])
    f, A, B = plant.derivative_jacobians(x, u)
    np.testing.assert_allclose(f, plant.derivative(x, u), rtol=1e-12, atol=1e-12)
    step = 1e-6 * np.maximum(np.abs(x), 1.0)
    numeric = np.column_stack(
        [
            (plant.derivative(x + e, u) - plant.derivative(x - e, u)) / (2 * h)
            for e, h in ((np.eye(x.size)[i] * step[i], step[i]) for i in range(x.size))
        ]
    )
    np.testing.assert_allclose(A, numeric, rtol=1e-5, atol=1e-6 * np.abs(A).max())
    w = slice(2 * plant.n + plant.n_za, None)
    np.testing.assert_allclose(B[w], 0.0)  # the command does not move a branch directly


@pytest.mark.skipif(not COMPILED, reason="the compiled core is not built")
@pytest.mark.parametrize("integrator", ["dp5", "exprb43"])
@pytest.mark.parametrize("actuator", [None, PressureLag()], ids=["torque", "pressure-lag"])
def test_the_compiled_core_advances_the_branches_as_the_python_plant(
    integrator: str, actuator: object
) -> None:
    arm = two_segments(actuator)
    compiled = Plant(CurvatureDynamics(arm, backend="compiled"))
    fast = compiled.compiled()
    assert fast is not None
    assert fast.viscoelastic is not None
    reference = Plant(CurvatureDynamics(arm, backend="numpy"))
    u = np.array([0.01, -0.01]) if actuator is None else np.array([50e3, 20e3])
    # 0.1 s: a time constant off by 0.1 % (the slowest branch's) moves q by 4e-7 rad there.
    runs = [
        simulate(p, Held(u), lambda t: np.zeros(2), t_final=0.1, integrator=integrator)
        for p in (compiled, reference)
    ]
    np.testing.assert_allclose(runs[0].q, runs[1].q, atol=1e-9)
    np.testing.assert_allclose(runs[0].z, runs[1].z, rtol=1e-8, atol=1e-9)


@pytest.mark.skipif(not COMPILED, reason="the compiled core is not built")
def test_the_core_branches_evaluate_the_python_formulas_and_refuse_bad_ones() -> None:
    from softmpc.model import _dynamics_core
    from softmpc.model.backends.compiled import core_viscoelastic

    branches = Plant(CurvatureDynamics(two_segments())).viscoelastic
    assert branches is not None
    core = core_viscoelastic(branches)
    q, w = np.array([0.3, -0.2]), np.array([0.1, 0.05, -0.4])
    np.testing.assert_allclose(core.torque(q, w), branches.torque(q, w), rtol=1e-15)
    np.testing.assert_allclose(
        core.state_derivative(q, w), branches.state_derivative(q, w), rtol=1e-15
    )
    with pytest.raises(ValueError, match="must be > 0"):
        _dynamics_core.Viscoelastic([0], np.array([0.1]), np.array([0.0]))
    with pytest.raises(ValueError, match="one entry per branch"):
        _dynamics_core.Viscoelastic([0, 1], np.array([0.1]), np.array([1.0]))
    dynamics = CurvatureDynamics(PAPER_ARM, backend="compiled")
    with pytest.raises(ValueError, match="acts on coordinate 2, the arm has 2"):
        dynamics.backend.core.advance_dp5(  # type: ignore[attr-defined]
            np.zeros(5),
            np.zeros(2),
            1e-4,
            1,
            10.0,
            1e3,
            None,
            None,
            _dynamics_core.Viscoelastic([2], np.array([0.1]), np.array([1.0])),
        )


def test_simulate_takes_the_actuators_state_alone_and_relaxes_the_branches() -> None:
    plant = Plant(CurvatureDynamics(two_segments(PressureLag())))
    run = simulate(
        plant,
        Held(np.zeros(2)),
        lambda t: np.zeros(2),
        t_final=0.01,
        q0=[0.2, 0.1],
        z0=[1e3, 2e3],
    )
    assert run.z is not None
    np.testing.assert_allclose(run.z[0], [1e3, 2e3, 0.2, 0.1, 0.1])
    with pytest.raises(ShapeError, match="z0"):
        simulate(plant, Held(np.zeros(2)), lambda t: np.zeros(2), t_final=0.01, z0=[1.0])
