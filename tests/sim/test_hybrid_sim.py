"""A rigid robot carrying the soft arm in the loop: Plant, simulate, HybridController,
the scenarios' pieces, the replay with the robot's meshes and ``softmpc run --robot``."""

from __future__ import annotations

import base64
import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import umsgpack

from softmpc.cli import main
from softmpc.controllers import PID
from softmpc.controllers.hybrid import HybridController, ReferenceBlock
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.actuators import IdealTorque, PressureLag
from softmpc.model.actuators.hybrid import HybridActuator
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.hybrid import HybridRobot
from softmpc.model.hybrid.robots import load_robot
from softmpc.model.kinematics import tip_positions
from softmpc.model.plant import Plant
from softmpc.references import paper_ramp
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult
from softmpc.studies.hybrid import (
    PANDA_READY,
    JointTrajectory,
    hand_path_trajectory,
    minimum_jerk,
    panda_finger,
    reach_configuration,
    run_robot,
    soft_model,
    tip_jacobian,
)
from softmpc.viz.replay import replay_html
from softmpc.viz.robot_scene import RobotScene

DT = 1e-3


class Zero:
    """No input on any joint."""

    def __init__(self, n: int) -> None:
        self.n = n

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Any) -> np.ndarray:
        return np.zeros(self.n)


def undamped(arm: SoftArm) -> SoftArm:
    return SoftArm(segments=tuple(dataclasses.replace(s, damping=0.0) for s in arm.segments))


@pytest.fixture(scope="module")
def pendulum() -> HybridRobot:
    """The double pendulum of example-robot-data carrying the paper's finger at its tip."""
    return HybridRobot("double_pendulum", "link2", PAPER_ARM)


@pytest.fixture(scope="module")
def panda() -> HybridRobot:
    return panda_finger()


@pytest.fixture(scope="module")
def held(panda: HybridRobot) -> SimulationResult:
    """The Panda holding its pose while the finger (PID) tracks the paper's ramp."""
    return run_robot(panda, "pid", paper_ramp, t_final=0.03)


# --- the plant --------------------------------------------------------------------------


def test_plant_of_a_robot_has_rigid_torques_then_the_arm_actuator(panda: HybridRobot) -> None:
    plant = Plant(panda)
    assert (plant.n, plant.n_rigid, plant.n_z, plant.n_u) == (11, 9, 0, 11)
    assert isinstance(plant.actuator, HybridActuator)
    assert isinstance(plant.soft_actuator, IdealTorque)
    assert not plant.ideal_torque  # the rigid torques are clipped
    # The core advances the robot when it evaluates it, with the arm's actuator too.
    assert (plant.compiled() is not None) == (panda.backend.name == "compiled")
    lagged = Plant(panda, PressureLag())
    assert (lagged.n_z, lagged.n_u) == (2, 11)
    assert isinstance(lagged.soft_actuator, PressureLag)
    assert (lagged.compiled() is not None) == (panda.backend.name == "compiled")


def test_rigid_torques_are_clipped_at_the_urdf_effort_limits(panda: HybridRobot) -> None:
    actuator = Plant(panda).actuator
    effort = load_robot("panda").model.effortLimit  # the URDF's <limit effort>
    u = np.r_[np.full(9, 1e3), 0.01, -0.02]
    tau = actuator.torque(np.zeros(11), np.zeros(0), u)
    np.testing.assert_allclose(tau[:9], effort, rtol=0, atol=0)
    np.testing.assert_allclose(tau[9:], [0.01, -0.02], rtol=0, atol=0)
    np.testing.assert_allclose(actuator.torque(np.zeros(11), np.zeros(0), -u)[:9], -effort)
    # What the loop hands the compiled core, which applies u as τ: the same torques.
    np.testing.assert_allclose(Plant(panda).limited(u), tau, rtol=0, atol=0)


