"""Controllers on a spatial arm with chambers at angles: InverseActuator's least pressures
and ActuatorMPC on the trunk's circle."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from softmpc import ActuatorMPC, CurvatureDynamics, InverseActuator, Plant, load_arm, simulate
from softmpc.errors import SoftMPCTypeError
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import Segment, SoftArm
from softmpc.references import bending_path

TRUNK = Path(__file__).resolve().parents[2] / "models" / "spatial_trunk.toml"
GAIN = 5e-7  # [N·m/Pa]


class Fixed:
    """τ = tau at every call."""

    last_objective = None

    def __init__(self, tau: np.ndarray) -> None:
        self.tau = np.asarray(tau, dtype=float)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return self.tau.copy()

    def reset(self) -> None:
        pass


def _plant(elongation: bool, n: int = 2) -> Plant:
    extra = {"axial_stiffness": 10.0} if elongation else {}
    segment = Segment(
        length=0.1,
        mass=0.03,
        stiffness=0.1,
        damping=0.004,
        spatial=True,
        elongation=elongation,
        **extra,  # type: ignore[arg-type]
    )
    arm = SoftArm(segments=(segment,) * n, gravity=(0.0, 0.0, 0.0))
    lag = PressureLag(gain=GAIN, chamber_radius=0.005, p_max=150e3)
    return Plant(CurvatureDynamics(arm), lag)


def test_the_least_pressures_of_three_chambers_leave_one_at_zero() -> None:
    # Two bending coordinates, three chambers at 120°: the pressures that give τ are
    # p₀ + c (1, 1, 1) with p₀ = G⁺ τ (the null space of G is (1, 1, 1)); the least ones
    # >= 0 take c = −min(p₀), so the chamber the bend points at is at 0.
    plant = _plant(elongation=False)
    tau = np.array([0.012, -0.02, -0.005, 0.003])
    wrapped = InverseActuator(Fixed(tau), plant)
    p = wrapped(0.0, np.zeros(4), np.zeros(4), lambda t: np.zeros(4))
    angles = np.array([0.0, 2 * math.pi / 3, 4 * math.pi / 3])
    G = -GAIN * np.vstack((np.cos(angles), np.sin(angles)))
    for j in range(2):
        p0 = np.linalg.pinv(G) @ tau[2 * j : 2 * j + 2]
        expected = p0 - p0.min()
        np.testing.assert_allclose(p[3 * j : 3 * j + 3], expected, rtol=0.0, atol=1e-6 * 150e3)
    np.testing.assert_allclose(plant.actuator.torque(np.zeros(4), p, p), tau, rtol=1e-7)
    assert np.all(p >= 0.0)


def test_an_elongating_segment_round_trips_tau_to_pressures() -> None:
    # Three coordinates, three chambers: G is square, the pressures are G⁻¹ τ when >= 0.
    plant = _plant(elongation=True, n=3)
    rng = np.random.default_rng(7)
    pressures = rng.uniform(5e3, 120e3, 9)
    tau = plant.actuator.torque(np.zeros(9), pressures, pressures)
    wrapped = InverseActuator(Fixed(tau), plant)
    p = wrapped(0.0, np.zeros(9), np.zeros(9), lambda t: np.zeros(9))
    # ε's bias: 1e-6 of the pressure range at most
    np.testing.assert_allclose(p, pressures, rtol=0.0, atol=1e-6 * 150e3)
    np.testing.assert_allclose(plant.actuator.torque(np.zeros(9), p, p), tau, rtol=1e-7)


def test_a_torque_beyond_the_chambers_is_met_within_their_bounds() -> None:
    plant = _plant(elongation=False, n=1)
    wrapped = InverseActuator(Fixed(np.array([1.0, 0.0])), plant)  # needs ~ 2 MPa
    p = wrapped(0.0, np.zeros(2), np.zeros(2), lambda t: np.zeros(2))
    assert np.all(p >= 0.0)
    assert np.all(p <= 150e3)
    # towards +x: the chambers at 120° and 240° full, the one at 0° empty
    np.testing.assert_allclose(p, [0.0, 150e3, 150e3], atol=1e-3)


def test_the_chambers_have_no_torque_box() -> None:
    wrapped = InverseActuator(Fixed(np.zeros(4)), _plant(elongation=False))
    with pytest.raises(SoftMPCTypeError, match=r"no torque box"):
        wrapped.torque_limits()


@pytest.mark.timeout(600)
def test_actuator_mpc_tracks_the_circle_on_the_trunk() -> None:
    # The chambers cannot bend the trunk without stretching it, and the circle holds the
    # elongations at 0: the controller tracks the bending (weight 1 on bx, by, 0 on e).
    arm = load_arm(TRUNK)
    plant = Plant(CurvatureDynamics(arm))
    controller = ActuatorMPC(plant, dt=1e-3, horizon=10, step=0.01)  # the default weights
    np.testing.assert_array_equal(controller.tracking_weight, np.tile([1.0, 1.0, 0.0], 3))
    reference = bending_path(arm, "circle")
    res = simulate(plant, controller, reference, t_final=1.0)
    assert res.u is not None
    assert res.z is not None
    assert res.u.shape == (res.t.shape[0], 9)
    assert float(res.u.min()) >= 0.0
    assert float(res.u.max()) <= 150e3
    after = res.t >= 0.5  # on the path (the reference's ramp takes 0.5 s)
    error = np.abs(res.q - res.q_ref)[after]
    # Measured 3.7 mrad against the path's 400 mrad (docs/model.md section 13).
    assert float(error[:, [0, 1, 3, 4, 6, 7]].max()) < 0.010
    # The stretch the bending pressures give, measured 0.164 (a static estimate for the
    # base segment at its ~80 kPa: L A p / K_e ~ 0.05 per chamber, two chambers and the
    # segments beyond it pulling): bounded, not tracked.
    assert float(error[:, [2, 5, 8]].max()) < 0.25


def test_the_default_tracking_weight_is_one_without_elongations() -> None:
    assert ActuatorMPC(_plant(elongation=False, n=1)).tracking_weight == 1.0
    planar = Plant(CurvatureDynamics(SoftArm((Segment(0.1, 0.02, 0.05, 0.002),) * 2,
                                             actuator=PressureLag())))  # fmt: skip
    assert ActuatorMPC(planar).tracking_weight == 1.0
    assert ActuatorMPC(planar, tracking_weight=[1.0, 0.5]).tracking_weight.tolist() == [1.0, 0.5]


def test_a_tracking_weight_per_coordinate_is_checked() -> None:
    from softmpc.errors import InvalidParameterError, ShapeError

    plant = _plant(elongation=False, n=1)
    with pytest.raises(ShapeError, match=r"tracking_weight"):
        ActuatorMPC(plant, tracking_weight=[1.0, 1.0, 1.0])
    with pytest.raises(InvalidParameterError, match=r"not all 0, got \[0\.0, 0\.0\]"):
        ActuatorMPC(plant, tracking_weight=[0.0, 0.0])


def test_the_faces_solve_the_bounded_least_squares_problem_as_scipy_does() -> None:
    """bounded_least_squares against scipy's bounded-variable least squares (another
    algorithm) on random problems, rank-deficient ones among them: never a larger objective
    (to 1e-12 of it), always within the box."""
    from scipy.optimize import lsq_linear

    from softmpc.controllers.inverse_actuator import bounded_least_squares

    rng = np.random.default_rng(11)
    for trial in range(300):
        m, k, count = int(rng.integers(1, 4)), int(rng.integers(1, 6)), int(rng.integers(1, 4))
        A = rng.normal(size=(count, m, k))
        if trial % 3 == 0:  # two equal columns: rank deficient
            A[:, :, -1] = A[:, :, 0]
        b = rng.normal(size=(count, m)) * rng.uniform(0.1, 5.0)
        low = rng.uniform(-1.0, 0.5, (count, k))
        high = low + rng.uniform(0.01, 1.5, (count, k))
        w = 10.0 ** rng.uniform(-12.0, -2.0)
        x = bounded_least_squares(A, b, low, high, w)
        for s in range(count):
            system = np.vstack((A[s], math.sqrt(w) * np.eye(k)))
            rhs = np.concatenate((b[s], np.zeros(k)))
            bounds = (low[s], high[s])
            reference = lsq_linear(system, rhs, bounds=bounds, method="bvls", tol=1e-15).x
            objective = [float(np.sum((system @ p - rhs) ** 2)) for p in (x[s], reference)]
            assert objective[0] <= objective[1] * (1.0 + 1e-12) + 1e-300
            assert np.all(x[s] >= low[s])
            assert np.all(x[s] <= high[s])
