"""Arms on a fixed base among obstacles: each arm's body where its base frame is, one plant.

The reference of each check moves the obstacles instead of the arm: an arm alone, among
the obstacles carried into its base frame by the inverse of its mount, must meet the same
contacts (the same Q on its coordinates, the same forces turned back into the world).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import softmpc
from softmpc.errors import InvalidParameterError
from softmpc.model.contact.environment import PlantEnvironment
from softmpc.model.contact.scenes import hold_hand, hold_scene
from softmpc.model.contact.shapes import Plane, Sphere
from softmpc.model.kinematics import tip_position
from softmpc.studies.run import check_scenario_fits, run_scenario

ARM = softmpc.PAPER_ARM
PALM = '<robot name="palm"><link name="palm"/></robot>'


def _mounted(placements: list[pin.SE3]) -> softmpc.HybridRobot:
    return softmpc.HybridRobot.with_arms(
        PALM, [("palm", ARM, p) for p in placements], backend="numpy", gravity=(0, -9.81, 0)
    )


def _in_frame(item: Plane | Sphere, pose: pin.SE3) -> Plane | Sphere:
    """``item`` (given in the world) in the frame whose world pose is ``pose``."""
    inverse = pose.inverse()
    if isinstance(item, Plane):
        return Plane(
            point=inverse.act(np.asarray(item.point)),
            normal=inverse.rotation @ np.asarray(item.normal),
        )
    return Sphere(center=inverse.act(np.asarray(item.center)), radius=item.radius)


def _balls(q: np.ndarray) -> list[Plane | Sphere]:
    """A plane touched by neither arm, and a ball 1 mm into each arm's tip cap at q."""
    world: list[Plane | Sphere] = [Plane((0, -0.3, 0), (0, 1, 0))]
    for k, pose in enumerate(POSES):
        tip = pose.act(np.r_[tip_position(q[2 * k : 2 * k + 2], ARM), 0.0])
        out = (tip - pose.translation) / np.linalg.norm(tip - pose.translation)
        reach = 0.02 + ARM.segments[-1].radius - 1e-3
        world.append(Sphere(center=tip + reach * out, radius=0.02))
    return world


POSES = [
    pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.7), np.array([0.01, -0.02, 0.0])),
    pin.SE3(pin.rpy.rpyToMatrix(0.0, np.pi, 0.2), np.array([0.05, 0.01, 0.0])),
]


@pytest.mark.parametrize("q_seed", [0, 1, 2])
def test_two_mounted_arms_meet_what_each_arm_alone_meets_in_its_frame(q_seed: int) -> None:
    """Q of the hand equals, on each arm's coordinates, Q of that arm alone among the
    obstacles carried into its base frame; the forces agree once turned into the world."""
    rng = np.random.default_rng(q_seed)
    q = rng.uniform(-0.6, 0.9, 4)
    dq = rng.uniform(-1.0, 1.0, 4)
    hand = _mounted(POSES)
    base = softmpc.CurvatureDynamics(ARM, backend="numpy")
    world = _balls(q)
    env = PlantEnvironment(hand, world)
    Q = env.generalized_force(q, dq)
    touched = 0
    for k, pose in enumerate(POSES):
        alone = PlantEnvironment(base, [_in_frame(item, pose) for item in world])
        own = slice(2 * k, 2 * k + 2)
        np.testing.assert_allclose(Q[own], alone.generalized_force(q[own], dq[own]), atol=1e-12)
        mine = alone.contacts(q[own], dq[own])
        theirs = env.contacts(q, dq)
        rows = np.array([j * 4 + 2 * k + i for j in range(len(world)) for i in range(2)])
        np.testing.assert_allclose(theirs.gap[rows], mine.gap, atol=1e-12)
        np.testing.assert_allclose(
            theirs.force[rows], mine.force @ pose.rotation.T, rtol=1e-10, atol=1e-12
        )
        touched += int(mine.active.sum())
    assert touched >= 2  # the check is not vacuous: each arm is in contact


def test_the_hand_s_force_jacobians_match_differences_of_q() -> None:
    hand = _mounted(POSES)
    q, dq = np.array([0.3, 0.5, 0.2, 0.4]), np.array([0.2, -0.1, 0.3, 0.1])
    env = PlantEnvironment(hand, _balls(q))
    Q, _, dQ_ddq = env.generalized_force_jacobians(q, dq)
    assert np.abs(Q).max() > 1e-3
    step = 1e-6
    for j in range(4):
        e = np.zeros(4)
        e[j] = step
        column = (env.generalized_force(q, dq + e) - env.generalized_force(q, dq - e)) / (2 * step)
        np.testing.assert_allclose(dQ_ddq[:, j], column, rtol=1e-5, atol=1e-8)


