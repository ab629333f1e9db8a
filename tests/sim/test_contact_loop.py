"""softmpc.simulate among obstacles: the plant's contact force (eq. (C4)) through the loop,
against the independent oracle of tests/support/contact_statics.py (the rigid constrained
equilibrium, SLSQP, the force from its multiplier) and the energy balance; the result's
contacts, their metrics and files; bad input."""

from __future__ import annotations

import numpy as np
import pytest
from contact_statics import ArmData, constrained_equilibrium

import softmpc
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.contact import Box, Plane, RigidObject, Sphere
from softmpc.model.contact.force import contact_potential
from softmpc.references import constant
from softmpc.sim.result import SimulationResult

ARM = softmpc.PAPER_ARM
DATA = ArmData(ARM.lengths, ARM.masses, ARM.stiffness, ARM.segments[0].radius, 9.81)


class HeldTorque:
    """An open-loop controller: the same torque at every period [N·m]."""

    def __init__(self, tau: tuple[float, ...]) -> None:
        self.tau = np.array(tau, dtype=float)

    def reset(self) -> None:
        pass

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return self.tau.copy()


def held(tau: tuple[float, ...], environment: list, t_final: float, **options) -> SimulationResult:
    return softmpc.simulate(
        softmpc.CurvatureDynamics(ARM, **options.pop("model", {})),
        HeldTorque(tau),
        constant(np.zeros(len(tau))),
        t_final=t_final,
        environment=environment,
        **options,
    )


@pytest.mark.parametrize(
    ("point", "normal", "tau"),
    [((0.07, 0.0), (-1.0, 0.0), (0.06, 0.04)), ((0.09, 0.0), (-1.0, -0.4), (0.07, 0.05))],
    ids=["wall", "slanted wall"],
)
def test_a_pushed_arm_settles_at_the_constrained_equilibrium(point, normal, tau) -> None:
    """The paper's arm driven by constant torques from straight into a frictionless plane:
    after 0.6 s its q is within 1 % and its recorded normal force within 2 % of the rigid
    plane's constrained equilibrium (the default stiffness presses 0.2-0.5 mm)."""
    unit = np.array(normal) / np.linalg.norm(normal)
    plane = Plane((*point, 0.0), (*unit, 0.0), friction=0.0)
    result = held(tau, [plane], 0.6)
    oracle = constrained_equilibrium(np.array(tau), DATA, np.array(point), unit, np.zeros(2))
    assert np.abs(result.dq[-1]).max() < 1e-3  # settled
    q = result.q[-1]
    assert np.linalg.norm(q - oracle.q) < 0.01 * np.linalg.norm(oracle.q)
    contacts = result.contacts
    assert contacts is not None
    assert contacts.active[-1].sum() == 1
    force = contacts.force[-1, contacts.active[-1]][0]
    np.testing.assert_allclose(np.linalg.norm(force), oracle.normal_force, rtol=0.02)
    np.testing.assert_allclose(force[:2] / np.linalg.norm(force), unit, atol=1e-9)  # normal
    assert 0.3 < oracle.normal_force < 1.0


def test_an_arm_released_onto_a_wall_never_gains_energy() -> None:
    """Released bent with no input, the arm swings onto a wall (friction on): its energy
    plus the contacts' potential (C3), at each 1 ms sample of simulate, never rises by more
    than 1e-6 J, and the impact and the damping dissipate."""
    wall = Plane((-0.0115, 0.0, 0.0), (1.0, 0.0, 0.0))
    dyn = softmpc.CurvatureDynamics(ARM)
    result = softmpc.simulate(
        dyn, HeldTorque((0.0, 0.0)), constant((0.0, 0.0)), t_final=0.2, q0=(0.9, 0.9),
        environment=[wall],
    )  # fmt: skip
    contacts = result.contacts
    assert contacts is not None
    touching = contacts.active.any(axis=1)
    assert 3 <= touching.sum() < touching.size // 2  # it hits the wall and comes off again
    stored = contact_potential(
        np.where(contacts.active, contacts.gap, 0.0), np.full(contacts.gap.shape, wall.stiffness)
    ).sum(axis=1)
    total = np.array(
        [dyn.energy(q, dq)["total"] for q, dq in zip(result.q, result.dq, strict=True)]
    )
    total += stored
    assert np.max(np.diff(total)) < 1e-6
    assert total[-1] < total[0] - 0.01


