"""A Panda carrying the paper's finger: the arm's motion as a disturbance, and reaching with both.

Two scenarios on a :class:`~softmpc.model.hybrid.HybridRobot` (the finger mounted at the
Panda's hand, pointing out of it, bending in the hand's x-z plane), each driven by a
:class:`~softmpc.controllers.hybrid.HybridController` (computed torque on the Panda's
joints, a registered controller on the finger):

* **carry** (:func:`run_carry`): the hand moves along a straight 0.3 m path in 1 s
  (minimum-jerk timing; the joint trajectory is the inverse kinematics of the path,
  :func:`hand_path_trajectory`) while the finger tracks the paper's ramp in curvature
  (eq. (50)). The finger's controller sees the arm's motion only through its own state:
  run with and without the motion, the difference is the disturbance it did not reject.
* **reach** (:func:`run_reach`): the finger's tip must reach a point in the world frame.
  The goal configuration of the whole robot comes from damped least squares on the world
  tip's Jacobian over (q_rigid, q_soft) (:func:`reach_configuration`), with a cost per
  joint so that the finger bends for what it can reach and the arm does the rest; the
  robot then tracks a minimum-jerk joint path to it.

The soft controller is built by :func:`~softmpc.controllers.plant_controller` on the
finger's own :class:`~softmpc.model.dynamics.CurvatureDynamics`, with gravity as its base
sees it at the start (the arm's later tilting is part of the disturbance), so a finger
driven through pressure chambers works the same way.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from softmpc._validation import as_vector, positive
from softmpc.analysis.metrics import compute_metrics
from softmpc.controllers.for_plant import plant_controller
from softmpc.controllers.hybrid import HybridController
from softmpc.errors import InvalidParameterError, SoftMPCError
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.hybrid import HybridRobot
from softmpc.model.plant import Plant
from softmpc.references import paper_ramp
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult
from softmpc.studies.run import json_ready

__all__ = [
    "HAND_PATH",
    "PANDA_PLACEMENT",
    "PANDA_READY",
    "PANDA_SPATIAL_PLACEMENT",
    "JointTrajectory",
    "RobotReference",
    "carry_metrics",
    "hand_path_trajectory",
    "minimum_jerk",
    "panda_finger",
    "reach_configuration",
    "reach_metrics",
    "run_carry",
    "run_reach",
    "run_robot",
    "soft_model",
    "start_pose",
    "tip_jacobian",
]

PANDA_READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4, 0.02, 0.02)
"""The Panda's "ready" pose [rad] (joints 1-7, the hand pointing down) and half-open gripper
[m] (the two finger joints)."""

PANDA_PLACEMENT = ((0.0, 0.0, 0.11), (math.pi / 2, 0.0, 0.0))
"""The finger's base in the Panda's ``panda_hand`` frame, (xyz [m], rpy [rad]): 0.11 m out
of the hand, between the gripper's jaws, its +y (the straight finger) along the hand's +z."""

PANDA_SPATIAL_PLACEMENT = ((0.0, 0.0, 0.11), (0.0, 0.0, 0.0))
"""A spatial finger's base in ``panda_hand``: 0.11 m out of the hand, its +z (the straight
finger's backbone) along the hand's +z."""

HAND_PATH = (0.3, 0.0, 0.0)
"""The hand's displacement in the world frame over the carry scenario [m]: 0.3 m along
world x, in the finger's plane of bending (world x-z at the ready pose)."""

MOVE_START = 0.5
"""When the hand starts moving [s] (with the finger's ramp, eq. (50))."""

MOVE_TIME = 1.0
"""How long the hand moves [s]."""


def minimum_jerk(s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """σ(s) = 10s³ − 15s⁴ + 6s⁵ on [0, 1] (held outside) and its first two derivatives."""
    x = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    inside = (np.asarray(s) > 0.0) & (np.asarray(s) < 1.0)
    sigma = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
    d1 = np.where(inside, 30.0 * x**2 * (1.0 - x) ** 2, 0.0)
    d2 = np.where(inside, 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x), 0.0)
    return sigma, d1, d2


