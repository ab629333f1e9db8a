"""Tendons (eqs. (T1)-(T3)): the moment arms against the length of a fibre measured along
the arc, frictionless statics against independently written energies, the capstan law,
the hysteresis friction makes, slack and clipping, and bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from contact_statics import ArmData, energy
from scipy.optimize import minimize, root
from spatial_helpers import reference

import softmpc
from softmpc.errors import InvalidParameterError, ShapeError
from softmpc.model.actuators.tendons import Tendons
from softmpc.references import constant

PAPER = softmpc.PAPER_ARM
SPATIAL = softmpc.SoftArm(
    tuple(
        dataclasses.replace(s, spatial=True, elongation=True, axial_stiffness=40.0 * (i + 1))
        for i, s in enumerate(PAPER.segments)
    ),
    gravity=(1.0, -2.0, -9.0),
)


def _equilibrium(plant: softmpc.Plant, u: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """The rest q of the plant under the constant command u (q̈ = 0 at q̇ = 0, the
    actuator's state at its steady value for u)."""
    n = plant.n
    z = plant.actuator.initial_state()
    if plant.actuator.has_lag:
        z[: plant.actuator.n_tendons] = plant.actuator.command(u)

    def accelerations(q: np.ndarray) -> np.ndarray:
        x = np.concatenate((q, np.zeros(n), z))
        return plant.derivative(x, u)[n : 2 * n]

    solution = root(accelerations, q0, method="hybr", tol=1e-14)
    rest = np.asarray(solution.x)
    # q̈ is ~1e4 rad/s² per rad here: a residual below 1e-7 puts q within ~1e-11 rad
    assert np.abs(accelerations(rest)).max() < 1e-7, solution.message
    return rest


def _fibre_length(arm: softmpc.SoftArm, q: np.ndarray, offsets: np.ndarray) -> float:
    """A fibre's length, measured along 20 000 points per segment: at fraction f of segment
    i it sits at the arc's point plus the frame's turn of its offset in the section (the
    sub-arc of fraction f bends by f b and is f L (1 + e) long), up to its anchor (the end
    of the last segment where its offset is not 0). Written from the geometry, not from
    softmpc's kinematics."""
    total, base, frame, row = 0.0, np.zeros(3), np.eye(3), 0
    f = np.linspace(0.0, 1.0, 20_001)
    anchor = max(i for i, r in enumerate(offsets) if np.any(np.asarray(r) != 0.0))
    for i, segment in enumerate(arm.segments[: anchor + 1]):
        bx, by = q[row], q[row + 1]
        e = q[row + 2] if segment.elongation else 0.0
        row += segment.n_coordinates
        length = segment.length * (1.0 + e)
        theta = math.hypot(bx, by)
        a = f * theta
        s = np.where(a > 0, np.sin(a) / np.where(a > 0, a, 1.0), 1.0)
        c = np.where(a > 0, (1.0 - np.cos(a)) / np.where(a > 0, a * a, 1.0), 0.5)
        local = f[:, None] * length * np.stack((f * bx * c, f * by * c, s), axis=1)
        axis = np.array([-by, bx, 0.0]) / theta if theta > 0 else np.array([1.0, 0.0, 0.0])
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        turns = np.eye(3) + np.sin(a)[:, None, None] * K + (1 - np.cos(a))[:, None, None] * (K @ K)
        r = np.array([offsets[i][0], offsets[i][1], 0.0])
        points = base + (local + turns @ r) @ frame.T
        total += float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
        base = base + frame @ local[-1]
        frame = frame @ turns[-1]
    return total


def test_the_moment_arms_are_the_fibres_length_derivatives(rng) -> None:
    """Without friction τ = −Σ T_j ∂ℓ_j/∂q, ℓ_j measured along the bent, elongated arm
    (_fibre_length): to 1e-6 of |τ| at random states of two elongating spatial segments,
    tendons through both or one of them."""
    offsets = [[(0.004, 0.0), (0.003, 0.001)], [(-0.002, 0.003), (0.0, 0.0)]]
    tendons = Tendons(offsets, tension_max=20.0).for_arm(SPATIAL)
    T = np.array([3.0, 2.0])
    for _ in range(3):
        q = np.concatenate([(*rng.uniform(-0.6, 0.6, 2), rng.uniform(-0.2, 0.2)) for _ in range(2)])
        tau = tendons.torque(q, np.zeros(0), T)
        expected = np.zeros(6)
        for j in range(2):
            for k in range(6):
                step = np.zeros(6)
                step[k] = 1e-5
                d = _fibre_length(SPATIAL, q + step, np.array(offsets[j])) - _fibre_length(
                    SPATIAL, q - step, np.array(offsets[j])
                )
                expected[k] -= T[j] * d / 2e-5
        np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-6 * np.abs(expected).max())


