"""A robot carrying a soft arm: computed torque on its joints, any softmpc controller on the arm.

With q = (q_r, q_s), the rigid joints first, the robot's equation of motion splits into

    M_rr q̈_r + M_rs q̈_s + h_r(q, q̇) = τ_r,       M_sr q̈_r + M_ss q̈_s + h_s(q, q̇) = τ_s.

:class:`HybridController` drives the rigid rows by computed torque on the robot's model,

    τ_r = M_rr (q̈_d + K_p e + K_d ė + K_i ∫e) + h_r(q, q̇),     e = q_d,r − q_r,

(:class:`~softmpc.controllers.computed_torque.ComputedTorque`, with its limits and
anti-windup, on the rigid block of M and h at the current state: the soft joints'
accelerations are not fed forward, so M_rs q̈_s, of the order of the arm's mass, is left to
the feedback) and the soft rows by any controller of the soft arm, which sees only its own
block (q_s, q̇_s), its block of the reference, and, if it asks for it, the actuator's state
z: the robot's motion is a disturbance it must reject. The command is u = (τ_r, u_s), what
:class:`~softmpc.model.actuators.hybrid.HybridActuator` takes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive_int
from softmpc.controllers.base import (
    Controller,
    Reference,
    controller_dt,
    objective_of,
    uses_actuator_state,
)
from softmpc.controllers.computed_torque import ComputedTorque
from softmpc.controllers.prediction import DynamicsModel
from softmpc.errors import InvalidParameterError, SoftMPCTypeError

__all__ = ["RIGID_BANDWIDTH", "HybridController", "ReferenceBlock"]

RIGID_BANDWIDTH = 50.0
"""The rigid joints' closed-loop poles [rad/s] by default: K_p = ω², K_d = 2ω (critically
damped, 20 ms), well inside a 1 ms control period and below the arm's own fast modes."""


class ReferenceBlock:
    """Entries ``start:stop`` of a reference t -> q_d (and of its velocity and acceleration).

    Args:
        reference: the whole robot's reference, t -> shape (n,).
        start: the first entry.
        stop: one past the last entry.

    Attributes:
        velocity: t -> the block of ``reference.velocity(t)``, or None if it has none.
        acceleration: t -> the block of ``reference.acceleration(t)``, or None.
    """

    def __init__(self, reference: Reference, start: int, stop: int) -> None:
        self.reference = reference
        self.start, self.stop = int(start), int(stop)
        velocity = getattr(reference, "velocity", None)
        acceleration = getattr(reference, "acceleration", None)
        both = callable(velocity) and callable(acceleration)
        self.velocity = self._block(velocity) if both else None
        self.acceleration = self._block(acceleration) if both else None

    def _block(self, function: Any) -> Any:
        return lambda t: np.asarray(function(t), dtype=float)[self.start : self.stop]

    def __call__(self, t: float) -> np.ndarray:
        """q_d(t)[start:stop]."""
        return np.asarray(self.reference(t), dtype=float)[self.start : self.stop]

    def __repr__(self) -> str:
        return f"ReferenceBlock({self.reference!r}, {self.start}, {self.stop})"


class _RigidBlock:
    """The rigid rows of a robot's model at the soft joints' current state: M_rr, h_r."""

    def __init__(self, model: DynamicsModel, n_rigid: int) -> None:
        self.model = model
        self.n = n_rigid
        self.soft_q = np.zeros(model.n - n_rigid)
        self.soft_dq = np.zeros(model.n - n_rigid)

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        r = self.n
        M, h = self.model.mass_matrix_and_bias(
            np.concatenate((np.asarray(q, dtype=float), self.soft_q)),
            np.concatenate((np.asarray(dq, dtype=float), self.soft_dq)),
        )
        return M[:r, :r], h[:r]


