"""The contact scenarios' scenes (softmpc/model/contact/scenes.py): sized to the arm, the
arm clear of them at the start, and what each scenario's reference brings it to."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.errors import SoftMPCTypeError
from softmpc.model.contact.environment import PlantEnvironment
from softmpc.references import SCENARIOS
from softmpc.studies.run import run_scenario

BIG = softmpc.SoftArm(
    tuple(
        softmpc.Segment(length=2.5 * s.length, mass=s.mass, stiffness=s.stiffness,
                        damping=s.damping, radius=2.5 * s.radius)
        for s in softmpc.PAPER_ARM.segments
    )
)  # fmt: skip


def _first_contact(name: str, arm: softmpc.SoftArm) -> float:
    """The bending a = q1 = q2 [rad] at which the arm's body first touches the scene."""
    spec = SCENARIOS[name]
    assert spec.environment is not None
    environment = PlantEnvironment(softmpc.CurvatureDynamics(arm), spec.environment(arm))
    o = environment.initial_state()
    for a in np.arange(0.0, 1.5, 0.005):
        q = np.array([a, a])
        if environment.contacts(q, np.zeros(2), o).active.any():
            return float(a)
    raise AssertionError(f"the {name} scene is never touched")


@pytest.mark.parametrize(("name", "reach"), [("wall", 0.4), ("press", 0.86), ("push", 0.8)])
def test_each_scene_is_met_at_the_same_bending_on_any_size(name: str, reach: float) -> None:
    """Straight, the arm is clear of its scene; bending both segments alike it first
    touches at about the bending docs/contact.md gives, on the paper's arm and on one
    2.5 times longer (the scenes are placed in units of the arm's length), and before the
    reference's deepest bending."""
    paper, big = _first_contact(name, softmpc.PAPER_ARM), _first_contact(name, BIG)
    deepest = max(SCENARIOS[name].reference(t).min() for t in np.linspace(0.0, 3.0, 31))
    assert 0.1 < paper < deepest
    assert paper == pytest.approx(reach, abs=0.08)
    assert big == pytest.approx(paper, abs=0.05)  # the radius scales too: nearly the same


def test_the_push_ball_rests_on_the_table() -> None:
    spec = SCENARIOS["push"]
    assert spec.environment is not None
    table, ball = spec.environment(softmpc.PAPER_ARM)
    top = table.center[1] + table.half_extents[1]
    assert ball.position[1] - ball.shape.radius == pytest.approx(top, abs=1e-12)
    assert table.center[0] - table.half_extents[0] < ball.position[0]


def test_a_scene_needs_an_arm() -> None:
    with pytest.raises(SoftMPCTypeError, match="arm must be a SoftArm"):
        SCENARIOS["wall"].environment("paper")  # type: ignore[misc,arg-type]


@pytest.mark.slow
def test_the_finger_rolls_the_ball_along_the_table() -> None:
    """The push scenario with the clipped MPC: the tip strikes the ball about 0.85 s in and
    the ball rolls off along +x, turning clockwise (rolling: v = −ω r to 5 %)."""
    result = run_scenario("push", "mpc", t_final=1.2, tau_min=-0.1, tau_max=0.1)
    contacts = result.contacts
    assert contacts is not None
    assert contacts.objects is not None
    pose = contacts.objects[:, 0]
    assert pose[-1, 0] - pose[0, 0] > 0.01
    rate = np.gradient(pose[:, :3], result.t, axis=0)[-1]
    radius = SCENARIOS["push"].environment(softmpc.PAPER_ARM)[1].shape.radius  # type: ignore[misc]
    assert rate[0] == pytest.approx(-rate[2] * radius, rel=0.05)
