"""The plant over one period in a bounded, known time: the simulated device's integrator.

:func:`softmpc.simulate` advances the plant with exprb43 under error control: a period
starts with one substep and doubles them until the error estimate is within 1e-8 rad, so
a violent transient costs tens of substeps a period. A device serving in wall-clock time
cannot afford that: its period must cost the same every time. :class:`FixedStep` runs a
fixed number of exprb43 substeps a period without error control
(:meth:`~softmpc.sim.integrators.exprb43.Exprb43.advance_fixed`, the same step). The
method integrates the plant's linearisation exactly, so the arm's fast damped mode (time
constant, below a millisecond for a soft arm's light segments) does not limit the step's
stability; the count sets the accuracy.

:meth:`FixedStep.choose` picks the count at start-up from the arm's time constants and
checks it:

* the test motion: the arm released at q0 + 0.5 rad with q̇ = ±50 rad/s alternating per
  coordinate (a near-deadbeat controller's first step is that fast; a spatial segment's
  elongation at a tenth of that, :data:`~softmpc.model.layout.ELONGATION_SCALE`: a strain
  of 0.05 at 5 /s), the safe command held, over the slowest time constant 1/|Re λ| of the
  arm linearised at q0 (at least 20 periods);
* the count: the smallest of 1, 2, 4, … :data:`MAX_SUBSTEPS` whose motion stays within
  :data:`ACCURACY` of the error-controlled exprb43 over it;
* the check: the one-period map linearised at rest has spectral radius < 1 (the fixed
  step is stable for the arm; a state that no state depends on there, such as a tendon's
  friction state at zero tension, whose own eigenvalue is 1 as it holds its value, is
  left out: it cannot make the step unstable), and the cost: the median time of a period
  over the test motion (:attr:`FixedStep.cost`), which also warms up every path a period
  takes.
"""

from __future__ import annotations

import math
import time

import numpy as np

from softmpc._validation import positive, positive_int
from softmpc.errors import InvalidParameterError, SimulationDiverged
from softmpc.model.linearisation import plant_eigenvalues
from softmpc.model.plant import Plant
from softmpc.sim.integrators.base import Force
from softmpc.sim.integrators.exprb43 import Exprb43

__all__ = ["ACCURACY", "MAX_SUBSTEPS", "FixedStep"]

ACCURACY = 1e-4
"""The largest deviation of q [rad] from the error-controlled integration over the test
motion that a substep count may give (a tenth of the sensor noise of docs/hardware.md's
runs, 1e-3 rad)."""

MAX_SUBSTEPS = 64
"""The most substeps a period :meth:`FixedStep.choose` tries."""

RELEASE_OFFSET = 0.5
"""The test motion's initial bend beyond q0 [rad] (on an elongation its
:data:`~softmpc.model.layout.ELONGATION_SCALE`)."""

RELEASE_RATE = 50.0
"""The test motion's initial |q̇| per coordinate [rad/s] (alternating in sign; on an
elongation its :data:`~softmpc.model.layout.ELONGATION_SCALE` [1/s])."""

MIN_TEST_PERIODS = 20
"""The fewest periods the test motion lasts."""


