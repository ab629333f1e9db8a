"""The bodies of a robot's arms in the world, where their base frames are.

A :class:`~softmpc.model.hybrid.HybridRobot` carries its arms at base frames that its rigid
joints move (a fixed base: none). Arm k's body in its base frame is a
:class:`~softmpc.model.contact.body.PlanarArmBody`; at q its base frame is (R_k, o_k)
(Pinocchio's forward kinematics of the model's base frame at q_rigid), so its arcs are
turned and moved there, x = R_k x_local + o_k, and a backbone point c of it moves with

    J_c = [J_v,k − [c − o_k]× J_ω,k | R_k J_c,local]     (rigid columns | arm k's columns)
    J_ω = [J_ω,k | R_k J_ω,local]

zero in the other arms' columns, (J_v,k, J_ω,k) the base frame's Jacobian by the rigid
joints (``pinocchio.computeFrameJacobian``, LOCAL_WORLD_ALIGNED). The arms' arcs follow
each other in q's order (arm 0's segments first), with no junction between two arms, so
:class:`~softmpc.model.contact.body.ArmContactModel` takes them as one body.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from softmpc.errors import InvalidParameterError
from softmpc.model.contact.body import ArmBody, PlanarArmBody
from softmpc.model.contact.geometry import BodyArcs, arc_points, cross
from softmpc.model.contact.spatial_body import SpatialArmBody
from softmpc.model.dynamics import RobotDynamics

__all__ = ["MountedArmsBody", "arms_body"]


class MountedArmsBody:
    """Every arm of a model, each where its base frame is at q (module docstring).

    Args:
        dynamics: the model (a robot carrying arms, or arms on a fixed base).
        planar_world: whether every arm must bend in the world's x-y plane (free objects
            move in it): its base frame's z axis along ±z, checked at the neutral q (a
            model with rigid joints is refused: they may turn the plane).

    Attributes:
        n: the size of q.
        n_rigid: the rigid joints (the first entries of q).
        first_arc: each arm's first arc among the body's arcs.

    Raises:
        InvalidParameterError: ``planar_world`` and an arm out of that plane, or rigid
            joints.
    """

    def __init__(self, dynamics: RobotDynamics, *, planar_world: bool = False) -> None:
        self.dynamics = dynamics
        self.n, self.n_rigid = dynamics.n, dynamics.n_rigid
        blocks = dynamics.layout.blocks
        self.bodies = [PlanarArmBody(b.arm) for b in blocks]
        self._slices = [b.q_slice for b in blocks]
        bases, _ = dynamics.layout.frame_names()
        self._frames = [int(dynamics.model.getFrameId(name)) for name in bases]
        self._data = dynamics.model.createData()
        counts = [body.n for body in self.bodies]  # a planar body: one arc per segment
        self.first_arc = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(int)
        self._owner = np.repeat(np.arange(len(counts)), counts)
        self._fixed = None if self.n_rigid else self._poses(np.zeros(self.n))
        if planar_world:
            self._check_planar()

    def _check_planar(self) -> None:
        if self.n_rigid:
            raise InvalidParameterError(
                "free objects move in the world's x-y plane, which a robot's rigid joints "
                f"could turn its arms out of: give them a fixed base, got {self.n_rigid} "
                "rigid joints"
            )
        for k, (R, _) in enumerate(self._poses(np.zeros(self.n))):
            normal = R[:, 2]
            if not np.allclose(np.abs(normal), (0.0, 0.0, 1.0), atol=1e-9):
                raise InvalidParameterError(
                    f"free objects move in the world's x-y plane, so every arm must bend in "
                    f"it: arm {k}'s base frame has its z axis along "
                    f"{np.round(normal, 9).tolist()}, expected (0, 0, ±1)"
                )

    def _poses(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(R_k, o_k) of each arm's base frame at q."""
        if getattr(self, "_fixed", None) is not None:
            return self._fixed  # type: ignore[return-value]
        model = self.dynamics.model
        pin.framesForwardKinematics(model, self._data, self.dynamics.joint_positions(q))
        return [
            (self._data.oMf[f].rotation.copy(), self._data.oMf[f].translation.copy())
            for f in self._frames
        ]

    def arm_of(self, arcs: np.ndarray) -> np.ndarray:
        """The arm of each arc index in ``arcs``."""
        result: np.ndarray = self._owner[np.asarray(arcs, dtype=int)]
        return result

    def arcs(self, q: np.ndarray) -> BodyArcs:
        """Every arm's arcs at q in the world, arm after arm."""
        parts = []
        for body, own, (R, o) in zip(self.bodies, self._slices, self._poses(q), strict=True):
            arcs = body.arcs(q[own])
            parts.append(
                arcs._replace(
                    origin=arcs.origin @ R.T + o, tangent=arcs.tangent @ R.T, bend=arcs.bend @ R.T
                )
            )
        return BodyArcs(*(np.concatenate(field) for field in zip(*parts, strict=True)))

    def followed(self) -> np.ndarray:
        """Each arm's junctions (an arm's last arc continues into no other)."""
        return np.concatenate([body.followed() for body in self.bodies])

    def jacobians(
        self, q: np.ndarray, segments: np.ndarray, fractions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(J_c, J_ω) of each backbone point over the whole q (module docstring)."""
        k, r = segments.shape[0], self.n_rigid
        J_c, J_w = np.zeros((k, 3, self.n)), np.zeros((k, 3, self.n))
        owner = self.arm_of(segments)
        poses = self._poses(q)
        if r:
            arcs = self.arcs(q)
            points, _ = arc_points(arcs, segments, fractions * arcs.length[segments])
        for a, body in enumerate(self.bodies):
            rows = np.flatnonzero(owner == a)
            if not rows.size:
                continue
            R, o = poses[a]
            own = self._slices[a]
            jc, jw = body.jacobians(q[own], segments[rows] - self.first_arc[a], fractions[rows])
            J_c[rows, :, own] = np.einsum("ab,kbn->kan", R, jc)
            J_w[rows, :, own] = np.einsum("ab,kbn->kan", R, jw)
            if r:
                base = self._base_jacobian(q, a)  # (6, r)
                lever = points[rows] - o
                J_w[rows, :, :r] = base[3:]
                J_c[rows, :, :r] = base[:3] - np.swapaxes(
                    cross(lever[:, None, :], base[3:].T[None, :, :]), 1, 2
                )
        return J_c, J_w

    def _base_jacobian(self, q: np.ndarray, arm: int) -> Any:
        """Arm ``arm``'s base frame Jacobian by the rigid joints, (6, n_rigid): linear
        then angular, in the world's axes at the frame's origin."""
        model = self.dynamics.model
        J = pin.computeFrameJacobian(
            model,
            self._data,
            self.dynamics.joint_positions(q),
            self._frames[arm],
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )
        return np.asarray(J)[:, : self.n_rigid]


def arms_body(dynamics: RobotDynamics, *, planar_world: bool = False) -> ArmBody:
    """The body of ``dynamics``' arms in its world frame: an arm alone is its
    :class:`~softmpc.model.contact.body.PlanarArmBody` (its base frame is the world's), a
    spatial arm alone its :class:`~softmpc.model.contact.spatial_body.SpatialArmBody`, any
    other model a :class:`MountedArmsBody` (``planar_world`` as there; planar arms).

    Raises:
        InvalidParameterError: a spatial arm on a robot or among several arms.
    """
    if any(b.arm.is_spatial for b in dynamics.layout.blocks):
        if dynamics.n_rigid or len(dynamics.layout.blocks) > 1:
            raise InvalidParameterError(
                "contact of a spatial arm is for the arm alone in this version, got one on a "
                f"model of {dynamics.n_rigid} rigid joints and {len(dynamics.layout.blocks)} "
                "arm(s)"
            )
        return SpatialArmBody(dynamics.layout.blocks[0].arm)
    if dynamics.n_rigid == 0 and len(dynamics.layout.blocks) == 1:
        model = dynamics.model
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        base = data.oMf[model.getFrameId(dynamics.layout.frame_names()[0][0])]
        if np.allclose(base.rotation, np.eye(3)) and not base.translation.any():
            return PlanarArmBody(dynamics.layout.blocks[0].arm)
    return MountedArmsBody(dynamics, planar_world=planar_world)
