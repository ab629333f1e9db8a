"""A spatial arm's body in contact: its segments' arcs in 3-D and their Jacobians.

The :class:`~softmpc.model.contact.body.ArmBody` of a
spatial :class:`~softmpc.model.arm.SoftArm` (docs/model.md, section 9): segment i leaves
its base frame (o_i, R_i) along R_i ẑ and bends towards R_i (cos φ, sin φ, 0), φ =
atan2(by, bx), with curvature κ = θ/ℓ over its length ℓ = L (1 + e), θ = |b| (eq. (G1) with
t = R_i ẑ, b = R_i (cos φ, sin φ, 0); straight, b is R_i x̂ and κ = 0). The backbone point
at fraction f and its frame's angular velocity come from the spatial kinematics' jets
(:mod:`softmpc.model.spatial.kinematics`):

    J_c = ∂c/∂q (its ``point_kinematics``),
    J_ω: R_k vee(∂R_k'/∂x R_k'ᵀ) for a coordinate x of a segment k before i (the whole
         segment's turn), R_i vee(∂R_f/∂x R_fᵀ) for one of segment i (the sub-arc's turn),

so :class:`~softmpc.model.contact.body.ArmContactModel` takes a spatial arm's contacts with
no change: the same search, force law and Q = Σ J_xᵀ f (eq. (C4)).
"""

from __future__ import annotations

import numpy as np

from softmpc.model.arm import SoftArm
from softmpc.model.contact.geometry import BodyArcs
from softmpc.model.spatial.arm import coordinate_columns, require_spatial, segment_coordinates
from softmpc.model.spatial.kinematics import (
    angular_rates,
    local_geometry,
    point_kinematics,
    segment_frames,
)

__all__ = ["SpatialArmBody"]


class SpatialArmBody:
    """A spatial arm's body: each segment a tube of its ``radius`` along its 3-D arc.

    Args:
        arm: the spatial arm (its world frame is segment 1's base frame).

    Raises:
        SoftMPCTypeError, InvalidParameterError: ``arm`` is not a SoftArm of spatial segments.
    """

    def __init__(self, arm: SoftArm) -> None:
        require_spatial(arm)
        self.arm = arm
        self.n = arm.n_coordinates
        self._lengths = arm.lengths
        self._radii = np.array([s.radius for s in arm.segments])
        self._columns = coordinate_columns(arm) >= 0  # (segments, 3): the (bx, by, e) in q

    def arcs(self, q: np.ndarray) -> BodyArcs:
        """The arcs at q, shape (n_coordinates,)."""
        rows = segment_coordinates(self.arm, q)
        frames = segment_frames(q, self.arm)[:-1]
        theta = np.hypot(rows[:, 0], rows[:, 1])
        direction = np.zeros((rows.shape[0], 3))
        bent = theta > 0.0
        direction[bent, :2] = rows[bent, :2] / theta[bent, None]
        direction[~bent, 0] = 1.0
        length = self._lengths * (1.0 + rows[:, 2])
        return BodyArcs(
            frames[:, :3, 3].copy(),
            frames[:, :3, 2].copy(),
            np.einsum("kab,kb->ka", frames[:, :3, :3], direction),
            theta / length,
            length,
            self._radii.copy(),
        )

    def followed(self) -> np.ndarray:
        """Every segment but the last continues into the next."""
        return np.arange(self._lengths.shape[0]) < self._lengths.shape[0] - 1

    def jacobians(
        self, q: np.ndarray, segments: np.ndarray, fractions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(J_c (k, 3, n) [m per unit of q], J_ω (k, 3, n)) of the backbone points at
        ``fractions`` (k,) of the arcs ``segments`` (k,) (module docstring)."""
        rows = segment_coordinates(self.arm, q)
        lengths = self._lengths
        base_R = segment_frames(q, self.arm)[:, :3, :3]
        _, R_tip = local_geometry(rows, lengths, order=1)
        turns = np.einsum("kab,kbj->kaj", base_R[:-1], angular_rates(R_tip))
        k, n_seg = segments.shape[0], lengths.shape[0]
        J_c = np.zeros((k, 3, self.n))
        J_w = np.zeros((k, 3, n_seg, 3))
        for row, (i, f) in enumerate(zip(segments.astype(int), fractions, strict=True)):
            f = min(max(float(f), 1e-12), 1.0)
            _, J = point_kinematics(q, self.arm, (f,))  # every segment's point at f
            J_c[row] = J[i]
            _, R_f = local_geometry(rows, lengths, order=1, fraction=f)
            J_w[row, :, i] = base_R[i] @ angular_rates(R_f)[i]
            J_w[row, :, :i] = np.moveaxis(turns[:i], 0, 1)
        return J_c, J_w[..., self._columns]