class JointTrajectory:
    """A joint path through knots (t_k, q_k): a clamped cubic spline (C², at rest at its ends).

    Outside the knots' time span the path is held; ``velocity`` and ``acceleration`` are the
    spline's exact derivatives.

    Args:
        t: knot times, strictly increasing, shape (k,), [s].
        q: the joint positions at the knots, shape (k, n).
    """

    def __init__(self, t: npt.ArrayLike, q: npt.ArrayLike) -> None:
        from scipy.interpolate import CubicSpline

        self.t = as_vector(t, "t")
        self.q = np.asarray(q, dtype=float)
        self._spline = CubicSpline(self.t, self.q, axis=0, bc_type="clamped")
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)

    def _at(self, function: Any, t: float, outside: np.ndarray | None) -> np.ndarray:
        if t <= self.t[0]:
            return self.q[0].copy() if outside is None else outside
        if t >= self.t[-1]:
            return self.q[-1].copy() if outside is None else outside
        return np.asarray(function(t), dtype=float)

    def __call__(self, t: float) -> np.ndarray:
        """q(t), shape (n,)."""
        return self._at(self._spline, float(t), None)

    def velocity(self, t: float) -> np.ndarray:
        """q̇(t), shape (n,)."""
        return self._at(self._d1, float(t), np.zeros(self.q.shape[1]))

    def acceleration(self, t: float) -> np.ndarray:
        """q̈(t), shape (n,)."""
        return self._at(self._d2, float(t), np.zeros(self.q.shape[1]))


class RobotReference:
    """The robot's reference t -> (q_rigid,d, q_soft,d), with velocities and accelerations.

    Args:
        rigid: the rigid joints' trajectory (with ``velocity`` and ``acceleration``).
        soft: the finger's reference t -> q_soft,d (central differences at ``step``
            give its derivatives unless it has its own).
        step: the finite-difference step [s].
    """

    def __init__(self, rigid: JointTrajectory, soft: Callable[[float], Any], step: float = 1e-3):
        self.rigid, self.soft, self.step = rigid, soft, positive(step, "step", "s")

    def _soft(self, t: float, order: int) -> np.ndarray:
        own = getattr(self.soft, ("velocity", "acceleration")[order - 1], None)
        if callable(own):
            return np.asarray(own(t), dtype=float)
        h = self.step
        after, before = np.asarray(self.soft(t + h)), np.asarray(self.soft(t - h))
        if order == 1:
            return (after - before) / (2.0 * h)
        now = np.asarray(self.soft(t), dtype=float)
        return np.asarray((after - 2.0 * now + before) / h**2)

    def __call__(self, t: float) -> np.ndarray:
        """(q_rigid,d(t), q_soft,d(t)), shape (n,)."""
        return np.concatenate((self.rigid(t), np.asarray(self.soft(t), dtype=float)))

    def velocity(self, t: float) -> np.ndarray:
        """The reference's rate, shape (n,)."""
        return np.concatenate((self.rigid.velocity(t), self._soft(t, 1)))

    def acceleration(self, t: float) -> np.ndarray:
        """The reference's acceleration, shape (n,)."""
        return np.concatenate((self.rigid.acceleration(t), self._soft(t, 2)))


def panda_finger(arm: SoftArm = PAPER_ARM, **options: Any) -> HybridRobot:
    """The Panda carrying ``arm`` at ``panda_hand`` in :data:`PANDA_PLACEMENT` (a spatial
    arm in :data:`PANDA_SPATIAL_PLACEMENT`)."""
    placement = PANDA_SPATIAL_PLACEMENT if arm.is_spatial else PANDA_PLACEMENT
    return HybridRobot("panda", "panda_hand", arm, placement, **options)


def _mount_frame(robot: HybridRobot) -> int:
    return int(robot.robot.model.getFrameId(robot.mounts[0].frame))