def test_frictionless_statics_of_the_paper_arm() -> None:
    """One tendon at d through both segments, then with a second one through segment 1:
    the plant's rest solves K q + G(q) = Σ_j T_j d_j, the minimiser of V(q) + Σ_j T_j ℓ_j(q)
    with V written from the arc geometry (tests/support/contact_statics.py) and
    ℓ_j = Σ_i (L_i − d_ji q_i): to 1e-6 rad."""
    data = ArmData(
        np.array([s.length for s in PAPER.segments]), PAPER.masses,
        np.array([s.stiffness for s in PAPER.segments]), 0.0, 9.81,
    )  # fmt: skip
    for offsets, T in (
        ([[0.005, 0.005]], [3.0]),
        ([[0.005, 0.005], [-0.004, 0.0]], [3.0, 2.0]),
    ):
        d, tensions = np.array(offsets), np.array(T)
        plant = softmpc.Plant(softmpc.CurvatureDynamics(PAPER), Tendons(offsets, tension_max=10.0))
        rest = _equilibrium(plant, tensions, np.zeros(2))

        def total(q: np.ndarray, d=d, tensions=tensions) -> float:
            lengths = (data.lengths[None, :] - d * q[None, :]).sum(axis=1)
            return energy(q, np.zeros(2), data) + float(tensions @ lengths)

        oracle = minimize(total, np.zeros(2), method="BFGS", options={"gtol": 1e-12}).x
        np.testing.assert_allclose(rest, oracle, rtol=0, atol=1e-6)
        assert np.abs(rest).min() > 0.05


def test_frictionless_statics_of_a_spatial_arm() -> None:
    """Two tendons with offsets in the section on two elongating spatial segments: at the
    plant's rest K q + g(q) = τ with g from the independent Lagrangian and τ the fibres'
    −T ∂ℓ/∂q (measured along the arc): the residual within 1e-6 of the tendons' torque."""
    offsets = [[(0.004, 0.0), (0.003, 0.001)], [(-0.002, 0.003), (-0.002, 0.003)]]
    T = np.array([3.0, 2.0])
    plant = softmpc.Plant(softmpc.CurvatureDynamics(SPATIAL), Tendons(offsets, tension_max=10.0))
    rest = _equilibrium(plant, T, np.zeros(6))
    stiffness = np.concatenate([s.coordinate_stiffness for s in SPATIAL.segments])
    gravity = reference(SPATIAL, rest, np.zeros(6)).gravity
    tau = np.zeros(6)
    for j in range(2):
        for k in range(6):
            step = np.zeros(6)
            step[k] = 1e-5
            d = _fibre_length(SPATIAL, rest + step, np.array(offsets[j])) - _fibre_length(
                SPATIAL, rest - step, np.array(offsets[j])
            )
            tau[k] -= T[j] * d / 2e-5
    residual = stiffness * rest + gravity - tau
    assert np.abs(residual).max() < 1e-6 * np.abs(tau).max()
    assert np.abs(rest[[0, 1, 3, 4]]).min() > 0.01  # it bends in both directions


def test_the_capstan_law_through_one_bent_segment() -> None:
    """A tendon through segment 1 only, pulled in (σ = 1) and held: its tension at the far
    end is T e^(−μθ), paid out (σ = −1) T e^(μθ), the mean over the segment
    T (1 − e^(−μθ))/(μθ); to 1e-12 (the formula is the check's, so also a run: below)."""
    tendons = Tendons([[0.005, 0.0]], friction=0.3, tension_max=20.0).for_segments(2)
    q, T = np.array([0.8, -0.4]), np.array([4.0])
    for sigma, sign in ((1.0, -1.0), (-1.0, 1.0)):
        far = tendons.far_tensions(q, np.array([sigma]), T)
        np.testing.assert_allclose(far[0, 0], 4.0 * math.exp(sign * 0.3 * 0.8), rtol=1e-12)
        assert far[0, 1] == 0.0  # beyond its anchor
        mean = 4.0 * (1 - math.exp(sign * 0.3 * 0.8)) / (-sign * 0.3 * 0.8)
        np.testing.assert_allclose(tendons.torque(q, np.array([sigma]), T), [0.005 * mean, 0.0])


