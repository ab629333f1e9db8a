"""HybridRobot: a rigid robot from a URDF carrying the soft finger, checked against
independent references: today's CurvatureDynamics (rigid part at rest), Pinocchio's ABA on
the rigid robot alone (massless finger), the Lagrangian of the combined model's own energy
(finite differences), and energy conservation along trajectories."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

import softmpc
from softmpc.errors import (
    InvalidParameterError,
    SoftMPCTypeError,
    SoftMPCWarning,
)
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.backends import backend_status
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.hybrid.robots import load_robot

PAPER_ARM_FILE = Path(__file__).resolve().parents[2] / "models" / "paper_arm.toml"

TILTED = ([0.01, 0.02, 0.05], [0.3, -0.2, 1.0])
"""A placement of the finger's base in the hand frame (xyz [m], rpy [rad]) that tilts its
plane out of every coordinate plane of the world."""


def _with(arm: SoftArm, **changes: float) -> SoftArm:
    return SoftArm(tuple(dataclasses.replace(s, **changes) for s in arm.segments))


def _random_state(robot: softmpc.HybridRobot, rng: np.random.Generator, spread: float = 0.4):
    q = robot.neutral() + spread * rng.standard_normal(robot.n)
    return q, rng.standard_normal(robot.n)


@pytest.fixture(scope="module")
def panda() -> softmpc.HybridRobot:
    return softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, TILTED, backend="numpy")


def _aligned_placement(robot_name: str, frame: str, q_rigid: np.ndarray) -> pin.SE3:
    """The placement whose finger base has world gravity along its -y (the paper's plane)."""
    model = load_robot(robot_name).model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_rigid)
    mount = data.oMf[model.getFrameId(frame)]
    # The base's +y along the world's +z (against gravity), its x along the world's x.
    target = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    return pin.SE3(mount.rotation.T @ target, np.zeros(3))


# ---- the soft part with the rigid part at rest ----------------------------------------------


@pytest.mark.parametrize("aligned", [True, False], ids=["gravity-aligned", "tilted"])
def test_soft_block_equals_curvature_dynamics(aligned: bool, rng: np.random.Generator) -> None:
    q_rigid = pin.neutral(load_robot("panda").model) + 0.4 * rng.standard_normal(9)
    placement = _aligned_placement("panda", "panda_hand", q_rigid) if aligned else TILTED
    robot = softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, placement, backend="numpy")
    s = robot.soft_slice(0)
    q = np.concatenate([q_rigid, [0.7, -0.4]])
    dq = np.concatenate([np.zeros(9), [1.3, -2.1]])  # rigid joints at rest
    # Today's model under the gravity the finger's base frame sees.
    g_base = robot.base_placements(q)[0].rotation.T @ robot.gravity
    if aligned:
        np.testing.assert_allclose(g_base, [0.0, -9.81, 0.0], atol=1e-12)
    reference = CurvatureDynamics(
        SoftArm(PAPER_ARM.segments, gravity=tuple(g_base)), backend="numpy"
    )
    M, h = robot.mass_matrix_and_bias(q, dq)
    M_ref, h_ref = reference.mass_matrix_and_bias(q[s], dq[s])
    np.testing.assert_allclose(M[s, s], M_ref, rtol=1e-12, atol=1e-12 * np.abs(M_ref).max())
    np.testing.assert_allclose(h[s], h_ref, rtol=1e-12, atol=1e-12 * np.abs(h_ref).max())
    # q̈: rigid torques that hold the rigid joints still leave the finger's q̈ of today.
    tau_soft = np.array([0.004, -0.002])
    ddq_ref = reference.forward(q[s], dq[s], tau_soft)
    tau = np.concatenate([M[:9, s] @ ddq_ref + h[:9], tau_soft])
    ddq = robot.forward(q, dq, tau)
    # M's condition number is ~1e7 (finger vs arm inertia): the solve's round-off sets 1e-12.
    np.testing.assert_allclose(ddq[s], ddq_ref, rtol=1e-12, atol=1e-12 * np.abs(ddq_ref).max())
    np.testing.assert_allclose(ddq[:9], 0.0, atol=1e-12)


