"""URDF of the rigid robot equivalent to a soft arm: one planar RPPR chain per segment.

Table I of the paper is garbled (docs/paper-notes.md, item 3); the chain here is the one whose
forward kinematics at ξ = m(q) equals the arc transform exactly (docs/model.md):

====  =========  =============  =========================================
 #     type       coordinate     meaning
====  =========  =============  =========================================
 1     revolute   q/2            turn clockwise onto the chord (axis -z)
 2     prismatic  L sin(q/2)/q   half the chord, along the new +y
 3     prismatic  L sin(q/2)/q   the other half of the chord
 4     revolute   q/2            turn clockwise onto the tip tangent
====  =========  =============  =========================================

The segment's mass is a point mass at the end of joint 2 (the chord midpoint), with an
optional rotational inertia about z there. Every other link is massless, which makes the
rigid 4n x 4n mass matrix singular: use CRBA and RNEA and pull back through J (never ABA).
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from softmpc.errors import SoftMPCTypeError
from softmpc.model.arm import Segment, SoftArm

__all__ = ["base_link_name", "build_urdf", "joint_names", "mass_link_names", "tip_frame_name"]

_REVOLUTE_AXIS = "0 0 -1"  # a positive angle turns clockwise in the x-y plane
_PRISMATIC_AXIS = "0 1 0"  # along the chord, which the revolute joint has turned onto +y
_EFFORT = 100.0  # [N·m] or [N]; URDF requires a value, softmpc does not use it
_VELOCITY = 1000.0  # [rad/s] or [m/s]; likewise


def _num(x: float) -> str:
    return repr(float(x))


def joint_names(i: int, prefix: str = "") -> tuple[str, str, str, str]:
    """Names of the four joints of segment i (0-based), base to tip (``prefix`` first)."""
    p = f"{prefix}seg{i}"
    return (f"{p}_bend_base", f"{p}_chord_1", f"{p}_chord_2", f"{p}_bend_tip")


def mass_link_names(n: int, prefix: str = "") -> list[str]:
    """Names of the links that carry each segment's point mass."""
    return [f"{prefix}seg{i}_mass" for i in range(n)]


def tip_frame_name(n: int, prefix: str = "") -> str:
    """Name of the link at the arm's tip."""
    return f"{prefix}seg{n - 1}_tip"


def base_link_name(prefix: str = "") -> str:
    """Name of the link the arm's first joint hangs from."""
    return f"{prefix}base_link"


def _inertial(mass: float, izz: float) -> str:
    return (
        "    <inertial>\n"
        '      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <mass value="{_num(mass)}"/>\n'
        f'      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="{_num(izz)}"/>\n'
        "    </inertial>\n"
    )


def _rod_visual(length: float, radius: float, center_y: float, material: str) -> str:
    # URDF cylinders lie along z; roll by -π/2 to lay them along +y (the chord).
    return (
        "    <visual>\n"
        f'      <origin xyz="0 {_num(center_y)} 0" rpy="{_num(-math.pi / 2)} 0 0"/>\n'
        f'      <geometry><cylinder radius="{_num(radius)}" length="{_num(length)}"/></geometry>\n'
        f'      <material name="{material}"/>\n'
        "    </visual>\n"
    )


def _sphere_visual(radius: float, material: str) -> str:
    return (
        "    <visual>\n"
        '      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <geometry><sphere radius="{_num(radius)}"/></geometry>\n'
        f'      <material name="{material}"/>\n'
        "    </visual>\n"
    )


def _link(name: str, body: str = "") -> str:
    return f"  <link name={quoteattr(name)}>\n{body}  </link>\n"


def _joint(
    name: str, kind: str, parent: str, child: str, axis: str, lower: float, upper: float
) -> str:
    return (
        f"  <joint name={quoteattr(name)} type={quoteattr(kind)}>\n"
        f"    <parent link={quoteattr(parent)}/>\n"
        f"    <child link={quoteattr(child)}/>\n"
        '    <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'    <axis xyz="{axis}"/>\n'
        f'    <limit lower="{_num(lower)}" upper="{_num(upper)}" '
        f'effort="{_num(_EFFORT)}" velocity="{_num(_VELOCITY)}"/>\n'
        "  </joint>\n"
    )


def _segment(i: int, seg: Segment, parent: str, prefix: str = "") -> tuple[str, str]:
    """URDF text of segment i attached to ``parent``; returns (text, tip link name)."""
    j_base, j_c1, j_c2, j_tip = joint_names(i, prefix)
    p = f"{prefix}seg{i}"
    l_chord, l_mass, l_end, l_tip = (f"{p}_chord", f"{p}_mass", f"{p}_chord_end", f"{p}_tip")
    half = seg.length / 2.0  # the largest value of L sin(q/2)/q, reached at q = 0
    rod = 0.5 * seg.radius
    text = (
        _joint(j_base, "revolute", parent, l_chord, _REVOLUTE_AXIS, -math.pi, math.pi)
        + _link(l_chord, _rod_visual(half, rod, half / 2.0, "chord"))
        + _joint(j_c1, "prismatic", l_chord, l_mass, _PRISMATIC_AXIS, 0.0, half)
        + _link(l_mass, _inertial(seg.mass, seg.inertia) + _sphere_visual(seg.radius, "mass"))
        + _joint(j_c2, "prismatic", l_mass, l_end, _PRISMATIC_AXIS, 0.0, half)
        + _link(l_end, _rod_visual(half, rod, -half / 2.0, "chord"))
        + _joint(j_tip, "revolute", l_end, l_tip, _REVOLUTE_AXIS, -math.pi, math.pi)
        + _link(l_tip)
    )
    return text, l_tip


def build_urdf(arm: SoftArm, name: str | None = None, *, prefix: str = "") -> str:
    """The URDF text of the arm's equivalent rigid robot (n x RPPR, planar in x-y; a
    spatial arm's eight-joint chains, :func:`softmpc.model.spatial.urdf.build_spatial_urdf`).

    Args:
        arm: the soft arm; every length, mass, inertia and visual size comes from it.
        name: the robot's name in the URDF (None: ``soft_arm_rppr``, a spatial arm's
            ``soft_arm_spatial``).
        prefix: put before every link and joint name (several arms in one robot).

    Returns:
        The URDF document as a string (load it with ``pinocchio.buildModelFromXML``).

    Raises:
        SoftMPCTypeError: arm is not a SoftArm.
    """
    if not isinstance(arm, SoftArm):
        raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
    if arm.is_spatial:
        from softmpc.model.spatial.urdf import build_spatial_urdf

        return build_spatial_urdf(arm, name or "soft_arm_spatial", prefix=prefix)
    name = name or "soft_arm_rppr"
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by softmpc.build_urdf: the rigid RPPR equivalent of a PCC soft arm.\n"
        "     Joint values are xi = m(q) of eqs. (4)-(5); do not edit, regenerate with\n"
        "     `softmpc urdf`. -->\n",
        f"<robot name={quoteattr(name)}>\n",
        '  <material name="chord"><color rgba="0.55 0.55 0.6 1"/></material>\n',
        '  <material name="mass"><color rgba="0.9 0.35 0.1 1"/></material>\n',
        _link(base_link_name(prefix)),
    ]
    parent = base_link_name(prefix)
    for i, seg in enumerate(arm.segments):
        text, parent = _segment(i, seg, parent, prefix)
        parts.append(text)
    parts.append("</robot>\n")
    return "".join(parts)
