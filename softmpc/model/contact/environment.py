"""A plant's environment: the fixed obstacles and free objects its arm's body touches.

:class:`PlantEnvironment` is what :class:`~softmpc.model.plant.Plant` holds when it is
given ``environment=[...]``: the items validated, the arm's contact pairs
(:class:`~softmpc.model.contact.body.ArmContactModel`, docs/contact.md eqs. (G1)-(C4))
with every fixed primitive and every free object's shape, the free objects' own rigid
model and state (:mod:`softmpc.model.contact.objects`, eqs. (O1)-(O2)), and
the check that a run does not start with the body inside anything. In the plant the
contacts enter the arm's equation of motion (2) as the generalized force

    M(q) q̈ + h(q, q̇) = τ + Q(q, q̇, o),   Q = Σ_p J_xᵀ f_p                 (eq. (C4))

and each arm–object pair's reaction −f_p acts on its object at the contact point. The
objects' state o is the plant's internal state after the actuator's and the viscoelastic
branches'. The arms are a planar arm alone, the planar arms a
:class:`~softmpc.model.hybrid.HybridRobot` carries, each arm's body where its base frame is
at q (:mod:`softmpc.model.contact.mounted`), or a spatial arm alone. Among planar arms on
a fixed base that bend in the world's x-y plane free objects move in that plane (3 degrees
of freedom each, :class:`~softmpc.model.contact.objects.PlanarObjects`); in a spatial
arm's world they have all 6 (:class:`~softmpc.model.contact.objects.SpatialObjects`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.contact.body import ArmContactModel, ArmContacts
from softmpc.model.contact.geometry import Placement, fixed
from softmpc.model.contact.mounted import MountedArmsBody, arms_body
from softmpc.model.contact.objects import FreeObjects, free_objects
from softmpc.model.contact.shapes import Box, Cylinder, Plane, Primitive, RigidObject, Sphere
from softmpc.model.dynamics import RobotDynamics

__all__ = ["START_TOLERANCE", "PlantEnvironment"]

START_TOLERANCE = 1e-6
"""How deep [m] the arm's body may start inside an obstacle or object (a run starting in
contact is allowed, one starting inside is refused)."""


def _checked_items(environment: object) -> tuple[Primitive | RigidObject, ...]:
    if isinstance(environment, (str, bytes)) or not isinstance(environment, Sequence):
        raise SoftMPCTypeError(
            "environment must be a sequence of Plane, Sphere, Cylinder, Box or RigidObject "
            f"items, got {type(environment).__name__}"
        )
    items = tuple(environment)
    for j, item in enumerate(items):
        if not isinstance(item, (Plane, Sphere, Cylinder, Box, RigidObject)):
            raise SoftMPCTypeError(
                f"environment[{j}] must be a Plane, Sphere, Cylinder, Box or RigidObject, got "
                f"{type(item).__name__}"
            )
    return items


class PlantEnvironment:
    """The obstacles and free objects of a plant, and its arm's contact pairs with them.

    Args:
        dynamics: the plant's dynamics: an arm alone, planar or spatial (a
            :class:`~softmpc.model.dynamics.CurvatureDynamics`), or a
            :class:`~softmpc.model.hybrid.HybridRobot` carrying planar arms, each arm's body
            where its base frame is in the world
            (:func:`~softmpc.model.contact.mounted.arms_body`).
        environment: a sequence of fixed :class:`~softmpc.model.contact.shapes.Plane`,
            ``Sphere``, ``Cylinder`` and ``Box`` items and free
            :class:`~softmpc.model.contact.shapes.RigidObject` items (at least one item).

    Attributes:
        items: the fixed primitives, then the free objects' shapes where they start
            (:attr:`~softmpc.model.contact.shapes.RigidObject.start_shape`; the order of
            the contact pairs' obstacles).
        fixed: the fixed primitives, in the order given.
        objects: the free objects' model (None without free objects): planar (3 degrees
            of freedom each) for planar arms, spatial (6) for a spatial arm.
        model: the arm's contact pairs, obstacle-major (pair p = j·n + i, j over ``items``).
        n_pairs: the number of pairs, k = len(items) · segments.
        n_states: the free objects' state size, 6 per object planar, 13 spatial (0
            without).
        twin: the compiled core's twin of ``model`` for ``dynamics`` (:meth:`compiled`), or
            None (the NumPy path).

    Raises:
        SoftMPCTypeError: not a sequence, or an item of another type.
        InvalidParameterError: an empty sequence, free objects with a robot's rigid joints
            or with an arm whose plane is not the world's x-y plane, or the objects' own
            errors
            (:class:`~softmpc.model.contact.free_body.FreeBodies`: one starting inside a
            fixed shape, out of the plane, ...).
    """

    def __init__(self, dynamics: RobotDynamics, environment: object) -> None:
        given = _checked_items(environment)
        if not given:
            raise InvalidParameterError(
                "environment must hold at least one obstacle, got an empty sequence (pass "
                "environment=None for free space)"
            )
        self.fixed: tuple[Primitive, ...] = tuple(
            i for i in given if not isinstance(i, RigidObject)
        )
        free = tuple(i for i in given if isinstance(i, RigidObject))
        spatial = any(b.arm.is_spatial for b in dynamics.layout.blocks)
        body = arms_body(dynamics, planar_world=bool(free) and not spatial)
        gravity = [float(g) for g in dynamics.model.gravity.linear]
        self.objects: FreeObjects | None = (
            None if not free else free_objects(free, self.fixed, gravity, planar=not spatial)
        )
        self.items: tuple[Primitive, ...] = self.fixed + tuple(o.start_shape for o in free)
        self.model = ArmContactModel(body, self.items)
        self.n_pairs = self.model.n_pairs
        self.n_states = 0 if self.objects is None else self.objects.size
        self._fixed_placements = tuple(fixed(item) for item in self.fixed)
        self.twin = self.compiled(dynamics)
        self._object_pairs = np.arange(self.n_pairs) >= len(self.fixed) * self.model.n_arcs

    def initial_state(self) -> np.ndarray:
        """The free objects' initial state, shape (n_states,)."""
        return np.zeros(0) if self.objects is None else self.objects.initial_state()

    def placements(self, o: np.ndarray | None) -> list[Placement] | None:
        """Where every item of :attr:`items` is at the objects' state o (None: no objects)."""
        if self.objects is None:
            return None
        return [*self._fixed_placements, *self.objects.placements(o)]  # type: ignore[arg-type]

    def generalized_force(self, q: np.ndarray, dq: np.ndarray, o: Any = None) -> np.ndarray:
        """Q of eq. (C4) at (q, q̇) and the objects' state o, shape (n,), [N·m]."""
        return self.model.generalized_force(q, dq, self.placements(o))

    def coupled(
        self, q: np.ndarray, dq: np.ndarray, o: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(Q (n,) [N·m], ȯ (n_states,)): the arm's generalized contact force and the
        objects' state rate, each arm–object pair's −f acting on its object (eq. (O1))."""
        state, Q = self.model.contacts_and_force(q, dq, self.placements(o))
        if self.objects is None:
            return Q, np.zeros(0)
        rows = np.flatnonzero(state.active & self._object_pairs)
        body = rows // self.model.n_arcs - len(self.fixed)
        rates = self.objects.state_derivative(o, body, state.point[rows], -state.force[rows])
        return Q, rates

    def generalized_force_jacobians(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Q (n,), ∂Q/∂q (n, n), ∂Q/∂q̇ (n, n)) at (q, q̇) among the fixed obstacles
        (docs/contact.md, Derivatives); a plant with free objects differentiates its
        derivative as a whole instead."""
        return self.model.generalized_force_jacobians(q, dq)

    def contacts(self, q: np.ndarray, dq: np.ndarray, o: Any = None) -> ArmContacts:
        """Every pair's state and force at (q, q̇) and the objects' state o (from the
        compiled twin when the plant's dynamics has the core and there are no free objects:
        the same pairs to round-off, tests/model/contact/test_contact_core.py)."""
        if self.twin is not None:
            return ArmContacts(**self.twin.evaluate(q, dq))
        return self.model.contacts(q, dq, self.placements(o))

    def compiled(self, dynamics: RobotDynamics) -> Any:
        """The compiled core's twin of :attr:`model` (``_dynamics_core.Contacts``: the same
        pairs, search and force law), or None when ``dynamics`` has no compiled core, the
        core does not cover this body, or there are free objects."""
        if getattr(dynamics.backend, "core", None) is None or self.objects is not None:
            return None
        from softmpc.model.backends import compiled

        return compiled.core_contacts(self.model)

    def check_start(self, q: np.ndarray, o: np.ndarray | None = None) -> None:
        """Refuse a start with the arm's body inside an obstacle or an object, the objects
        at state o (None: their initial poses).

        Raises:
            InvalidParameterError: a pair's gap is below −:data:`START_TOLERANCE` (the
                message names the item, the segment and the depth), or an object starts
                inside a fixed shape.
        """
        if o is None:
            o = self.initial_state()
        elif self.objects is not None:
            self.objects.world.check_state(o)
        state = self.contacts(q, np.zeros_like(q), o)
        p = int(np.argmin(state.gap)) if state.gap.size else 0
        if state.gap.size and state.gap[p] < -START_TOLERANCE:
            j, i = divmod(p, self.model.n_arcs)
            what = (
                f"environment[{j}] ({type(self.items[j]).__name__})"
                if j < len(self.fixed)
                else f"free object {j - len(self.fixed)} ({type(self.items[j]).__name__})"
            )
            body = self.model.body
            if isinstance(body, MountedArmsBody):
                a = int(body.arm_of(np.array([i]))[0])
                where = f"arm {a}'s segment {i - int(body.first_arc[a]) + 1}"
            else:
                where = f"segment {i + 1}"
            raise InvalidParameterError(
                f"the arm starts inside {what}: {where} overlaps it by "
                f"{-state.gap[p] * 1e3:.6g} mm at q0 = {np.asarray(q).tolist()} rad (at most "
                f"{START_TOLERANCE * 1e3:g} mm is allowed); move the obstacle or start from "
                "another q0"
            )

    @property
    def summary(self) -> str:
        """``"2 fixed obstacles and 1 free object"``: what the environment holds."""
        m = 0 if self.objects is None else len(self.objects.objects)
        k = len(self.fixed)
        return (
            f"{k} fixed obstacle{'s' if k != 1 else ''} and {m} free object{'s' if m != 1 else ''}"
        )

    def __repr__(self) -> str:
        free = () if self.objects is None else self.objects.objects
        return f"PlantEnvironment({[*self.fixed, *free]!r})"