def test_massless_finger_leaves_the_robots_aba(rng: np.random.Generator) -> None:
    light = _with(PAPER_ARM, mass=1e-9)
    robot = softmpc.HybridRobot("panda", "panda_hand", light, TILTED, backend="numpy")
    rigid = load_robot("panda").model
    data = rigid.createData()
    s = robot.soft_slice(0)
    for _ in range(5):
        q, dq = _random_state(robot, rng)
        tau = rng.standard_normal(robot.n)
        # The finger's own elastic and damping torques balanced: what is left of its
        # forces on the arm is O(its mass).
        tau[s] = robot.layout.stiffness[s] * q[s] + robot.damping[s] * dq[s]
        ddq = robot.forward(q, dq, tau)
        # ABA without the URDF's viscous damping, which the hybrid model includes in h.
        reference = pin.aba(rigid, data, q[:9], dq[:9], tau[:9] - rigid.damping * dq[:9])
        np.testing.assert_allclose(ddq[:9], reference, rtol=0, atol=1e-9 * np.abs(reference).max())


# ---- the Lagrangian identity ------------------------------------------------------------


def test_mass_matrix_and_bias_from_the_energy(
    panda: softmpc.HybridRobot, rng: np.random.Generator
) -> None:
    """M from ∂²T/∂q̇², h = (∂p/∂q) q̇ − ∂T/∂q + ∂V/∂q + D q̇ with p = ∂T/∂q̇, all from the
    combined model's kinetic and potential energy (Pinocchio's, neither CRBA nor RNEA)."""
    robot = panda
    n = robot.n
    eye = np.eye(n)

    def kinetic(q: np.ndarray, dq: np.ndarray) -> float:
        return robot.energy(q, dq)["kinetic"]

    def potential(q: np.ndarray) -> float:
        e = robot.energy(q, np.zeros(n))
        return e["gravity"] + e["elastic"]

    def momentum(q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        # T is quadratic in q̇: ∂T/∂q̇_i = T(q̇ + e_i) − T(q̇) − T(e_i), exactly.
        return np.array(
            [kinetic(q, dq + eye[i]) - kinetic(q, dq) - kinetic(q, eye[i]) for i in range(n)]
        )

    step = 1e-5
    for _ in range(3):
        q, dq = _random_state(robot, rng, spread=0.5)
        M, h = robot.mass_matrix_and_bias(q, dq)
        M_energy = np.array(
            [
                [
                    kinetic(q, eye[i] + eye[j]) - kinetic(q, eye[i]) - kinetic(q, eye[j])
                    for j in range(n)
                ]
                for i in range(n)
            ]
        )
        np.testing.assert_allclose(M, M_energy, rtol=1e-10, atol=1e-13 * np.abs(M).max())
        dp = (momentum(q + step * dq, dq) - momentum(q - step * dq, dq)) / (2 * step)
        dT = np.array(
            [
                (kinetic(q + step * eye[i], dq) - kinetic(q - step * eye[i], dq)) / (2 * step)
                for i in range(n)
            ]
        )
        dV = np.array(
            [
                (potential(q + step * eye[i]) - potential(q - step * eye[i])) / (2 * step)
                for i in range(n)
            ]
        )
        h_energy = dp - dT + dV + robot.damping * dq
        s = robot.soft_slice(0)
        # Central differences: truncation ~step², round-off ~1e-16 |E| / step.
        np.testing.assert_allclose(h[:9], h_energy[:9], rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(h[s], h_energy[s], rtol=1e-6, atol=1e-8)


# ---- energy along trajectories ------------------------------------------------------------


def _energy_run(damped: bool) -> np.ndarray:
    model = load_robot("panda").model
    arm = PAPER_ARM
    if not damped:
        model.damping[:] = 0.0
        arm = _with(PAPER_ARM, damping=0.0)
    # The compiled core when built (the same model to round-off, see below): 3x faster.
    robot = softmpc.HybridRobot(model, "panda_hand", arm, TILTED)
    n = robot.n
    rng = np.random.default_rng(3)
    x0 = np.concatenate(
        [robot.neutral() + 0.3 * rng.standard_normal(n), 0.5 * rng.standard_normal(n)]
    )

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[n:], robot.forward(x[:n], x[n:], np.zeros(n))])

    sol = solve_ivp(
        rhs, (0.0, 1.0), x0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=np.linspace(0, 1, 201)
    )
    assert sol.status == 0, sol.message
    return np.array([robot.energy(x[:n], x[n:])["total"] for x in sol.y.T])


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_energy_is_conserved_without_input_or_damping() -> None:
    energy = _energy_run(damped=False)
    np.testing.assert_allclose(energy, energy[0], rtol=0, atol=1e-6)


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_energy_never_increases_with_damping() -> None:
    energy = _energy_run(damped=True)
    assert energy[-1] < energy[0] - 1e-3  # the damping does dissipate
    assert np.all(np.diff(energy) <= 1e-9), np.diff(energy).max()


