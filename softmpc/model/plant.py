"""The plant: the arm's dynamics driven through an actuator, state x = (q, q̇, z).

    q̈ = M(q)⁻¹ (τ(q, z, u) + J_tipᵀ f_ext − h(q, q̇))      (eqs. (2)-(3))
    ż = f_z(q, q̇, z, u)                                   (the actuator's own dynamics)

:func:`softmpc.simulate` integrates a :class:`Plant`; a bare
:class:`~softmpc.model.dynamics.CurvatureDynamics` is the plant with its arm's actuator,
the ideal torque input for an arm without one (:func:`as_plant`).

A rigid robot carrying the arm (:class:`~softmpc.model.hybrid.HybridRobot`, q =
(q_rigid, q_soft)) is a plant the same way: its actuator is a
:class:`~softmpc.model.actuators.hybrid.HybridActuator`, the rigid joints' motor torques
(saturated at the URDF's effort limits) and the soft arm's actuator on the soft joints.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators import Actuator, IdealTorque
from softmpc.model.actuators.hybrid import HybridActuator
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.hybrid import HybridRobot

__all__ = ["CompiledPlant", "Plant", "as_plant"]


class CompiledPlant(NamedTuple):
    """What the compiled core needs to advance a plant (:meth:`Plant.compiled`)."""

    core: Any
    """The dynamics backend's C++ core (``_dynamics_core.DynamicsCore``)."""

    actuator: Any
    """Its actuator (``_dynamics_core.Actuator``), or None for the ideal torque."""