def hand_path_trajectory(
    robot: HybridRobot,
    q_start: npt.ArrayLike,
    displacement: npt.ArrayLike = HAND_PATH,
    *,
    t_start: float = MOVE_START,
    duration: float = MOVE_TIME,
    knots: int = 41,
) -> JointTrajectory:
    """The rigid joints' trajectory that moves the mount frame along a straight line.

    The frame's origin follows p(t) = p_0 + σ((t − t_start)/duration) Δp (minimum jerk,
    :func:`minimum_jerk`) at constant orientation; each knot's joints come from damped
    least squares on the frame's 6-D error (Pinocchio's frame Jacobian, warm-started from
    the previous knot).

    Args:
        robot: the robot.
        q_start: the rigid joints at the start, shape (n_rigid,).
        displacement: Δp in the world frame [m], shape (3,).
        t_start: when the motion starts [s].
        duration: how long it lasts [s].
        knots: inverse-kinematics solutions along the path (a C² spline joins them).

    Raises:
        SoftMPCError: the inverse kinematics did not converge to 1e-9 m at a knot.
    """
    model = robot.robot.model
    data = model.createData()
    frame = _mount_frame(robot)
    q = as_vector(q_start, "q_start", robot.n_rigid).copy()
    delta = as_vector(displacement, "displacement", 3)
    pin.framesForwardKinematics(model, data, q)
    start = pin.SE3(data.oMf[frame])
    times = t_start + duration * np.linspace(0.0, 1.0, knots)
    sigma, _, _ = minimum_jerk(np.linspace(0.0, 1.0, knots))
    rows = [q.copy()]
    for s in sigma[1:]:
        target = pin.SE3(start.rotation, start.translation + s * delta)
        for _ in range(50):
            pin.framesForwardKinematics(model, data, q)
            error = pin.log6(data.oMf[frame].actInv(target)).vector
            if np.linalg.norm(error) < 1e-10:
                break
            J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL)
            q = q + J.T @ np.linalg.solve(J @ J.T + 1e-10 * np.eye(6), error)
        else:
            raise SoftMPCError(f"the hand's inverse kinematics did not converge at σ = {s:.3g}")
        rows.append(q.copy())
    return JointTrajectory(times, np.array(rows))


def soft_model(robot: HybridRobot, q: npt.ArrayLike) -> CurvatureDynamics:
    """The finger's own dynamics with gravity as its base sees it at the robot's q."""
    base = robot.base_placements(q)[0]
    arm = dataclasses.replace(robot.arms[0], gravity=tuple(base.rotation.T @ robot.gravity))
    return CurvatureDynamics(arm)


def _controller(
    robot: HybridRobot,
    soft: str,
    q0: np.ndarray,
    dt: float,
    actuator: Any = None,
    tau_min: Any = None,
    tau_max: Any = None,
) -> HybridController:
    finger = Plant(soft_model(robot, q0), actuator)
    inner = plant_controller(soft, finger, dt=dt, tau_min=tau_min, tau_max=tau_max)
    return HybridController(robot, inner, dt=dt)


def start_pose(robot: HybridRobot) -> np.ndarray:
    """The rigid joints' start: :data:`PANDA_READY` for the Panda, else the neutral pose."""
    if robot.robot.name == "panda" and robot.n_rigid == len(PANDA_READY):
        return np.array(PANDA_READY)
    return robot.neutral()[: robot.n_rigid]


def run_robot(
    robot: HybridRobot,
    soft: str,
    finger_reference: Callable[[float], Any] = paper_ramp,
    *,
    displacement: npt.ArrayLike | None = None,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    actuator: Any = None,
    tau_min: npt.ArrayLike | None = None,
    tau_max: npt.ArrayLike | None = None,
    environment: Any = None,
) -> SimulationResult:
    """The finger tracks ``finger_reference`` while the mount holds or moves along a line.

    Args:
        robot: the robot.
        soft: the finger's controller, a registered name (``mpc``, ``pid``,
            ``computed-torque``, ...), built on the finger's own dynamics
            (:func:`soft_model`) for its actuator.
        finger_reference: the finger's reference t -> q_soft,d.
        displacement: the mount frame's straight path in the world frame [m], shape (3,),
            over [0.5, 1.5] s (:func:`hand_path_trajectory`), or None to hold it.
        t_final: simulated time [s].
        control_dt: control period [s].
        actuator: the finger's actuator (None: its arm's own, else the ideal torque).
        tau_min: the finger's lower torque limit [N·m] (scalar or (n_soft,)), or None.
        tau_max: its upper torque limit [N·m], or None; give both or neither.
        environment: fixed obstacles in the robot's world frame that the finger touches
            (:class:`~softmpc.model.plant.Plant`'s ``environment``), or None: free space.

    Returns:
        The run, from the reference at t = 0 at rest, the rigid joints at
        :func:`start_pose`.
    """
    q_rigid = start_pose(robot)
    path = np.zeros(3) if displacement is None else as_vector(displacement, "displacement", 3)
    rigid = hand_path_trajectory(robot, q_rigid, path)
    reference = RobotReference(rigid, finger_reference)
    q0 = reference(0.0)
    controller = _controller(robot, soft, q0, control_dt, actuator, tau_min, tau_max)
    plant = Plant(robot, actuator, environment=environment)
    return simulate(plant, controller, reference, t_final, control_dt, q0=q0)