class HybridController:
    """Computed torque on a robot's rigid joints plus a soft arm's controller on its segments.

    Every argument after ``soft`` is keyword-only.

    Args:
        model: the robot's model (``n``, ``n_rigid`` and ``mass_matrix_and_bias(q, dq)``,
            q = (q_rigid, q_soft)), e.g. a :class:`~softmpc.model.hybrid.HybridRobot`.
        soft: the soft arm's controller, called as ``soft(t, q_s, dq_s, reference_s)``
            (with ``z=`` the actuator's state if it has ``uses_actuator_state``); e.g. a
            registered controller built on the arm's own dynamics.
        kp: the rigid joints' proportional gain K_p [1/s²], scalar or (n_rigid,), > 0.
        kd: derivative gain K_d [1/s], scalar or (n_rigid,), ≥ 0.
        ki: integral gain K_i [1/s³], scalar or (n_rigid,), ≥ 0.
        tau_min: lower limit of the rigid torques [N·m], scalar or (n_rigid,) (None: minus
            the model's ``effort_limits()`` if it has them and every one is finite and
            positive, else unlimited).
        tau_max: upper limit [N·m] (None: the model's ``effort_limits()``).
        dt: control period Δt [s]; the soft controller's ``dt``, if it has one, must agree.

    Attributes:
        n, n_rigid, dt: number of joints, of rigid joints, control period [s].
        rigid: the rigid joints' ComputedTorque.
        soft: the soft arm's controller.
        uses_actuator_state: the soft controller's (it is then given z).

    Raises:
        SoftMPCTypeError: ``model`` lacks the interface, or ``soft`` is not a controller.
        InvalidParameterError: a robot without rigid or soft joints, dt disagreeing with
            the soft controller's, bad gains or limits.
    """

    def __init__(
        self,
        model: DynamicsModel,
        soft: Controller,
        *,
        kp: npt.ArrayLike = RIGID_BANDWIDTH**2,
        kd: npt.ArrayLike = 2.0 * RIGID_BANDWIDTH,
        ki: npt.ArrayLike = 0.0,
        tau_min: npt.ArrayLike | None = None,
        tau_max: npt.ArrayLike | None = None,
        dt: float = 1e-3,
    ) -> None:
        if not (isinstance(model, DynamicsModel) and hasattr(model, "n_rigid") and model.n_rigid):
            raise SoftMPCTypeError(
                "model must be a HybridRobot (with n, n_rigid and mass_matrix_and_bias), "
                f"got {type(model).__name__}"
            )
        if not callable(soft) or not hasattr(soft, "reset"):
            raise SoftMPCTypeError(
                f"soft must be a controller (callable, with reset()), got {type(soft).__name__}"
            )
        self.model = model
        self.n = int(model.n)
        self.n_rigid = positive_int(model.n_rigid, "model.n_rigid")
        if self.n_rigid >= self.n:
            raise InvalidParameterError(
                f"model must have soft joints after its {self.n_rigid} rigid ones, got n = {self.n}"
            )
        soft_dt = controller_dt(soft)
        if soft_dt is not None and abs(float(soft_dt) - dt) > 1e-12 * dt:
            raise InvalidParameterError(
                f"the soft controller's dt must equal dt, got {soft_dt!r} s and {dt!r} s"
            )
        effort = getattr(model, "effort_limits", None)
        if tau_min is None and tau_max is None and callable(effort):
            limit = np.asarray(effort(), dtype=float)
            if np.all(limit > 0.0) and np.isfinite(limit).all():  # 0: the URDF gives none
                tau_max, tau_min = limit, -limit
        self._block = _RigidBlock(model, self.n_rigid)
        self.rigid = ComputedTorque(
            self._block, kp=kp, kd=kd, ki=ki, tau_min=tau_min, tau_max=tau_max, dt=dt
        )
        self.soft = soft
        self.dt = self.rigid.dt
        self.uses_actuator_state = uses_actuator_state(soft)
        self._references: tuple[Reference, ReferenceBlock, ReferenceBlock] | None = None

    @property
    def last_objective(self) -> float | None:
        """The soft controller's last objective (None if it minimises nothing)."""
        value = objective_of(self.soft)
        return None if value is None else float(value)

    def reset(self) -> None:
        """Reset both controllers before a new run."""
        self.rigid.reset()
        self.soft.reset()
        self._references = None

    def blocks(self, reference: Reference) -> tuple[ReferenceBlock, ReferenceBlock]:
        """The rigid and soft blocks of the robot's reference (kept while it is the same)."""
        if self._references is None or self._references[0] is not reference:
            r = self.n_rigid
            self._references = (
                reference,
                ReferenceBlock(reference, 0, r),
                ReferenceBlock(reference, r, self.n),
            )
        return self._references[1], self._references[2]

    def __call__(
        self,
        t: float,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        reference: Reference,
        z: np.ndarray | None = None,
    ) -> np.ndarray:
        """u = (τ_r [N·m], the soft controller's command), shape (n_rigid + n_u_soft,).

        Raises:
            ControllerError: a reference of the wrong shape or non-finite (from either).
        """
        qv = np.asarray(q, dtype=float)
        dqv = np.asarray(dq, dtype=float)
        r = self.n_rigid
        rigid_reference, soft_reference = self.blocks(reference)
        self._block.soft_q, self._block.soft_dq = qv[r:], dqv[r:]
        tau = self.rigid(t, qv[:r], dqv[:r], rigid_reference)
        if self.uses_actuator_state:
            u_soft = self.soft(t, qv[r:].copy(), dqv[r:].copy(), soft_reference, z=z)  # type: ignore[call-arg]
        else:
            u_soft = self.soft(t, qv[r:].copy(), dqv[r:].copy(), soft_reference)
        return np.concatenate((tau, np.asarray(u_soft, dtype=float)))

    def __repr__(self) -> str:
        return f"HybridController(n_rigid={self.n_rigid}, rigid={self.rigid!r}, soft={self.soft!r})"