def test_a_tendon_pulled_slowly_and_held_is_at_the_capstan_tension() -> None:
    """The paper's arm, one tendon through both segments, μ = 0.2, its tension raised
    smoothly from 0 to 4 N over 3 s (it only pulls in): while it pulls, the friction state
    is 1 and each segment's far tension T e^(−μ Θ) (Θ the wraps so far) to 1e-6; held
    after, σ stays above 0.98 (the arm's small overshoot pays out a few µm) and the arm
    rests less bent than without friction."""
    tendons = Tendons([[0.005, 0.005]], friction=0.2, tension_max=10.0)
    plant = softmpc.Plant(softmpc.CurvatureDynamics(PAPER), tendons)

    class Ramp:
        def reset(self) -> None:
            pass

        def __call__(self, t, q, dq, ref):
            return np.array([2.0 * (1.0 - math.cos(math.pi * min(t / 3.0, 1.0)))])

    result = softmpc.simulate(plant, Ramp(), constant((0.0, 0.0)), t_final=3.3)
    k = int(np.searchsorted(result.t, 2.75))
    q, z, T = result.q[k], result.z[k], Ramp()(result.t[k], None, None, None)
    assert abs(z[0] - 1.0) < 1e-6
    far = plant.actuator.far_tensions(q, z, T)
    np.testing.assert_allclose(far[0], T[0] * np.exp(-0.2 * np.cumsum(np.abs(q))), rtol=1e-6)
    assert result.z[-1, 0] > 0.98
    free = softmpc.Plant(softmpc.CurvatureDynamics(PAPER), Tendons([[0.005, 0.005]]))
    frictionless = _equilibrium(free, np.array([4.0]), result.q[-1])
    assert np.all(np.abs(result.q[-1]) < np.abs(frictionless) - 0.005)


def test_friction_makes_the_rest_depend_on_the_loading_history() -> None:
    """Raised to 3 N and held, the arm (μ = 0.3) rests less bent than the frictionless
    rest under 3 N; raised to 5 N, lowered to 3 N and held, more bent: the hysteresis."""

    def rest(peak: float) -> np.ndarray:
        plant = softmpc.Plant(
            softmpc.CurvatureDynamics(PAPER), Tendons([[0.005, 0.005]], friction=0.3)
        )

        class Profile:
            def reset(self) -> None:
                pass

            def __call__(self, t, q, dq, ref):
                up = 0.5 * (1.0 - math.cos(math.pi * min(t, 1.0)))
                down = 0.5 * (1.0 - math.cos(math.pi * min(max(t - 1.0, 0.0), 1.0)))
                return np.array([peak * up + (3.0 - peak) * down])

        return softmpc.simulate(plant, Profile(), constant((0.0, 0.0)), t_final=2.5).q[-1]

    free = softmpc.Plant(softmpc.CurvatureDynamics(PAPER), Tendons([[0.005, 0.005]]))
    frictionless = _equilibrium(free, np.array([3.0]), np.full(2, 0.3))
    loading, unloading = rest(3.0), rest(5.0)
    assert np.all(loading < frictionless - 0.005)
    assert np.all(unloading > frictionless + 0.005)