def run_carry(
    soft: str = "mpc",
    *,
    moving: bool = True,
    robot: HybridRobot | None = None,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    displacement: npt.ArrayLike = HAND_PATH,
    finger_reference: Callable[[float], Any] = paper_ramp,
    actuator: Any = None,
) -> SimulationResult:
    """The carry scenario (module docstring): the hand moves (or holds) while the finger ramps.

    Args:
        soft: the finger's controller, a registered name.
        moving: move the hand along ``displacement`` (False: hold it at the start).
        robot: the robot (None: :func:`panda_finger` of the paper's arm).
        t_final: simulated time [s].
        control_dt: control period [s].
        displacement: the hand's path [m] (world frame).
        finger_reference: the finger's reference t -> q_soft,d (the paper's ramp).
        actuator: the finger's actuator (None: its arm's own, else the ideal torque).

    Returns:
        The run (:func:`run_robot`).
    """
    return run_robot(
        panda_finger() if robot is None else robot,
        soft,
        finger_reference,
        displacement=displacement if moving else None,
        t_final=t_final,
        control_dt=control_dt,
        actuator=actuator,
    )


def tip_jacobian(robot: HybridRobot, q: npt.ArrayLike) -> np.ndarray:
    """∂p_tip/∂q of the world tip over (q_rigid, q_soft), shape (3, n), [m/rad] or [1].

    Pinocchio's frame Jacobian of the tip (world-aligned, linear rows) over ξ, times the
    layout's ∂ξ/∂q (identity on the rigid joints, m'(q) on the segments).
    """
    qv = as_vector(q, "q", robot.n)
    xi, _, _, J = robot.layout.all_terms(qv, np.zeros(robot.n))
    frame = robot.tip_frame_ids()[0]
    pin.computeJointJacobians(robot.model, robot.data, xi)
    pin.updateFramePlacements(robot.model, robot.data)
    Jxi = pin.getFrameJacobian(robot.model, robot.data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
    result: np.ndarray = Jxi @ J
    return result


def reach_configuration(
    robot: HybridRobot,
    q_start: npt.ArrayLike,
    target: npt.ArrayLike,
    *,
    weights: npt.ArrayLike | None = None,
    damping: float = 1e-4,
    iterations: int = 200,
    tolerance: float = 1e-6,
) -> np.ndarray:
    """A configuration of the whole robot whose world tip is at ``target``.

    Weighted damped least squares on the tip error e = p* − p(q): each step solves
    min ‖J Δq − e‖² + λ ‖W^{1/2} Δq‖² (W = diag(weights)), Δq = W⁻¹Jᵀ(J W⁻¹ Jᵀ + λ I)⁻¹ e,
    so a joint with a small weight moves first. The finger's bending angles are kept
    within ±1 rad (their step is scaled back).

    Args:
        robot: the robot.
        q_start: the start, shape (n,).
        target: the tip's goal in the world frame [m], shape (3,).
        weights: the cost of moving each joint, shape (n,) (None: 1 for the rigid joints,
            0.05 for the segments, whose radians move the tip about 20x less).
        damping: λ [m²].
        iterations: the most steps.
        tolerance: stop when ‖e‖ is below this [m].

    Raises:
        SoftMPCError: ``target`` was not reached to ``tolerance``.
    """
    q = as_vector(q_start, "q_start", robot.n).copy()
    goal = as_vector(target, "target", 3)
    r = robot.n_rigid
    w = (
        np.r_[np.ones(r), np.full(robot.n - r, 0.05)]
        if weights is None
        else as_vector(weights, "weights", robot.n)
    )
    inverse = 1.0 / w
    for _ in range(iterations):
        error = goal - robot.tip_position(q)
        if np.linalg.norm(error) < tolerance:
            return q
        J = tip_jacobian(robot, q)
        JW = J * inverse
        step = JW.T @ np.linalg.solve(JW @ J.T + damping * np.eye(3), error)
        q = q + step
        q[r:] = np.clip(q[r:], -1.0, 1.0)
    raise SoftMPCError(
        f"the tip did not reach {goal.tolist()} m to {tolerance:g} m: "
        f"{np.linalg.norm(goal - robot.tip_position(q)):.3g} m left"
    )


def run_reach(
    target_offset: npt.ArrayLike = (0.05, 0.08, -0.05),
    soft: str = "mpc",
    *,
    robot: HybridRobot | None = None,
    t_final: float = 2.0,
    control_dt: float = 1e-3,
    t_start: float = 0.2,
    duration: float = 1.0,
) -> tuple[SimulationResult, np.ndarray, np.ndarray]:
    """The reach scenario: the world tip to the start tip + ``target_offset`` [m].

    Returns:
        (the run, the target [m] (3,), the goal configuration q* (n,)).
    """
    the_robot = panda_finger() if robot is None else robot
    r = the_robot.n_rigid
    q0 = np.zeros(the_robot.n)
    q0[:r] = start_pose(the_robot)
    target = the_robot.tip_position(q0) + as_vector(target_offset, "target_offset", 3)
    goal = reach_configuration(the_robot, q0, target)
    t = t_start + duration * np.linspace(0.0, 1.0, 21)
    sigma, _, _ = minimum_jerk(np.linspace(0.0, 1.0, 21))
    path = q0 + sigma[:, None] * (goal - q0)
    rigid = JointTrajectory(t, path[:, :r])
    finger = JointTrajectory(t, path[:, r:])
    reference = RobotReference(rigid, finger)
    controller = _controller(the_robot, soft, q0, control_dt)
    result = simulate(Plant(the_robot), controller, reference, t_final, control_dt, q0=q0)
    return result, target, goal


def carry_metrics(result: SimulationResult) -> dict[str, Any]:
    """The finger's metrics (:func:`~softmpc.analysis.metrics.compute_metrics` of its part)
    and the arm's: the rigid joints' largest tracking error [rad] and torque over effort."""
    finger = compute_metrics(result.soft())
    q_r, _, q_r_ref = result.rigid()
    out = {
        "finger_curvature_rms_rad": finger["curvature_error_rms_rad"],
        "finger_curvature_rms_per_segment_rad": finger["curvature_error_rms_per_segment_rad"],
        "finger_curvature_max_rad": float(np.max(np.abs(result.soft().q - result.soft().q_ref))),
        "rigid_error_max_rad": float(np.max(np.abs(q_r - q_r_ref))),
        "rigid_torque_max_abs": np.max(np.abs(result.tau[:, : result.n_rigid]), axis=0),
        "controller_time_median_us": finger["controller_time_median_us"],
    }
    if result.tip_world is not None:
        travel = result.tip_world - result.tip_world[0]
        out["tip_world_travel_m"] = float(np.max(np.linalg.norm(travel, axis=1)))
    plain: dict[str, Any] = json_ready(out)
    return plain


def reach_metrics(
    result: SimulationResult, target: npt.ArrayLike, band: float = 5e-3
) -> dict[str, Any]:
    """The reach's final tip error [m], when it entered ``band`` for good [s], and the
    finger's share: its final bending angles [rad]."""
    if result.tip_world is None:
        raise InvalidParameterError("reach_metrics needs a robot's run (tip_world), got None")
    distance = np.linalg.norm(result.tip_world - np.asarray(target, dtype=float), axis=1)
    outside = np.nonzero(distance > band)[0]
    settled: float | None
    if outside.size == 0:
        settled = float(result.t[0])  # within the band from the start
    elif outside[-1] == distance.size - 1:
        settled = None  # still outside at the end
    else:
        settled = float(result.t[outside[-1] + 1])
    plain: dict[str, Any] = json_ready(
        {
            "tip_error_final_m": float(distance[-1]),
            "tip_error_start_m": float(distance[0]),
            "time_within_band_s": settled,
            "band_m": band,
            "finger_final_rad": result.q[-1, result.n_rigid :],
        }
    )
    return plain