class FixedStep:
    """``substeps`` exprb43 steps per period, without error control (module docstring).

    Args:
        plant: the plant.
        period: the period [s].
        substeps: steps per period (>= 1).

    Attributes:
        cost: the median time of one period measured by :meth:`choose` [s] (None when
            built directly).
        error: the test motion's largest deviation of q from the error-controlled
            integration [rad] (None when built directly).
        spectral_radius: the spectral radius of the one-period map linearised at rest
            (None when built directly).
    """

    def __init__(self, plant: Plant, period: float, substeps: int) -> None:
        self.plant = plant
        self.period = positive(period, "period", "s")
        self.substeps = positive_int(substeps, "substeps")
        n = plant.n
        self._exprb43 = Exprb43(
            plant, self.period, None, plant.initial_state(np.zeros(n), np.zeros(n))
        )
        self.cost: float | None = None
        self.error: float | None = None
        self.spectral_radius: float | None = None

    @property
    def step(self) -> float:
        """The substep [s]."""
        return self.period / self.substeps

    def describe(self) -> str:
        """The step and what :meth:`choose` measured, in words."""
        text = f"{self.substeps} exprb43 substeps a period of {self.period * 1e3:.4g} ms"
        if self.error is None or self.spectral_radius is None or self.cost is None:
            return text
        return (
            f"{text} (test motion within {self.error:.2g} rad of the error-controlled "
            f"integration, one-period map's spectral radius {self.spectral_radius:.6f} at rest, "
            f"{self.cost * 1e3:.3g} ms a period measured at start-up)"
        )

    def advance(
        self, x: np.ndarray, u: np.ndarray, t0: float = 0.0, force: Force | None = None
    ) -> np.ndarray:
        """The state one period after x at t0 [s] with the command u held (the signature of
        :meth:`Integrator.advance <softmpc.sim.integrators.base.Integrator.advance>`).

        Raises:
            InvalidParameterError: a tip force (the fixed step integrates the plant alone).
            SimulationDiverged: the state left the range (the message names it).
        """
        if force is not None:
            raise InvalidParameterError(
                "FixedStep integrates the plant without a tip force: force must be None, got "
                f"a {type(force).__name__}"
            )
        return self._exprb43.advance_fixed(x, u, t0, self.substeps)

    @classmethod
    def choose(cls, plant: Plant, period: float, q0: np.ndarray, command: np.ndarray) -> FixedStep:
        """The fewest substeps that are accurate on the test motion, checked (module docstring).

        Args:
            plant: the plant.
            period: the period [s].
            q0: the pose the device starts from [rad], shape (n,).
            command: the command held over the test motion (the safe command), (n_u,).

        Raises:
            InvalidParameterError: no count up to :data:`MAX_SUBSTEPS` is accurate enough,
                the period is too long to integrate the test motion at all, or the fixed
                step is unstable at rest (the message gives the figures).
        """
        period = positive(period, "period", "s")
        n = plant.n
        slowest = 1.0 / float(np.min(np.abs(plant_eigenvalues(plant.dynamics, q0).real)))
        periods = max(MIN_TEST_PERIODS, math.ceil(slowest / period))
        scale = plant.dynamics.layout.motion_scale
        rates = RELEASE_RATE * (-1.0) ** np.arange(n) * scale
        x0 = plant.initial_state(q0 + RELEASE_OFFSET * scale, rates)
        reference = _error_controlled(plant, period, x0, command, periods)
        substeps = 1
        while True:
            stepper = cls(plant, period, substeps)
            try:
                motion, times = stepper._motion(x0, command, periods)
                error = float(np.abs(motion[:, :n] - reference[:, :n]).max())
            except SimulationDiverged:
                error = math.inf
            if error <= ACCURACY:
                break
            if 2 * substeps > MAX_SUBSTEPS:
                raise InvalidParameterError(
                    f"the device's plant must be integrable in at most {MAX_SUBSTEPS} fixed "
                    f"substeps a period of {period * 1e3:.4g} ms: with {substeps} the test "
                    f"motion is {error:.3g} rad off the error-controlled one (expected <= "
                    f"{ACCURACY:g} rad); a higher --rate gives shorter periods"
                )
            substeps *= 2
        stepper.error = error
        stepper.cost = float(np.median(times))
        stepper.spectral_radius = stepper._spectral_radius(q0, command)
        if not stepper.spectral_radius < 1.0:
            raise InvalidParameterError(
                f"the device's fixed step must be stable at rest: {substeps} exprb43 substeps "
                f"of {stepper.step:.3g} s give a one-period map of spectral radius "
                f"{stepper.spectral_radius:.6g} at q0 = {q0.tolist()} (expected < 1)"
            )
        return stepper

    def _motion(
        self, x0: np.ndarray, command: np.ndarray, periods: int
    ) -> tuple[np.ndarray, list[float]]:
        states, times, x = [x0], [], x0
        clock = time.perf_counter
        for k in range(periods):
            started = clock()
            x = self.advance(x, command, k * self.period)
            times.append(clock() - started)
            states.append(x)
        return np.array(states), times

    def _spectral_radius(self, q0: np.ndarray, command: np.ndarray) -> float:
        """ρ of ∂Φ/∂x at the rest state under ``command`` (central differences)."""
        x = self.plant.initial_state(q0, np.zeros(self.plant.n))
        d = x.shape[0]
        step = 1e-7
        jacobian = np.empty((d, d))
        for j in range(d):
            dx = np.zeros(d)
            dx[j] = step * max(1.0, abs(float(x[j])))
            plus = self.advance(x + dx, command)
            minus = self.advance(x - dx, command)
            jacobian[:, j] = (plus - minus) / (2.0 * dx[j])
        # A state no other state depends on (its column is the identity's) holds its
        # eigenvalue 1 for itself: a memory, not an instability.
        column = np.abs(jacobian - np.eye(d)).max(axis=0)
        kept = np.flatnonzero(column > 1e-9 * max(1.0, float(np.abs(jacobian).max())))
        jacobian = jacobian[np.ix_(kept, kept)]
        return float(np.max(np.abs(np.linalg.eigvals(jacobian)), initial=0.0))


def _error_controlled(
    plant: Plant, period: float, x0: np.ndarray, command: np.ndarray, periods: int
) -> np.ndarray:
    """The test motion by the simulation's error-controlled exprb43."""
    reference = Exprb43(plant, period, None, x0)
    states, x = [x0], x0
    try:
        for k in range(periods):
            x = reference.advance(x, command, k * period, None)
            states.append(x)
    except SimulationDiverged as exc:
        raise InvalidParameterError(
            f"the device's period of {period * 1e3:.4g} ms must be short enough to integrate "
            f"the arm's test motion over it ({exc}); a higher --rate gives shorter periods"
        ) from None
    return np.array(states)