def test_the_plant_jacobians_hold_the_contact() -> None:
    """Plant.derivative_jacobians among obstacles (friction on, the arm pressing and
    sliding): f equals derivative, and A matches central differences of it."""
    plant = softmpc.Plant(
        softmpc.CurvatureDynamics(ARM), environment=[Plane((0.07, 0, 0), (-1, 0, 0))]
    )
    x = np.array([0.4479, 0.4472, 0.3, -0.2])
    u = np.array([0.06, 0.04])
    assert plant.environment is not None
    assert plant.environment.contacts(x[:2], x[2:]).active.any()
    f, A, B = plant.derivative_jacobians(x, u)
    np.testing.assert_allclose(f, plant.derivative(x, u), rtol=1e-12, atol=1e-12)
    numeric = np.empty((4, 4))
    for j in range(4):
        step = np.zeros(4)
        step[j] = 1e-7
        numeric[:, j] = (plant.derivative(x + step, u) - plant.derivative(x - step, u)) / 2e-7
    np.testing.assert_allclose(A, numeric, rtol=1e-4, atol=1e-4 * np.abs(numeric).max())
    free = softmpc.Plant(softmpc.CurvatureDynamics(ARM))
    _, A_free, B_free = free.derivative_jacobians(x, u)
    np.testing.assert_allclose(B, B_free)  # the contact does not depend on u
    assert np.abs(A - A_free).max() > 1.0  # and it is there


def test_the_result_keeps_its_contacts_in_its_files(tmp_path) -> None:
    """result.contacts survives NPZ; the CSV gets a contact_force column; the metrics
    report the peak, mean and final force and the first contact."""
    plane = Plane((0.07, 0, 0), (-1, 0, 0), friction=0.0, damping=2.0)
    result = held((0.06, 0.04), [plane], 0.3)
    contacts = result.contacts
    assert contacts is not None
    samples, k = result.t.shape[0], 2
    assert contacts.force.shape == (samples, k, 3)
    assert contacts.point.shape == (samples, k, 3)
    assert contacts.active.shape == (samples, k)
    assert contacts.active.dtype == bool
    np.testing.assert_array_equal(contacts.segment, [0, 1])
    np.testing.assert_array_equal(contacts.obstacle, [0, 0])
    again = SimulationResult.load_npz(result.save_npz(tmp_path / "run.npz")).contacts
    assert again is not None
    for name in ("force", "point", "active", "gap", "obstacle", "segment"):
        np.testing.assert_array_equal(getattr(again, name), getattr(contacts, name))
    assert again.environment == contacts.environment == (plane,)
    frame = result.to_dataframe()
    np.testing.assert_allclose(frame["contact_force"], contacts.total_force)
    metrics = softmpc.compute_metrics(result)
    assert metrics["contact_force_peak_n"] == pytest.approx(contacts.total_force.max())
    assert metrics["contact_force_final_n"] == pytest.approx(contacts.total_force[-1])
    assert 0.0 < metrics["first_contact_s"] < 0.3
    deepest = -contacts.gap[contacts.active].min() * 1e3
    assert metrics["penetration_max_mm"] == pytest.approx(deepest)
    assert 0.1 < deepest < 2.0  # the impact's, beyond the 0.2 mm of the rest
    assert 0.0 < metrics["contact_fraction"] < 1.0


def test_free_space_results_have_no_contacts() -> None:
    result = softmpc.simulate(
        softmpc.CurvatureDynamics(ARM), HeldTorque((0.0, 0.0)), constant((0.0, 0.0)), t_final=0.01
    )
    assert result.contacts is None
    assert "contact_force_peak_n" not in softmpc.compute_metrics(result)


@pytest.mark.parametrize(
    ("environment", "error", "match"),
    [
        ("plane", SoftMPCTypeError, r"environment must be a sequence"),
        ([], InvalidParameterError, r"at least one obstacle"),
        ([Plane((0.07, 0, 0), (-1, 0, 0)), 3.0], SoftMPCTypeError, r"environment\[1\] must be"),
        (
            [
                Plane((0, 0.1, 0), (0, -1, 0)),
                RigidObject(Sphere((0.05, 0.095, 0), 0.01), mass=0.01),
            ],
            InvalidParameterError,
            r"objects\[0\] starts inside environment\[0\] \(Plane\)",
        ),
        (
            [Box((0.0, 0.07, 0.0), (0.02, 0.02, 0.02))],
            InvalidParameterError,
            r"the arm starts inside environment\[0\] \(Box\): segment \d overlaps it by \d+",
        ),
    ],
    ids=["not a sequence", "empty", "not a shape", "object inside a shape", "starts inside"],
)
def test_bad_environments_are_refused(environment, error, match) -> None:
    with pytest.raises(error, match=match):
        held((0.0, 0.0), environment, 0.01)


