"""The contact scenarios' obstacles, sized to the arm (``softmpc run --scenario press|wall``).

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

import numpy as np

from softmpc.errors import SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.contact.shapes import Box, Plane, RigidObject, Sphere

__all__ = ["push_scene", "table_scene", "wall_scene"]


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
