"""The RPPR URDF: the committed model file, its structure in Pinocchio, and its forward
kinematics at ξ = m(q) against the arc transform (docs/paper-notes.md, items 2-3)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from softmpc import PAPER_ARM, Segment, SoftArm, build_urdf
from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.model.kinematics import half_sinc, segment_frames
from softmpc.model.mapping import CurvatureMapping
from softmpc.model.urdf import joint_names, mass_link_names, tip_frame_name

MODEL_FILE = Path(__file__).resolve().parents[2] / "models" / "two_segment_rppr.urdf"
REGENERATE = (
    "python -c \"import pathlib, softmpc; pathlib.Path('models/two_segment_rppr.urdf')"
    ".write_text(softmpc.build_urdf(softmpc.PAPER_ARM), encoding='utf-8')\""
    " (or: softmpc urdf --out models/two_segment_rppr.urdf --force)"
)


def random_arm(rng: np.random.Generator, n: int) -> SoftArm:
    return SoftArm(
        segments=tuple(
            Segment(
                length=float(rng.uniform(0.03, 0.12)),
                mass=float(rng.uniform(0.005, 0.05)),
                stiffness=0.05,
                damping=0.003,
                inertia=float(rng.uniform(0.0, 1e-5)),
            )
            for _ in range(n)
        )
    )


def test_model_file_equals_generator() -> None:
    expected = build_urdf(PAPER_ARM).encode("utf-8")
    actual = MODEL_FILE.read_bytes()
    assert actual == expected, (
        f"{MODEL_FILE} has drifted from softmpc.build_urdf(PAPER_ARM); regenerate it from "
        f"the repository root with: {REGENERATE}"
    )


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_urdf_structure_in_pinocchio(rng: np.random.Generator, n: int) -> None:
    arm = random_arm(rng, n)
    model = pin.buildModelFromXML(build_urdf(arm))
    assert model.nq == model.nv == 4 * n
    names = list(model.names)[1:]  # [0] is the universe
    assert names == [name for i in range(n) for name in joint_names(i)]
    for i, seg in enumerate(arm.segments):
        bend_base, chord_1, chord_2, bend_tip = (model.getJointId(j) for j in joint_names(i))
        # The point mass (and optional inertia about z) rides on the first prismatic joint.
        body = model.inertias[chord_1]
        np.testing.assert_allclose(body.mass, seg.mass, rtol=1e-15)
        np.testing.assert_allclose(body.lever, np.zeros(3), atol=0)
        np.testing.assert_allclose(body.inertia, np.diag([0.0, 0.0, seg.inertia]), atol=0)
        for massless in (bend_base, chord_2, bend_tip):
            assert model.inertias[massless].mass == 0.0
        # Limits: revolute ±π (|q| <= 2π), prismatic [0, L/2] (the range of L sin(q/2)/q).
        lo, hi = model.lowerPositionLimit, model.upperPositionLimit
        for j in (bend_base, bend_tip):
            k = model.joints[j].idx_q
            np.testing.assert_allclose([lo[k], hi[k]], [-math.pi, math.pi], rtol=1e-15)
        for j in (chord_1, chord_2):
            k = model.joints[j].idx_q
            np.testing.assert_allclose([lo[k], hi[k]], [0.0, seg.length / 2], rtol=1e-15)
    assert model.existFrame(tip_frame_name(n))
    assert all(model.existFrame(name) for name in mass_link_names(n))


def test_mapped_configurations_lie_within_joint_limits(rng: np.random.Generator) -> None:
    arm = random_arm(rng, 3)
    model = pin.buildModelFromXML(build_urdf(arm))
    mapping = CurvatureMapping(arm.lengths)
    for q in rng.uniform(-2 * math.pi, 2 * math.pi, (50, 3)):
        xi = mapping.joint_positions(q)
        assert np.all(xi >= model.lowerPositionLimit - 1e-15)
        assert np.all(xi <= model.upperPositionLimit + 1e-15)


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_pinocchio_kinematics_equal_arc_frames(rng: np.random.Generator, n: int) -> None:
    """oMf of seg{i}_tip at ξ = m(q) is segment_frames(q)[i+1], position and orientation."""
    arm = random_arm(rng, n)
    model = pin.buildModelFromXML(build_urdf(arm))
    data = model.createData()
    mapping = CurvatureMapping(arm.lengths)
    states = [np.zeros(n), np.full(n, 1e-12), np.full(n, SERIES_THRESHOLD)]
    states += list(rng.uniform(-3.0, 3.0, (8, n)))
    for q in states:
        pin.framesForwardKinematics(model, data, mapping.joint_positions(q))
        frames = segment_frames(q, arm)
        for i in range(n):
            placement = data.oMf[model.getFrameId(f"seg{i}_tip")]
            np.testing.assert_allclose(placement.translation[:2], frames[i + 1][:2, 2], atol=1e-12)
            np.testing.assert_allclose(placement.translation[2], 0.0, atol=1e-15)
            expected_rotation = np.eye(3)
            expected_rotation[:2, :2] = frames[i + 1][:2, :2]
            np.testing.assert_allclose(placement.rotation, expected_rotation, atol=1e-12)
            # The point mass sits at the chord midpoint of segment i.
            s, _, _ = half_sinc(q[i])
            half = q[i] / 2
            midpoint = frames[i][:2, 2] + frames[i][:2, :2] @ (
                arm.lengths[i] * s * np.array([math.sin(half), math.cos(half)])
            )
            mass_frame = data.oMf[model.getFrameId(f"seg{i}_mass")]
            np.testing.assert_allclose(mass_frame.translation[:2], midpoint, atol=1e-12)


def test_build_urdf_uses_the_name() -> None:
    text = build_urdf(PAPER_ARM, name="my_arm")
    assert '<robot name="my_arm">' in text
    assert pin.buildModelFromXML(text).name == "my_arm"