def test_unlimited_effort_of_a_urdf_without_limits(pendulum: HybridRobot) -> None:
    # The double pendulum's URDF gives effort 0: no limit, not "no torque".
    tau = Plant(pendulum).actuator.torque(np.zeros(4), np.zeros(0), np.r_[50.0, -70.0, 0, 0])
    np.testing.assert_allclose(tau[:2], [50.0, -70.0])


def test_with_the_hand_held_the_finger_accelerates_as_the_arm_alone(
    panda: HybridRobot, rng: np.random.Generator
) -> None:
    # The rigid torques that keep q̈_r = 0 for given finger torques (from the block rows
    # of M q̈ + h = τ): the finger then moves as its own CurvatureDynamics under the
    # gravity its base sees.
    plant = Plant(panda)
    q = np.r_[PANDA_READY, rng.uniform(-0.5, 0.5, 2)]
    dq = np.r_[np.zeros(9), rng.uniform(-1.0, 1.0, 2)]
    tau_s = rng.uniform(-0.02, 0.02, 2)
    M, h = panda.mass_matrix_and_bias(q, dq)
    ddq_s = np.linalg.solve(M[9:, 9:], tau_s - h[9:])
    tau_r = M[:9, 9:] @ ddq_s + h[:9]
    xdot = plant.derivative(np.r_[q, dq], np.r_[tau_r, tau_s])
    np.testing.assert_allclose(xdot[11:20], np.zeros(9), atol=1e-8)
    alone = soft_model(panda, q).forward(q[9:], dq[9:], tau_s)
    np.testing.assert_allclose(xdot[20:], alone, rtol=1e-9, atol=1e-9)


# --- simulate -----------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_no_input_no_damping_conserves_energy(rng: np.random.Generator) -> None:
    model = load_robot("double_pendulum").model.copy()
    model.damping[:] = 0.0
    robot = HybridRobot(model, "link2", undamped(PAPER_ARM))
    q0 = np.r_[0.3, -0.2, 0.3, -0.2]
    result = simulate(Plant(robot), Zero(4), lambda t: q0, 0.04, DT, q0=q0)
    energy = np.array(
        [robot.energy(q, dq)["total"] for q, dq in zip(result.q, result.dq, strict=False)]
    )
    kinetic = robot.energy(result.q[-1], result.dq[-1])["kinetic"]
    assert kinetic > 1e-3  # it did fall
    np.testing.assert_allclose(energy, energy[0], rtol=0, atol=1e-7)


@pytest.mark.timeout(120)
def test_with_damping_energy_never_increases(pendulum: HybridRobot) -> None:
    q0 = np.r_[0.3, -0.2, 0.3, -0.2]
    result = simulate(Plant(pendulum), Zero(4), lambda t: q0, 0.04, DT, q0=q0)
    energy = np.array(
        [pendulum.energy(q, dq)["total"] for q, dq in zip(result.q, result.dq, strict=False)]
    )
    assert np.all(np.diff(energy) <= 1e-9)


def test_result_fields_of_a_robot_run(held: SimulationResult, panda: HybridRobot) -> None:
    assert held.n_rigid == 9
    assert held.q.shape == (31, 11)
    assert held.tau.shape == (31, 11)
    assert held.tip_world is not None
    for k in (0, 15, 30):
        np.testing.assert_allclose(held.tip_world[k], panda.tip_position(held.q[k]), atol=1e-12)
    np.testing.assert_allclose(held.tip, tip_positions(held.q[:, 9:], PAPER_ARM), atol=1e-12)
    finger = held.soft()
    assert finger.n_rigid == 0
    assert finger.q.shape == (31, 2)
    assert finger.tip_world is None
    q_r, _, q_r_ref = held.rigid()
    np.testing.assert_allclose(q_r_ref, np.tile(PANDA_READY, (31, 1)), atol=1e-12)
    assert np.max(np.abs(q_r - q_r_ref)) < 1e-4  # computed torque holds the Panda


