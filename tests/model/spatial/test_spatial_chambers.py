"""Chambers at angles around spatial segments: the map τ = G p (S14)-(S15), the actuators'
spatial forms, their sizing, the plant (the compiled core's chamber map against the Python
actuator, a run on the core against the NumPy path) and the validation of the chamber
fields."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from actuator_helpers import Hold

from softmpc.errors import InvalidParameterError, NonFiniteError
from softmpc.model.actuators import PressureLag, ValveChamber
from softmpc.model.actuators.base import FD_RELATIVE_STEP
from softmpc.model.arm import Segment, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

GAIN = 4e-7  # [N·m/Pa]
RADIUS = 0.006  # [m]
LENGTH = 0.1  # [m]


def _segment(elongation: bool = True) -> Segment:
    extra = {"axial_stiffness": 10.0, "axial_damping": 0.1} if elongation else {}
    return Segment(
        length=LENGTH,
        mass=0.03,
        stiffness=0.1,
        damping=0.004,
        spatial=True,
        elongation=elongation,
        **extra,  # type: ignore[arg-type]
    )


def _arm(actuator: object, n: int = 1, elongation: bool = True, gravity: float = 0.0) -> SoftArm:
    return SoftArm(
        segments=(_segment(elongation),) * n,
        gravity=(0.0, 0.0, gravity),
        actuator=actuator,  # type: ignore[arg-type]
    )


def test_the_chamber_torque_is_the_hand_computation() -> None:
    angles = (0.3, 2.1, 4.4)
    arm = _arm(PressureLag(gain=GAIN, chamber_radius=RADIUS, chamber_angles=angles))
    actuator = arm.actuator
    assert isinstance(actuator, PressureLag)
    p = np.array([20e3, 50e3, 35e3])
    tau = actuator.torque(np.zeros(3), p, p)
    # By hand: each chamber pushes b towards its angle + π with g p, and stretches the
    # segment by its area g / r times L.
    bx = -GAIN * (20e3 * math.cos(0.3) + 50e3 * math.cos(2.1) + 35e3 * math.cos(4.4))
    by = -GAIN * (20e3 * math.sin(0.3) + 50e3 * math.sin(2.1) + 35e3 * math.sin(4.4))
    e = LENGTH * (GAIN / RADIUS) * (20e3 + 50e3 + 35e3)
    np.testing.assert_allclose(tau, [bx, by, e], rtol=1e-14, atol=0.0)


def test_a_chamber_bends_the_segment_away_from_it() -> None:
    # The chamber at 0° (on +x) bends the segment towards −x: bx < 0 (b = θ (cos φ, sin φ)
    # bends towards (cos φ, sin φ)); the tip moves to −x.
    arm = _arm(PressureLag(gain=GAIN, chamber_radius=RADIUS), elongation=False)
    plant = Plant(CurvatureDynamics(arm))
    tau = plant.actuator.torque(np.zeros(2), np.array([1e4, 0.0, 0.0]), np.zeros(3))
    np.testing.assert_allclose(tau, [-GAIN * 1e4, 0.0], atol=1e-20)


def test_three_equal_pressures_stretch_without_bending() -> None:
    arm = _arm(PressureLag(gain=GAIN, chamber_radius=RADIUS), n=2)
    actuator = arm.actuator
    assert isinstance(actuator, PressureLag)
    p = np.full(6, 40e3)
    tau = actuator.torque(np.zeros(6), p, p)
    axial = LENGTH * 3 * (GAIN / RADIUS) * 40e3
    np.testing.assert_allclose(tau[[0, 1, 3, 4]], 0.0, atol=1e-14 * GAIN * 40e3)  # rounding
    np.testing.assert_allclose(tau[[2, 5]], axial, rtol=1e-14)


def test_an_antagonistic_pair_is_the_planar_antagonistic_actuator() -> None:
    # Four chambers at 90°: the pair at 180° (bends towards +x) and 0° (towards −x) on a
    # spatial segment without elongation, by = 0: the planar antagonistic chambers on q = bx.
    spatial = _arm(
        PressureLag(
            gain=GAIN,
            chamber_radius=RADIUS,
            chamber_angles=(0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi),
        ),
        elongation=False,
    ).actuator
    planar_arm = SoftArm(
        segments=(Segment(length=LENGTH, mass=0.03, stiffness=0.1, damping=0.004),),
        actuator=PressureLag(gain=GAIN, antagonistic=True),
    )
    planar = planar_arm.actuator
    assert spatial is not None
    assert planar is not None
    for p1, p2 in ((60e3, 10e3), (5e3, 90e3), (30e3, 30e3)):
        p = np.array([p2, 0.0, p1, 0.0])
        tau = spatial.torque(np.array([0.2, 0.0]), p, p)
        flat = planar.torque(np.array([0.2]), np.array([p1, p2]), np.array([p1, p2]))
        np.testing.assert_allclose(tau[0], flat[0], rtol=1e-15)
        assert abs(tau[1]) <= 1e-15 * GAIN * 1e5


@pytest.mark.parametrize("kind", ["lag", "source", "valve"])
def test_the_jacobians_are_central_differences(kind: str) -> None:
    rng = np.random.default_rng(3)
    given = {
        "lag": PressureLag(gain=GAIN, chamber_radius=RADIUS),
        "source": PressureLag(gain=GAIN, chamber_radius=RADIUS, tau_up=0.0, tau_down=0.0),
        "valve": ValveChamber(gain=GAIN, chamber_radius=RADIUS, volume=8e-6, volume_slope=1e-6),
    }[kind]
    arm = _arm(given, n=2)
    actuator = arm.actuator
    assert actuator is not None
    q, dq = rng.uniform(-0.5, 0.5, 6), rng.uniform(-1.0, 1.0, 6)
    z = rng.uniform(1e3, 60e3, actuator.n_states)
    u = rng.uniform(0.1, 0.9, 6) if kind == "valve" else rng.uniform(1e3, 100e3, 6)
    own = actuator.jacobians(q, dq, z, u)  # type: ignore[attr-defined]
    stripped = _Differenced(actuator)
    from softmpc.model.actuators.base import actuator_jacobians

    fd = actuator_jacobians(stripped, q, dq, z, u)  # type: ignore[arg-type]
    for name, a, b in zip(own._fields, own, fd, strict=True):
        scale = max(float(np.abs(b).max(initial=0.0)), 1e-30)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e3 * FD_RELATIVE_STEP * scale, err_msg=name)


class _Differenced:
    """The actuator without its own ``jacobians``: actuator_jacobians differentiates it."""

    def __init__(self, actuator: object) -> None:
        self.torque = actuator.torque  # type: ignore[attr-defined]
        self.state_derivative = actuator.state_derivative  # type: ignore[attr-defined]


def test_a_valve_chambers_volume_follows_its_own_bending() -> None:
    arm = _arm(ValveChamber(gain=GAIN, chamber_radius=RADIUS, volume_slope=1e-6), elongation=False)
    valve = arm.actuator
    assert isinstance(valve, ValveChamber)
    b = np.array([0.3, -0.2])
    s = [
        -(math.cos(a) * b[0] + math.sin(a) * b[1]) for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)
    ]
    np.testing.assert_allclose(valve.volume_at(b), 8e-6 + 1e-6 * np.array(s), rtol=1e-14)
    assert valve.n_states == 3
    assert valve.n_inputs == 3


def test_the_plant_settles_at_the_static_bend() -> None:
    from softmpc.references import constant
    from softmpc.sim.loop import simulate

    arm = _arm(PressureLag(gain=GAIN, chamber_radius=RADIUS))
    plant = Plant(CurvatureDynamics(arm, backend="auto"))
    assert plant.compiled() is not None  # the core drives the chamber map
    p = np.array([0.0, 40e3, 10e3])
    res = simulate(plant, Hold(p.tolist()), constant(np.zeros(3)), 3.0)
    assert res.u is not None
    assert res.z is not None
    assert res.u.shape == (res.t.shape[0], 3)
    np.testing.assert_allclose(res.z[-1], p, rtol=1e-9)
    # Without gravity the rest is K q = G p, by hand from (S14)-(S15).
    c, s = math.cos(2 * math.pi / 3), math.sin(2 * math.pi / 3)
    tau = np.array(
        [
            -GAIN * (40e3 * c + 10e3 * c),
            -GAIN * (40e3 * s - 10e3 * s),
            LENGTH * GAIN / RADIUS * 50e3,
        ]
    )
    np.testing.assert_allclose(res.q[-1], tau / np.array([0.1, 0.1, 10.0]), rtol=2e-4)


def test_sizing_takes_the_segments_half_radius_and_keeps_its_size() -> None:
    arm = _arm(PressureLag(gain=GAIN), n=2)
    actuator = arm.actuator
    assert isinstance(actuator, PressureLag)
    assert actuator.chamber_radius == (0.004, 0.004)  # Segment's default radius 8 mm, halved
    assert actuator.n_inputs == 6
    assert actuator.for_segments(6) is actuator
    assert actuator.for_segments(2) is actuator
    with pytest.raises(InvalidParameterError, match=r"sized for a spatial arm of 2 segments"):
        actuator.for_segments(4)
    kind, parameters = actuator.core_parameters()
    assert kind == "pressure_lag"
    assert [a.size for a in parameters] == [0, 0, 6, 6, 6, 6, 6 * 6]  # G: 6 coordinates x 6
    chamber_map = actuator.chamber_map
    assert chamber_map is not None
    np.testing.assert_array_equal(parameters[-1].reshape(6, 6), chamber_map.matrix)


def test_the_planar_actuator_is_unchanged() -> None:
    planar = PressureLag(gain=(1e-6, 2e-6)).for_segments(2)
    assert planar.chamber_map is None
    assert planar.n_inputs == 2
    assert planar.core_parameters() is not None


@pytest.mark.parametrize(
    ("fields", "error", "match"),
    [
        ({"chamber_angles": (0.0, math.pi)}, InvalidParameterError, r"at least 3 angles"),
        ({"chamber_angles": (0.0, 1.0, 1.0)}, InvalidParameterError, r"distinct modulo 2π"),
        ({"chamber_angles": (0.0, 0.5, 1.0)}, InvalidParameterError, r"no gap of π or more"),
        ({"chamber_angles": (0.0, 2.0, float("nan"))}, NonFiniteError, r"chamber_angles"),
        ({"chamber_radius": 0.0}, InvalidParameterError, r"chamber_radius must be > 0"),
        ({"chamber_radius": -0.01}, InvalidParameterError, r"chamber_radius must be > 0"),
    ],
)
def test_bad_chamber_fields_are_refused(fields: dict[str, object], error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        PressureLag(**fields)  # type: ignore[arg-type]
    with pytest.raises(error, match=match):
        ValveChamber(**fields)  # type: ignore[arg-type]


def test_chamber_fields_on_a_planar_arm_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match=r"chamber_angles: chambers at angles"):
        SoftArm(
            segments=(Segment(length=0.1, mass=0.02, stiffness=0.07, damping=0.003),),
            actuator=PressureLag(chamber_angles=(0.0, 2.0, 4.0)),
        )


@pytest.mark.parametrize("fields", [{"antagonistic": True}, {"gain_q": 1e-7}])
def test_planar_only_fields_on_a_spatial_arm_are_refused(fields: dict[str, object]) -> None:
    with pytest.raises(InvalidParameterError, match=r"antagonistic and gain_q are a planar"):
        _arm(PressureLag(**fields))  # type: ignore[arg-type]


def test_the_trunk_file_has_three_chambers_per_segment(tmp_path: Path) -> None:
    import tomllib

    from softmpc.io.arm_file import arm_to_toml, load_arm

    path = Path(__file__).resolve().parents[3] / "models" / "spatial_trunk.toml"
    arm = load_arm(path)
    actuator = arm.actuator
    assert isinstance(actuator, PressureLag)
    assert actuator.chambers == 3
    assert actuator.n_inputs == 9
    # gain = A r_c = π r³ / 12 with r_c = r / 2 (the file's derivation)
    radii = np.array([s.radius for s in arm.segments])
    np.testing.assert_allclose(actuator.gain, np.pi * radii**3 / 12, rtol=5e-3)
    np.testing.assert_allclose(actuator.chamber_radius, radii / 2, rtol=1e-12)
    text = arm_to_toml(arm)
    copy = tmp_path / "trunk.toml"
    copy.write_text(text, encoding="utf-8")
    assert load_arm(copy).actuator == actuator
    written = tomllib.loads(text)["segments"][0]["actuator"]["chamber_angles"]
    assert written == list(actuator.chamber_angles or ())


CORE_CASES = {
    "lag, elongation": (PressureLag(gain=GAIN, chamber_radius=RADIUS, tau_up=0.02), True),
    "lag, bending only": (
        PressureLag(gain=(GAIN, 2 * GAIN), chamber_radius=RADIUS, chamber_angles=(0.2, 1.9, 4.0)),
        False,
    ),
    "instantaneous": (
        PressureLag(gain=GAIN, chamber_radius=RADIUS, tau_up=0.0, tau_down=0.0),
        True,
    ),
    "valve, elongation": (
        ValveChamber(gain=GAIN, chamber_radius=RADIUS, volume=8e-6, volume_slope=1e-6),
        True,
    ),
    "valve, bending only": (
        ValveChamber(
            gain=(GAIN, 2 * GAIN),
            chamber_radius=RADIUS,
            chamber_angles=(0.2, 1.9, 4.0),
            volume=8e-6,
            volume_slope=(1e-6, -0.5e-6),
            polytropic_index=1.3,
        ),
        False,
    ),
}
"""Chambers at angles the compiled core drives: with a lag and without, valve-fed, with and
without elongation, two segments (their chambers' columns and rows apart)."""


def _random_command(plant: Plant, rng: np.random.Generator) -> np.ndarray:
    """A pressure command beyond the chambers' range (it is clipped) or a valve opening."""
    if isinstance(plant.actuator, ValveChamber):
        return rng.uniform(-1.0, 1.0, plant.n_u)
    return rng.uniform(-30e3, 200e3, plant.n_u)


class _WithoutCore:
    """The compiled backend without its ``core``: the integrators take their NumPy paths on
    the same M, h, q̈ and derivatives as the fast paths."""

    name = "compiled"

    def __init__(self, inner: object) -> None:
        self.mass_matrix_and_bias = inner.mass_matrix_and_bias  # type: ignore[attr-defined]
        self.forward = inner.forward  # type: ignore[attr-defined]
        self.forward_derivatives = inner.forward_derivatives  # type: ignore[attr-defined]


def _core_plant(case: str, core: bool = True) -> Plant:
    actuator, elongation = CORE_CASES[case]
    dyn = CurvatureDynamics(_arm(actuator, n=2, elongation=elongation, gravity=-9.81),
                            backend="compiled")  # fmt: skip
    if not core:
        dyn.backend = _WithoutCore(dyn.backend)
    return Plant(dyn)


@pytest.mark.parametrize("case", CORE_CASES)
def test_the_cores_chamber_map_evaluates_the_python_formulas(case: str) -> None:
    """τ = G p and ż of the core's actuator equal the Python actuator's at random states."""
    pytest.importorskip("softmpc.model._dynamics_core")
    plant = _core_plant(case)
    compiled = plant.compiled()
    assert compiled is not None
    core = compiled.actuator
    assert (core.n_states, core.n_inputs) == (plant.n_z, plant.n_u) == (
        plant.n_z, 6
    )  # fmt: skip
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, dq = rng.uniform(-0.8, 0.8, plant.n), rng.uniform(-3.0, 3.0, plant.n)
        z, u = rng.uniform(0.0, 150e3, plant.n_z), _random_command(plant, rng)
        tau = plant.actuator.torque(q, z, u)
        assert np.abs(tau).max() > 0.0
        np.testing.assert_allclose(
            core.torque(q, z, u), tau, rtol=1e-13, atol=1e-15 * np.abs(tau).max()
        )
        np.testing.assert_allclose(
            core.state_derivative(q, dq, z, u), plant.actuator.state_derivative(q, dq, z, u),
            rtol=1e-14, atol=1e-300,
        )  # fmt: skip


@pytest.mark.parametrize("case", CORE_CASES)
def test_the_cores_plant_jacobians_are_the_python_ones(case: str) -> None:
    """f, ∂f/∂x and ∂f/∂u of the core's plant (Plant::jacobians: the chamber map, the valves'
    volumes V₀ + V_q s_i through the chamber directions) against Plant.derivative_jacobians,
    to 1e-10 of each block's size, at random states."""
    pytest.importorskip("softmpc.model._dynamics_core")
    plant = _core_plant(case)
    compiled = plant.compiled()
    assert compiled is not None
    n = plant.n
    rng = np.random.default_rng(7)
    for _ in range(6):
        q, dq = rng.uniform(-0.8, 0.8, n), rng.uniform(-3.0, 3.0, n)
        x = np.concatenate((q, dq, rng.uniform(0.0, 150e3, plant.n_z)))
        u = _random_command(plant, rng)
        f, A, B = compiled.core.plant_jacobians(x, u, compiled.actuator)
        f_ref, A_ref, B_ref = plant.derivative_jacobians(x, u)
        np.testing.assert_allclose(f, f_ref, rtol=0.0, atol=1e-12 * np.abs(f_ref).max())
        for rows in (slice(n, 2 * n), slice(2 * n, None)):
            for got, want in ((A, A_ref), (B, B_ref)):
                if want[rows].size:  # no ż rows without a lag
                    scale = float(np.abs(want[rows]).max())
                    np.testing.assert_allclose(got[rows], want[rows], rtol=0.0, atol=1e-10 * scale)
        if isinstance(plant.actuator, ValveChamber):  # ż couples to q, q̇ through S
            assert np.abs(A[2 * n :, : 2 * n]).max() > 0.0


@pytest.mark.parametrize("integrator", ["dp5", "exprb43"])
@pytest.mark.parametrize("case", CORE_CASES)
def test_a_run_on_the_core_agrees_with_the_numpy_path(case: str, integrator: str) -> None:
    """0.3 s of unequal, stepping pressures under gravity: the core's fast path against the
    NumPy path on the same dynamics, q to 1e-9 of its peak (dp5's same operations to
    round-off, exprb43's φ by eigendecomposition against SciPy's expm)."""
    pytest.importorskip("softmpc.model._dynamics_core")
    from softmpc.references import constant
    from softmpc.sim.loop import simulate

    valve = isinstance(CORE_CASES[case][0], ValveChamber)
    command = [0.2, 0.9, 0.4, 1.0, 0.1, 0.6] if valve else [20e3, 90e3, 40e3, 120e3, 10e3, 60e3]
    runs = []
    for core in (True, False):
        plant = _core_plant(case, core)
        assert (plant.compiled() is not None) is core
        runs.append(simulate(plant, Hold(command), constant(np.zeros(plant.n)), 0.3,
                             integrator=integrator))  # fmt: skip
    fast, python = runs
    peak = float(np.abs(python.q).max())
    assert peak > 0.05  # it bent
    np.testing.assert_allclose(fast.q, python.q, rtol=0.0, atol=1e-9 * peak)
    np.testing.assert_allclose(fast.tau, python.tau, rtol=0.0,
                               atol=1e-9 * float(np.abs(python.tau).max()))  # fmt: skip


def test_the_core_refuses_a_chamber_map_of_the_wrong_size() -> None:
    pytest.importorskip("softmpc.model._dynamics_core")
    from softmpc.model.backends.compiled import core_actuator

    plant = _core_plant("lag, elongation")
    kind, parameters = plant.actuator.core_parameters()  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match=r"chamber map must have n x k = 6 x 6 entries, got 35"):
        core_actuator(kind, 6, [*parameters[:6], parameters[6][:35]])
    with pytest.raises(ValueError, match=r"chamber map must be finite"):
        core_actuator(kind, 6, [*parameters[:6], np.full(36, np.nan)])
    with pytest.raises(ValueError, match=r"parameter 0 must have 0 entries, got 6"):
        core_actuator(kind, 6, [np.ones(6), *parameters[1:]])
