"""A model's input: motor torques on its rigid joints, the soft arm's actuator on its own.

A model's coordinates are (q_rigid, q_soft) (:mod:`softmpc.model.layout`). Its command is
u = (τ_rigid, u_soft):

    τ = (clip(τ_rigid, −τ_effort, τ_effort), τ_soft(q_soft, z, u_soft)),
    ż = f_z(q_soft, q̇_soft, z, u_soft),

the rigid joints' motor torques [N·m] (or forces [N] for prismatic joints) saturated at the
effort limits of the robot's URDF, and the soft arm's actuator
(:class:`~softmpc.model.actuators.IdealTorque`, :class:`~softmpc.model.actuators.PressureLag`,
...) on the soft joints with its own state z. Without rigid joints (an arm alone) that is
the arm's actuator itself: :func:`model_actuator` gives a model's actuator either way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators.base import Actuator

__all__ = ["HybridActuator", "model_actuator"]


@dataclass(frozen=True)
class HybridActuator:
    """Saturated motor torques on the rigid joints, the soft arm's actuator on the soft ones.

    Args:
        effort: the rigid joints' effort limits (URDF ``<limit effort>``), shape
            (n_rigid,), [N·m] or [N], each ≥ 0; 0 (a URDF that gives none, as
            Pinocchio reads it) and ``inf`` mean unlimited.
        soft: the soft arm's actuator, sized for its ``n_soft`` segments.
        n_soft: number of soft segments.

    Attributes:
        n_rigid: number of rigid joints.
    """

    effort: npt.ArrayLike
    soft: Actuator
    n_soft: int
    _limit: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        limit = np.atleast_1d(np.asarray(self.effort, dtype=float)).copy()
        if limit.ndim != 1 or np.isnan(limit).any() or np.any(limit < 0.0):
            raise InvalidParameterError(
                f"effort must be a vector of effort limits >= 0 [N·m], got {limit.tolist()}"
            )
        limit[limit == 0.0] = np.inf
        if not isinstance(self.soft, Actuator):
            raise SoftMPCTypeError(
                f"soft must implement the Actuator protocol, got {type(self.soft).__name__}"
            )
        object.__setattr__(self, "soft", self.soft.for_segments(self.n_soft))
        object.__setattr__(self, "_limit", limit)

    @property
    def n_rigid(self) -> int:
        """Number of rigid joints."""
        return int(self._limit.shape[0])

    @property
    def limit(self) -> np.ndarray:
        """The effort limits, shape (n_rigid,), [N·m] or [N] (``inf``: unlimited)."""
        return self._limit.copy()

    @property
    def n_states(self) -> int:
        """The soft actuator's state size."""
        return int(self.soft.n_states)

    @property
    def n_inputs(self) -> int:
        """n_rigid torques, then the soft actuator's commands."""
        return self.n_rigid + int(self.soft.n_inputs)

    @property
    def delay(self) -> float:
        """The soft actuator's transport delay [s] (the rigid motors have none)."""
        return float(getattr(self.soft, "delay", 0.0))

    def for_segments(self, n: int) -> HybridActuator:
        """Itself, if ``n`` is its number of joints, n_rigid + n_soft.

        Raises:
            InvalidParameterError: ``n`` is another number.
        """
        if n != self.n_rigid + self.n_soft:
            raise InvalidParameterError(
                f"a HybridActuator for {self.n_rigid} rigid joints and {self.n_soft} soft "
                f"segments drives {self.n_rigid + self.n_soft} joints, got n = {n}"
            )
        return self

    def initial_state(self) -> np.ndarray:
        """The soft actuator's rest state."""
        return self.soft.initial_state()

    def split(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ_rigid, u_soft) of a command u."""
        return u[: self.n_rigid], u[self.n_rigid :]

    def state_derivative(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """ż of the soft actuator on the soft block of (q, q̇)."""
        r = self.n_rigid
        return self.soft.state_derivative(q[r:], dq[r:], z, u[r:])

    def torque(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ = (clip(τ_rigid, ±effort), τ_soft(q_soft, z, u_soft)), shape (n,)."""
        r = self.n_rigid
        rigid = np.clip(u[:r], -self._limit, self._limit)
        return np.concatenate((rigid, self.soft.torque(q[r:], z, u[r:])))

    def check_command(self, u: np.ndarray) -> None:
        """The soft actuator's check of its commands (the rigid torques are clipped).

        Raises:
            ControllerError: from the soft actuator.
        """
        check = getattr(self.soft, "check_command", None)
        if check is not None:
            check(u[self.n_rigid :])

    def limited(self, u: np.ndarray) -> np.ndarray:
        """The command with its rigid torques clipped to the effort limits (u_soft as is).

        ``torque(q, z, limited(u))`` equals ``torque(q, z, u)``: the clip depends on the
        command alone, so a caller may apply it before handing u to an integrator that
        does not know the limits (the compiled core).
        """
        r = self.n_rigid
        return np.concatenate((np.clip(u[:r], -self._limit, self._limit), u[r:]))

    def core_parameters(self) -> tuple[str, tuple[np.ndarray, ...]] | None:
        """The soft actuator's, as the compiled core drives it: the core applies the rigid
        joints' torques as they come (the loop clips them first, :meth:`limited`) and the
        soft actuator on the segments. None when the soft actuator has no compiled form."""
        export = getattr(self.soft, "core_parameters", None)
        if export is None:
            return None
        exported: tuple[str, tuple[np.ndarray, ...]] = export()
        return exported

    def saturate(self, tau_rigid: npt.ArrayLike) -> np.ndarray:
        """The rigid torques clipped to the effort limits, shape (n_rigid,)."""
        return np.clip(as_vector(tau_rigid, "tau_rigid", self.n_rigid), -self._limit, self._limit)


def model_actuator(
    effort: npt.ArrayLike, actuator: Actuator, n_soft: int
) -> tuple[Actuator, Actuator]:
    """A model's actuator, sized for its coordinates, and the soft arm's part of it.

    Args:
        effort: the rigid joints' effort limits, shape (n_rigid,) (empty for an arm alone).
        actuator: the soft arm's actuator, or a :class:`HybridActuator` of both parts.
        n_soft: number of the arm's coordinates.

    Returns:
        (the actuator of the whole q, the soft arm's actuator): for an arm alone both are
        the arm's actuator sized for it; with rigid joints the :class:`HybridActuator` of
        the effort limits and the arm's actuator.

    Raises:
        InvalidParameterError: a HybridActuator for another number of joints.
    """
    limits = np.asarray(effort, dtype=float)
    if isinstance(actuator, HybridActuator):
        whole = actuator.for_segments(limits.shape[0] + n_soft)
        return whole, whole.soft
    if limits.shape[0] == 0:
        sized = actuator.for_segments(n_soft)
        return sized, sized
    whole = HybridActuator(limits, actuator, n_soft)
    return whole, whole.soft