def test_the_hold_scene_starts_touching_both_fingers_on_any_size() -> None:
    """Straight fingers touch the cylinder with zero gap, on the paper's arm and on one
    twice as long and thicker."""
    big = dataclasses.replace(
        ARM,
        segments=tuple(
            dataclasses.replace(s, length=2 * s.length, radius=1.5 * s.radius) for s in ARM.segments
        ),
    )
    for arm in (ARM, big):
        env = PlantEnvironment(hold_hand(arm, backend="numpy"), hold_scene(arm))
        state = env.contacts(np.zeros(4), np.zeros(4), env.initial_state())
        second = state.gap[[1, 3]]  # each finger's second segment
        np.testing.assert_allclose(second, 0.0, atol=1e-12)
        assert state.gap[[0, 2]].min() > 0.1 * arm.segments[0].length
        env.check_start(np.zeros(4))


def test_a_finger_starting_inside_the_object_is_named() -> None:
    hand = hold_hand(ARM, backend="numpy")
    env = PlantEnvironment(hand, hold_scene(ARM))
    with pytest.raises(InvalidParameterError, match=r"arm 1's segment 2 overlaps it by"):
        env.check_start(np.array([0.0, 0.0, 0.0, 0.3]))


@pytest.mark.slow  # 15 s; tests/cli/test_contact_cli.py runs the scenario's first 2 ms
def test_the_hold_scenario_holds_the_cylinder_between_the_fingers() -> None:
    """A short hold under the clipped paper MPC: both fingers squeeze the cylinder alike,
    it stays between them on the symmetry line and does not fall (docs/contact.md, Hold,
    has the whole second)."""
    result = run_scenario("hold", "mpc", t_final=0.01, tau_min=-0.02, tau_max=0.02)
    contacts = result.contacts
    assert contacts is not None
    assert contacts.objects is not None
    np.testing.assert_allclose(result.q[:, :2], result.q[:, 2:], atol=1e-8)  # mirrored
    assert np.abs(contacts.objects[:, 0, 0]).max() < 1e-9  # on the symmetry line
    drop = contacts.objects[0, 0, 1] - contacts.objects[:, 0, 1].min()
    assert drop < 1e-3  # less than 1 mm below its start
    force = np.linalg.norm(contacts.force[-1], axis=1)
    assert force[1] > 0.1  # each finger's second segment squeezes
    assert force[3] > 0.1
    assert force[3] == pytest.approx(force[1], rel=1e-6)
    metrics = softmpc.compute_metrics(result)
    assert metrics["object_displacement_max_mm"][0] >= drop * 1e3 - 1e-9


def test_a_plant_of_several_arms_is_refused_what_it_does_not_drive() -> None:
    hand = _mounted(POSES)
    with pytest.raises(InvalidParameterError, match="of 2 arms drives them by the ideal torque"):
        softmpc.Plant(hand, softmpc.PressureLag())
    visco = dataclasses.replace(
        ARM,
        segments=tuple(dataclasses.replace(s, viscoelastic=((0.01, 0.05),)) for s in ARM.segments),
    )
    robot = softmpc.HybridRobot.with_arms(PALM, [("palm", visco, None), ("palm", ARM, None)])
    with pytest.raises(InvalidParameterError, match=r"viscoelastic segments on arm\(s\) \[0\]"):
        softmpc.Plant(robot)
    two = softmpc.HybridRobot.with_arms(
        "double_pendulum",
        [("link2", ARM, None), ("link2", ARM, ((0, 0, 0.05), (0, 0, 0)))],
        backend="numpy",
    )
    with pytest.raises(InvalidParameterError, match="takes them on a fixed base in this step"):
        softmpc.Plant(two)
    with pytest.raises(InvalidParameterError, match="tip target and obstacles are an arm alone"):
        softmpc.NonlinearMPC(softmpc.Plant(hand), tip_target=(0.05, 0.1))
    with pytest.raises(InvalidParameterError, match="is for 2 segments \\(2 fingers of 2\\)"):
        check_scenario_fits("hold", dataclasses.replace(ARM, segments=ARM.segments * 2))