def test_robot_result_round_trips_through_npz(held: SimulationResult, tmp_path: Path) -> None:
    back = SimulationResult.load_npz(held.save_npz(tmp_path / "run.npz"))
    assert back.n_rigid == 9
    np.testing.assert_array_equal(back.tip_world, held.tip_world)
    assert "tip_world_z" in held.to_dataframe().columns


def test_a_robot_takes_no_planar_tip_force(pendulum: HybridRobot) -> None:
    with pytest.raises(InvalidParameterError, match="takes no f_ext"):
        simulate(Plant(pendulum), Zero(4), lambda t: np.zeros(4), 0.01, DT, f_ext=(0.1, 0.0))


class OpenLoop:
    """Fixed torques: a sine on the first joint, -5 N·m on the second, 0.01 on segment 1."""

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Any) -> np.ndarray:
        return np.r_[2.0 * np.sin(40.0 * t), -5.0, 0.01, 0.0]


@pytest.mark.timeout(120)
def test_compiled_and_numpy_paths_run_the_same_robot() -> None:
    fast_robot = HybridRobot("double_pendulum", "link2", PAPER_ARM)
    if fast_robot.backend.name != "compiled":
        pytest.skip("the compiled core is not built")
    slow_robot = HybridRobot("double_pendulum", "link2", PAPER_ARM, backend="numpy")
    q0 = np.r_[0.3, -0.2, 0.3, -0.2]
    fast = simulate(fast_robot, OpenLoop(), lambda t: q0, 0.03, DT, q0=q0)
    reference = simulate(slow_robot, OpenLoop(), lambda t: q0, 0.03, DT, q0=q0)
    np.testing.assert_allclose(fast.q, reference.q, rtol=0, atol=1e-9)
    # -5 N·m on joint 2 is applied as it comes (the URDF gives no effort limit).
    np.testing.assert_allclose(fast.tau[:-1, 1], -5.0)


class OpenLoopPressures:
    """Fixed rigid torques (a sine, -5 N·m) and chamber pressures rising to 80 and 40 kPa."""

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Any) -> np.ndarray:
        return np.r_[2.0 * np.sin(40.0 * t), -5.0, 8e4 * min(1.0, 50.0 * t), 4e4]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("integrator", ["exprb43", "dp5"])
def test_compiled_and_numpy_paths_run_the_same_robot_with_chambers(integrator: str) -> None:
    """The core drives the finger's chambers on a robot (u = (τ_rigid, pressures)) as the
    Python HybridActuator and PressureLag do: both paths give the same run."""
    fast_robot = HybridRobot("double_pendulum", "link2", PAPER_ARM)
    if fast_robot.backend.name != "compiled":
        pytest.skip("the compiled core is not built")
    chambers = PressureLag(tau_up=0.02, tau_down=0.03, gain_q=1e-7)
    fast_plant = Plant(fast_robot, chambers)
    assert fast_plant.compiled() is not None
    slow_plant = Plant(
        HybridRobot("double_pendulum", "link2", PAPER_ARM, backend="numpy"), chambers
    )
    assert slow_plant.compiled() is None
    q0 = np.r_[0.3, -0.2, 0.3, -0.2]
    runs = [
        simulate(plant, OpenLoopPressures(), lambda t: q0, 0.03, DT, q0=q0, integrator=integrator)
        for plant in (fast_plant, slow_plant)
    ]
    # The two paths evaluate f to round-off of each other (tests/model/test_hybrid.py) over 30
    # periods of a finger whose fastest mode is ~1e-4 s.
    np.testing.assert_allclose(runs[0].q, runs[1].q, rtol=0, atol=1e-9)
    assert runs[0].z is not None
    assert runs[1].z is not None
    np.testing.assert_allclose(runs[0].z, runs[1].z, rtol=1e-9, atol=1e-6)  # [Pa] of ~1e4
    assert float(runs[0].z[-1].min()) > 1e4  # the chambers did fill


# --- the composite controller -----------------------------------------------------------


