"""The coordinate layout of a model: which entries of q are rigid joints and which belong to
which segment of which arm, and the mapping ξ = m(q) of the whole model.

A model is one Pinocchio model: a rigid robot's joints (none for an arm alone), then each
arm's chain (its segments' joints, as the arm's segment kind writes them,
:mod:`softmpc.model.segments`). Its coordinates are

    q = (q_rigid, q_arm0, q_arm1, ...)

one per rigid joint, in the robot's joint order, then each arm's segment coordinates, and
its rigid configuration is

    ξ = (q_rigid, m_0(q_arm0), m_1(q_arm1), ...)        (eqs. (4)-(5) on each planar arm)

in the same order, so J = ∂ξ/∂q is block diagonal: an identity block, then each arm's
Jacobian, and J̇ q̇ is zero on the rigid rows. An arm alone is the case of no rigid joints.
Both dynamics backends evaluate this one layout (:mod:`softmpc.model.backends`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.kinematics import tip_jacobian
from softmpc.model.segments import ArmMapping, SegmentKind, segment_kind

__all__ = ["ELONGATION_SCALE", "ArmBlock", "CoordinateLayout"]


ELONGATION_SCALE = 0.1
"""The size of a motion's elongation e [-] against its bending [rad] wherever one size
serves every coordinate (an identification excitation, the simulated device's test motion):
e gets this fraction of it, so an offset of 0.25 rad becomes a strain of 0.025, which a soft
segment reaches (its valid range is e > −1)."""


@dataclass(frozen=True)
class ArmBlock:
    """One soft arm's place in q and in ξ.

    Attributes:
        arm: the soft arm.
        kind: its segments' kind.
        prefix: the name prefix of its chain's links and joints.
        q_start: index of its first coordinate in q.
        v_start: index of its chain's first joint in ξ.
        mapping: its mapping ξ = m(q).
    """

    arm: SoftArm
    kind: SegmentKind
    prefix: str
    q_start: int
    v_start: int
    mapping: ArmMapping

    @property
    def n(self) -> int:
        """Number of segments."""
        return self.arm.n_segments

    @property
    def nq(self) -> int:
        """Number of its coordinates in q."""
        return self.arm.n_coordinates

    @property
    def nxi(self) -> int:
        """Number of its chain's joints in ξ."""
        return self.kind.joints * self.n

    @property
    def q_slice(self) -> slice:
        """Its coordinates in q."""
        return slice(self.q_start, self.q_start + self.nq)

    @property
    def v_slice(self) -> slice:
        """Its chain's joints in ξ."""
        return slice(self.v_start, self.v_start + self.nxi)


class CoordinateLayout:
    """ξ, ξ̇, J̇ q̇ and J of a model from q and q̇, and where each coordinate belongs.

    Args:
        arms: the soft arms, in the order of their chains in the model.
        prefixes: the name prefix of each arm's chain (``""`` for an arm alone).
        rigid_joints: the names of the rigid joints, in the model's order (first in it).
        rigid_damping: their viscous damping [N·m·s/rad] or [N·s/m], one per rigid joint
            (None: none).

    Attributes:
        n: dimension of q.
        n_rigid: number of rigid joints (0 for an arm alone).
        nxi: dimension of ξ (the model's nv).
        arms: the soft arms.
        blocks: one :class:`ArmBlock` per arm.
        rigid_joints: the rigid joints' names.
        stiffness: K per coordinate, shape (n,) (zero on the rigid joints).
        damping: D per coordinate, shape (n,) (the rigid joints' own, then the arms').

    Raises:
        SoftMPCTypeError: an arm that is not a SoftArm.
        InvalidParameterError: no arm, or prefixes or damping of the wrong length.
    """

    def __init__(
        self,
        arms: Sequence[SoftArm],
        prefixes: Sequence[str],
        *,
        rigid_joints: Sequence[str] = (),
        rigid_damping: npt.ArrayLike | None = None,
    ) -> None:
        if not arms:
            raise InvalidParameterError("a model needs at least one soft arm, got none")
        for arm in arms:
            if not isinstance(arm, SoftArm):
                raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
        if len(prefixes) != len(arms):
            raise InvalidParameterError(
                f"prefixes must hold one name prefix per arm ({len(arms)}), got {len(prefixes)}"
            )
        self.rigid_joints = [str(name) for name in rigid_joints]
        self.n_rigid = len(self.rigid_joints)
        rigid_d = np.zeros(self.n_rigid) if rigid_damping is None else rigid_damping
        rigid_d = as_vector(rigid_d, "rigid_damping", self.n_rigid)
        blocks = []
        q_start = v_start = self.n_rigid
        for arm, prefix in zip(arms, prefixes, strict=True):
            kind = segment_kind(arm)
            block = ArmBlock(arm, kind, prefix, q_start, v_start, kind.mapping(arm))
            blocks.append(block)
            q_start += block.nq
            v_start += block.nxi
        self.blocks = blocks
        self._checked_blocks = [b for b in blocks if b.kind.range_check is not None]
        self._range_checks = [
            (b.q_slice, b.kind.range_check(b.arm))
            for b in self._checked_blocks
            if b.kind.range_check is not None
        ]
        self.arms = [b.arm for b in blocks]
        self.n, self.nxi = q_start, v_start
        self.stiffness = np.zeros(self.n)
        self.damping = np.zeros(self.n)
        self.damping[: self.n_rigid] = rigid_d
        for b in blocks:
            self.stiffness[b.q_slice] = b.kind.stiffness(b.arm)
            self.damping[b.q_slice] = b.kind.damping(b.arm)

    # ---- the mapping --------------------------------------------------------------------

    def all_terms(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """ξ, ξ̇ = J q̇, J̇ q̇ (each (nξ,)) and J, shape (nξ, n), for validated q, q̇."""
        xi, dxi, acc = np.empty(self.nxi), np.empty(self.nxi), np.zeros(self.nxi)
        J = np.zeros((self.nxi, self.n))
        r = self.n_rigid
        xi[:r], dxi[:r] = q[:r], dq[:r]
        J[:r, :r] = np.eye(r)
        for b in self.blocks:
            rows, cols = b.v_slice, b.q_slice
            xi[rows], dxi[rows], acc[rows], J[rows, cols] = b.mapping.dense_terms(q[cols], dq[cols])
        return xi, dxi, acc, J

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """ξ = (q_rigid, m(q_arm) per arm), shape (nξ,), for a validated q."""
        return self.all_terms(q, np.zeros(self.n))[0]

    def second_order_terms(
        self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, r: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """∂ξ̇/∂q and ∂ξ̈/∂q, each (nξ, n), and ∂(Jᵀ r)/∂q at fixed r, (n, n).

        ξ̇ = J q̇ and ξ̈ = J q̈ + J̇ q̇ (docs/derivatives.md); zero on the rigid joints, whose
        mapping is the identity. ∂ξ̇/∂q is also J̇ (J is the Jacobian of a map, so its
        second derivatives are symmetric).

        Args:
            q: coordinates, shape (n,) (validated).
            dq: their rates, shape (n,).
            ddq: their accelerations, shape (n,).
            r: a generalized force on ξ, shape (nξ,).
        """
        dxi_dq = np.zeros((self.nxi, self.n))
        ddxi_dq = np.zeros((self.nxi, self.n))
        transpose = np.zeros((self.n, self.n))
        for b in self.blocks:
            rows, cols = b.v_slice, b.q_slice
            dxi_dq[rows, cols], ddxi_dq[rows, cols], transpose[cols, cols] = (
                b.mapping.second_order_terms(q[cols], dq[cols], ddq[cols], r[rows])
            )
        return dxi_dq, ddxi_dq, transpose

    # ---- a tip force --------------------------------------------------------------------

    @property
    def takes_tip_force(self) -> bool:
        """Whether the model takes a tip force: an arm alone, whose base frame is the world
        (a robot carrying arms takes none)."""
        return self.n_rigid == 0 and len(self.blocks) == 1

    @property
    def tip_force_size(self) -> int:
        """The size of a tip force: 2 (f_x, f_y) on a planar arm, 3 on a spatial one."""
        return self.blocks[0].kind.space

    def tip_force_torque(self, q: np.ndarray, force: np.ndarray) -> np.ndarray:
        """J_tipᵀ f of eq. (2), shape (n,), for a tip force f [N] in the world frame,
        (:attr:`tip_force_size`,), on an arm alone (validated q; :attr:`takes_tip_force`)."""
        if not self.takes_tip_force:
            raise InvalidParameterError(
                "a tip force is for an arm alone; this model has "
                f"{self.n_rigid} rigid joints and {len(self.blocks)} arm(s)"
            )
        result: np.ndarray = tip_jacobian(q, self.arms[0]).T @ force
        return result

    # ---- names and checks ---------------------------------------------------------------

    def first_invalid(self, rows: np.ndarray) -> tuple[int, str] | None:
        """The first of the configurations ``rows`` (N, n) with an arm outside its kind's
        valid range, and why (None: all valid)."""
        found = []
        for b in self._checked_blocks:
            assert b.kind.first_invalid is not None
            bad = b.kind.first_invalid(b.arm, rows[:, b.q_slice])
            if bad is not None:
                found.append(bad)
        return min(found) if found else None

    def check_coordinates(self, q: np.ndarray, name: str = "q") -> None:
        """Raise InvalidParameterError when an arm's part of q (a finite vector of size n)
        leaves its segment kind's valid range (a spatial segment's |b| < 2π, e > −1)."""
        for columns, check in self._range_checks:
            check(q[columns], name)

    @property
    def coordinate_names(self) -> list[str]:
        """A name per coordinate: the rigid joints', then ``<prefix>q<i>`` per segment."""
        names = list(self.rigid_joints)
        for b in self.blocks:
            for i, seg in enumerate(b.arm.segments):
                names += [f"{b.prefix}{c}{i + 1}" for c in b.kind.coordinate_names(seg)]
        return names

    @property
    def elongations(self) -> np.ndarray:
        """Whether each coordinate is a segment's elongation e [-] (not an angle), shape (n,)."""
        flags = [False] * len(self.rigid_joints)
        for b in self.blocks:
            for seg in b.arm.segments:
                flags += [c == "e" for c in b.kind.coordinate_names(seg)]
        return np.array(flags, dtype=bool)

    @property
    def motion_scale(self) -> np.ndarray:
        """The size of a motion in each coordinate against a bending angle's: 1 on angles
        [rad] and rigid joints, :data:`ELONGATION_SCALE` on elongations [-], shape (n,)."""
        scale: np.ndarray = np.where(self.elongations, ELONGATION_SCALE, 1.0)
        return scale

    @property
    def core_kinds(self) -> str | None:
        """None when the compiled core evaluates every arm's segment kind, else the name
        of the first kind it lacks."""
        missing = [b.kind.name for b in self.blocks if not b.kind.in_core]
        return missing[0] if missing else None

    def core_segments(self) -> tuple[list[int], list[int], np.ndarray]:
        """Every segment's kind (its core code), number of coordinates and length [m], for
        the compiled core."""
        kinds = [b.kind.core_code for b in self.blocks for _ in range(b.n)]
        coordinates = [
            len(b.kind.coordinate_names(seg)) for b in self.blocks for seg in b.arm.segments
        ]
        return kinds, coordinates, np.concatenate([b.arm.lengths for b in self.blocks])

    def frame_names(self) -> tuple[list[str], list[str]]:
        """(each arm's base frame, each arm's tip frame): the names in the model."""
        bases = [b.kind.base_frame(b.prefix) for b in self.blocks]
        return bases, [b.kind.tip_frame(b.n, b.prefix) for b in self.blocks]

    def check(self, model: Any) -> None:
        """Raise RuntimeError unless the Pinocchio model's joints are where this layout says:
        the rigid joints first, by name and one coordinate each, then each arm's chain.

        A model softmpc composed always passes; a failure is a bug of the composition.
        """
        if model.nv != self.nxi or model.nq != self.nxi or model.njoints != 1 + self.nxi:
            raise RuntimeError(
                f"the model must have {self.nxi} one-coordinate joints, got njoints = "
                f"{model.njoints - 1}, nq = {model.nq}, nv = {model.nv}"
            )
        expected = list(self.rigid_joints)
        for b in self.blocks:
            for i in range(b.n):
                expected += b.kind.joint_names(i, b.prefix)
        actual = [str(model.names[i]) for i in range(1, model.njoints)]
        for index, (want, got) in enumerate(zip(expected, actual, strict=True)):
            if want != got or int(model.idx_vs[index + 1]) != index:
                raise RuntimeError(f"joint {index + 1} of the model must be {want!r}, got {got!r}")
