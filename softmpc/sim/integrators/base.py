"""The integrator seam: what advances a plant over one control period, with the input held.

An :class:`Integrator` is made for one run (``Integrator(plant, control_dt, physics_dt,
x0)``): it chooses its own step (``physics_dt=None`` is its default), keeps whatever it
adapts from period to period, and integrates through the plant's compiled core when it can
(its fast path) or through :meth:`~softmpc.model.plant.Plant.derivative` otherwise. The
loop (:func:`softmpc.simulate`) only calls :meth:`Integrator.advance`.

Divergence is checked after every step: the state must be finite, every |q_i| <=
:data:`Q_BOUND` and every |q̇_i| <= :data:`DQ_BOUND`; otherwise
:class:`~softmpc.errors.SimulationDiverged` names the time, the state and the remedy.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from softmpc._validation import positive
from softmpc.errors import InvalidParameterError, SimulationDiverged
from softmpc.model.plant import Plant

__all__ = [
    "DQ_BOUND",
    "Q_BOUND",
    "Force",
    "Integrator",
    "check_state",
    "diverged",
    "steps_per_period",
]

Q_BOUND = 4.0 * math.pi
"""Largest |q_i| [rad] a simulation accepts before it reports divergence (two turns)."""

DQ_BOUND = 1e4
"""Largest |q̇_i| [rad/s] a simulation accepts before it reports divergence."""

DIVIDES_RTOL = 1e-9
"""Relative tolerance of "physics_dt divides control_dt" and "t_final is a whole number of
control periods"."""

Force = Callable[[float], np.ndarray]
"""A planar tip force as a function of time: t [s] -> (f_x, f_y) [N], checked."""


def steps_per_period(control_dt: float, physics_dt: float) -> int:
    """control_dt / physics_dt as a whole number of steps.

    Raises:
        InvalidParameterError: physics_dt does not divide control_dt (to 1e-9 relative).
    """
    ratio = control_dt / physics_dt
    steps = round(ratio)
    if steps < 1 or abs(ratio - steps) > DIVIDES_RTOL * ratio:
        raise InvalidParameterError(
            f"physics_dt must divide control_dt into a whole number of steps (to within "
            f"{DIVIDES_RTOL:g} relative), got physics_dt = {physics_dt!r} s and "
            f"control_dt = {control_dt!r} s (ratio {ratio:.12g})"
        )
    return steps


def _state_text(x: np.ndarray, n: int) -> str:
    text = f"q = {x[:n].tolist()} rad, dq = {x[n : 2 * n].tolist()} rad/s"
    if x.shape[0] > 2 * n:
        text += f", z = {x[2 * n :].tolist()}"
    return text


def diverged(
    t: float, x: np.ndarray, n: int, step: str, detail: str | None = None
) -> SimulationDiverged:
    """The error for a state x (q, q̇[, z]) that left the range at time t [s].

    Args:
        t: time of the state [s].
        x: the state that failed the check.
        n: number of segments.
        step: how it was integrated (``"physics_dt = 0.000125 s"``, ``"Radau"``).
        detail: why, when known (e.g. "M(q) is not positive definite").
    """
    why = f" ({detail})" if detail else ""
    return SimulationDiverged(
        f"simulation diverged at t = {t:.6g} s with {step}: {_state_text(x, n)} left the "
        f"range (finite, |q| <= 4π rad, |dq| <= {DQ_BOUND:g} rad/s){why}"
    )


def check_state(x: np.ndarray, t: float, n: int, step: str) -> None:
    """Raise :func:`diverged` unless x is finite with |q| <= Q_BOUND and |q̇| <= DQ_BOUND."""
    a = np.abs(x)
    # Written so that NaN fails the test too (NaN <= bound is False).
    if not (a[:n].max() <= Q_BOUND and a[n : 2 * n].max() <= DQ_BOUND and np.isfinite(a).all()):
        raise diverged(t, x, n, step)


class Integrator(ABC):
    """Advances a plant over one control period with the command held (zero-order hold).

    Args:
        plant: the plant.
        control_dt: the control period [s].
        physics_dt: the integrator's step [s], or None for its default.
        x0: the initial state, shape (2n + n_z,) (some defaults depend on it).

    Attributes:
        plant: the plant.
        control_dt: the control period [s].
        step: the physics step [s] recorded in the result (None for a step-size-free
            method such as Radau).
    """

    name: ClassVar[str]
    """The registry name (``"dp5"``)."""

    description: ClassVar[str]
    """One line for the CLI and the docs."""

    def __init__(
        self, plant: Plant, control_dt: float, physics_dt: float | None, x0: np.ndarray
    ) -> None:
        self.plant = plant
        self.control_dt = positive(control_dt, "control_dt", "s")
        self.step: float | None = None
        del physics_dt, x0  # used by subclasses

    @abstractmethod
    def advance(self, x: np.ndarray, u: np.ndarray, t0: float, force: Force | None) -> np.ndarray:
        """The state at t0 + control_dt from x at t0, with the command u held.

        Raises:
            SimulationDiverged: the state left the range (the message names the time and
                the state).
        """

    def remedy(self, q0: np.ndarray) -> str:
        """What to try when a run diverged, with this plant's numbers at q0."""
        del q0
        return "Remedy: use a smaller physics_dt, or the stiff-capable integrator='radau'"

    def evaluations_per_period(self) -> float:
        """About how many evaluations of the dynamics one period costs (for cost estimates)."""
        return 1.0

    def _step_text(self) -> str:
        return "Radau" if self.step is None else f"physics_dt = {self.step:.6g} s"

    def _rhs(self, u: np.ndarray, force: Force | None) -> Callable[[float, np.ndarray], np.ndarray]:
        """f(t, x) = ẋ of the plant with u held (the NumPy path of every integrator)."""
        derivative = self.plant.derivative
        if force is None:
            return lambda t, x: derivative(x, u)
        return lambda t, x: derivative(x, u, force(t))