def test_a_tendon_never_pushes() -> None:
    """A negative or zero command gives no torque (slack), one above tension_max is held
    there; with a lag the tension decays to 0 from a negative command, never below."""
    tendons = Tendons([[0.005, 0.005], [-0.005, -0.005]], tension_max=6.0).for_segments(2)
    q = np.array([0.3, 0.2])
    np.testing.assert_array_equal(tendons.torque(q, np.zeros(0), np.array([-2.0, 0.0])), 0.0)
    np.testing.assert_allclose(
        tendons.torque(q, np.zeros(0), np.array([9.0, -1.0])), [0.03, 0.03], rtol=1e-15
    )
    lagged = Tendons([[0.005, 0.005]], tau=0.02).for_segments(2)
    plant = softmpc.Plant(softmpc.CurvatureDynamics(PAPER), lagged)

    class Negative:
        def reset(self) -> None:
            pass

        def __call__(self, t, q, dq, ref):
            return np.array([4.0 if t < 0.5 else -50.0])

    result = softmpc.simulate(plant, Negative(), constant((0.0, 0.0)), t_final=1.0)
    assert result.z[:, 0].min() >= 0.0
    assert result.z[-1, 0] < 1e-6
    assert result.z[400, 0] > 3.9


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"offsets": [[0.02, 0.005]]}, InvalidParameterError, r"offsets\[0\]\[0\] .* radius"),
        ({"offsets": [[0.005, 0.0]], "friction": -0.1}, InvalidParameterError, "friction"),
        ({"offsets": [[0.0, 0.0]]}, InvalidParameterError, r"offsets\[0\] passes no segment"),
        ({"offsets": [[0.005, 0.005, 0.005]]}, ShapeError, "one offset per segment"),
        ({"offsets": [[0.005, 0.0]], "tension_max": 0.0}, InvalidParameterError, "tension_max"),
        ({"offsets": [[0.005, float("nan")]]}, InvalidParameterError, "finite"),
        ({"offsets": [[(0.005, 0.0), (0.0, 0.0)]]}, ShapeError, "signed scalars"),
    ],
)
def test_bad_tendons_are_refused_with_the_field_named(kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        softmpc.Plant(softmpc.CurvatureDynamics(PAPER), Tendons(**kwargs))


def test_the_tendon_finger_file_and_bad_tendon_tables() -> None:
    """models/tendon_finger.toml: four tendons, two antagonistic pairs, their moment arms
    and friction; [[tendons]] tables with a problem are refused naming the field."""
    from pathlib import Path

    from softmpc.errors import ConfigError
    from softmpc.io.arm_file import arm_from_mapping, load_arm

    arm = load_arm(Path(__file__).parents[2] / "models" / "tendon_finger.toml")
    tendons = arm.actuator
    assert isinstance(tendons, Tendons)
    np.testing.assert_allclose(
        tendons.moment_arms(), [[0.006, -0.006, 0.006, -0.006], [0.0, 0.0, 0.006, -0.006]]
    )
    assert tendons.friction == (0.1,) * 4
    segments = [
        {"length": 0.067, "mass": 0.02, "stiffness": 0.068, "damping": 0.0029},
        {"length": 0.077, "mass": 0.0251, "stiffness": 0.07, "damping": 0.0029},
    ]
    for tendon, match in (
        ({"friction": 0.1}, r"tendons\[0\]\.offsets is missing"),
        ({"offsets": [0.005, 0.0], "frictoin": 0.1}, r"tendons\[0\]\.frictoin"),
        ({"offsets": ["5 mm", 0.0]}, r"tendons\[0\]\.offsets\[0\] must be a number"),
        ({"offsets": [0.005, 0.0], "friction": -1.0}, r"tendons: .*friction"),
        ({"offsets": [0.05, 0.0]}, r"offsets\[0\]\[0\] .* radius"),
    ):
        with pytest.raises(ConfigError, match=match):
            arm_from_mapping({"segments": segments, "tendons": [tendon]})
    with pytest.raises(ConfigError, match="not both"):
        arm_from_mapping({
            "segments": [{**s, "actuator": {"type": "pressure_lag"}} for s in segments],
            "tendons": [{"offsets": [0.005, 0.0]}],
        })  # fmt: skip


def test_the_inverse_map_gives_the_least_tensions(rng) -> None:
    """InverseActuator's tendon_tensions on the four-tendon finger: a τ within reach is met
    to 1e-9 of its size with tensions in [0, tension_max], one tendon of each antagonistic
    pair slack, and the objective no larger than scipy's bounded least squares (the same
    scaled problem); a τ beyond reach saturates the pulling tendons."""
    from scipy.optimize import lsq_linear

    from softmpc.controllers.inverse_actuator import LEAST_PRESSURE, tendon_tensions

    tendons = Tendons(
        [[0.006, 0.0], [-0.006, 0.0], [0.006, 0.006], [-0.006, -0.006]], tension_max=20.0
    ).for_segments(2)
    G = tendons.moment_arms()
    for _ in range(50):
        tau = rng.uniform(-0.05, 0.05, 2)
        T = tendon_tensions(tendons, np.zeros(2), tau)
        assert np.all((T >= 0.0) & (T <= 20.0))
        np.testing.assert_allclose(G @ T, tau, rtol=0, atol=1e-9 * np.abs(tau).max())
        assert min(T[0], T[1]) < 1e-9
        assert min(T[2], T[3]) < 1e-9
        scale = 20.0 * 0.006
        w = math.sqrt(LEAST_PRESSURE)
        A = np.vstack((G * 20.0 / scale, w * np.eye(4)))
        b = np.concatenate((tau / scale, np.zeros(4)))
        theirs = lsq_linear(A, b, bounds=(0.0, 1.0), method="bvls", tol=1e-15).x
        ours = T / 20.0
        assert np.sum((A @ ours - b) ** 2) <= np.sum((A @ theirs - b) ** 2) * (1 + 1e-9) + 1e-30
    T = tendon_tensions(tendons, np.zeros(2), np.array([1.0, 1.0]))
    np.testing.assert_allclose(T, [20.0, 0.0, 20.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("name", ["tendon_finger.toml", "spatial_tendon_arm.toml"])
def test_the_least_tensions_walk_finds_the_face_every_face_search_finds(name, rng) -> None:
    """tendon_tensions' active-set walk against bounded_least_squares, which tries all 3^m
    faces, on the same scaled problem: torques within reach and beyond it (4 tendons on the
    finger, 8 on the spatial arm), the same tensions to 1e-9 of tension_max."""
    from pathlib import Path

    from softmpc.controllers.inverse_actuator import (
        LEAST_PRESSURE,
        bounded_least_squares,
        tendon_tensions,
    )
    from softmpc.io.arm_file import load_arm

    tendons = load_arm(Path(__file__).parents[2] / "models" / name).actuator
    G, m = tendons.moment_arms(), tendons.n_tendons
    reach = 20.0 * 0.006
    A = (G * 20.0 / np.abs(G * 20.0).max())[None]
    for size in (0.3, 1.0, 3.0):  # within reach, at its edge, beyond
        for _ in range(10):
            tau = rng.uniform(-size, size, G.shape[0]) * reach
            ours = tendon_tensions(tendons, np.zeros(G.shape[0]), tau)
            b = (tau / np.abs(G * 20.0).max())[None]
            theirs = bounded_least_squares(A, b, np.zeros((1, m)), np.ones((1, m)), LEAST_PRESSURE)
            np.testing.assert_allclose(ours, 20.0 * theirs[0], rtol=0, atol=1e-9 * 20.0)


@pytest.mark.parametrize("spatial", [False, True], ids=["planar", "spatial"])
@pytest.mark.parametrize("lag", [0.0, 0.02], ids=["no-lag", "lag"])
def test_the_jacobians_are_the_central_differences(rng, spatial, lag) -> None:
    """Tendons.jacobians against central differences of torque and state_derivative at
    random states away from the kinks (wraps, clip, the Dahl rate's sign): to 1e-7 of each
    block's size."""
    if spatial:
        offsets = [[(0.004, 0.0), (0.003, 0.001)], [(-0.002, 0.003), (0.0, 0.0)]]
        arm = SPATIAL
    else:
        offsets = [[0.006, 0.0], [-0.006, 0.0], [0.006, 0.006], [-0.005, -0.004]]
        arm = PAPER
    tendons = Tendons(offsets, friction=[0.3, 0.1, 0.2, 0.4][: len(offsets)], tau=lag)
    tendons = tendons.for_arm(arm)
    n, m = tendons.n, tendons.n_tendons
    for _ in range(5):
        q = rng.uniform(0.1, 0.7, n) * rng.choice([-1.0, 1.0], n)
        dq = rng.uniform(0.2, 1.0, n) * rng.choice([-1.0, 1.0], n)
        z = np.concatenate((rng.uniform(1.0, 5.0, m) if lag else [], rng.uniform(-0.9, 0.9, m)))
        u = rng.uniform(1.0, 9.0, m)
        _assert_jacobians(tendons, q, dq, z, u)


def _assert_jacobians(
    tendons: Tendons, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
) -> None:
    """Each block of Tendons.jacobians within 1e-7 of its size of central differences."""
    from softmpc.model.actuators.base import _central

    n, nz = tendons.n, z.shape[0]
    ours = tendons.jacobians(q, dq, z, u)
    theirs = (
        _central(lambda v: tendons.torque(v, z, u), q, n),
        _central(lambda v: tendons.torque(q, v, u), z, n),
        _central(lambda v: tendons.torque(q, z, v), u, n),
        _central(lambda v: tendons.state_derivative(v, dq, z, u), q, nz),
        _central(lambda v: tendons.state_derivative(q, v, z, u), dq, nz),
        _central(lambda v: tendons.state_derivative(q, dq, v, u), z, nz),
        _central(lambda v: tendons.state_derivative(q, dq, z, v), u, nz),
    )
    for name, mine, reference_block in zip(ours._fields, ours, theirs, strict=True):
        size = max(np.abs(reference_block).max(initial=0.0), 1e-12)
        np.testing.assert_allclose(mine, reference_block, rtol=0, atol=1e-7 * size, err_msg=name)


def test_the_simulated_device_takes_tendons_with_friction() -> None:
    """The device's fixed step on the tendon finger: its friction states hold their value
    at rest (an eigenvalue 1 of their own, on which nothing depends), which the stability
    check leaves out; the rest of the one-period map is stable, and the device's command
    range is [0, tension_max]."""
    from pathlib import Path

    from softmpc.io.arm_file import load_arm
    from softmpc.realtime.fixed_step import FixedStep
    from softmpc.realtime.limits import command_limits

    arm = load_arm(Path(__file__).parents[2] / "models" / "tendon_finger.toml")
    plant = softmpc.Plant(softmpc.CurvatureDynamics(arm))
    safe, low, high = command_limits(plant)
    np.testing.assert_array_equal(safe, 0.0)
    np.testing.assert_array_equal(low, 0.0)
    np.testing.assert_array_equal(high, 20.0)
    stepper = FixedStep.choose(plant, 2e-3, np.zeros(2), safe)
    assert stepper.spectral_radius is not None
    assert 0.9 < stepper.spectral_radius < 1.0


def _core_cases() -> dict[str, tuple[softmpc.SoftArm, Tendons]]:
    return {
        "planar, friction and lag": (
            PAPER,
            Tendons(
                [[0.006, 0.0], [-0.006, 0.0], [0.006, 0.006], [-0.005, -0.004]],
                friction=[0.3, 0.0, 0.2, 0.4], tau=0.02, tension_max=[8.0, 9.0, 10.0, 7.0],
            ),
        ),
        "planar, frictionless": (PAPER, Tendons([[0.005, 0.005], [-0.005, 0.0]])),
        "spatial, friction": (
            SPATIAL,
            Tendons([[(0.004, 0.0), (0.003, 0.001)], [(-0.002, 0.003), (0.0, 0.0)]], friction=0.3),
        ),
    }  # fmt: skip


def _random_point(plant: softmpc.Plant, rng: np.random.Generator) -> tuple:
    tendons = plant.actuator
    n, m = plant.n, tendons.n_tendons
    q = rng.uniform(0.05, 0.7, n) * rng.choice([-1.0, 1.0], n)
    dq = rng.uniform(0.2, 1.0, n) * rng.choice([-1.0, 1.0], n)
    parts = [rng.uniform(0.0, 8.0, m)] if tendons.has_lag else []
    if tendons.has_friction:
        parts.append(rng.uniform(-1.2, 1.2, m))  # beyond ±1 too (σ is clipped)
    z = np.concatenate(parts) if parts else np.zeros(0)
    u = rng.uniform(-2.0, 12.0, m)  # beyond [0, tension_max] too
    return q, dq, z, u


@pytest.mark.parametrize("case", list(_core_cases()))
def test_the_cores_tendons_are_the_python_ones(case: str, rng) -> None:
    """The compiled core's tendons: τ and ż equal the Python class's to 1e-13, and the
    core's plant Jacobians (f, A, B, what its exprb43 takes) Plant.derivative_jacobians'
    (the Python jacobians) to 1e-10 of each block's size, at random states."""
    from softmpc.model.backends import backend_status

    if not backend_status()[0]:
        pytest.skip("the compiled core is not built")
    arm, tendons = _core_cases()[case]
    plant = softmpc.Plant(softmpc.CurvatureDynamics(arm), tendons)
    compiled = plant.compiled()
    assert compiled is not None
    core = compiled.actuator
    assert (core.n_states, core.n_inputs) == (plant.n_z, plant.n_u)
    n = plant.n
    for _ in range(10):
        q, dq, z, u = _random_point(plant, rng)
        tau = plant.actuator.torque(q, z, u)
        np.testing.assert_allclose(core.torque(q, z, u), tau, rtol=1e-13, atol=1e-15)
        dz = plant.actuator.state_derivative(q, dq, z, u)
        np.testing.assert_allclose(core.state_derivative(q, dq, z, u), dz, rtol=1e-13, atol=1e-12)
        x = np.concatenate((q, dq, z))
        f, A, B = compiled.core.plant_jacobians(x, u, compiled.actuator)
        f_ref, A_ref, B_ref = plant.derivative_jacobians(x, u)
        np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * np.abs(f_ref).max())
        for block in (slice(n, 2 * n), slice(2 * n, None)):
            for got, want in ((A, A_ref), (B, B_ref)):
                scale = float(np.abs(want[block]).max(initial=0.0))
                np.testing.assert_allclose(got[block], want[block], rtol=0, atol=1e-10 * scale)


def test_the_tendon_finger_runs_in_the_core_as_on_the_numpy_backend() -> None:
    """The paper's MPC through the tendon finger's four tendons (μ = 0.1), 0.5 s of the
    ramp: the compiled core's periods and the NumPy backend's give the same curvatures to
    1e-7 rad."""
    from pathlib import Path

    from softmpc.controllers import plant_controller
    from softmpc.io.arm_file import load_arm
    from softmpc.model.backends import backend_status
    from softmpc.references import paper_ramp

    if not backend_status()[0]:
        pytest.skip("the compiled core is not built")
    arm = load_arm(Path(__file__).parents[2] / "models" / "tendon_finger.toml")
    runs = []
    for backend in ("compiled", "numpy"):
        plant = softmpc.Plant(softmpc.CurvatureDynamics(arm, backend=backend))
        assert (plant.compiled() is not None) == (backend == "compiled")
        controller = plant_controller("mpc", plant, dt=1e-3)
        runs.append(softmpc.simulate(plant, controller, paper_ramp, t_final=0.5))
    np.testing.assert_allclose(runs[0].q, runs[1].q, rtol=0, atol=1e-7)
    assert np.abs(runs[0].q).max() > 0.1


@pytest.mark.parametrize("name", ["tendon_finger.toml", "spatial_tendon_arm.toml"])
def test_an_arm_with_tendons_is_saved_and_read_back_exactly(name: str, tmp_path) -> None:
    """save_arm writes [[tendons]] tables that load_arm reads back as the same tendons
    (offsets, μ, limits, lag and slip length; planar and spatial offsets)."""
    from pathlib import Path

    from softmpc.io.arm_file import load_arm, save_arm

    arm = load_arm(Path(__file__).parents[2] / "models" / name)
    m = arm.actuator.n_tendons
    friction = tuple(0.05 * (j + 1) for j in range(m))  # one μ per tendon, as the tables give
    lagged = dataclasses.replace(arm.actuator, tau=0.015, slip_length=2e-4, friction=friction)
    arm = softmpc.SoftArm(arm.segments, gravity=arm.gravity, actuator=lagged)
    again = load_arm(save_arm(arm, tmp_path / "arm.toml"))
    assert again.actuator == arm.actuator
    assert again.segments == arm.segments


def test_the_spatial_tendon_arm_bends_its_segments_any_way() -> None:
    """models/spatial_tendon_arm.toml: four tendons at 90° per segment; their moment arms
    span both bending coordinates of each segment with opposite pairs antagonistic."""
    from pathlib import Path

    from softmpc.io.arm_file import load_arm

    arm = load_arm(Path(__file__).parents[2] / "models" / "spatial_tendon_arm.toml")
    G = arm.actuator.moment_arms()
    assert G.shape == (4, 8)
    assert np.linalg.matrix_rank(G) == 4
    for j in range(0, 8, 2):  # tendon j and j + 2 of each segment's four pull opposite ways
        if j % 4 < 2:
            np.testing.assert_allclose(G[:, j], -G[:, j + 2], atol=0.0)