def test_finger_on_the_held_hand_tracks_as_the_finger_alone(
    held: SimulationResult, panda: HybridRobot
) -> None:
    # The same PID on the finger alone (under the gravity its base sees): the hybrid run
    # differs by the hand's reaction to the finger, tens of µrad of the Panda's joints.
    dyn = soft_model(panda, held.q[0])
    alone = simulate(dyn, PID(dt=DT), paper_ramp, 0.03, DT, q0=held.q[0, 9:])
    np.testing.assert_allclose(held.q[:, 9:], alone.q, atol=5e-4)  # of ~4.5e-3 rad of error


@pytest.mark.timeout(120)
def test_composite_controller_tracks_the_rigid_trajectory(pendulum: HybridRobot) -> None:
    t = np.linspace(0.0, 0.04, 5)
    rigid = JointTrajectory(t, np.column_stack([0.2 * minimum_jerk(t / 0.04)[0]] * 2))
    reference = lambda s: np.r_[rigid(s), 0.1, 0.1]  # noqa: E731
    reference_with_rates = type(
        "Ref",
        (),
        {
            "__call__": lambda self, s: reference(s),
            "velocity": lambda self, s: np.r_[rigid.velocity(s), 0.0, 0.0],
            "acceleration": lambda self, s: np.r_[rigid.acceleration(s), 0.0, 0.0],
        },
    )()
    controller = HybridController(pendulum, PID(dt=DT), kp=400.0, kd=40.0, dt=DT)
    q0 = np.r_[0.0, 0.0, 0.1, 0.1]
    result = simulate(Plant(pendulum), controller, reference_with_rates, 0.05, DT, q0=q0)
    q_r, _, q_r_ref = result.rigid()
    travel = 0.2
    assert np.max(np.abs(q_r - q_r_ref)) < 0.05 * travel
    np.testing.assert_allclose(q_r[-1], [travel, travel], atol=0.01 * travel)


def test_reference_block_keeps_rates() -> None:
    class Ref:
        def __call__(self, t: float) -> np.ndarray:
            return np.array([t, 2 * t, 3 * t])

        def velocity(self, t: float) -> np.ndarray:
            return np.array([1.0, 2.0, 3.0])

        def acceleration(self, t: float) -> np.ndarray:
            return np.zeros(3)

    block = ReferenceBlock(Ref(), 1, 3)
    np.testing.assert_allclose(block(2.0), [4.0, 6.0])
    assert block.velocity is not None
    np.testing.assert_allclose(block.velocity(0.0), [2.0, 3.0])
    assert ReferenceBlock(lambda t: np.zeros(3), 0, 2).velocity is None


def test_composite_controller_refuses_what_it_cannot_drive(pendulum: HybridRobot) -> None:
    with pytest.raises(SoftMPCTypeError, match="must be a HybridRobot"):
        HybridController(CurvatureDynamics(PAPER_ARM), PID(dt=DT))  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="dt must equal"):
        HybridController(pendulum, PID(dt=2e-3), dt=DT)


# --- the scenarios' pieces --------------------------------------------------------------


def test_hand_path_follows_the_straight_line(panda: HybridRobot) -> None:
    import pinocchio as pin

    trajectory = hand_path_trajectory(panda, PANDA_READY, (0.3, 0.0, 0.0))
    model = panda.robot.model
    data = model.createData()
    frame = model.getFrameId("panda_hand")
    pin.framesForwardKinematics(model, data, trajectory(0.0))
    start = data.oMf[frame].translation.copy()
    for t, sigma in ((1.0, 0.5), (1.5, 1.0), (2.0, 1.0)):
        pin.framesForwardKinematics(model, data, trajectory(t))
        np.testing.assert_allclose(
            data.oMf[frame].translation - start, [0.3 * sigma, 0, 0], atol=1e-9
        )
    np.testing.assert_allclose(trajectory.velocity(1.5), np.zeros(9), atol=1e-12)


