"""The contact scenarios' obstacles, sized to the arm (``softmpc run --scenario press|hold|...``).

Each scene is placed in units of the arm's total length L = Σ L_i, so an arm of another
size meets the same obstacles at the same bending (the planar arm leaves its base along +y
and bends towards +x; docs/contact.md, Scenarios):

- ``wall``: a plane x = 0.45 L facing the arm (normal −x), the default contact law. The
  paper's arm (L = 0.144 m) reaches it at about q = (0.4, 0.4) rad.
- ``table``: a box with its top face at y = 0.5 L over 0.6 L ≤ x ≤ 1.5 L (down to
  y = −0.5 L, ±0.5 L across), which the tip cap reaches from above when the arm bends
  over: the paper's arm at about q = (0.86, 0.86) rad.
- ``push``: the same table with a free ball on it (radius 0.1 L, 10 g per 0.144 m of L
  cubed, at x = 0.82 L), which the bending finger strikes from above-left and rolls along
  the table.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc.errors import SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.contact.shapes import Box, Cylinder, Plane, RigidObject, Sphere

__all__ = ["hold_hand", "hold_scene", "push_scene", "table_scene", "wall_scene"]

_HOLD_RADIUS = 0.07  # the held cylinder's radius [L]
_HOLD_DEPTH = 0.8  # its centre below the palm [L]


def _length(arm: object) -> float:
    if not isinstance(arm, SoftArm):
        raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
    return float(np.sum(arm.lengths))


def wall_scene(arm: SoftArm) -> tuple[Plane]:
    """The ``wall`` scenario's obstacle for ``arm`` (module docstring)."""
    length = _length(arm)
    return (Plane(point=(0.45 * length, 0.0, 0.0), normal=(-1.0, 0.0, 0.0)),)


def table_scene(arm: SoftArm) -> tuple[Box]:
    """The ``press`` scenario's table for ``arm`` (module docstring)."""
    length = _length(arm)
    top, bottom, left, right = 0.5 * length, -0.5 * length, 0.6 * length, 1.5 * length
    return (
        Box(
            center=(0.5 * (left + right), 0.5 * (top + bottom), 0.0),
            half_extents=(0.5 * (right - left), 0.5 * (top - bottom), 0.5 * length),
        ),
    )


def push_scene(arm: SoftArm) -> tuple[Box, RigidObject]:
    """The ``push`` scenario's table and ball for ``arm`` (module docstring)."""
    length = _length(arm)
    radius = 0.1 * length
    mass = 0.01 * (length / 0.144) ** 3
    ball = Sphere(center=(0.82 * length, 0.5 * length + radius, 0.0), radius=radius)
    return table_scene(arm)[0], RigidObject(ball, mass=mass)


def _hold_geometry(arm: SoftArm) -> tuple[float, float, float]:
    """(L, the cylinder's radius, the fingers' half spacing d) [m] of the hold scene."""
    length = _length(arm)
    radius = _HOLD_RADIUS * length
    below = np.cumsum(arm.lengths) >= _HOLD_DEPTH * length  # the segment at the cylinder
    return length, radius, radius + arm.segments[int(np.argmax(below))].radius


def hold_hand(arm: SoftArm, *, backend: str = "auto") -> Any:
    """The ``hold`` scenario's two fingers: a :class:`~softmpc.model.hybrid.HybridRobot`
    of a fixed palm (no rigid joints, a box drawn 0.02 L thick) carrying ``arm`` twice, q =
    (finger 0 at x = −d, finger 1 at x = +d), under the arm's gravity magnitude along −y.

    Finger 0's base frame is the world's turned by π about z and then about its y axis
    (its x axis along +x, its backbone along −y), finger 1's turned by π about z (x along
    −x): positive q bends each towards the other.
    """
    import pinocchio as pin

    from softmpc.model.hybrid import HybridRobot

    length, _, half = _hold_geometry(arm)
    width, thick = 2.0 * half + 0.2 * length, 0.02 * length
    palm = (
        '<robot name="palm"><link name="palm"><visual><origin xyz="0 '
        f'{0.5 * thick!r} 0"/><geometry><box size="{width!r} {thick!r} {0.2 * length!r}"/>'
        "</geometry></visual></link></robot>"
    )
    down = pin.rpy.rpyToMatrix(0.0, 0.0, np.pi)
    flipped = down @ pin.rpy.rpyToMatrix(0.0, np.pi, 0.0)
    g = float(np.linalg.norm(arm.gravity))
    return HybridRobot.with_arms(
        palm,
        [
            ("palm", arm, pin.SE3(flipped, np.array([-half, 0.0, 0.0]))),
            ("palm", arm, pin.SE3(down, np.array([half, 0.0, 0.0]))),
        ],
        backend=backend,
        gravity=(0.0, -g, 0.0),
    )


def hold_scene(arm: SoftArm) -> tuple[RigidObject]:
    """The ``hold`` scenario's cylinder between :func:`hold_hand`'s fingers (module
    docstring)."""
    length, radius, _ = _hold_geometry(arm)
    mass = 0.01 * (length / 0.144) ** 3
    cylinder = Cylinder(
        center=(0.0, -_HOLD_DEPTH * length, 0.0),
        axis=(0.0, 0.0, 1.0),
        radius=radius,
        length=0.2 * length,
    )
    return (RigidObject(cylinder, mass=mass),)