# ---- kinematics, limits, several arms ---------------------------------------------------


def test_tip_in_the_world_frame(panda: softmpc.HybridRobot, rng: np.random.Generator) -> None:
    """The tip is the arm's own tip (kinematics.tip_position, in its base plane) carried
    by the finger's base placement."""
    from softmpc.model.kinematics import tip_position

    q, _ = _random_state(panda, rng)
    base = panda.base_placements(q)[0]
    planar = tip_position(q[panda.soft_slice(0)], PAPER_ARM)
    expected = base.act(np.array([planar[0], planar[1], 0.0]))
    np.testing.assert_allclose(panda.tip_position(q), expected, atol=1e-14)


def test_effort_limits_come_from_the_urdf(panda: softmpc.HybridRobot) -> None:
    limits = panda.effort_limits()
    assert limits.shape == (panda.n_rigid,)
    np.testing.assert_array_equal(limits[:7], [87, 87, 87, 87, 12, 12, 12])  # panda.urdf


def test_two_arms(rng: np.random.Generator) -> None:
    robot = softmpc.HybridRobot.with_arms(
        "panda",
        [("panda_hand", PAPER_ARM, TILTED), ("panda_link5", PAPER_ARM, ([0, 0.05, 0], [0, 0, 0]))],
        backend="numpy",
    )
    assert robot.n == 9 + 2 + 2
    q, dq = _random_state(robot, rng)
    M, h = robot.mass_matrix_and_bias(q, dq)
    assert np.isfinite(h).all()
    np.testing.assert_allclose(M, M.T, atol=0)
    assert np.linalg.eigvalsh(M).min() > 0
    assert robot.tip_positions(q).shape == (2, 3)
    # An arm's own block of M depends only on the bodies it carries (its subtree): the
    # same as on a robot carrying that arm alone.
    single = softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, TILTED, backend="numpy")
    s0 = robot.soft_slice(0)
    np.testing.assert_allclose(
        robot.mass_matrix(q)[s0, s0], single.mass_matrix(q[:11])[s0, s0], rtol=1e-12
    )


# ---- the combined URDF -----------------------------------------------------------------


def test_combined_urdf_gives_the_same_model(
    panda: softmpc.HybridRobot, rng: np.random.Generator
) -> None:
    """The URDF text (the mount a fixed joint) loads into a model with the same dynamics
    (its joints in the URDF parser's order: compared joint by joint, by name)."""
    model = pin.buildModelFromXML(panda.urdf())
    assert model.nv == panda.model.nv
    order = [model.idx_vs[model.getJointId(panda.model.names[i])] for i in range(1, model.njoints)]
    q, dq = _random_state(panda, rng)
    xi, dxi, _, _ = panda.layout.all_terms(q, dq)
    xi_urdf, dxi_urdf = np.zeros(model.nv), np.zeros(model.nv)
    xi_urdf[order], dxi_urdf[order] = xi, dxi
    data, own = model.createData(), panda.model.createData()
    B_urdf = pin.crba(model, data, xi_urdf)
    B_urdf = np.triu(B_urdf) + np.triu(B_urdf, 1).T
    B = pin.crba(panda.model, own, xi)
    B = np.triu(B) + np.triu(B, 1).T
    np.testing.assert_allclose(B_urdf[np.ix_(order, order)], B, atol=1e-12)
    np.testing.assert_allclose(
        pin.rnea(model, data, xi_urdf, dxi_urdf, np.zeros(model.nv))[order],
        pin.rnea(panda.model, own, xi, dxi, np.zeros(model.nv)),
        atol=1e-11,
    )
    pin.framesForwardKinematics(model, data, xi_urdf)
    tip = data.oMf[model.getFrameId("arm0_seg1_tip")].translation
    np.testing.assert_allclose(tip, panda.tip_position(q), atol=1e-12)


