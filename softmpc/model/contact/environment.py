"""A plant's environment: the fixed primitives its arm's body touches, checked once.

:class:`PlantEnvironment` is what :class:`~softmpc.model.plant.Plant` holds when it is
given ``environment=[...]``: the items validated, the arm's contact pairs
(:class:`~softmpc.model.contact.body.ArmContactModel`, docs/contact.md eqs. (G1)-(C4)) and
the check that a run does not start with the body inside an obstacle. In the plant the
contacts enter the arm's equation of motion (2) as the generalized force

    M(q) q̈ + h(q, q̇) = τ + Q(q, q̇),   Q = Σ_p J_xᵀ f_p                 (eq. (C4))

This step covers a planar arm alone (no rigid joints) against fixed Planes, Spheres,
Cylinders and Boxes; free objects (:class:`~softmpc.model.contact.shapes.RigidObject`) in the
plant are refused with an error that says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.contact.body import ArmContactModel, ArmContacts
from softmpc.model.contact.shapes import Box, Cylinder, Plane, Primitive, RigidObject, Sphere
from softmpc.model.dynamics import RobotDynamics

__all__ = ["START_TOLERANCE", "PlantEnvironment"]

START_TOLERANCE = 1e-6
"""How deep [m] the arm's body may start inside an obstacle (a run starting in contact
is allowed, one starting inside is refused)."""


def _checked_items(environment: object) -> tuple[Primitive, ...]:
    if isinstance(environment, (str, bytes)) or not isinstance(environment, Sequence):
        raise SoftMPCTypeError(
            "environment must be a sequence of Plane, Sphere, Cylinder or Box items, got "
            f"{type(environment).__name__}"
        )
    items = tuple(environment)
    for j, item in enumerate(items):
        if isinstance(item, RigidObject):
            raise InvalidParameterError(
                f"environment[{j}] is a RigidObject: free objects in the plant (their own "
                "degrees of freedom in the model) are not supported yet; a plant's environment "
                "holds fixed Plane, Sphere, Cylinder and Box items (a free object alone on "
                "fixed shapes: softmpc.model.contact.free_body.FreeBodies)"
            )
        if not isinstance(item, (Plane, Sphere, Cylinder, Box)):
            raise SoftMPCTypeError(
                f"environment[{j}] must be a Plane, Sphere, Cylinder or Box, got "
                f"{type(item).__name__}"
            )
    return items


class PlantEnvironment:
    """The fixed obstacles of a plant and its arm's contact pairs with them.

    Args:
        dynamics: the plant's dynamics: a planar arm alone (a
            :class:`~softmpc.model.dynamics.CurvatureDynamics` without rigid joints).
        environment: the obstacles, a sequence of :class:`~softmpc.model.contact.shapes.
            Plane`, ``Sphere``, ``Cylinder`` and ``Box`` (at least one).

    Attributes:
        items: the obstacles, in the order given.
        model: the arm's contact pairs, primitive-major (pair p = j·n + i).
        n_pairs: the number of pairs, k = len(items) · segments.

    Raises:
        SoftMPCTypeError: not a sequence, or an item that is not a fixed primitive.
        InvalidParameterError: an empty sequence, a RigidObject (not supported in the plant
            yet), or a robot with rigid joints (contact covers the arm alone in this step).
    """

    def __init__(self, dynamics: RobotDynamics, environment: object) -> None:
        items = _checked_items(environment)
        if not items:
            raise InvalidParameterError(
                "environment must hold at least one obstacle, got an empty sequence (pass "
                "environment=None for free space)"
            )
        if dynamics.n_rigid or len(dynamics.arms) != 1:
            raise InvalidParameterError(
                "contact with an environment covers an arm alone in this step, got a robot "
                f"with {dynamics.n_rigid} rigid joints carrying {len(dynamics.arms)} arm(s)"
            )
        self.items = items
        self.model = ArmContactModel(dynamics.arms[0], items)
        self.n_pairs = self.model.n_pairs

    def generalized_force(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Q of eq. (C4) at (q, q̇), shape (n,), [N·m]."""
        return self.model.generalized_force(q, dq)

    def generalized_force_jacobians(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Q (n,), ∂Q/∂q (n, n), ∂Q/∂q̇ (n, n)) at (q, q̇) (docs/contact.md, Derivatives)."""
        return self.model.generalized_force_jacobians(q, dq)

    def contacts(self, q: np.ndarray, dq: np.ndarray) -> ArmContacts:
        """Every pair's state and force at (q, q̇)."""
        return self.model.contacts(q, dq)

    def compiled(self, dynamics: RobotDynamics) -> Any:
        """The compiled core's twin of :attr:`model` (``_dynamics_core.Contacts``: the same
        pairs, search and force law), or None when ``dynamics`` has no compiled core or the
        core does not cover this body."""
        if getattr(dynamics.backend, "core", None) is None:
            return None
        from softmpc.model.backends import compiled

        make = getattr(compiled, "core_contacts", None)
        return None if make is None else make(self.model)

    def check_start(self, q: np.ndarray) -> None:
        """Refuse a start with the arm's body inside an obstacle.

        Raises:
            InvalidParameterError: a pair's gap is below −:data:`START_TOLERANCE` (the
                message names the obstacle, the segment and the depth).
        """
        state = self.model.contacts(q, np.zeros_like(q))
        p = int(np.argmin(state.gap)) if state.gap.size else 0
        if state.gap.size and state.gap[p] < -START_TOLERANCE:
            j, i = divmod(p, self.model.n_arcs)
            raise InvalidParameterError(
                f"the arm starts inside environment[{j}] ({type(self.items[j]).__name__}): "
                f"segment {i + 1} overlaps it by {-state.gap[p] * 1e3:.6g} mm at q0 = "
                f"{np.asarray(q).tolist()} rad (at most {START_TOLERANCE * 1e3:g} mm is "
                "allowed); move the obstacle or start from another q0"
            )

    def __repr__(self) -> str:
        return f"PlantEnvironment({list(self.items)!r})"