def test_an_environment_is_given_once() -> None:
    """A plant among obstacles refuses a second environment (a robot's plant takes one
    too: tests/model/contact/test_contact_robot.py)."""
    wall = Plane((0.07, 0, 0), (-1, 0, 0))
    plant = softmpc.Plant(softmpc.CurvatureDynamics(ARM), environment=[wall])
    with pytest.raises(InvalidParameterError, match="the plant has an environment already"):
        softmpc.simulate(
            plant, HeldTorque((0.0, 0.0)), constant((0.0, 0.0)), t_final=0.01, environment=[wall]
        )
    robot = softmpc.HybridRobot("panda", "panda_hand", ARM, backend="numpy")
    walled = softmpc.Plant(robot, environment=[wall])
    with pytest.raises(InvalidParameterError, match="the plant has an environment already"):
        walled.with_environment([wall])


def test_nonlinear_mpc_predicts_with_the_fixed_obstacles() -> None:
    """NonlinearMPC's node Jacobians on a plant with a wall are the plant's, contacts
    included (its fast path is free space's only)."""
    from softmpc.controllers.nonlinear_mpc.problem import node_jacobians

    wall = Plane((0.065, 0, 0), (-1, 0, 0))
    plant = softmpc.Plant(softmpc.CurvatureDynamics(ARM), environment=[wall])
    X, U = np.array([[0.4075, 0.4075, 0.1, 0.0]]), np.array([[0.05, 0.03]])
    assert plant.environment is not None
    assert plant.environment.contacts(X[0, :2], X[0, 2:]).active.any()
    f, A, B = node_jacobians(plant, X, U)
    f_plant, A_plant, B_plant = plant.derivative_jacobians(X[0], U[0])
    np.testing.assert_array_equal(f[0], f_plant)
    np.testing.assert_array_equal(A[0], A_plant)
    np.testing.assert_array_equal(B[0], B_plant)
    free = softmpc.Plant(softmpc.CurvatureDynamics(ARM))
    assert np.abs(node_jacobians(free, X, U)[0][0] - f[0]).max() > 100.0  # the wall is felt


@pytest.mark.parametrize("tool", ["ekf", "device", "nonlinear-mpc with objects"])
def test_the_tools_without_contacts_refuse_a_contact_plant(tool: str) -> None:
    from softmpc.estimators.ekf import ExtendedKalmanFilter
    from softmpc.realtime.simulated import SimulatedDevice

    wall = Plane((0.065, 0, 0), (-1, 0, 0))
    dyn = softmpc.CurvatureDynamics(ARM)
    if tool == "ekf":
        with pytest.raises(
            InvalidParameterError, match="the estimators model an arm in free space"
        ):
            ExtendedKalmanFilter(softmpc.Plant(dyn, environment=[wall]), dt=1e-3)
    elif tool == "device":
        with pytest.raises(
            InvalidParameterError, match="the simulated device runs its arm in free"
        ):
            SimulatedDevice(softmpc.Plant(dyn, environment=[wall]), port=0)
    else:
        ball = RigidObject(Sphere((0.05, 0.1, 0), 0.01), mass=0.01)
        with pytest.raises(InvalidParameterError, match="NonlinearMPC's model cannot hold free"):
            softmpc.NonlinearMPC(softmpc.Plant(dyn, environment=[ball]))


def test_the_start_check_takes_the_objects_from_z0() -> None:
    """z0's object poses are the ones checked: a ball whose default pose overlaps the arm
    starts clear when z0 moves it, and one z0 puts inside the arm is refused."""
    ball = RigidObject(Sphere((0.0, 0.1, 0.0), 0.01), mass=0.01)  # on the straight arm
    weightless = softmpc.SoftArm(ARM.segments, gravity=(0.0, 0.0, 0.0))
    plant = softmpc.Plant(softmpc.CurvatureDynamics(weightless), environment=[ball])
    clear = np.array([0.05, 0.1, 0.0, 0.0, 0.0, 0.0])
    result = softmpc.simulate(
        plant, HeldTorque((0.0, 0.0)), constant((0.0, 0.0)), t_final=0.005, z0=clear
    )
    assert result.contacts is not None
    np.testing.assert_allclose(result.contacts.objects[0, 0], clear[:3])
    far = softmpc.RigidObject(Sphere((0.05, 0.1, 0.0), 0.01), mass=0.01)
    plant = softmpc.Plant(softmpc.CurvatureDynamics(weightless), environment=[far])
    with pytest.raises(InvalidParameterError, match=r"the arm starts inside free object 0"):
        softmpc.simulate(
            plant, HeldTorque((0.0, 0.0)), constant((0.0, 0.0)), t_final=0.005,
            z0=np.array([0.0, 0.1, 0.0, 0.0, 0.0, 0.0]),
        )  # fmt: skip
