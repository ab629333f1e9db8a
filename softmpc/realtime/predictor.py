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
simulation's integrator, on the compiled core, without its error control: a prediction
must take a bounded time; docs/hardware.md gives its cost), or the simulation's
integrator when the plant has no compiled core.

:class:`CommandTimeline` says which commands those are. A device holds each command from
its first period boundary after the command arrived, and its echo (the sequence number of
the command it held over the interval that ended at the sample) tells which commands it
had not applied yet at the sample: those written after the echoed one, each taken as held
for one period, in order. The count is the loop's delay, measured each sample, not assumed
(after a stall of the runner nothing is pending: the device held the last command over
the stall, and the sample shows it). Without an echo the latest ``assumed_delay`` commands
are taken as pending at a fresh sample, one more for every period without a sample.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from softmpc._validation import positive
from softmpc.errors import SimulationDiverged
from softmpc.model.backends.base import PeriodStatus
from softmpc.model.plant import Plant, as_plant
from softmpc.realtime.protocol import newer
from softmpc.sim.integrators import default_integrator, integrator_class
from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND

__all__ = ["MAX_DELAY", "CommandTimeline", "DelayPredictor"]

MAX_DELAY = 20
"""The most pending commands the timeline keeps (a longer delay is a stall: predict no further)."""


class CommandTimeline:
    """The commands written and which of them the device had not applied at the sample.

    Args:
        assumed_delay: the latest commands taken as pending at a fresh sample when the
            device does not echo what it held.
    """

    def __init__(self, assumed_delay: int = 0) -> None:
        self.assumed_delay = assumed_delay
        self.sent: deque[tuple[int, np.ndarray]] = deque(maxlen=MAX_DELAY)
        self.pending: list[np.ndarray] = []
        """The commands still to be applied after the newest sample, oldest first."""

    def written(self, sequence: int, command: np.ndarray) -> None:
        """The runner wrote ``command`` as packet ``sequence``: pending until echoed."""
        self.sent.append((sequence, command))
        if len(self.pending) < MAX_DELAY:
            self.pending.append(command)

    def assumed_held(self) -> np.ndarray | None:
        """Without an echo, the command taken as held before a fresh sample: the one
        written just before the ``assumed_delay`` latest (None: none written yet)."""
        index = len(self.sent) - 1 - self.assumed_delay
        return self.sent[index][1] if index >= 0 else None

    def fresh(self, applied_sequence: int | None) -> None:
        """A fresh sample that echoed ``applied_sequence`` (None: no echo)."""
        if applied_sequence is None:
            count = min(self.assumed_delay, len(self.sent))
            self.pending = [c for _, c in list(self.sent)[len(self.sent) - count :]]
        else:
            self.pending = [c for s, c in self.sent if newer(s, applied_sequence)]


class DelayPredictor:
    """x̂ after the pending commands, by the plant's model (module docstring).

    Args:
        plant: the model (a :class:`~softmpc.model.plant.Plant` or CurvatureDynamics).
        dt: the control period Δt [s], the time each pending command is held.
        integrator: the integrator's name (None: the simulation's default for ``plant``).
    """

    def __init__(self, plant: Plant | object, dt: float, integrator: str | None = None) -> None:
        self.plant = as_plant(plant)
        self.dt = positive(dt, "dt", "s")
        n = self.plant.n
        x0 = self.plant.initial_state(np.zeros(n), np.zeros(n))
        name = integrator or default_integrator(self.plant, self.dt, np.zeros(n))
        self._stepper = integrator_class(name)(self.plant, self.dt, None, x0)
        self._compiled = self.plant.compiled()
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
        if self._compiled is not None:
            core, actuator = self._compiled
            for u in commands:
                state, status, _, _, _ = core.advance_exprb43(
                    state, u, self.dt, 1, 1.0, 1, Q_BOUND, DQ_BOUND, actuator
                )
                if status not in (PeriodStatus.OK, PeriodStatus.ABOVE_TOLERANCE):
                    self.failures += 1
                    return x
            return state
        try:
            for j, u in enumerate(commands):
                state = self._stepper.advance(state, u, t + j * self.dt, None)
        except SimulationDiverged:
            self.failures += 1
            return x
        return state
