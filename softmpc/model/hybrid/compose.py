"""Composing a rigid robot and soft arms into one Pinocchio model, and into one URDF.

Each soft arm's chain (its segment kind's URDF, :mod:`softmpc.model.segments`: the RPPR
chain of :func:`softmpc.model.urdf.build_urdf` for a planar arm; its names prefixed
``arm<k>_``) is attached by :func:`pinocchio.appendModel` at a frame of the robot, with the
finger's base frame placed at ``frame ∘ placement``. The finger extends along the +y axis
of its base frame and bends in that frame's x-y plane (the soft arm's planar convention),
so the rigid joints carry and tilt the plane. Gravity is the robot's (world frame); the
arm's own ``gravity`` field is not used.

In the combined URDF the mount is a fixed joint ``arm<k>_mount`` from the link that holds
the mount frame to the arm's base link, its origin the frame's placement in that link
composed with ``placement``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from softmpc._validation import did_you_mean
from softmpc.errors import (
    InvalidParameterError,
    MissingDependencyError,
    SoftMPCTypeError,
    SoftMPCWarning,
)
from softmpc.model.arm import SoftArm
from softmpc.model.hybrid.robots import LoadedRobot
from softmpc.model.segments import segment_kind

__all__ = ["Mount", "append_arms", "arm_prefix", "arm_urdf", "combined_urdf", "parse_placement"]


def arm_prefix(k: int) -> str:
    """The name prefix of soft arm k's links and joints."""
    return f"arm{k}_"


def arm_urdf(arm: SoftArm, prefix: str) -> str:
    """The URDF of the arm's chain (its segment kind's), every name prefixed."""
    return segment_kind(arm).urdf(arm, prefix=prefix)


@dataclass(frozen=True)
class Mount:
    """Where one soft arm sits: a frame of the robot and the arm's base relative to it.

    Attributes:
        frame: name of the robot's frame.
        arm: the soft arm.
        placement: the arm's base frame in the mount frame (a pinocchio.SE3).
    """

    frame: str
    arm: SoftArm
    placement: Any


def parse_placement(placement: Any, name: str = "placement") -> Any:
    """A pinocchio.SE3 from None (identity), an SE3, or (xyz [m], rpy [rad]).

    Raises:
        InvalidParameterError: not two triples of finite numbers.
    """
    if placement is None:
        return pin.SE3.Identity()
    if isinstance(placement, pin.SE3):
        return pin.SE3(placement)
    try:
        xyz, rpy = placement
        xyz_v = np.asarray(xyz, dtype=float)
        rpy_v = np.asarray(rpy, dtype=float)
    except (TypeError, ValueError):
        xyz_v = rpy_v = np.zeros(0)
    if xyz_v.shape != (3,) or rpy_v.shape != (3,) or not np.isfinite([*xyz_v, *rpy_v]).all():
        raise InvalidParameterError(
            f"{name} must be a pinocchio.SE3 or (xyz [m], rpy [rad]) with three finite "
            f"numbers each, got {placement!r}"
        )
    return pin.SE3(pin.rpy.rpyToMatrix(rpy_v), xyz_v)


def frame_id(model: Any, frame: str, robot_name: str) -> int:
    """The id of the frame called ``frame``.

    Raises:
        InvalidParameterError: no such frame (with the closest names).
    """
    if not isinstance(frame, str):
        raise SoftMPCTypeError(f"mount must be a frame name (str), got {type(frame).__name__}")
    if model.existFrame(frame):
        return int(model.getFrameId(frame))
    names = [f.name for f in model.frames]
    hint = did_you_mean(frame, names, n=3)
    raise InvalidParameterError(
        f"mount frame {frame!r} is not a frame of {robot_name}{hint} ({len(names)} frames, "
        f"e.g. {names[-3:]})"
    )


def append_arms(robot: LoadedRobot, mounts: Sequence[Mount]) -> Any:
    """The robot's model with every arm appended at its frame (joints in mount order).

    Raises:
        InvalidParameterError: an unknown frame.
    """
    model = robot.model
    for k, mount in enumerate(mounts):
        fid = frame_id(model, mount.frame, robot.name)
        soft = pin.buildModelFromXML(arm_urdf(mount.arm, arm_prefix(k)))
        model = pin.appendModel(model, soft, fid, mount.placement)
    model.gravity = pin.Motion(robot.model.gravity)
    return model