# ---- bad input ----------------------------------------------------------------------------


def test_unknown_robot_lists_the_available_ones() -> None:
    with pytest.raises(InvalidParameterError, match=r"one of \[.*'panda'.*'ur5'.*got 'pandas'"):
        softmpc.HybridRobot("pandas", "panda_hand", PAPER_ARM)


def test_unknown_frame_suggests_the_closest() -> None:
    with pytest.raises(
        InvalidParameterError, match=r"'panda_hnd' is not a frame.*did you mean 'panda_hand'"
    ):
        softmpc.HybridRobot("panda", "panda_hnd", PAPER_ARM)


def test_continuous_joint_is_refused() -> None:
    with pytest.raises(
        InvalidParameterError,
        match=r"joint 'joint1' .* revolute or prismatic .*JointModelRUBX with nq=2.*continuous",
    ):
        softmpc.HybridRobot("double_pendulum_continuous", "link2", PAPER_ARM)


def test_free_flyer_is_refused() -> None:
    model = pin.buildModelFromUrdf(str(load_robot("panda").urdf_path), pin.JointModelFreeFlyer())
    with pytest.raises(InvalidParameterError, match=r"JointModelFreeFlyer with nq=7"):
        softmpc.HybridRobot(model, "panda_hand", PAPER_ARM)


def test_bad_placement_and_arm() -> None:
    with pytest.raises(InvalidParameterError, match=r"placement must be a pinocchio.SE3 or \(xyz"):
        softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, placement=[1, 2, 3])
    with pytest.raises(SoftMPCTypeError, match="arm must be a SoftArm, got str"):
        softmpc.HybridRobot("panda", "panda_hand", "paper")  # type: ignore[arg-type]


def test_a_finger_inside_the_base_warns() -> None:
    with pytest.warns(
        SoftMPCWarning, match=r"soft arm 0 mounted at 'panda_link0' lies inside the robot's base"
    ):
        softmpc.HybridRobot("panda", "panda_link0", PAPER_ARM, backend="numpy")
    with warnings.catch_warnings():
        warnings.simplefilter("error", SoftMPCWarning)
        softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, backend="numpy")


# ---- the compiled core against the NumPy reference ----------------------------------------


def _compiled_available() -> bool:
    return backend_status()[0]


@pytest.mark.skipif(not _compiled_available(), reason="the compiled core is not built")
@pytest.mark.parametrize(
    ("robot", "arms"),
    [
        ("panda", [("panda_hand", PAPER_ARM, TILTED)]),
        ("ur5", [("tool0", PAPER_ARM, None)]),
        (
            "double_pendulum",
            [
                ("link2", PAPER_ARM, None),
                ("link1", _with(PAPER_ARM, mass=0.05), ([0, 0, 0.2], [0, 0, 0])),
            ],
        ),
    ],
    ids=["panda", "ur5", "double-pendulum-two-arms"],
)
def test_compiled_equals_numpy(robot: str, arms: list, rng: np.random.Generator) -> None:
    numpy_robot = softmpc.HybridRobot.with_arms(robot, arms, backend="numpy")
    compiled = softmpc.HybridRobot.with_arms(robot, arms, backend="compiled")
    assert compiled.backend.name == "compiled"
    for _ in range(5):
        q, dq = _random_state(numpy_robot, rng, spread=0.6)
        tau = rng.standard_normal(numpy_robot.n)
        M, h = numpy_robot.mass_matrix_and_bias(q, dq)
        M_c, h_c = compiled.mass_matrix_and_bias(q, dq)
        np.testing.assert_allclose(M_c, M, rtol=0, atol=1e-13 * np.abs(M).max())
        np.testing.assert_allclose(h_c, h, rtol=0, atol=1e-13 * np.abs(h).max())
        ddq = numpy_robot.forward(q, dq, tau)
        # Two Cholesky solves of M (condition ~1e7) agree to ~1e7 eps.
        np.testing.assert_allclose(
            compiled.forward(q, dq, tau), ddq, rtol=0, atol=1e-8 * np.abs(ddq).max()
        )