def test_tip_jacobian_matches_finite_differences(
    panda: HybridRobot, rng: np.random.Generator
) -> None:
    q = np.r_[PANDA_READY, rng.uniform(-0.6, 0.6, 2)]
    J = tip_jacobian(panda, q)
    h = 1e-6
    numeric = np.column_stack(
        [
            (panda.tip_position(q + h * e) - panda.tip_position(q - h * e)) / (2 * h)
            for e in np.eye(11)
        ]
    )
    np.testing.assert_allclose(J, numeric, atol=1e-8)


def test_reach_configuration_puts_the_tip_on_the_target(panda: HybridRobot) -> None:
    q0 = np.r_[PANDA_READY, 0.0, 0.0]
    target = panda.tip_position(q0) + np.array([0.05, 0.08, -0.05])
    goal = reach_configuration(panda, q0, target)
    np.testing.assert_allclose(panda.tip_position(goal), target, atol=1e-6)
    assert np.max(np.abs(goal[9:])) > 0.05  # the finger bends too


# --- the replay and the CLI -------------------------------------------------------------


def _commands(html: str) -> list[dict[str, Any]]:
    match = re.search(
        r'<script type="application/json" id="softmpc-commands">(.*?)</script>', html, re.S
    )
    assert match is not None
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(match.group(1))]


def test_replay_draws_the_robot_meshes_and_carries_the_finger(
    held: SimulationResult, panda: HybridRobot
) -> None:
    html = replay_html(held, panda, meshes="collision")
    assert "<script src" not in html
    assert "MeshCat.Viewer" in html
    commands = _commands(html)
    meshes = [
        c for c in commands if c["type"] == "set_object" and c["path"].startswith("/softmpc/robot/")
    ]
    assert len(meshes) == len(load_robot("panda").geometry("collision").geometryObjects)
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    assert "/softmpc/mount" in clips  # the finger's base moves with the hand
    assert any(p.startswith("/softmpc/robot/") for p in clips)
    assert any(p.startswith("/softmpc/mount/arm/piece") for p in clips)
    # The mount node is the finger's base frame in the world.
    scene = RobotScene(panda, meshes="collision")
    np.testing.assert_allclose(
        scene.base_pose(held.q[-1]), panda.base_placements(held.q[-1])[0].homogeneous, atol=1e-12
    )


