"""A peer for the contact law: the free-object cases of tests/test_free_body.py in MuJoCo
(soft-constraint contacts, an implementation that shares nothing with softmpc), agreeing
on sliding against sticking, the sliding and rolling accelerations and the rest pose.

The two models differ by design (docs/contact.md): MuJoCo's contacts are soft constraints
(solref time constant 0.02 s, its default), softmpc's a Hunt–Crossley penalty; MuJoCo's
friction cone is exact where softmpc's is regularised by v_s. So the rest pose agrees to
the two penetrations (< 0.3 mm), accelerations to 1 %, and sticking means both moved less
than a millimetre.
"""

from __future__ import annotations

import numpy as np
import pytest

from softmpc.model.contact import Box, Plane, RigidObject, Sphere
from softmpc.model.contact.free_body import FreeBodies, simulate_free_bodies
from softmpc.model.contact.shapes import rotation_about

mujoco = pytest.importorskip("mujoco", reason="the peer needs MuJoCo: pip install mujoco")

G = 9.81
HALF = (0.02, 0.015, 0.01)  # the box's half extents [m], the short one along the normal
MASS = 0.05
RADIUS = 0.02  # the ball's [m]
T_FINAL = 0.4


def mujoco_run(alpha: float, mu: float, body: str) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo: a box or ball resting on a plane tilted by α about y (downhill +x).

    Returns:
        (t (N,) [s], centre (N, 3) [m]) sampled every millisecond.
    """
    normal = np.array([np.sin(alpha), 0.0, np.cos(alpha)])
    if body == "box":
        geom = f'<geom type="box" size="{HALF[0]} {HALF[1]} {HALF[2]}" friction="{mu} 0 0"/>'
        start = HALF[2] * normal
    else:
        geom = f'<geom type="sphere" size="{RADIUS}" friction="{mu} 0 0"/>'
        start = RADIUS * normal
    xml = f"""
    <mujoco>
      <compiler angle="radian"/>
      <option timestep="0.0002" gravity="0 0 -{G}" cone="elliptic" impratio="10"
              integrator="implicitfast"/>
      <worldbody>
        <geom type="plane" size="1 1 0.1" euler="0 {alpha} 0" friction="{mu} 0 0"/>
        <body pos="{start[0]} {start[1]} {start[2]}" euler="0 {alpha} 0">
          <freejoint/>
          {geom.replace("/>", f' mass="{MASS}"/>')}
        </body>
      </worldbody>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    every = round(1e-3 / model.opt.timestep)
    t, centre = [0.0], [data.qpos[:3].copy()]
    while data.time < T_FINAL - 1e-9:
        mujoco.mj_step(model, data, nstep=every)
        t.append(data.time)
        centre.append(data.qpos[:3].copy())
    return np.array(t), np.array(centre)


def softmpc_run(alpha: float, mu: float, body: str) -> tuple[np.ndarray, np.ndarray]:
    """The same case in softmpc's 6-DOF free-body dynamics."""
    normal = np.array([np.sin(alpha), 0.0, np.cos(alpha)])
    plane = Plane((0.0, 0.0, 0.0), normal, friction=mu)
    if body == "box":
        shape = Box(HALF[2] * normal, HALF, rotation=rotation_about((0, 1, 0), alpha))
    else:
        shape = Sphere(RADIUS * normal, RADIUS)
    world = FreeBodies([RigidObject(shape, mass=MASS)], [plane], gravity=(0, 0, -G))
    run = simulate_free_bodies(world, T_FINAL, sample_dt=1e-3)
    return run.t, run.position[:, 0]


def downhill(alpha: float, centre: np.ndarray) -> np.ndarray:
    return (centre - centre[0]) @ np.array([np.cos(alpha), 0.0, -np.sin(alpha)])


def acceleration(t: np.ndarray, travel: np.ndarray) -> float:
    late = t >= 0.15
    return float(2.0 * np.polyfit(t[late], travel[late], 2)[0])


@pytest.mark.parametrize("ratio", [0.7, 1.3])
def test_sliding_and_sticking_agree_with_mujoco(ratio: float) -> None:
    mu = 0.5
    alpha = float(np.arctan(ratio * mu))
    ours = downhill(alpha, softmpc_run(alpha, mu, "box")[1])
    t, centre = mujoco_run(alpha, mu, "box")
    theirs = downhill(alpha, centre)
    if ratio < 1.0:
        assert abs(ours[-1]) < 1e-3
        assert abs(theirs[-1]) < 1e-3
    else:
        expected = G * (np.sin(alpha) - mu * np.cos(alpha))
        np.testing.assert_allclose(acceleration(t, ours), expected, rtol=0.01)
        np.testing.assert_allclose(acceleration(t, theirs), expected, rtol=0.01)
        np.testing.assert_allclose(ours[-1], theirs[-1], rtol=0.02)


def test_a_rolling_ball_agrees_with_mujoco() -> None:
    """A ball on a rough incline rolls at (5/7) g sin α in both."""
    alpha, mu = np.radians(20.0), 1.0
    t, ours = softmpc_run(alpha, mu, "ball")
    _, theirs = mujoco_run(alpha, mu, "ball")
    expected = 5.0 / 7.0 * G * np.sin(alpha)
    np.testing.assert_allclose(acceleration(t, downhill(alpha, ours)), expected, rtol=0.01)
    np.testing.assert_allclose(acceleration(t, downhill(alpha, theirs)), expected, rtol=0.01)


def test_the_rest_pose_agrees_with_mujoco() -> None:
    """A box set down on a flat floor: both settle on it, level, within their penetrations."""
    _, ours = softmpc_run(0.0, 0.5, "box")
    _, theirs = mujoco_run(0.0, 0.5, "box")
    np.testing.assert_allclose(ours[-1], [0.0, 0.0, HALF[2]], atol=2e-4)
    np.testing.assert_allclose(theirs[-1], [0.0, 0.0, HALF[2]], atol=3e-4)
    np.testing.assert_allclose(ours[-1], theirs[-1], atol=3e-4)
    assert abs(ours[-1, 2] - ours[-50, 2]) < 1e-6  # at rest