def check_not_in_base(robot: LoadedRobot, model: Any, mounts: Sequence[Mount]) -> None:
    """Warn when, at the neutral configuration, a straight finger enters the robot's base.

    The base is every collision geometry fixed to the world; a finger point (its base, tip
    and three points between) inside one's bounding box in its own frame counts.
    """
    if robot.urdf() is None:
        return
    try:
        collision = robot.geometry("collision")
    except MissingDependencyError:  # no meshes, no check (the dynamics do not need them)
        return
    if collision is None:
        return
    boxes = []
    for obj in collision.geometryObjects:
        if obj.parentJoint != 0:
            continue
        obj.geometry.computeLocalAABB()
        box = obj.geometry.aabb_local
        boxes.append((obj.name, obj.placement, np.asarray(box.min_), np.asarray(box.max_)))
    if not boxes:
        return
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, pin.neutral(robot.model))
    for k, mount in enumerate(mounts):
        base = data.oMf[robot.model.getFrameId(mount.frame)] * mount.placement
        for fraction in np.linspace(0.0, 1.0, 5):
            point = base.act(np.array([0.0, fraction * mount.arm.total_length, 0.0]))
            for name, placement, lo, hi in boxes:
                local = placement.actInv(point)
                if np.all(local >= lo) and np.all(local <= hi):
                    warnings.warn(
                        f"soft arm {k} mounted at {mount.frame!r} lies inside the robot's base "
                        f"({name!r}) at the neutral configuration: the point "
                        f"{np.round(point, 4).tolist()} m, {fraction:.2f} of the way along the "
                        "straight finger, is within its bounding box; check the placement",
                        SoftMPCWarning,
                        stacklevel=4,
                    )
                    break
            else:
                continue
            break


def _mount_link(model: Any, fid: int) -> tuple[str, Any]:
    """(link name, frame placement in that link) for the frame ``fid``."""
    frame = model.frames[fid]
    if frame.type == pin.FrameType.JOINT:  # moves with its joint: its child link holds it
        for i, other in enumerate(model.frames):
            if other.type == pin.FrameType.BODY and other.parentFrame == fid:
                return other.name, model.frames[i].placement.inverse() * frame.placement
    link = fid
    while model.frames[link].type != pin.FrameType.BODY and link != model.frames[link].parentFrame:
        link = model.frames[link].parentFrame
    return model.frames[link].name, model.frames[link].placement.inverse() * frame.placement


def _num(x: float) -> str:
    return repr(0.0 if abs(x) < 1e-15 else float(x))


def combined_urdf(robot: LoadedRobot, mounts: Sequence[Mount]) -> str:
    """The URDF of the robot carrying the arms: its own text plus each prefixed RPPR chain.

    Raises:
        InvalidParameterError: the robot was given as a model (no URDF text to extend).
    """
    text = robot.urdf()
    if text is None:
        raise InvalidParameterError(
            "the combined URDF needs the robot's URDF: give robot as a name, a URDF path or "
            "a URDF text, not a pinocchio.Model"
        )
    end = text.rfind("</robot>")
    parts = [text[:end]]
    for k, mount in enumerate(mounts):
        prefix = arm_prefix(k)
        link, offset = _mount_link(robot.model, frame_id(robot.model, mount.frame, robot.name))
        origin = offset * mount.placement
        xyz = " ".join(_num(v) for v in origin.translation)
        rpy = " ".join(_num(v) for v in pin.rpy.matrixToRpy(origin.rotation))
        soft = arm_urdf(mount.arm, prefix)
        body = soft[soft.index(">", soft.index("<robot")) + 1 : soft.rfind("</robot>")]
        if k > 0:  # the materials are defined once (URDF refuses a second definition)
            body = "".join(
                line
                for line in body.splitlines(keepends=True)
                if not line.startswith("  <material ")
            )
        parts.append(
            f"  <!-- soft arm {k} (softmpc RPPR equivalent), mounted at {mount.frame} -->\n"
            f'  <joint name="{prefix}mount" type="fixed">\n'
            f'    <parent link="{link}"/>\n'
            f'    <child link="{segment_kind(mount.arm).base_frame(prefix)}"/>\n'
            f'    <origin xyz="{xyz}" rpy="{rpy}"/>\n'
            "  </joint>\n" + body.lstrip("\n")
        )
    parts.append(text[end:])
    return "".join(parts)