@pytest.mark.skipif(not _compiled_available(), reason="the compiled core is not built")
@pytest.mark.parametrize("robot", ["double_pendulum", "panda"])
def test_compiled_forward_derivatives_with_rigid_joints(
    robot: str, rng: np.random.Generator
) -> None:
    """The core's ∂q̈/∂(q, q̇, τ) on a robot carrying a finger: central differences of q̈."""
    mount, placement = ("link2", None) if robot == "double_pendulum" else ("panda_hand", TILTED)
    hybrid = softmpc.HybridRobot(robot, mount, PAPER_ARM, placement, backend="compiled")
    step = 1e-6
    for _ in range(3):
        q, dq = _random_state(hybrid, rng, spread=0.6)
        tau = rng.standard_normal(hybrid.n)
        ddq, d_q, d_dq, d_tau = hybrid.backend.forward_derivatives(q, dq, tau)
        np.testing.assert_allclose(ddq, hybrid.forward(q, dq, tau), rtol=1e-10, atol=1e-10)
        for derivative, moved in ((d_q, 0), (d_dq, 1), (d_tau, 2)):
            reference = np.empty_like(derivative)
            for j in range(hybrid.n):
                args_plus = [q.copy(), dq.copy(), tau.copy()]
                args_minus = [q.copy(), dq.copy(), tau.copy()]
                args_plus[moved][j] += step
                args_minus[moved][j] -= step
                reference[:, j] = (hybrid.forward(*args_plus) - hybrid.forward(*args_minus)) / (
                    2 * step
                )
            scale = np.abs(reference).max()
            np.testing.assert_allclose(derivative, reference, rtol=0, atol=1e-5 * scale)
    # The plant's Jacobians of ẋ = f(x, u) take them (the rigid torques and the ideal torque).
    _, A, _ = softmpc.Plant(hybrid).derivative_jacobians(np.concatenate([q, dq]), tau)
    np.testing.assert_allclose(A[hybrid.n :, : hybrid.n], d_q)


@pytest.mark.skipif(not _compiled_available(), reason="the compiled core is not built")
@pytest.mark.parametrize("robot", ["double_pendulum", "panda"])
def test_numpy_derivatives_with_rigid_joints_equal_the_cores(
    robot: str, rng: np.random.Generator
) -> None:
    """The NumPy reference of ∂q̈/∂(q, q̇, τ) serves a robot too: the core's, to the round-off
    of two solves with M (condition up to ~1e7 for the Panda carrying the finger)."""
    mount, placement = ("link2", None) if robot == "double_pendulum" else ("panda_hand", TILTED)
    fast, reference = (
        softmpc.HybridRobot(robot, mount, PAPER_ARM, placement, backend=backend)
        for backend in ("compiled", "numpy")
    )
    for _ in range(3):
        q, dq = _random_state(fast, rng, spread=0.6)
        tau = rng.standard_normal(fast.n)
        for got, expected in zip(
            fast.forward_derivatives(q, dq, tau),
            reference.forward_derivatives(q, dq, tau),
            strict=True,
        ):
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-8 * np.abs(expected).max())


@pytest.mark.skipif(not _compiled_available(), reason="the compiled core is not built")
def test_auto_picks_the_compiled_core() -> None:
    assert softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, TILTED).backend.name == "compiled"


# ---- softmpc urdf --robot ------------------------------------------------------------------


def test_cli_writes_the_combined_urdf(tmp_path, rng: np.random.Generator) -> None:
    from softmpc.cli.app import main

    out = tmp_path / "panda_finger.urdf"
    argv = ["urdf", "--robot", "panda", "--mount", "panda_hand", "--arm", str(PAPER_ARM_FILE)]
    assert (
        main(
            [*argv, "--placement", "0.01", "0.02", "0.05", "0.3", "-0.2", "1.0", "--out", str(out)]
        )
        == 0
    )
    robot = softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, TILTED, backend="numpy")
    model = pin.buildModelFromXML(out.read_text(encoding="utf-8"))
    data = model.createData()
    q, _ = _random_state(robot, rng)
    xi = np.zeros(model.nv)
    for i in range(1, robot.model.njoints):
        xi[model.idx_vs[model.getJointId(robot.model.names[i])]] = robot.joint_positions(q)[
            robot.model.idx_vs[i]
        ]
    pin.framesForwardKinematics(model, data, xi)
    np.testing.assert_allclose(
        data.oMf[model.getFrameId("arm0_seg1_tip")].translation, robot.tip_position(q), atol=1e-12
    )


