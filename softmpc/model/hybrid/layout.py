"""The hybrid robot's mapping: identity on the rigid joints, m(q) on each soft arm.

The coordinates are q = (q_rigid, q_arm0, q_arm1, ...): one per rigid joint, in the
robot's joint order, then one bending angle per segment of each arm. The combined rigid
model's configuration is

    ξ = (q_rigid, m_0(q_arm0), m_1(q_arm1), ...)        (eqs. (4)-(5) on each arm)

placed at each joint's velocity index, so J = ∂ξ/∂q is block diagonal: an identity block,
then one 4x1 column per segment, and J̇ q̇ is zero on the rigid rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from softmpc.model.arm import SoftArm
from softmpc.model.mapping import JOINTS_PER_SEGMENT, CurvatureMapping
from softmpc.model.urdf import joint_names

__all__ = ["ArmBlock", "CoordinateLayout"]


@dataclass(frozen=True)
class ArmBlock:
    """One soft arm's place in q and in ξ.

    Attributes:
        arm: the soft arm.
        q_start: index of its first bending angle in q.
        v_start: velocity index of its first RPPR joint in ξ (its 4n joints follow).
        mapping: its curvature-to-joint mapping.
    """

    arm: SoftArm
    q_start: int
    v_start: int
    mapping: CurvatureMapping

    @property
    def n(self) -> int:
        """Number of segments."""
        return self.arm.n_segments


class CoordinateLayout:
    """ξ, ξ̇, J̇ q̇ and J for the combined model, from q and q̇.

    Args:
        model: the combined Pinocchio model (rigid joints first, then the arms' chains).
        n_rigid_joints: how many of its joints (after the universe) are the robot's.
        arms: the soft arms, in mount order, with their name prefixes.

    Attributes:
        n: dimension of q.
        n_rigid: number of rigid coordinates.
        nxi: dimension of ξ (the combined model's nv).
        rigid_v: the rigid joints' velocity indices, in coordinate order.
        blocks: one ArmBlock per arm.
    """

    def __init__(self, model: Any, n_rigid_joints: int, arms: list[tuple[SoftArm, str]]) -> None:
        self.nxi = int(model.nv)
        self.rigid_v = np.array([model.idx_vs[i] for i in range(1, 1 + n_rigid_joints)], dtype=int)
        self.n_rigid = len(self.rigid_v)
        blocks = []
        q_start = self.n_rigid
        for arm, prefix in arms:
            first = model.getJointId(joint_names(0, prefix)[0])
            v_start = int(model.idx_vs[first])
            for i in range(arm.n_segments):  # the chain is contiguous, segment by segment
                for k, name in enumerate(joint_names(i, prefix)):
                    v = int(model.idx_vs[model.getJointId(name)])
                    if v != v_start + JOINTS_PER_SEGMENT * i + k:  # pragma: no cover
                        raise RuntimeError(f"joint {name} is not where the layout expects it")
            blocks.append(ArmBlock(arm, q_start, v_start, CurvatureMapping(arm.lengths)))
            q_start += arm.n_segments
        self.blocks = blocks
        self.n = q_start
        self.stiffness = np.zeros(self.n)
        self.soft_damping = np.zeros(self.n)
        for block in blocks:
            sl = slice(block.q_start, block.q_start + block.n)
            self.stiffness[sl] = block.arm.stiffness
            self.soft_damping[sl] = block.arm.damping
        # The position of each non-zero entry of J: (row in ξ, column in q).
        rows = [self.rigid_v]
        cols = [np.arange(self.n_rigid)]
        for block in blocks:
            nx = JOINTS_PER_SEGMENT * block.n
            rows.append(np.arange(block.v_start, block.v_start + nx))
            cols.append(block.q_start + np.repeat(np.arange(block.n), JOINTS_PER_SEGMENT))
        self._rows = np.concatenate(rows)
        self._cols = np.concatenate(cols)

    def all_terms(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """ξ, ξ̇ = J q̇, J̇ q̇ and the dense J, shape (nξ, n), for validated q, q̇."""
        xi = np.zeros(self.nxi)
        dxi = np.zeros(self.nxi)
        acc = np.zeros(self.nxi)
        entries = [np.ones(self.n_rigid)]
        r = self.n_rigid
        xi[self.rigid_v] = q[:r]
        dxi[self.rigid_v] = dq[:r]
        for block in self.blocks:
            sl = slice(block.q_start, block.q_start + block.n)
            x, dx, a, jac = block.mapping.all_terms(q[sl], dq[sl])
            rows = slice(block.v_start, block.v_start + x.shape[0])
            xi[rows], dxi[rows], acc[rows] = x, dx, a
            entries.append(jac)
        J = np.zeros((self.nxi, self.n))
        J[self._rows, self._cols] = np.concatenate(entries)
        return xi, dxi, acc, J

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """ξ = (q_rigid, m(q_arm) per arm), shape (nξ,)."""
        return self.all_terms(q, np.zeros(self.n))[0]
