"""B plants of one arm advanced together: :class:`PlantBatch`, the batched sampled-data step.

A batch holds B plants of the same coordinate layout and actuator kind whose parameters may
differ env by env (:func:`batch_arms`: stiffness K and damping D per segment and env; any
per-env plant of one layout, e.g. actuator parameters, through the plants themselves), one
state per env, and advances all of them over one control period Δt per :meth:`PlantBatch.step`
with each env's command held (zero-order hold), in one call of the compiled core
(``advance_dp5_batch`` or ``advance_exprb43_batch``): the envs are split across ``threads``
threads with the GIL released, each env with a core of its own (its parameters, Pinocchio
data and work space).

Per env, a step does what :class:`~softmpc.sim.session.PlantSession` does for one plant, in
the same order: the command's check against the actuator's range, the actuator's transport
delay (a delay line of whole periods), a robot's rigid torques at their effort limits, and
the integrator's fixed substeps of eq. (2) with the divergence check after every substep
(:func:`~softmpc.sim.integrators.base.check_state`'s bounds). An env that diverges is marked
in :attr:`PlantBatch.diverged` with the message a single run would raise, its state left at
the period's start, and it is skipped until it is reset; the other envs go on.

The integrator takes a fixed number of substeps a period, so that a period costs the same
whatever the command does (exprb43's error control restarts its step at every jump of the
command; docs/batch.md measures it):

* ``"dp5"`` (the default): Dormand-Prince 5 at a fixed step, by default the smallest of the
  envs' :func:`~softmpc.sim.integrators.dp5.default_physics_step` at rest;
* ``"exprb43"``: exprb43 substeps without error control, by default
  :data:`EXPRB43_SUBSTEPS` a period, the period of
  :meth:`Exprb43.advance_fixed <softmpc.sim.integrators.exprb43.Exprb43.advance_fixed>`
  (it integrates the plant's linearisation exactly, so the count sets the accuracy, not the
  stability).

The step is common to the batch.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_matrix, positive, positive_int
from softmpc.errors import ControllerError, InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.backends.base import PeriodStatus
from softmpc.model.plant import Plant
from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND, diverged, steps_per_period
from softmpc.sim.integrators.dp5 import default_physics_step

__all__ = ["BATCH_INTEGRATORS", "EXPRB43_SUBSTEPS", "PlantBatch", "batch_arms"]

BATCH_INTEGRATORS = ("dp5", "exprb43")
"""The integrators a batch takes (module docstring)."""

EXPRB43_SUBSTEPS = 1
"""The default exprb43 substeps a period: under random command jumps on the paper's arm its
q stays within 2.2e-4 rad of a converged integration at a quarter of DP5's cost
(docs/batch.md's table)."""


def batch_arms(
    arm: SoftArm,
    count: int,
    *,
    stiffness: npt.ArrayLike | None = None,
    damping: npt.ArrayLike | None = None,
) -> list[SoftArm]:
    """``count`` copies of ``arm`` with per-env stiffness and damping.

    Args:
        arm: the arm every env starts from (its layout, masses, actuator).
        count: the number of envs B.
        stiffness: K per env and segment, shape (B, n) [N·m/rad], or None (the arm's).
        damping: D per env and segment, shape (B, n) [N·m·s/rad], or None (the arm's).

    Returns:
        B arms (each checked as any :class:`~softmpc.model.arm.SoftArm`).

    Raises:
        ShapeError, NonFiniteError: a table of another shape, or not finite.
        InvalidParameterError: a non-positive count, or a value outside the segments' range.
    """
    if not isinstance(arm, SoftArm):
        raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
    b, n = positive_int(count, "count"), arm.n_segments
    tables = {}
    for name, value in (("stiffness", stiffness), ("damping", damping)):
        if value is not None:
            tables[name] = as_matrix(value, name, (b, n))
    arms = []
    for i in range(b):
        segments = []
        for j, seg in enumerate(arm.segments):
            values: dict[str, Any] = {name: float(t[i, j]) for name, t in tables.items()}
            segments.append(dataclasses.replace(seg, **values))
        arms.append(dataclasses.replace(arm, segments=tuple(segments)))
    return arms


class PlantBatch:
    """B plants of one layout stepped together (module docstring): ``reset(x0)``, then
    ``step(u, t)``.

    Args:
        plants: the B plants, one per env (each with a dynamics object of its own), of one
            coordinate layout and actuator kind, each one the compiled core can advance
            (:meth:`~softmpc.model.plant.Plant.compiled`).
        control_dt: the control period Δt [s].
        physics_dt: the integrator's step [s], dividing control_dt (None: ``substeps``, or
            the integrator's default: for dp5 the smallest of the plants'
            :func:`~softmpc.sim.integrators.dp5.default_physics_step` at rest, for exprb43
            :data:`EXPRB43_SUBSTEPS` a period).
        integrator: a name of :data:`BATCH_INTEGRATORS`.
        substeps: the substeps a period (>= 1), instead of physics_dt.
        threads: the number of threads the envs are split across (None: the machine's
            cores, ``os.cpu_count()``).

    Attributes:
        plants: the plants.
        size: B.
        control_dt: Δt [s].
        integrator: the integrator's name.
        step_size: the integrator's step [s] (control_dt / substeps).
        substeps: the integrator's steps per period.
        threads: the threads a step uses.
        x: the states, shape (B, 2n + n_z) (the batch's own array: copy it to keep it).
        applied: the commands held over the last period, shape (B, n_u).
        periods: per env, the periods advanced since its last reset, shape (B,).
        diverged: per env, whether it has diverged since its last reset, shape (B,).
        messages: per env, the divergence's message (None while it has not diverged).

    Raises:
        SoftMPCTypeError: something other than Plants.
        InvalidParameterError: no plants, plants of different layouts or actuator kinds, a
            plant the core cannot advance (the NumPy backend, an actuator without
            ``core_parameters``), two plants sharing a dynamics object, different delays, an
            unknown integrator, both physics_dt and substeps, a physics_dt that does not
            divide control_dt, or a non-positive substeps or threads.
    """

    def __init__(
        self,
        plants: Sequence[Plant],
        control_dt: float,
        physics_dt: float | None = None,
        *,
        integrator: str = "dp5",
        substeps: int | None = None,
        threads: int | None = None,
    ) -> None:
        plants = list(plants)
        if not plants:
            raise InvalidParameterError("a PlantBatch needs at least one plant, got 0")
        for i, plant in enumerate(plants):
            if not isinstance(plant, Plant):
                raise SoftMPCTypeError(f"plants[{i}] must be a Plant, got {type(plant).__name__}")
        first = plants[0]
        self.control_dt = positive(control_dt, "control_dt", "s")
        if integrator not in BATCH_INTEGRATORS:
            raise InvalidParameterError(
                f"integrator must be one of {BATCH_INTEGRATORS}, got {integrator!r}"
            )
        if physics_dt is not None and substeps is not None:
            raise InvalidParameterError(
                f"give physics_dt or substeps, not both: got physics_dt = {physics_dt!r} s and "
                f"substeps = {substeps!r}"
            )
        self.integrator = integrator
        shape = _signature(first)
        compiled = []
        for i, plant in enumerate(plants):
            if _signature(plant) != shape:
                raise InvalidParameterError(
                    f"the plants of a batch must share one layout and actuator kind: plant {i} "
                    f"has (n, n_u, n_z, actuator) = {_signature(plant)}, plant 0 {shape}"
                )
            if plant.environment is not None:
                raise InvalidParameterError(
                    f"plant {i} has an environment: a batch of compiled plants is for free "
                    "space in this step (simulate each contact plant with softmpc.simulate)"
                )
            made = plant.compiled()
            if made is None:
                raise InvalidParameterError(
                    f"plant {i} cannot be advanced by the compiled core (backend "
                    f"{plant.dynamics.backend.name!r}, actuator {type(plant.actuator).__name__}):"
                    " a batch needs the compiled backend and an actuator it knows"
                )
            compiled.append(made)
        if len({id(c.core) for c in compiled}) != len(compiled):
            raise InvalidParameterError(
                "each plant of a batch needs a dynamics object of its own (two share one)"
            )
        delays = {plant.delay_periods(self.control_dt) for plant in plants}
        if len(delays) != 1:
            raise InvalidParameterError(
                f"the plants of a batch must have one transport delay, got {sorted(delays)} "
                f"periods of control_dt = {self.control_dt!r} s"
            )
        self.plants = plants
        self.size = len(plants)
        self._cores = [c.core for c in compiled]
        self._actuators = [c.actuator for c in compiled]
        self._branches = [c.viscoelastic for c in compiled]
        if substeps is not None:
            self.substeps = positive_int(substeps, "substeps")
        elif physics_dt is not None:
            self.substeps = steps_per_period(
                self.control_dt, positive(physics_dt, "physics_dt", "s")
            )
        elif integrator == "exprb43":
            self.substeps = EXPRB43_SUBSTEPS
        else:
            self.substeps = steps_per_period(self.control_dt, _common_step(plants, self.control_dt))
        self.step_size = self.control_dt / self.substeps
        self.threads = positive_int(
            (os.cpu_count() or 1) if threads is None else threads, "threads"
        )
        self._n = first.n
        self._clipped = first.n_rigid > 0
        self._lag = delays.pop()
        b = self.size
        # the delay line: per env a ring of its last d commands, slot periods % d next
        self._pending = np.zeros((self._lag, b, first.n_u))
        self.x = np.zeros((b, 2 * first.n + first.n_z))
        self.applied = np.zeros((b, first.n_u))
        self.periods = np.zeros(b, dtype=int)
        self.diverged = np.zeros(b, dtype=bool)
        self.messages: list[str | None] = [None] * b

    def _mask(self, envs: npt.ArrayLike | None) -> np.ndarray:
        if envs is None:
            return np.ones(self.size, dtype=bool)
        mask = np.asarray(envs)
        if mask.shape != (self.size,) or mask.dtype != np.bool_:
            raise ShapeError(
                f"envs must be a boolean mask of shape ({self.size},), got "
                f"{mask.dtype} of shape {mask.shape}"
            )
        return mask

    def reset(self, x0: npt.ArrayLike, envs: npt.ArrayLike | None = None) -> np.ndarray:
        """Start the runs of the envs ``envs`` (None: all) at the rows of x0, with delay lines
        of zero commands.

        Args:
            x0: the initial states, shape (B, 2n + n_z) (the rows of the other envs are not
                read).
            envs: a boolean mask of shape (B,), or None for every env.

        Returns:
            The states :attr:`x`.

        Raises:
            ShapeError: x0 or the mask of another shape.
            NonFiniteError: a reset row of x0 is not finite.
        """
        mask = self._mask(envs)
        x = np.asarray(x0, dtype=float)
        if x.shape != self.x.shape:
            raise ShapeError(f"x0 must have shape {self.x.shape}, got {x.shape}")
        x = as_matrix(np.where(mask[:, None], x, 0.0), "x0", self.x.shape)
        self.x[mask] = x[mask]
        self._pending[:, mask] = 0.0
        self.applied[mask] = 0.0
        self.periods[mask] = 0
        self.diverged[mask] = False
        for i in np.flatnonzero(mask):
            self.messages[i] = None
        return self.x

    def step(
        self, u: npt.ArrayLike, t: npt.ArrayLike, envs: npt.ArrayLike | None = None
    ) -> np.ndarray:
        """Hold the row u_i over [t_i, t_i + Δt) for every env i of ``envs`` that has not
        diverged (module docstring) and return the states.

        Args:
            u: the commands, shape (B, n_u) (rows of envs not stepped are not read; a
                non-finite row diverges its env).
            t: the periods' starts [s], a scalar or shape (B,) (for the messages).
            envs: a boolean mask of shape (B,) of the envs to step, or None for every env.

        Returns:
            The states :attr:`x`, shape (B, 2n + n_z).

        Raises:
            ShapeError: u or the mask of another shape.
            ControllerError: a command outside an env's actuator range (the message names
                the env, the period counted from its reset, and t); no env is advanced.
        """
        commands = np.asarray(u, dtype=float)
        if commands.shape != self.applied.shape:
            raise ShapeError(f"u must have shape {self.applied.shape}, got {commands.shape}")
        times = np.broadcast_to(np.asarray(t, dtype=float), (self.size,))
        active = self._mask(envs) & ~self.diverged
        for i in np.flatnonzero(active):
            try:
                self.plants[i].check_command(commands[i])
            except ControllerError as exc:
                raise ControllerError(
                    f"controller: env {i}: {exc} at step {self.periods[i]} (t = {times[i]:.6g} s)"
                ) from exc
        applied = commands
        if self._lag:  # the command issued d periods ago arrives now
            rows = np.flatnonzero(active)
            slots = self.periods[rows] % self._lag
            applied = commands.copy()
            applied[rows] = self._pending[slots, rows]
            self._pending[slots, rows] = commands[rows]
        if self._clipped:  # a robot's rigid torques at their effort limits
            applied = np.array(
                [p.limited(row) for p, row in zip(self.plants, applied, strict=True)]
            )
        self.applied[active] = applied[active]
        start = self.x.copy()
        status, failed = _advance(self, applied, active)
        self.periods[active] += 1
        bad = np.flatnonzero(status != PeriodStatus.OK)
        for i in bad:
            detail = (
                "M(q) is not positive definite"
                if status[i] == PeriodStatus.NOT_POSITIVE_DEFINITE
                else None
            )
            t_fail = times[i] + (failed[i] + 1) * self.step_size
            self.messages[i] = str(
                diverged(t_fail, self.x[i], self._n, f"physics_dt = {self.step_size:.6g} s", detail)
            )
            self.diverged[i] = True
            self.periods[i] -= 1
            self.x[i] = start[i]  # the state stays the period's start, as PlantSession's
        return self.x


def _advance(batch: PlantBatch, u: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One period of the core's batched integrator over the active envs (x advanced in
    place): DP5 takes the step, exprb43 the period."""
    from softmpc.model import _dynamics_core

    if batch.integrator == "dp5":
        advance, span = _dynamics_core.advance_dp5_batch, batch.step_size
    else:
        advance, span = _dynamics_core.advance_exprb43_batch, batch.control_dt
    status, failed = advance(
        batch._cores,
        batch.x,
        np.ascontiguousarray(u, dtype=float),
        span,
        batch.substeps,
        Q_BOUND,
        DQ_BOUND,
        batch._actuators,
        batch._branches,
        active,
        batch.threads,
    )
    return status, failed


def _signature(plant: Plant) -> tuple[int, int, int, str]:
    """What the plants of one batch share: n, n_u, n_z and the actuator's kind."""
    return plant.n, plant.n_u, plant.n_z, type(plant.actuator).__name__


def _common_step(plants: Sequence[Plant], control_dt: float) -> float:
    """The smallest DP5 default step at rest over the plants (one computation per arm)."""
    steps: dict[object, float] = {}
    for plant in plants:
        key = repr(plant.dynamics.arms[0]), repr(plant.actuator)
        if key not in steps:
            steps[key] = default_physics_step(plant, control_dt)
    return min(steps.values())