def test_cli_mount_needs_a_robot(capsys: pytest.CaptureFixture[str]) -> None:
    from softmpc.cli.app import main

    assert main(["urdf", "--mount", "panda_hand"]) != 0
    assert "--mount and --placement need --robot" in capsys.readouterr().err


@pytest.mark.skipif(not _compiled_available(), reason="the compiled core is not built")
@pytest.mark.parametrize("method", ["dp5", "exprb43"])
def test_compiled_period_integrators_advance_the_hybrid_robot(method: str) -> None:
    """The core's control periods (ideal torque, x = (q, q̇)) on the hybrid robot against
    SciPy's DOP853 at tight tolerances over 0.1 s (100 periods of 1 ms)."""
    robot = softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, TILTED, backend="compiled")
    n = robot.n
    x0 = np.concatenate([robot.neutral() + 0.1, np.zeros(n)])
    u = np.zeros(n)
    u[robot.soft_slice(0)] = 0.01
    x = x0.copy()
    core = robot.backend.core
    for _ in range(100):
        if method == "dp5":  # 8 fixed substeps of 0.125 ms
            x, status, _ = core.advance_dp5(x, u, 1e-3 / 8, 8, 1e3, 1e4)
        else:  # substeps doubled until q's error estimate is within 1e-8
            x, status, *_ = core.advance_exprb43(x, u, 1e-3, 1, 1e-8, 64, 1e3, 1e4)
        assert status == 0

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        return np.concatenate([y[n:], robot.forward(y[:n], y[n:], u)])

    reference = solve_ivp(rhs, (0.0, 0.1), x0, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
    # Both methods' error over 0.1 s on the finger's ~60 Hz mode is ~1e-8 (measured).
    np.testing.assert_allclose(x, reference, rtol=0, atol=1e-7)


def test_pickles_and_names_its_coordinates(rng: np.random.Generator) -> None:
    import pickle

    robot = softmpc.HybridRobot("panda", "panda_hand", PAPER_ARM, TILTED)
    copy = pickle.loads(pickle.dumps(robot))
    assert copy.backend.name == robot.backend.name
    q, dq = _random_state(robot, rng)
    np.testing.assert_array_equal(copy.forward(q, dq, 0 * q), robot.forward(q, dq, 0 * q))
    assert robot.coordinate_names[:2] == ["panda_joint1", "panda_joint2"]
    assert robot.coordinate_names[-2:] == ["arm0_q1", "arm0_q2"]


def test_visual_model_has_the_robots_meshes_and_the_finger(
    panda: softmpc.HybridRobot, rng: np.random.Generator
) -> None:
    visual = panda.visual_model
    meshes = [o.meshPath for o in visual.geometryObjects if o.meshPath.endswith(".dae")]
    assert meshes
    assert all(Path(m).is_file() for m in meshes)  # package:// resolved
    assert {o.name for o in visual.geometryObjects} >= {"arm0_seg1_mass_0"}
    # Placed by the combined model: the finger's last mass sphere sits on the chord midpoint
    # of its segment, i.e. on the model's mass link.
    q, _ = _random_state(panda, rng)
    xi = panda.joint_positions(q)
    data, geometry_data = panda.model.createData(), visual.createData()
    pin.forwardKinematics(panda.model, data, xi)
    pin.updateGeometryPlacements(panda.model, data, visual, geometry_data)
    pin.updateFramePlacements(panda.model, data)
    sphere = geometry_data.oMg[visual.getGeometryId("arm0_seg1_mass_0")].translation
    mass = data.oMf[panda.model.getFrameId("arm0_seg1_mass")].translation
    np.testing.assert_allclose(sphere, mass, atol=1e-12)
