"""The delay-compensating predictor: the state when the next command takes effect.

In :func:`softmpc.simulate` the command computed from x(t_k) acts from t_k. Against a
device it acts later: the newest sample x(t_s) is already some periods old when the runner
reads it, and the commands written since (the device's echo of the command it held says
which) are still to be applied before the next one takes effect. The predictor advances
the model from x(t_s) over those pending commands, one period each, with the same
integrator as the simulation,

    x̂ = Φ(… Φ(Φ(x(t_s), u_{p₁}), u_{p₂}) …, u_{p_m}),

and the controller is called with x̂: with an exact model the loop is then the simulated
one, whatever the delay m. Each period is one exponential Rosenbrock step (exprb43, the
simulation's integrator, without its error control: a prediction must take a bounded
time, :class:`~softmpc.realtime.fixed_step.FixedStep`; docs/hardware.md gives its cost).

:class:`~softmpc.realtime.timeline.CommandTimeline` says which commands those are.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from softmpc._validation import positive
from softmpc.errors import SimulationDiverged
from softmpc.model.plant import Plant, as_plant
from softmpc.realtime.fixed_step import FixedStep

__all__ = ["DelayPredictor"]


class DelayPredictor:
    """x̂ after the pending commands, by the plant's model (module docstring).

    Args:
        plant: the model (a :class:`~softmpc.model.plant.Plant` or CurvatureDynamics).
        dt: the control period Δt [s], the time each pending command is held.
    """

    def __init__(self, plant: Plant | object, dt: float) -> None:
        self.plant = as_plant(plant)
        self.dt = positive(dt, "dt", "s")
        n = self.plant.n
        self._stepper = FixedStep(self.plant, self.dt, 1)
        x0 = self.plant.initial_state(np.zeros(n), np.zeros(n))
        self.predict(x0, [np.zeros(self.plant.n_u)])  # warm up the path
        self.failures = 0
        """Predictions abandoned because the model diverged (the sample was used as is)."""

    def predict(self, x: np.ndarray, commands: Sequence[np.ndarray], t: float = 0.0) -> np.ndarray:
        """The state after holding each of ``commands`` for one period, from ``x``.

        Args:
            x: the state at the sample, (q, q̇, z), shape (2n + n_z,).
            commands: the pending commands, oldest first, each shape (n_u,).
            t: the sample's time [s] (for time-varying models; the plant ignores it).

        Returns:
            x̂, shape (2n + n_z,); ``x`` itself when there is nothing pending or the
            model diverged on the way (counted in :attr:`failures`).
        """
        state = x
        try:
            for j, u in enumerate(commands):
                state = self._stepper.advance(state, u, t + j * self.dt)
        except SimulationDiverged:
            self.failures += 1
            return x
        return state
