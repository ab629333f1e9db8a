"""A simulated plant whose parameters drift, for the estimators' tests and demonstrations.

A :class:`Drift` moves one parameter of every segment linearly from its value to ``factor``
times it between two times (``stiffness=1.2@1.0:2.0``, the form of ``softmpc device-sim
--drift``, whose simulated device switches its plant at :func:`level_times`).
:func:`run_drifting` is the sampled-data loop of :func:`softmpc.simulate` (the
controller once per period, its command held, the default integrator over the period) on
a plant rebuilt whenever the drifting parameters have moved by a level (:data:`LEVELS`
per second of drift): the drift is a staircase of steps of a thousandth of it or finer.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from softmpc._validation import as_real, positive
from softmpc.controllers.base import uses_actuator_state
from softmpc.errors import InvalidParameterError
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.sim.integrators import integrator_class
from softmpc.sim.session import PlantSession

__all__ = [
    "DRIFTABLE",
    "LEVELS",
    "Drift",
    "DriftRun",
    "drifted_arm",
    "level_times",
    "run_drifting",
]

DRIFTABLE = ("stiffness", "damping", "mass", "gain")
"""The parameters a drift may move (every segment's, or every chamber's gain)."""

LEVELS = 200
"""Plant rebuilds per second of drift (a staircase of 1/200 s steps)."""

_FORM = re.compile(r"^\s*([a-z_]+)\s*=\s*([^@\s]+)\s*@\s*([^:\s]+)\s*:\s*(\S+)\s*$")


@dataclass(frozen=True)
class Drift:
    """One parameter moving linearly by ``factor`` between ``start`` and ``end``.

    Attributes:
        name: the parameter (:data:`DRIFTABLE`).
        factor: its value at ``end`` over its value before ``start``, > 0.
        start: when the drift starts [s], >= 0.
        end: when it ends [s], >= start (equal: a step).
    """

    name: str
    factor: float
    start: float
    end: float

    def __post_init__(self) -> None:
        if self.name not in DRIFTABLE:
            raise InvalidParameterError(
                f"drift: {self.name!r} cannot drift (one of {', '.join(DRIFTABLE)})"
            )
        object.__setattr__(self, "factor", positive(self.factor, "drift factor"))
        start, end = as_real(self.start, "drift start"), as_real(self.end, "drift end")
        if not 0.0 <= start <= end:
            raise InvalidParameterError(
                f"drift times must satisfy 0 <= T0 <= T1 [s], got T0 = {start!r}, T1 = {end!r}"
            )
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)

    @classmethod
    def parse(cls, text: str) -> Drift:
        """``NAME=FACTOR@T0:T1`` (``stiffness=1.2@1.0:2.0``) as a Drift.

        Raises:
            InvalidParameterError: text of another form, or values out of range.
        """
        match = _FORM.match(str(text))
        if match is None:
            raise InvalidParameterError(
                f"drift must read NAME=FACTOR@T0:T1 (e.g. stiffness=1.2@1.0:2.0), got {text!r}"
            )
        name, factor, start, end = match.groups()
        try:
            values = float(factor), float(start), float(end)
        except ValueError:
            raise InvalidParameterError(
                f"drift {text!r}: FACTOR, T0 and T1 must be numbers, got {factor!r}, {start!r}, "
                f"{end!r}"
            ) from None
        return cls(name, *values)

    def factor_at(self, t: float) -> float:
        """The factor at time t [s]: 1 before the start, ``factor`` after the end."""
        if t <= self.start:
            return 1.0
        if t >= self.end:
            return self.factor
        return 1.0 + (self.factor - 1.0) * (t - self.start) / (self.end - self.start)


def drifted_arm(arm: SoftArm, drifts: Sequence[Drift], t: float) -> SoftArm:
    """``arm`` with every drift's parameter scaled by its factor at time t [s].

    Raises:
        InvalidParameterError: a gain drift on an arm without a PressureLag.
    """
    factors = {name: 1.0 for name in DRIFTABLE}
    for drift in drifts:
        factors[drift.name] *= drift.factor_at(t)
    scaled = arm.scaled(
        mass=factors["mass"], stiffness=factors["stiffness"], damping=factors["damping"]
    )
    if factors["gain"] == 1.0 and not any(d.name == "gain" for d in drifts):
        return scaled
    lag = arm.actuator
    if not isinstance(lag, PressureLag):
        raise InvalidParameterError("a gain drift needs an arm whose actuator is a PressureLag")
    gain = np.asarray(lag.gain, dtype=float) * factors["gain"]
    value: Any = float(gain) if gain.ndim == 0 else tuple(gain.tolist())
    return dataclasses.replace(scaled, actuator=dataclasses.replace(lag, gain=value))


@dataclass(frozen=True)
class DriftRun:
    """A run of :func:`run_drifting` (the true plant's trajectory).

    Attributes:
        t: the control periods' start times, shape (N+1,), [s].
        q, dq: the plant's bending angles [rad] and rates [rad/s], shape (N+1, n).
        z: its actuator state, shape (N+1, n_z).
        u: the command held from each time, shape (N+1, n_u) (the last repeated).
        q_ref: the reference, shape (N+1, n), [rad].
        arms: the plant's arm at each level change, as (time [s], arm).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    z: np.ndarray
    u: np.ndarray
    q_ref: np.ndarray
    arms: tuple[tuple[float, SoftArm], ...]


def run_drifting(
    arm: SoftArm,
    controller: Any,
    reference: Any,
    drifts: Sequence[Drift],
    *,
    t_final: float,
    control_dt: float = 1e-3,
    backend: str = "auto",
) -> DriftRun:
    """The sampled-data loop on ``arm`` with its parameters drifting (module docstring).

    The controller is reset, then called once per period as ``controller(t, q, dq,
    reference)`` (with ``z=`` the actuator's state when it has ``uses_actuator_state``).

    Raises:
        InvalidParameterError: a plant with a transport delay (not modelled here), bad
            times, a drift the arm cannot take.
        ControllerError: a command outside the actuator's range (naming the period).
        SimulationDiverged: from the integrator.
    """
    dt = positive(control_dt, "control_dt", "s")
    steps = round(positive(t_final, "t_final", "s") / dt)
    plant = Plant(CurvatureDynamics(drifted_arm(arm, drifts, 0.0), backend=backend))
    if plant.delay:
        raise InvalidParameterError("run_drifting does not model a transport delay; use delay = 0")
    n, n_z, n_u = plant.n, plant.n_z, plant.n_u
    session = PlantSession(plant, None, dt)
    x = session.reset(plant.initial_state(np.zeros(n), np.zeros(n)))
    method = integrator_class(session.name)
    level_of = _levels(drifts)
    level = level_of(0.0)
    arms = [(0.0, plant.arm)]
    with_z = uses_actuator_state(controller)
    log = np.empty((steps + 1, 3 * n + n_z + n_u))
    controller.reset()
    with threadpool_limits(limits=1, user_api="blas"):  # tiny matrices: threads only cost
        for k in range(steps):
            t = k * dt
            if level_of(t) != level:
                level = level_of(t)
                plant = Plant(CurvatureDynamics(drifted_arm(arm, drifts, t), backend=backend))
                session.switch(method(plant, dt, None, x))
                arms.append((t, plant.arm))
            q, dq, z = x[:n].copy(), x[n : 2 * n].copy(), x[2 * n : 2 * n + plant.n_za].copy()
            args = (t, q, dq, reference)
            u = np.asarray(controller(*args, z=z) if with_z else controller(*args), dtype=float)
            log[k] = np.concatenate((x, u, reference(t)))
            x = session.step(u, t)
    held = log[steps - 1, 2 * n + n_z : 2 * n + n_z + n_u]
    log[steps] = np.concatenate((x, held, reference(steps * dt)))
    cut = np.cumsum([n, n, n_z, n_u])
    q_log, dq_log, z_log, u_log, ref_log = np.split(log, cut, axis=1)
    return DriftRun(np.arange(steps + 1) * dt, q_log, dq_log, z_log, u_log, ref_log, tuple(arms))


def level_times(drifts: Sequence[Drift]) -> list[float]:
    """The times [s] at which the staircase of ``drifts`` moves to a new level, in order:
    each drift's ramp in equal steps of at most 1/:data:`LEVELS` s, the last at its end (a
    step's at its start); the plant from each on is ``drifted_arm(arm, drifts, t)`` just
    after t."""
    times: set[float] = set()
    for d in drifts:
        steps = max(1, math.ceil((d.end - d.start) * LEVELS - 1e-9))
        times.update(d.start + (d.end - d.start) * i / steps for i in range(1, steps + 1))
    return sorted(times)


def _levels(drifts: Sequence[Drift]) -> Any:
    """t -> the index of the staircase level at t (changes only while a drift runs)."""

    def level(t: float) -> tuple[int, ...]:
        out = []
        for d in drifts:
            if d.end <= d.start:
                out.append(int(t >= d.start))
            else:
                clipped = min(max(t, d.start), d.end)
                out.append(math.floor((clipped - d.start) * LEVELS + 1e-9))
        return tuple(out)

    return level
