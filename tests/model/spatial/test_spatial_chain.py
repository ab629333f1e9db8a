"""The eight-joint chain of a spatial segment: its URDF, its forward kinematics at ξ = m(q)
(the arc frames exactly), and the mapping's Jacobian and second-order terms."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from spatial_helpers import (
    ELONGATION,
    bending,
    jacobian_by_differences,
    random_arm,
    random_state,
    spatial_segment,
)

from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.half_sinc import half_sinc
from softmpc.model.mapping import CurvatureMapping
from softmpc.model.spatial.chain import JOINTS_PER_SEGMENT, SpatialMapping, joint_names
from softmpc.model.spatial.half_angle import SQUARE_SERIES_THRESHOLD
from softmpc.model.spatial.kinematics import segment_frames
from softmpc.model.spatial.urdf import (
    build_spatial_urdf,
    link_names,
    mass_link_names,
    tip_frame_name,
)


def _model(arm: SoftArm) -> tuple[object, object]:
    model = pin.buildModelFromXML(build_spatial_urdf(arm))
    return model, model.createData()


@pytest.mark.parametrize("elongation", ELONGATION)
@pytest.mark.parametrize("n", [1, 2, 4])
def test_pinocchio_kinematics_equal_the_arc_frames(
    rng: np.random.Generator, n: int, elongation: str
) -> None:
    """Every segment's tip frame is the arc's, its mass sits at the chord midpoint, and the
    mass link is the base frame turned by R(θ/2, u), up to θ = 6.2 (nearly 2π)."""
    arm = random_arm(rng, n, elongation)
    model, data = _model(arm)
    mapping = SpatialMapping(arm)
    for theta_max in (1e-9, 1.0, 6.2):
        q, _ = random_state(rng, arm, theta_max=theta_max)
        pin.framesForwardKinematics(model, data, mapping.joint_positions(q))
        frames = segment_frames(q, arm)
        for i in range(n):
            tip = data.oMf[model.getFrameId(tip_frame_name(i))]
            np.testing.assert_allclose(tip.homogeneous, frames[i + 1], atol=1e-14)
            mass = data.oMf[model.getFrameId(mass_link_names(n)[i])]
            midpoint = 0.5 * (frames[i, :3, 3] + frames[i + 1, :3, 3])
            np.testing.assert_allclose(mass.translation, midpoint, atol=1e-16)
            # Half the bending: turned twice, the mass frame is the tip frame, and its z
            # axis is the chord.
            base = frames[i, :3, :3]
            relative = base.T @ mass.rotation
            np.testing.assert_allclose(
                base @ relative @ relative, frames[i + 1, :3, :3], atol=1e-14
            )
            chord = midpoint - frames[i, :3, 3]
            np.testing.assert_allclose(
                mass.rotation[:, 2], chord / np.linalg.norm(chord), atol=1e-12
            )


def test_urdf_structure_in_pinocchio(rng: np.random.Generator) -> None:
    arm = random_arm(rng, 3, "mixed")
    model, _ = _model(arm)
    assert model.nq == model.nv == JOINTS_PER_SEGMENT * 3
    kinds = ["RY", "RZ", "RX", "PZ", "PZ", "RY", "RZ", "RX"]
    for i, seg in enumerate(arm.segments):
        for k, (name, kind) in enumerate(zip(joint_names(i), kinds, strict=True)):
            joint = model.joints[model.getJointId(name)]
            assert joint.shortname() == f"JointModel{kind}"
            assert joint.idx_v == JOINTS_PER_SEGMENT * i + k
            inertia = model.inertias[model.getJointId(name)]
            if name.endswith("chord_1"):
                assert inertia.mass == pytest.approx(seg.mass, rel=1e-15)
                np.testing.assert_allclose(
                    np.diag(inertia.inertia), [seg.inertia, seg.inertia, seg.axial_inertia]
                )
                np.testing.assert_allclose(inertia.lever, 0.0, atol=0)
            else:
                assert inertia.mass == 0.0
        for link in link_names(i):
            assert model.existFrame(link)
    prefixed = pin.buildModelFromXML(build_spatial_urdf(arm, prefix="left_"))
    assert prefixed.existFrame("left_seg2_tip")
    assert prefixed.getJointId("left_seg0_base_y") == 1


def test_mapped_configurations_lie_within_joint_limits(rng: np.random.Generator) -> None:
    arm = random_arm(rng, 2, "all")
    model, _ = _model(arm)
    mapping = SpatialMapping(arm)
    for _ in range(200):
        q, _ = random_state(rng, arm, theta_max=6.28)
        q[2::3] = rng.uniform(-0.9, 1.0, 2)  # the URDF's elongation limit is e <= 1
        xi = mapping.joint_positions(q)
        assert np.all(xi >= model.lowerPositionLimit - 1e-15)
        assert np.all(xi <= model.upperPositionLimit + 1e-15)


def test_straight_pose_values_and_jacobian() -> None:
    """At b = 0: α = β = γ = 0, ℓ = L(1 + e)/2; α moves as bx/2, γ as −by/2, ℓ as L e/2."""
    arm = SoftArm((spatial_segment(0.08, 0.02, 0.05, 0.001, elongation=True),))
    mapping = SpatialMapping(arm)
    xi, _, acc, J = mapping.all_terms(np.array([0.0, 0.0, 0.5]), np.zeros(3))
    np.testing.assert_allclose(xi, [0, 0, 0, 0.06, 0.06, 0, 0, 0], atol=1e-17)
    expected = np.zeros((8, 3))
    expected[[0, 5], 0] = 0.5
    expected[[2, 7], 1] = -0.5
    expected[[3, 4], 2] = 0.04
    np.testing.assert_allclose(J, expected, atol=1e-17)
    np.testing.assert_allclose(acc, 0.0, atol=0)


def test_in_plane_mapping_is_the_planar_rppr_mapping(rng: np.random.Generator) -> None:
    """by = 0: ξ = (bx/2, 0, 0, L s, L s, bx/2, 0, 0), the planar (q/2, L s, L s, q/2)."""
    lengths = rng.uniform(0.03, 0.12, 3)
    arm = SoftArm(tuple(spatial_segment(float(L), 0.02, 0.05, 0.001) for L in lengths))
    mapping, planar = SpatialMapping(arm), CurvatureMapping(lengths)
    q = rng.uniform(-6.2, 6.2, 3)
    dq = rng.uniform(-3.0, 3.0, 3)
    q2, dq2 = np.zeros(6), np.zeros(6)
    q2[0::2], dq2[0::2] = q, dq
    xi, dxi, acc, _ = mapping.all_terms(q2, dq2)
    p_xi, p_dxi, p_acc, _ = planar.all_terms(q, dq)
    for mine, theirs in ((xi, p_xi), (dxi, p_dxi), (acc, p_acc)):
        mine, theirs = mine.reshape(3, 8), theirs.reshape(3, 4)
        np.testing.assert_allclose(mine[:, [0, 3, 4, 5]], theirs, rtol=1e-14, atol=1e-16)
        np.testing.assert_allclose(mine[:, [1, 2, 6, 7]], 0.0, atol=1e-16)
    np.testing.assert_allclose(half_sinc(q)[0] * lengths, xi.reshape(3, 8)[:, 3], rtol=1e-14)


@pytest.mark.parametrize("elongation", ELONGATION)
def test_mapping_derivatives_match_finite_differences(
    rng: np.random.Generator, elongation: str
) -> None:
    """J, J̇ q̇ (the second difference along q̇), ∂J/∂q and ∂(J̇ q̇)/∂q, at the straight pose,
    across σ's and κ's series switches and at large bending."""
    arm = random_arm(rng, 3, elongation)
    mapping = SpatialMapping(arm)
    for theta in (0.0, 1e-9, SQUARE_SERIES_THRESHOLD, 2 * SQUARE_SERIES_THRESHOLD, 3.0, 6.0):
        q, dq = random_state(rng, arm)
        q[0:2] = bending(theta, rng.uniform(-math.pi, math.pi))
        xi, dxi, acc, J = mapping.all_terms(q, dq)
        np.testing.assert_allclose(
            J, jacobian_by_differences(mapping.joint_positions, q), atol=1e-9
        )
        np.testing.assert_allclose(dxi, J @ dq, rtol=1e-15, atol=1e-17)
        h = 1e-4
        second = (
            mapping.joint_positions(q + h * dq) - 2 * xi + mapping.joint_positions(q - h * dq)
        ) / h**2
        np.testing.assert_allclose(acc, second, rtol=0, atol=1e-6 * (1 + np.abs(acc).max()))
        d_jac, d_acc = mapping.derivative_terms(q, dq)
        np.testing.assert_allclose(
            d_jac,
            jacobian_by_differences(lambda x, dq=dq: mapping.all_terms(x, dq)[3], q),
            atol=1e-8,
        )
        np.testing.assert_allclose(
            d_acc,
            jacobian_by_differences(lambda x, dq=dq: mapping.all_terms(x, dq)[2], q),
            atol=1e-8 * (1 + np.abs(d_acc).max()),
        )
        np.testing.assert_allclose(d_jac, d_jac.swapaxes(1, 2), atol=1e-15)


def test_build_spatial_urdf_refuses_a_planar_arm() -> None:
    from softmpc import PAPER_ARM

    with pytest.raises(InvalidParameterError, match="arm must have spatial segments"):
        build_spatial_urdf(PAPER_ARM)
    with pytest.raises(SoftMPCTypeError, match="arm must be a SoftArm, got str"):
        build_spatial_urdf("arm")  # type: ignore[arg-type]


def test_visual_geometry_follows_the_chain(rng: np.random.Generator) -> None:
    """The URDF's visuals (for viewers): two chord rods and a sphere per segment, the
    spheres at the chord midpoints, the rods along the chord."""
    arm = random_arm(rng, 2, "mixed")
    urdf = build_spatial_urdf(arm)
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    geometry = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.VISUAL)
    assert geometry.ngeoms == 3 * arm.n_segments
    q, _ = random_state(rng, arm)
    geometry_data = geometry.createData()
    pin.forwardKinematics(model, data, SpatialMapping(arm).joint_positions(q))
    pin.updateGeometryPlacements(model, data, geometry, geometry_data)
    frames = segment_frames(q, arm)
    for i in range(arm.n_segments):
        chord = frames[i + 1, :3, 3] - frames[i, :3, 3]
        sphere = geometry_data.oMg[geometry.getGeometryId(f"seg{i}_mass_0")]
        np.testing.assert_allclose(sphere.translation, frames[i, :3, 3] + chord / 2, atol=1e-15)
        rod = geometry_data.oMg[geometry.getGeometryId(f"seg{i}_chord_0")]
        np.testing.assert_allclose(rod.rotation[:, 2], chord / np.linalg.norm(chord), atol=1e-12)
