"""One plant's sampled-data step: a command held over one control period (zero-order hold).

:class:`PlantSession` owns what happens to a plant between two calls of its controller,
in this order: the command's check against the actuator's range
(:meth:`~softmpc.model.plant.Plant.check_command`), the actuator's transport delay (a
delay line of d = :meth:`~softmpc.model.plant.Plant.delay_periods` whole periods: the
command applied over period k is the one issued in period k − d, a zero command before
the first d), a robot's rigid torques clipped at their effort limits
(:meth:`~softmpc.model.plant.Plant.limited`), and the period integrator's advance of

    M(q) q̈ + h(q, q̇) = τ(q, z, u) + J_tipᵀ f_ext,   ż = f_z(q, q̇, z, u)      (eq. (2))

from t to t + Δt with that command held. :func:`softmpc.simulate`, the Gymnasium
environment (:class:`~softmpc.envs.soft_arm.SoftArmEnv`), the simulated device
(:class:`~softmpc.realtime.simulated.SimulatedDevice`) and the drifting plant's loop
(:func:`~softmpc.sim.drift.run_drifting`) are loops over it; what each adds (calling and
recording the controller, the action's clip and the reward, the wire protocol and the
wall clock) stays in the loop.

The period integrator is either made by the session from a name of
:data:`~softmpc.sim.integrators.INTEGRATORS`, afresh at every :meth:`PlantSession.reset`
(what it adapts belongs to one run), or one built already and kept (the simulated
device's :class:`~softmpc.realtime.fixed_step.FixedStep`): any object with
``advance(x, u, t0, force)``, ``plant`` and ``step``.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive
from softmpc.errors import ControllerError, InvalidParameterError, ShapeError
from softmpc.model.plant import Plant
from softmpc.sim.integrators import default_integrator, integrator_class
from softmpc.sim.integrators.base import Force, Integrator

__all__ = ["PeriodIntegrator", "PlantSession"]


class PeriodIntegrator(Protocol):
    """What advances a plant over one control period (an :class:`Integrator`, a FixedStep)."""

    @property
    def plant(self) -> Plant:
        """The plant it advances."""
        ...

    @property
    def step(self) -> float | None:
        """Its physics step [s] (None for a step-size-free method)."""
        ...

    def advance(self, x: np.ndarray, u: np.ndarray, t0: float, force: Force | None) -> np.ndarray:
        """The state at t0 + Δt from x at t0 [s], with the command u held."""
        ...


class PlantSession:
    """A plant's sampled-data step (module docstring): ``reset(x0)``, then ``step(u, t)``.

    Args:
        plant: the plant.
        integrator: a name of :data:`~softmpc.sim.integrators.INTEGRATORS` (None: the
            default, :func:`~softmpc.sim.integrators.default_integrator` at rest), made
            afresh by every :meth:`reset`; or a built :class:`PeriodIntegrator`, kept.
        control_dt: the control period Δt [s].
        physics_dt: the named integrator's step [s] (None: its default; must divide
            control_dt); None with a built integrator.
        as_given: advance with each command as it is given: no check, delay line or
            limits (the simulated device: its inbox checked the commands against the
            device's range, and it models no transport delay).

    Attributes:
        plant: the plant the integrator advances.
        control_dt: Δt [s].
        name: the integrator's name (the class name of a built one without ``name``).
        integrator: the period integrator of this run (None before the first reset of a
            session made from a name).
        x: the state (q, q̇, z), shape (2n + n_z,).
        applied: the command the integrator held over the last period (after the delay
            line and the limits), shape (n_u,); zeros before the first period.
        periods: the periods advanced since the last :meth:`reset`.

    Raises:
        InvalidParameterError: a non-positive control_dt, an unknown integrator name, or
            physics_dt given with a built integrator.
    """

    def __init__(
        self,
        plant: Plant,
        integrator: str | PeriodIntegrator | None,
        control_dt: float,
        physics_dt: float | None = None,
        *,
        as_given: bool = False,
    ) -> None:
        self.plant = plant
        self.control_dt = positive(control_dt, "control_dt", "s")
        self.integrator: PeriodIntegrator | None
        if integrator is None or isinstance(integrator, str) or not hasattr(integrator, "advance"):
            # a name (integrator_class refuses anything but a registered one)
            rest = np.zeros(plant.n)
            name = (
                default_integrator(plant, self.control_dt, rest)
                if integrator is None
                else integrator
            )
            self._method: type[Integrator] | None = integrator_class(name)
            self.name = self._method.name
            self.integrator = None
        else:
            if physics_dt is not None:
                raise InvalidParameterError(
                    "physics_dt must be None with a built period integrator (it has its own "
                    f"step), got physics_dt = {physics_dt!r} s"
                )
            self.name = str(getattr(integrator, "name", type(integrator).__name__))
            self._method = None
            self.integrator = integrator
        self.physics_dt = physics_dt
        self.as_given = bool(as_given)
        self._clipped = plant.n_rigid > 0
        self._lag = 0
        self._pending: deque[np.ndarray] = deque()
        self.x = np.zeros(2 * plant.n + plant.n_z)
        self.applied = np.zeros(plant.n_u)
        self.periods = 0

    def reset(self, x0: npt.ArrayLike) -> np.ndarray:
        """Start a run at the state x0: a fresh integrator (of a name) and a delay line of
        zero commands.

        Args:
            x0: the initial state (q, q̇, z), shape (2n + n_z,).

        Returns:
            The state x0 (as the session holds it).

        Raises:
            ShapeError: x0 of another shape.
            InvalidParameterError: a physics_dt that does not divide control_dt, or an
                actuator delay that is not a whole number of periods.
        """
        x = np.asarray(x0, dtype=float)
        if x.shape != self.x.shape:
            raise ShapeError(f"x0 must have shape {self.x.shape}, got {x.shape}")
        if self._method is not None:
            self.integrator = self._method(self.plant, self.control_dt, self.physics_dt, x)
        self._lag = 0 if self.as_given else self.plant.delay_periods(self.control_dt)
        self._pending = deque(np.zeros(self.plant.n_u) for _ in range(self._lag))
        self.x = x
        self.applied = np.zeros(self.plant.n_u)
        self.periods = 0
        return x

    def switch(self, integrator: PeriodIntegrator) -> None:
        """Advance with ``integrator`` (and its plant) from the next period on, keeping the
        state and the delay line: a drifting plant's next level."""
        self.integrator = integrator
        self.plant = integrator.plant
        self._clipped = self.plant.n_rigid > 0

    def step(self, u: np.ndarray, t: float, force: Force | None = None) -> np.ndarray:
        """Hold the command u over [t, t + Δt) (module docstring) and return the new state.

        Args:
            u: the command issued at t, shape (n_u,), finite.
            t: the period's start [s].
            force: a planar tip force t -> (2,) [N] over the period, or None.

        Raises:
            ControllerError: a command outside the actuator's range (the message names the
                period, counted from the reset, and t).
            SimulationDiverged: from the integrator (the state stays the period's start).
        """
        if self.integrator is None:
            raise InvalidParameterError("the session has not been reset: call reset(x0) first")
        applied = u
        if not self.as_given:
            try:
                self.plant.check_command(u)
            except ControllerError as exc:
                raise ControllerError(
                    f"controller: {exc} at step {self.periods} (t = {t:.6g} s)"
                ) from exc
            if self._lag:  # the command issued d periods ago arrives now
                self._pending.append(u)
                applied = self._pending.popleft()
            if self._clipped:  # a robot's rigid torques at their effort limits, every path
                applied = self.plant.limited(applied)
        self.applied = applied
        self.x = self.integrator.advance(self.x, applied, t, force)
        self.periods += 1
        return self.x
