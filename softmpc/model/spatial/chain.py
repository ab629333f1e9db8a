"""The rigid chain equivalent to a spatial segment, and the mapping ξ = m(q) onto it.

Each spatial segment is replaced by eight one-degree-of-freedom joints, every one of them
native to URDF (docs/model.md, section 10):

====  ===========  =========  ==============  =================================
 #     name         type       axis            joint value ξ
====  ===========  =========  ==============  =================================
 1     base_y       revolute   y               α = atan2(bx σ, 1 − bx² κ)
 2     base_z       revolute   z               β = asin(−bx by κ)
 3     base_x       revolute   x               γ = atan2(−by σ, 1 − by² κ)
 4     chord_1      prismatic  z               ℓ = L (1 + e) σ
 5     chord_2      prismatic  z               ℓ
 6-8   tip_y/z/x    revolute   y, z, x         α, β, γ
====  ===========  =========  ==============  =================================

with σ = sin(θ/2)/θ and κ = (1 − cos(θ/2))/θ² (:mod:`softmpc.model.spatial.half_angle`).
Joints 1-3 are the Y-Z-X Euler angles of R(θ/2, u), the rotation by half the bending angle
about u = (−by, bx, 0)/θ, which turns +z onto the chord; ℓ is half the chord. Since u is
fixed by R(θ/2, u), joints 6-8 turn the frame by R(θ/2, u) again about the same axis, and
the chain's forward kinematics is the arc transform exactly: R(θ/2, u)², whose translation
is 2ℓ R(θ/2, u) e_z = p. The segment's mass sits at the end of joint 4 (the chord
midpoint), its inertia in that frame (the chord's). The Euler angles are singular only
where cos β = 0, i.e. R(θ/2, u) e_x = ±e_y, which needs θ = 2π; below it they are smooth,
and β = 0, γ = 0, α = bx/2 when by = 0 (the planar RPPR chain in the x-z plane).

The mapping is separable by segment: J = ∂ξ/∂q is block diagonal with an 8 x 2 (8 x 3 with
elongation) block per segment, and ξ̈ = J q̈ + J̇ q̇ with J̇ q̇ = q̇ᵀ ∇²ξ q̇ per joint. All of
them, and the second-order terms the analytical derivatives need, come from jets
(:mod:`softmpc.model.spatial.jet`), exact at b = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from softmpc.model.arm import SoftArm
from softmpc.model.spatial.arm import coordinate_columns, segment_coordinates, spread
from softmpc.model.spatial.half_angle import kappa, sigma, squared_bending
from softmpc.model.spatial.jet import Jet, arcsin, arctan2, stack

__all__ = ["JOINTS", "JOINTS_PER_SEGMENT", "ChainJoint", "SpatialMapping", "joint_names"]


@dataclass(frozen=True)
class ChainJoint:
    """One joint of a segment's chain.

    Attributes:
        suffix: its name after ``seg{i}_``.
        kind: ``"revolute"`` or ``"prismatic"``.
        axis: its axis in its parent link's frame (a unit vector along x, y or z).
    """

    suffix: str
    kind: str
    axis: tuple[float, float, float]


_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)

JOINTS: tuple[ChainJoint, ...] = (
    ChainJoint("base_y", "revolute", _Y),
    ChainJoint("base_z", "revolute", _Z),
    ChainJoint("base_x", "revolute", _X),
    ChainJoint("chord_1", "prismatic", _Z),
    ChainJoint("chord_2", "prismatic", _Z),
    ChainJoint("tip_y", "revolute", _Y),
    ChainJoint("tip_z", "revolute", _Z),
    ChainJoint("tip_x", "revolute", _X),
)
"""A segment's joints, base to tip; the segment's mass is on the link of ``chord_1``."""

JOINTS_PER_SEGMENT = len(JOINTS)
"""Rigid joints per spatial segment (8)."""

MASS_JOINT = 3
"""Index in :data:`JOINTS` of the joint whose child link carries the mass (``chord_1``)."""


def joint_names(i: int, prefix: str = "") -> tuple[str, ...]:
    """Names of the eight joints of segment i (0-based), base to tip (``prefix`` first)."""
    return tuple(f"{prefix}seg{i}_{joint.suffix}" for joint in JOINTS)


def segment_joint_jets(rows: np.ndarray, lengths: np.ndarray, order: int) -> Jet:
    """ξ of every segment as a jet in its (bx, by, e), shape (n, 8) (the module's table).

    Args:
        rows: the segments' (bx, by, e), shape (n, 3) (unchecked, |b| < 2π).
        lengths: rest lengths L, shape (n,), [m].
        order: the highest derivative carried (1-3).
    """
    bx, by, e = Jet.variables(rows, order)
    w = squared_bending(rows, order)
    sig = sigma(w)
    kap = kappa(w)
    bx_kap, by_kap = bx * kap, by * kap
    alpha = arctan2(bx * sig, 1.0 - bx * bx_kap)
    beta = arcsin(-(by * bx_kap))
    gamma = arctan2(-(by * sig), 1.0 - by * by_kap)
    half_chord = (1.0 + e) * (sig * lengths)
    return stack([alpha, beta, gamma, half_chord, half_chord, alpha, beta, gamma])


class SpatialMapping:
    """ξ = m(q), J = ∂m/∂q, J̇ q̇ and the second-order terms, for a spatial arm.

    Args:
        arm: the spatial arm.

    Attributes:
        n: dimension of q.
        nxi: dimension of ξ (8 per segment).
    """

    def __init__(self, arm: SoftArm) -> None:
        self.arm = arm
        self.n_segments = arm.n_segments
        self.lengths = arm.lengths
        self.n = arm.n_coordinates
        self.nxi = JOINTS_PER_SEGMENT * arm.n_segments
        self._columns = coordinate_columns(arm)
        # Where each entry of the per-segment blocks goes in the dense J: block (i, r, c)
        # (segment, joint, coordinate) -> J[8 i + r, columns[i, c]] for the present c.
        seg, row, coord = np.nonzero(
            np.broadcast_to(self._columns[:, None, :] >= 0, (arm.n_segments, 8, 3))
        )
        self._block = (seg, row, coord)
        self._rows = JOINTS_PER_SEGMENT * seg + row
        self._cols = self._columns[seg, coord]

    def _jets(self, q: np.ndarray, order: int) -> Jet:
        return segment_joint_jets(spread(q, self._columns), self.lengths, order)

    def _dense(self, blocks: np.ndarray) -> np.ndarray:
        """(n_segments, 8, 3) per-segment derivatives -> the dense (nξ, n) matrix."""
        J = np.zeros((self.nxi, self.n))
        J[self._rows, self._cols] = blocks[self._block]
        return J

    def joint_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """ξ = m(q), shape (8 n_segments,): [rad, rad, rad, m, m, rad, rad, rad] per segment.

        Raises:
            InvalidParameterError, ShapeError, NonFiniteError: q is not a finite vector of
                the arm's size in its valid range
                (:func:`~softmpc.model.spatial.arm.check_configuration`).
        """
        rows = segment_coordinates(self.arm, q)
        return segment_joint_jets(rows, self.lengths, 1).value.reshape(-1)

    def all_terms(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """ξ, ξ̇ = J q̇, J̇ q̇ and the dense J, shape (nξ, n), for checked q, q̇ (shape (n,))."""
        jets = self._jets(q, 2)
        assert jets.hess is not None  # order 2
        rates = spread(dq, self._columns)
        J = self._dense(jets.grad)
        acc = np.einsum("nrij,ni,nj->nr", jets.hess, rates, rates).reshape(-1)
        return jets.value.reshape(-1), J @ dq, acc, J

    def dense_terms(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """ξ, ξ̇, J̇ q̇ and J (:meth:`all_terms`; the coordinate layout's
        :class:`~softmpc.model.segments.ArmMapping`)."""
        return self.all_terms(q, dq)

    def second_order_terms(
        self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, r: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """∂ξ̇/∂q = J′ q̇ and ∂ξ̈/∂q = J′ q̈ + ∂(J̇ q̇)/∂q (each (nξ, n)), and ∂(Jᵀ r)/∂q
        = Σ_k r_k J′_k at fixed r, (n, n), with J′ = ∂J/∂q (:meth:`derivative_terms`;
        docs/derivatives.md).

        Args:
            q: coordinates, shape (n,) (checked).
            dq: their rates, shape (n,).
            ddq: their accelerations, shape (n,).
            r: a generalized force on ξ, shape (nξ,).
        """
        d_jac, d_acc = self.derivative_terms(q, dq)
        transpose: np.ndarray = np.einsum("kab,k->ab", d_jac, r)
        return d_jac @ dq, d_jac @ ddq + d_acc, transpose

    def derivative_terms(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂J/∂q, shape (nξ, n, n), and ∂(J̇ q̇)/∂q, shape (nξ, n), for checked q, q̇.

        Entry [k, a, b] of the first is ∂J_ka/∂q_b = ∂²ξ_k/∂q_a∂q_b (symmetric in a, b);
        entry [k, b] of the second is Σ_ac ∂³ξ_k/∂q_a∂q_c∂q_b q̇_a q̇_c. Both are block
        diagonal by segment like J.
        """
        jets = self._jets(q, 3)
        assert jets.hess is not None  # order 3
        assert jets.third is not None
        rates = spread(dq, self._columns)
        d_jac = np.zeros((self.nxi, self.n, self.n))
        d_acc = np.zeros((self.nxi, self.n))
        third = np.einsum("nrijk,ni,nj->nrk", jets.third, rates, rates)
        seg, row, coord = self._block
        # The block pairs (coordinate a, coordinate b) of one segment.
        for c_b in range(3):
            has_b = self._columns[seg, c_b] >= 0
            rows_b, cols_b = self._rows[has_b], self._cols[has_b]
            cols_other = self._columns[seg[has_b], c_b]
            d_jac[rows_b, cols_b, cols_other] = jets.hess[seg[has_b], row[has_b], coord[has_b], c_b]
        d_acc[self._rows, self._cols] = third[self._block]
        return d_jac, d_acc
