"""The arm's body in contact: its arcs, the contact pairs, and their generalized forces.

A body is anything with the two methods of :class:`ArmBody` (a planar arm is
:class:`PlanarArmBody`; a spatial arm gives its own arcs and Jacobians the same way). The
contact pairs are every (primitive j, segment i), primitive-major: pair p = j·n + i, each
at the segment's deepest point against the primitive (docs/contact.md, eqs. (G1)-(G3)).

At a contact with backbone point c (the tube's axis) and contact point x = c + ℓ, ℓ =
−(r + g/2) n, the body's material point moves with v = J_c q̇ + ω × ℓ = J_x q̇, where
J_x = J_c − [ℓ]× J_ω (J_c = ∂c/∂q, ω = J_ω q̇ the tube's angular velocity there), so the
force f of eqs. (C1)-(C2) enters the arm's equation of motion (2) as

    Q = Σ_p J_xᵀ f_p                                                   (C4)

and its power Q·q̇ = Σ f_p·v_p is the contacts' (never positive beyond dU/dt).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numpy as np

from softmpc.errors import ShapeError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.contact.force import (
    ContactForceJacobians,
    contact_force_jacobians,
    contact_forces,
)
from softmpc.model.contact.geometry import (
    ArcContacts,
    BodyArcs,
    Placement,
    cross,
    deepest_points,
    fixed,
)
from softmpc.model.contact.shapes import Box, Cylinder, Plane, Primitive, Sphere
from softmpc.model.kinematics import point_kinematics, segment_frames

__all__ = ["ArmBody", "ArmContactModel", "ArmContacts", "PlanarArmBody"]

_FD_STEP = 1e-7  # central-difference step of ∂Q/∂q [rad]


class ArmBody(Protocol):
    """The arm's geometry as contact needs it."""

    n: int
    """Number of generalized coordinates."""

    def arcs(self, q: np.ndarray) -> BodyArcs:
        """The segments' arcs at q (checked q, shape (n,))."""
        ...

    def followed(self) -> np.ndarray:
        """Whether arc i's end is arc i+1's start (the junction rule (G3)), shape (arcs,)."""
        ...

    def jacobians(
        self, q: np.ndarray, segments: np.ndarray, fractions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(J_c (k, 3, n) [m/rad], J_ω (k, 3, n) [1]) of the backbone point at ``fractions``
        (k,) of the arcs ``segments`` (k,)."""
        ...


class PlanarArmBody:
    """A planar arm's body: its segments' arcs in the x-y plane (z = 0), tubes of radius
    ``Segment.radius``.

    Segment i starts at its base frame (:func:`~softmpc.model.kinematics.segment_frames`),
    tangent along the frame's y axis, bending towards its x axis with κ = q_i/L_i; its
    frame at fraction f has turned clockwise by φ_i + f q_i (φ_i the sum of the q before
    it), so ω = −(Σ_{k<i} q̇_k + f q̇_i) ẑ.
    """

    def __init__(self, arm: SoftArm) -> None:
        if not isinstance(arm, SoftArm):
            raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
        self.arm = arm
        self.n = arm.n_segments
        self._lengths = arm.lengths
        self._radii = np.array([s.radius for s in arm.segments])

    def arcs(self, q: np.ndarray) -> BodyArcs:
        """The arcs at q, shape (n,) [rad]."""
        frames = segment_frames(q, self.arm)[:-1]
        n = self.n
        origin, tangent, bend = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        origin[:, :2] = frames[:, :2, 2]
        tangent[:, :2] = frames[:, :2, 1]
        bend[:, :2] = frames[:, :2, 0]
        return BodyArcs(origin, tangent, bend, q / self._lengths, self._lengths, self._radii)

    def followed(self) -> np.ndarray:
        """Every segment but the last continues into the next."""
        return np.arange(self.n) < self.n - 1

    def jacobians(
        self, q: np.ndarray, segments: np.ndarray, fractions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """J_c from :func:`~softmpc.model.kinematics.point_kinematics`, J_ω (class docstring)."""
        k, n = segments.shape[0], self.n
        _, J = point_kinematics(q[None, :], self.arm, tuple(float(f) for f in fractions))
        rows = segments * k + np.arange(k)  # segment i at the j-th fraction
        J_c = np.zeros((k, 3, n))
        J_c[:, :2, :] = J[0, rows]
        J_w = np.zeros((k, 3, n))
        before = np.arange(n)[None, :] < segments[:, None]
        own = np.arange(n)[None, :] == segments[:, None]
        J_w[:, 2, :] = -(before + own * fractions[:, None])
        return J_c, J_w


class ArmContacts(NamedTuple):
    """The state of every contact pair (p = j·n_arcs + i), one row each."""

    gap: np.ndarray
    """g [m], shape (k,): negative when penetrating; a lower bound where not searched."""
    point: np.ndarray
    """Contact point in the world, shape (k, 3), [m] (meaningful where active)."""
    normal: np.ndarray
    """Unit normal from the primitive towards the arm, shape (k, 3)."""
    velocity: np.ndarray
    """Velocity of the arm's material point relative to the primitive's, (k, 3), [m/s]."""
    force: np.ndarray
    """World-frame force on the arm, shape (k, 3), [N] (zero where inactive)."""
    active: np.ndarray
    """Whether the pair is in contact, shape (k,), bool."""
    segment: np.ndarray
    """The segment of each pair, shape (k,)."""
    fraction: np.ndarray
    """The deepest point's fraction of its segment's length, shape (k,)."""


def _parameters(items: Sequence[Primitive], n_arcs: int) -> tuple[np.ndarray, ...]:
    table = np.repeat(np.array([p.contact_parameters for p in items]), n_arcs, axis=0)
    return tuple(table[:, j] for j in range(4))


class ArmContactModel:
    """The contacts of an arm with the environment's shapes: detection, forces, generalized
    forces.

    Args:
        body: the arm's body (a :class:`SoftArm` is taken as its :class:`PlanarArmBody`).
        environment: the shapes (Plane, Sphere, Cylinder, Box), whose contact parameters
            apply: fixed where they are, or moved at each evaluation by ``placements`` (a
            free object's shape at its current pose).

    Raises:
        SoftMPCTypeError: an item is not a fixed primitive.
    """

    def __init__(self, body: ArmBody | SoftArm, environment: Sequence[Primitive]) -> None:
        self.body: ArmBody = PlanarArmBody(body) if isinstance(body, SoftArm) else body
        items = tuple(environment)
        for j, item in enumerate(items):
            if not isinstance(item, (Plane, Sphere, Cylinder, Box)):
                raise SoftMPCTypeError(
                    f"environment[{j}] must be a Plane, Sphere, Cylinder or Box, got "
                    f"{type(item).__name__}"
                )
        self.environment = items
        self._placements = tuple(fixed(item) for item in items)
        self.n = self.body.n
        arcs = self.body.arcs(np.zeros(self.n))
        self.n_arcs = arcs.length.shape[0]
        self.n_pairs = self.n_arcs * len(items)
        self._law = _parameters(items, self.n_arcs) if items else (np.zeros(0),) * 4
        self._followed = self.body.followed()

    def _detect(
        self, q: np.ndarray, placements: Sequence[Placement]
    ) -> tuple[BodyArcs, list[ArcContacts]]:
        arcs = self.body.arcs(q)
        return arcs, [deepest_points(arcs, where, followed=self._followed) for where in placements]

    def _kinematics(
        self, q: np.ndarray, dq: np.ndarray, placements: Sequence[Placement]
    ) -> tuple[ArmContacts, np.ndarray]:
        """The pairs' state without forces, and J_x of the active ones (m, 3, n)."""
        arcs, found = self._detect(q, placements)
        k = self.n_pairs
        gap = np.concatenate([c.gap for c in found]) if found else np.zeros(0)
        point = np.concatenate([c.point for c in found]) if found else np.zeros((0, 3))
        normal = np.concatenate([c.normal for c in found]) if found else np.zeros((0, 3))
        backbone = np.concatenate([c.backbone for c in found]) if found else np.zeros((0, 3))
        s = np.concatenate([c.s for c in found]) if found else np.zeros(0)
        active = np.concatenate([c.active for c in found]) if found else np.zeros(0, bool)
        segment = np.tile(np.arange(self.n_arcs), len(placements))
        fraction = s / arcs.length[segment]
        velocity = np.zeros((k, 3))
        rows = np.flatnonzero(active)
        J_x = np.zeros((rows.size, 3, self.n))
        if rows.size:
            J_c, J_w = self.body.jacobians(q, segment[rows], fraction[rows])
            lever = point[rows] - backbone[rows]
            # [ℓ]× J_ω, column by column
            J_x = J_c - np.swapaxes(cross(lever[:, None, :], np.swapaxes(J_w, 1, 2)), 1, 2)
            velocity[rows] = J_x @ dq
            for j, where in enumerate(placements):
                mine = rows[rows // self.n_arcs == j]
                if mine.size and (where.velocity.any() or where.angular_velocity.any()):
                    velocity[mine] -= where.velocity_at(point[mine])
        state = ArmContacts(
            gap, point, normal, velocity, np.zeros((k, 3)), active, segment, fraction
        )
        return state, J_x

    def _placed(self, placements: Sequence[Placement] | None) -> Sequence[Placement]:
        if placements is None:
            return self._placements
        if len(placements) != len(self.environment):
            raise ShapeError(
                f"placements must hold one Placement per environment item "
                f"({len(self.environment)}), got {len(placements)}"
            )
        return placements

    def _evaluate(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        placements: Sequence[Placement] | None,
        *,
        jacobians: bool = False,
    ) -> tuple[ArmContacts, np.ndarray, ContactForceJacobians | None]:
        """The pairs with their forces, J_x of the active ones, and ∂f if asked for."""
        state, J_x = self._kinematics(q, dq, self._placed(placements))
        rows = np.flatnonzero(state.active)
        if not rows.size:
            return state, J_x, None
        args = (
            state.gap[rows],
            state.normal[rows],
            state.velocity[rows],
            *(p[rows] for p in self._law),
        )
        if jacobians:
            jac = contact_force_jacobians(*args)
            state.force[rows] = jac.force
            return state, J_x, jac
        state.force[rows] = contact_forces(*args)
        return state, J_x, None

    def contacts(
        self, q: np.ndarray, dq: np.ndarray, placements: Sequence[Placement] | None = None
    ) -> ArmContacts:
        """Every pair's contact and force at (q, q̇).

        Args:
            q: bending angles, shape (n,), [rad] (checked).
            dq: their rates, shape (n,), [rad/s].
            placements: where each environment item is now and how it moves (a free
                object's pose and twist), one per item; None: fixed where they are, at rest.
        """
        state, _, _ = self._evaluate(q, dq, placements)
        return state

    def generalized_force(
        self, q: np.ndarray, dq: np.ndarray, placements: Sequence[Placement] | None = None
    ) -> np.ndarray:
        """Q of eq. (C4), shape (n,), [N·m] (arguments as :meth:`contacts`)."""
        return self.contacts_and_force(q, dq, placements)[1]

    def contacts_and_force(
        self, q: np.ndarray, dq: np.ndarray, placements: Sequence[Placement] | None = None
    ) -> tuple[ArmContacts, np.ndarray]:
        """(:meth:`contacts`, :meth:`generalized_force`) from one evaluation."""
        state, J_x, _ = self._evaluate(q, dq, placements)
        if not state.active.any():
            return state, np.zeros(self.n)
        result: np.ndarray = np.einsum("kan,ka->n", J_x, state.force[state.active])
        return state, result

    def generalized_force_jacobians(
        self, q: np.ndarray, dq: np.ndarray, placements: Sequence[Placement] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Q of eq. (C4) and its Jacobians (arguments as :meth:`contacts`).

        ∂Q/∂q̇ = Σ J_xᵀ (∂f/∂v) J_x is analytical (:func:`contact_force_jacobians`; the gap,
        normal and J_x do not depend on q̇); ∂Q/∂q comes from central differences of Q
        (step 1e-7 rad), since it holds the second derivatives of the kinematics.

        Returns:
            (Q (n,) [N·m], ∂Q/∂q (n, n) [N·m/rad], ∂Q/∂q̇ (n, n) [N·m·s/rad]).
        """
        _, J_x, jac = self._evaluate(q, dq, placements, jacobians=True)
        n = self.n
        Q, dQ_ddq = np.zeros(n), np.zeros((n, n))
        if jac is not None:
            Q = np.einsum("kan,ka->n", J_x, jac.force)
            dQ_ddq = np.einsum("kan,kab,kbm->nm", J_x, jac.d_velocity, J_x)
        dQ_dq = np.empty((n, n))
        for j in range(n):
            step = np.zeros(n)
            step[j] = _FD_STEP
            plus = self.generalized_force(q + step, dq, placements)
            minus = self.generalized_force(q - step, dq, placements)
            dQ_dq[:, j] = (plus - minus) / (2.0 * _FD_STEP)
        return Q, dQ_dq, dQ_ddq