class Plant:
    """Dynamics + actuator.

    Args:
        dynamics: the arm's curvature-space dynamics, or a rigid robot carrying one arm
            (a :class:`~softmpc.model.hybrid.HybridRobot`).
        actuator: the actuator, sized for the arm (None: the arm's own actuator,
            ``dynamics.arm.actuator``, or :class:`IdealTorque`, u = τ, if it has none).
            On a robot it drives the soft joints and the plant's actuator is the
            :class:`~softmpc.model.actuators.hybrid.HybridActuator` of it and the robot's
            effort limits (or give that HybridActuator itself).

    Attributes:
        dynamics: the arm's dynamics (or the robot's).
        actuator: the actuator, sized for ``dynamics.n`` joints.
        n: number of generalized coordinates (size of q: the segments, and on a robot
            its rigid joints first).
        n_rigid: number of rigid joints (0 for an arm alone).
        n_z: size of the actuator state z.
        n_u: size of the command u.
    """

    def __init__(
        self, dynamics: CurvatureDynamics | HybridRobot, actuator: Actuator | None = None
    ) -> None:
        robot = isinstance(dynamics, HybridRobot)
        if not (robot or isinstance(dynamics, CurvatureDynamics)):
            raise SoftMPCTypeError(
                "dynamics must be a CurvatureDynamics or a HybridRobot, got "
                f"{type(dynamics).__name__}"
            )
        if isinstance(dynamics, HybridRobot) and len(dynamics.arms) != 1:
            raise InvalidParameterError(
                f"a Plant drives a robot carrying one soft arm, got {len(dynamics.arms)} arms"
            )
        arm = dynamics.arms[0] if isinstance(dynamics, HybridRobot) else dynamics.arm
        given = actuator if actuator is not None else arm.actuator
        chosen = IdealTorque() if given is None else given
        if not isinstance(chosen, Actuator):
            raise SoftMPCTypeError(
                "actuator must implement the Actuator protocol (n_states, n_inputs, "
                f"for_segments, initial_state, state_derivative, torque), got "
                f"{type(chosen).__name__}"
            )
        self.n_rigid = 0
        self._arm = arm
        if isinstance(dynamics, HybridRobot):
            self.n_rigid = dynamics.n_rigid
            if not isinstance(chosen, HybridActuator):
                chosen = HybridActuator(dynamics.effort_limits(), chosen, arm.n_segments)
            robot_forward = dynamics.backend.forward
            self._forward = lambda q, dq, tau, f_ext: robot_forward(q, dq, tau)
        else:
            self._forward = dynamics.backend.forward
        self.dynamics = dynamics
        self.actuator: Actuator = chosen.for_segments(dynamics.n)
        self.n = dynamics.n
        self.n_z = self.actuator.n_states
        self.n_u = self.actuator.n_inputs
        self._check_command = getattr(self.actuator, "check_command", None)

    @property
    def arm(self) -> SoftArm:
        """The arm (the soft arm a robot carries)."""
        return self._arm

    @property
    def ideal_torque(self) -> bool:
        """Whether the input is the ideal torque (no actuator state; u = τ).

        False on a robot: its rigid joints' torques are clipped at the effort limits, so u
        and τ may differ (:attr:`soft_actuator` is the soft arm's input)."""
        return isinstance(self.actuator, IdealTorque)

    @property
    def soft_actuator(self) -> Actuator:
        """The actuator of the soft joints (the plant's own for an arm alone)."""
        if isinstance(self.actuator, HybridActuator):
            return self.actuator.soft
        return self.actuator

    @property
    def delay(self) -> float:
        """The actuator's transport delay of the command [s] (0 for one without)."""
        return float(getattr(self.actuator, "delay", 0.0))

    def delay_periods(self, control_dt: float) -> int:
        """The transport delay as a whole number of control periods of ``control_dt`` [s].

        Raises:
            InvalidParameterError: the delay is not a whole number of periods (to 1e-9).
        """
        ratio = self.delay / control_dt
        periods = round(ratio)
        if abs(ratio - periods) > 1e-9 * max(ratio, 1.0):
            raise InvalidParameterError(
                f"the actuator's delay must be a whole number of control periods, got delay = "
                f"{self.delay!r} s and control_dt = {control_dt!r} s (ratio {ratio:.12g})"
            )
        return periods

    def initial_state(self, q0: np.ndarray, dq0: np.ndarray) -> np.ndarray:
        """x = (q0, q̇0, z at rest), shape (2n + n_z,)."""
        return np.concatenate((q0, dq0, self.actuator.initial_state()))

    def check_command(self, u: np.ndarray) -> None:
        """Refuse a command outside the actuator's range, if the actuator has one.

        An actuator may define ``check_command(u)`` (e.g. a valve opening must lie in
        [−1, 1]); without it every finite command is accepted.

        Raises:
            ControllerError: from the actuator, naming the entry, the bound and the value.
        """
        if self._check_command is not None:
            self._check_command(u)

    def limited(self, u: np.ndarray) -> np.ndarray:
        """The command as the plant's actuator takes it: on a robot its rigid torques
        clipped at the effort limits (:meth:`HybridActuator.limited`), else u itself."""
        if isinstance(self.actuator, HybridActuator):
            return self.actuator.limited(u)
        return u

    def compiled(self) -> CompiledPlant | None:
        """The compiled core and this plant's actuator in it, when the core can advance it.

        The core advances the plant when the dynamics' backend has one (the compiled
        backend) and the actuator is the ideal torque or exports its parameters to it
        (``core_parameters()``: :class:`~softmpc.model.actuators.PressureLag`, with or
        without a lag, and :class:`~softmpc.model.actuators.ValveChamber`), evaluating
        the same formulas as the actuator's methods; otherwise None (the integrators then
        step :meth:`derivative`). A robot's plant runs on the core (a HybridRobot on the
        compiled backend) when its arm's input is the ideal torque: the core applies
        u as τ, so :func:`softmpc.simulate` hands it :meth:`limited` commands; a robot
        whose arm has an actuator takes the NumPy path.
        """
        core = getattr(self.dynamics.backend, "core", None)
        if core is None:
            return None
        if self.n_rigid:
            soft = self.soft_actuator
            return CompiledPlant(core, None) if isinstance(soft, IdealTorque) else None
        if self.ideal_torque:
            return CompiledPlant(core, None)
        export = getattr(self.actuator, "core_parameters", None)
        if export is None:
            return None
        from softmpc.model.backends.compiled import core_actuator

        kind, parameters = export()
        return CompiledPlant(core, core_actuator(kind, self.n, parameters))

    def derivative(
        self, x: np.ndarray, u: np.ndarray, f_ext: np.ndarray | None = None
    ) -> np.ndarray:
        """ẋ = (q̇, q̈, ż) for an unchecked state x, command u and optional tip force [N].

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        n = self.n
        q, dq, z = x[:n], x[n : 2 * n], x[2 * n :]
        tau = self.actuator.torque(q, z, u)
        ddq = self._forward(q, dq, tau, f_ext)
        if self.n_z == 0:
            return np.concatenate((dq, ddq))
        return np.concatenate((dq, ddq, self.actuator.state_derivative(q, dq, z, u)))


def as_plant(plant_or_dynamics: object) -> Plant:
    """``plant_or_dynamics`` as a :class:`Plant` (dynamics alone: the arm's actuator).

    Raises:
        SoftMPCTypeError: neither a Plant, a CurvatureDynamics nor a robot.
    """
    if isinstance(plant_or_dynamics, Plant):
        return plant_or_dynamics
    if isinstance(plant_or_dynamics, (CurvatureDynamics, HybridRobot)):
        return Plant(plant_or_dynamics)
    raise SoftMPCTypeError(
        "plant must be a Plant, a CurvatureDynamics or a HybridRobot (the plant), got "
        f"{type(plant_or_dynamics).__name__}"
    )