def test_cli_run_on_a_robot_writes_a_self_contained_replay(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "out.html"
    code = main(
        [
            "run",
            "--robot",
            "panda",
            "--mount",
            "panda_hand",
            "--arm",
            str(Path(__file__).resolve().parents[2] / "models" / "paper_arm.toml"),
            "--scenario",
            "ramp",
            "--controller",
            "pid",
            "--placement",
            *("0", "0", "0.11", "1.5707963", "0", "0"),
            "--hand-path",
            "0.3,0,0",
            "--t-final",
            "0.02",
            "--html",
            str(page),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "rigid_error_max" in out
    assert "tip_world_final_m" in out
    html = page.read_text(encoding="utf-8")
    assert "<script src" not in html
    assert "panda carrying a 2-segment arm" in html
    assert "_meshfile_object" in html or any(
        c.get("object", {}).get("object", {}).get("type") == "_meshfile_object"
        for c in _commands(html)
        if c["type"] == "set_object"
    )


def test_cli_robot_needs_a_mount(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "--robot", "panda", "--scenario", "ramp", "--controller", "pid"])
    assert code == 2
    assert "needs --mount" in capsys.readouterr().err


def test_a_finger_with_pressure_chambers_on_a_robot(pendulum: HybridRobot) -> None:
    chambers = PressureLag(tau_up=0.02, tau_down=0.02)
    result = run_robot(pendulum, "computed-torque", paper_ramp, t_final=0.02, actuator=chambers)
    assert result.z is not None
    assert result.u is not None
    assert result.z.shape == (21, 2)
    assert result.u.shape == (21, 4)
    # τ of the finger is the chambers' gain times their pressure (PressureLag's own map).
    np.testing.assert_allclose(
        result.tau[:, 2:],
        chambers.for_segments(2).torque(result.q[:, 2:], result.z, result.u[:, 2:]),
        rtol=1e-12,
    )
    assert np.all(result.z >= 0.0)  # one-sided chambers: gauge pressure from the atmosphere up


def test_reach_metrics_time_within_the_band(held: SimulationResult) -> None:
    from softmpc.studies.hybrid import reach_metrics

    target = np.array([1.0, 0.0, 0.0])
    # The tip closes on the target at 1 m/s from 20.5 mm: inside 5 mm from t = 0.0155 s on.
    distance = np.maximum(0.0205 - held.t, 0.0)
    path = target - distance[:, None] * np.array([1.0, 0.0, 0.0])
    metrics = reach_metrics(dataclasses.replace(held, tip_world=path), target)
    np.testing.assert_allclose(metrics["time_within_band_s"], 0.016, atol=1e-12)
    np.testing.assert_allclose(metrics["tip_error_start_m"], 0.0205, atol=1e-15)
    away = reach_metrics(dataclasses.replace(held, tip_world=path[::-1]), target)
    assert away["time_within_band_s"] is None


@pytest.mark.timeout(120)
def test_live_viewer_plays_a_robot_run(held: SimulationResult, panda: HybridRobot) -> None:
    from softmpc.viz.live import LiveViewer

    with LiveViewer(panda) as viewer:
        assert viewer.url.startswith("http://127.0.0.1:")
        viewer.show(held.q[-1], held.q_ref[-1])
        with pytest.raises(ShapeError, match=r"q must have shape \(11,\)"):
            viewer.show(held.q[-1, 9:])
        viewer.play(held, speed=4.0)
    assert viewer.closed


def test_nonlinear_mpc_over_the_whole_robot() -> None:
    """NonlinearMPC on a robot's plant plans the rigid joints and the finger together."""
    from softmpc.controllers.nonlinear_mpc import NonlinearMPC

    robot = HybridRobot("double_pendulum", "link2", PAPER_ARM)
    if robot.backend.name != "compiled":
        pytest.skip("the compiled core is not built (on NumPy the run is too slow here)")
    target = np.array([0.3, -0.2, 0.2, 0.1])
    result = simulate(robot, NonlinearMPC(robot, dt=1e-3), lambda t: target, t_final=0.5)
    # Rigid joints and finger reach their targets (hundreds of mrad from the start) together.
    np.testing.assert_allclose(result.q[-1], target, atol=2e-3)


def test_a_hand_path_across_the_old_plane_excites_a_spatial_finger() -> None:
    """The Panda's hand moving along world y at the ready pose (normal to the planar
    finger's bending plane, which it leaves still) bends a spatial finger's by, and the
    replay draws the finger on the robot in 3-D."""
    from softmpc.model.arm import Segment
    from softmpc.studies.hybrid.scenarios import PANDA_SPATIAL_PLACEMENT, panda_finger, run_robot

    segments = tuple(
        Segment(s.length, s.mass, s.stiffness, s.damping, spatial=True) for s in PAPER_ARM.segments
    )
    robot = panda_finger(SoftArm(segments))
    assert PANDA_SPATIAL_PLACEMENT[1] == (0.0, 0.0, 0.0)  # the backbone along the hand's +z
    result = run_robot(
        robot, "mpc", lambda t: np.zeros(4), displacement=(0.0, 0.3, 0.0), t_final=0.8
    )
    soft = result.soft()
    assert np.abs(soft.q[:, [1, 3]]).max() > 2e-5  # by: out of the old plane
    assert np.abs(soft.q[:, [0, 2]]).max() < 1e-6  # bx: in it, as the planar finger's q
    assert result.tip_world[-1, 1] > 0.04  # the hand has moved along world y
    page = replay_html(result, robot)
    found = re.search(r'id="softmpc-commands">(.*?)</script>', page, re.S)
    assert found is not None
    paths = {
        str(umsgpack.unpackb(base64.b64decode(c)).get("path")) for c in json.loads(found.group(1))
    }
    assert any(p.startswith("/softmpc/mount/arm/piece") for p in paths)
