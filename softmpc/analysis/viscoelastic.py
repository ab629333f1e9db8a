"""What viscoelastic segments do under slow inputs: the hysteresis loop and creep.

Both run the plant open loop (:func:`softmpc.simulate` with the command as a function of
time) from rest:

- :func:`hysteresis_sweep`: the command swept up and down as a triangle between 0 and
  ``amplitude`` for whole cycles of ``period`` [s]; the loop of the last cycle in the
  (command, q) plane encloses the work the input did over the cycle, ∮ τ dq [J] for a
  torque input (:attr:`Sweep.loop_work`): the energy the dampers dissipated (eq. (V3)),
  zero for a loop of a lossless arm;
- :func:`creep`: the command stepped to ``command`` and held, the curvature still moving
  as the branches relax.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector, positive, positive_int
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult

__all__ = ["Sweep", "creep", "hysteresis_sweep"]


class _OpenLoop:
    """A "controller" returning a command that is a function of time alone."""

    def __init__(self, command: npt.ArrayLike, shape: Callable[[float], float]) -> None:
        self._u = np.asarray(command, dtype=float)
        self._shape = shape

    def reset(self) -> None:
        """No state."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        """The command at t [s]."""
        result: np.ndarray = self._u * self._shape(t)
        return result


@dataclass(frozen=True)
class Sweep:
    """A quasi-static up-and-down sweep (:func:`hysteresis_sweep`).

    Attributes:
        run: the simulation.
        command: the command at each sample, shape (N+1, n_u).
        last_cycle: the samples of the last cycle (a slice of the run's).
        loop_work: per input, ∮ u dq_i over the last cycle (input units × rad; [J] for a
            torque input driving its own segment), the area the loop encloses.
    """

    run: SimulationResult
    command: np.ndarray
    last_cycle: slice
    loop_work: np.ndarray


def _plant(plant: object) -> Plant:
    """``plant`` itself, or the plant of an arm (its own actuator)."""
    if isinstance(plant, Plant):
        return plant
    if not isinstance(plant, SoftArm):
        raise SoftMPCTypeError(f"plant must be a Plant or a SoftArm, got {type(plant).__name__}")
    return Plant(CurvatureDynamics(plant))


def _triangle(period: float) -> Callable[[float], float]:
    def shape(t: float) -> float:
        phase = (t / period) % 1.0
        return 2.0 * phase if phase < 0.5 else 2.0 * (1.0 - phase)

    return shape


def hysteresis_sweep(
    plant: object,
    amplitude: npt.ArrayLike,
    period: float = 10.0,
    cycles: int = 2,
    control_dt: float = 1e-3,
) -> Sweep:
    """Sweep the command as a triangle 0 → ``amplitude`` → 0, ``cycles`` times.

    Args:
        plant: a :class:`~softmpc.model.plant.Plant` or an arm (its own actuator).
        amplitude: the command's peak, shape (n_u,) (N·m for the ideal torque, Pa for a
            pressure actuator).
        period: one cycle [s]; slow against the arm's time constants for a quasi-static
            loop.
        cycles: whole cycles, >= 1 (the first starts from rest; the loop is the last's).
        control_dt: the command's hold period [s].

    Raises:
        InvalidParameterError: a period that is not a whole number of control periods,
            or non-positive values.
    """
    the_plant = _plant(plant)
    u_peak = as_vector(amplitude, "amplitude", the_plant.n_u)
    period = positive(period, "period", "s")
    count = positive_int(cycles, "cycles")
    per_cycle = round(period / control_dt)
    if abs(per_cycle * control_dt - period) > 1e-9 * period:
        raise InvalidParameterError(
            f"period must be a whole number of control periods ({control_dt:g} s), got {period!r}"
        )
    shape = _triangle(period)
    run = simulate(
        the_plant,
        _OpenLoop(u_peak, shape),
        lambda t: np.zeros(the_plant.n),
        t_final=count * period,
        control_dt=control_dt,
    )
    command = np.outer([shape(float(t)) for t in run.t], u_peak)
    last = slice(run.t.shape[0] - 1 - per_cycle, run.t.shape[0])
    u, q = command[last], run.q[last]
    # ∮ u dq with the command held over each period (the left value).
    dq = np.diff(q, axis=0)
    segments = min(u.shape[1], q.shape[1])
    work = np.array([float(np.sum(u[:-1, i] * dq[:, i])) for i in range(segments)])
    return Sweep(run, command, last, work)


def creep(
    plant: object,
    command: npt.ArrayLike,
    t_final: float = 5.0,
    control_dt: float = 1e-3,
) -> SimulationResult:
    """The response from rest to the command stepped at t = 0 and held for ``t_final`` [s].

    Args:
        plant: a :class:`~softmpc.model.plant.Plant` or an arm.
        command: the held command, shape (n_u,).
        t_final: duration [s].
        control_dt: control period [s].
    """
    the_plant = _plant(plant)
    u = as_vector(command, "command", the_plant.n_u)
    return simulate(
        the_plant,
        _OpenLoop(u, lambda t: 1.0),
        lambda t: np.zeros(the_plant.n),
        t_final=t_final,
        control_dt=control_dt,
    )
