"""A robot carrying the arm among obstacles: the arm's body where its base frame is at q,
its contacts' generalized force on the rigid joints too (softmpc/model/contact/mounted.py).

The references share none of the Jacobians: the rigid joints' part of Q is the virtual work
of the contact forces when the joint moves the whole arm rigidly (the base frames' poses at
q ± h alone), the arm's part is the arm alone's among the obstacles carried into its base
frame, and a finger on a free vertical slider dropped on a table ends up carried by it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import softmpc
from softmpc.errors import InvalidParameterError
from softmpc.model.contact.environment import PlantEnvironment
from softmpc.model.contact.shapes import Plane, Sphere

ARM = softmpc.PAPER_ARM
SLIDER = """<robot name="slider">
  <link name="ground"/>
  <link name="carriage"><inertial><mass value="0.01"/><origin xyz="0 0 0"/>
    <inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="lift" type="prismatic"><parent link="ground"/><child link="carriage"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/>
    <dynamics damping="0.5"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def pendulum() -> softmpc.HybridRobot:
    return softmpc.HybridRobot("double_pendulum", "link2", ARM, backend="numpy")


def _pressed(robot: softmpc.HybridRobot, q: np.ndarray) -> list[Plane | Sphere]:
    """A plane nobody touches and a ball 1 mm into the tip cap at q."""
    tip, base = robot.tip_position(q), robot.base_placements(q)[0].translation
    out = (tip - base) / np.linalg.norm(tip - base)
    ball = Sphere(tip + (0.02 + ARM.segments[-1].radius - 1e-3) * out, 0.02)
    return [Plane(base + np.array([0.0, 0.0, -1.0]), (0.0, 0.0, 1.0)), ball]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_q_is_the_contacts_virtual_work_on_every_joint(pendulum, seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = np.r_[rng.uniform(-1.0, 1.0, 2), rng.uniform(-0.6, 0.8, 2)]
    dq = rng.uniform(-0.5, 0.5, 4)
    world = _pressed(pendulum, q)
    env = PlantEnvironment(pendulum, world)
    state, Q = env.model.contacts_and_force(q, dq)
    rows = np.flatnonzero(state.active)
    assert rows.size >= 1
    base = pendulum.base_placements(q)[0]
    h = 1e-6
    for j in range(2):  # the rigid joints: each moves the whole arm rigidly
        e = np.zeros(4)
        e[j] = h
        moved = [pendulum.base_placements(q + s * e)[0] * base.inverse() for s in (1, -1)]
        work = sum(
            state.force[p] @ (moved[0].act(state.point[p]) - moved[1].act(state.point[p]))
            for p in rows
        ) / (2 * h)
        assert Q[j] == pytest.approx(work, rel=1e-6, abs=1e-10)
    inverse = base.inverse()  # the arm's part: the arm alone among the obstacles in its frame
    alone = PlantEnvironment(
        softmpc.CurvatureDynamics(ARM, backend="numpy"),
        [
            Plane(inverse.act(np.asarray(world[0].point)), inverse.rotation @ world[0].normal),
            Sphere(inverse.act(np.asarray(world[1].center)), world[1].radius),
        ],
    )
    soft_dq = dq[2:] + 0.0  # the base's own motion changes the friction's slip, so at rest:
    rest = np.r_[0.0, 0.0, soft_dq]
    np.testing.assert_allclose(
        env.generalized_force(q, rest)[2:], alone.generalized_force(q[2:], soft_dq), atol=1e-12
    )


def test_the_jacobians_match_differences_with_rigid_joints(pendulum) -> None:
    q, dq = np.array([0.3, -0.4, 0.5, 0.2]), np.array([0.2, -0.1, 0.3, 0.1])
    env = PlantEnvironment(pendulum, _pressed(pendulum, q))
    Q, _, dQ_ddq = env.generalized_force_jacobians(q, dq)
    assert np.abs(Q).max() > 1e-4
    h = 1e-7
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        column = (env.generalized_force(q, dq + e) - env.generalized_force(q, dq - e)) / (2 * h)
        np.testing.assert_allclose(dQ_ddq[:, j], column, rtol=1e-5, atol=1e-9)


def test_a_finger_on_a_free_slider_comes_to_rest_on_a_table() -> None:
    """Dropped 2 mm onto a table, the straight finger hanging from a free vertical slider
    (10 g, damped) settles carried by its tip: the contact force is the weight of slider
    and arm, (0.01 + 0.0451) kg · 9.81 m/s², to 0.1 %."""
    robot = softmpc.HybridRobot(SLIDER, "carriage", ARM, ((0, 0, 0), (-np.pi / 2, 0, 0)))
    reach = float(np.sum(ARM.lengths)) + ARM.segments[-1].radius
    table = Plane((0.0, 0.0, -reach - 0.002), (0.0, 0.0, 1.0))
    plant = softmpc.Plant(robot, environment=[table])

    class Held:
        dt = 1e-3

        def reset(self) -> None:
            pass

        def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, ref: object) -> np.ndarray:
            return np.zeros(3)

    result = softmpc.simulate(plant, Held(), lambda t: np.zeros(3), 0.3, control_dt=1e-3)
    assert result.contacts is not None
    weight = (0.01 + sum(s.mass for s in ARM.segments)) * 9.81
    total = result.contacts.force[-1].sum(axis=0)
    assert total[2] == pytest.approx(weight, rel=1e-3)
    np.testing.assert_allclose(total[:2], 0.0, atol=1e-9)
    assert result.q[-1, 0] == pytest.approx(-0.002, abs=5e-4)  # it fell onto the table


def test_free_objects_with_a_robot_s_rigid_joints_are_refused(pendulum) -> None:
    ball = softmpc.RigidObject(softmpc.Sphere((0.0, 0.0, -1.0), 0.01), mass=0.01)
    with pytest.raises(InvalidParameterError, match="give them a fixed base, got 2 rigid"):
        PlantEnvironment(pendulum, [ball])


def test_the_placed_body_follows_the_robot_s_base(pendulum) -> None:
    """The arcs' start is the base frame's origin at every q."""
    env = PlantEnvironment(pendulum, [Plane((0, 0, -5.0), (0, 0, 1))])
    for q in (np.zeros(4), np.array([0.7, -1.1, 0.2, 0.4])):
        base = pendulum.base_placements(q)[0]
        arcs = env.model.body.arcs(q)
        np.testing.assert_allclose(arcs.origin[0], base.translation, atol=1e-15)
        np.testing.assert_allclose(arcs.tangent[0], base.rotation[:, 1], atol=1e-15)
        assert isinstance(base, pin.SE3)
