"""The measured input replayed into a model: the open-loop simulation a fit compares.

The input of each sample is held until the next (zero-order hold, as a controller's
command is in :func:`softmpc.simulate`), shifted by the delay d: with d = (k + f) Δt, the
command held over [t_j, t_j+1) is (1 − f) u_{j−k} + f u_{j−k−1} (the mean over the period
of the exactly delayed hold, so the simulated curvature is continuous in d; exact when d is
a whole number of periods), with u = 0 before the record starts. The model is
:func:`softmpc.simulate` itself (its default integrator, the compiled fast path for an
ideal-torque arm), run from the record's first measured state.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from softmpc.errors import SimulationDiverged
from softmpc.ident.data import Record
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.sim.loop import simulate

__all__ = ["InputReplay", "delayed_input", "initial_state", "simulate_record"]

INITIAL_WINDOW = 7
"""Samples of the local quadratic fit that estimates a record's initial state."""

DIVERGED_RESIDUAL = 10.0
"""The residual [rad] every sample gets when a trial parameter makes the model diverge."""


class InputReplay:
    """A "controller" that returns the recorded input of the current period.

    Args:
        u: the input held over each period, shape (N, m).
        dt: the period [s].
    """

    def __init__(self, u: np.ndarray, dt: float) -> None:
        self.u = u
        self.dt = dt
        self._last = u.shape[0] - 1

    def reset(self) -> None:
        """Nothing to reset: the replay has no state."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        """The input held from t [s] (the sample index is t / Δt, rounded)."""
        k = min(int(t / self.dt + 0.5), self._last)
        result: np.ndarray = self.u[k]
        return result


def delayed_input(u: np.ndarray, delay: float, dt: float) -> np.ndarray:
    """The held input shifted by ``delay`` [s] (module docstring), shape as ``u``."""
    if delay <= 0.0:
        return u
    periods = delay / dt
    k = math.floor(periods)
    f = periods - k
    padded = np.vstack((np.zeros((k + 1, u.shape[1])), u))
    n = u.shape[0]
    later = padded[1 : n + 1]  # u_{j-k}
    earlier = padded[:n]  # u_{j-k-1}
    result: np.ndarray = (1.0 - f) * later + f * earlier
    return result


def initial_state(record: Record) -> tuple[np.ndarray, np.ndarray]:
    """(q0 [rad], q̇0 [rad/s]) at the record's start: a quadratic fitted to its first samples.

    The fit takes some of the measurement noise out of q0 over a window short enough
    (:data:`INITIAL_WINDOW` samples) for a moving arm; q̇0 is the first measured rate
    where the data have one, else the quadratic's slope.
    """
    window = min(INITIAL_WINDOW, record.t.shape[0])
    tau = record.t[:window] - record.t[0]
    degree = 2 if window >= 5 else 1
    coef = np.polynomial.polynomial.polyfit(tau, record.q[:window], degree)
    q0 = coef[0]
    if record.dq is not None:
        dq0 = record.dq[0]
    else:
        dq0 = coef[1]
    return np.asarray(q0, dtype=float), np.asarray(dq0, dtype=float)


def simulate_record(
    arm: SoftArm,
    record: Record,
    offset: np.ndarray,
    delay: float,
    backend: str = "auto",
) -> np.ndarray | None:
    """The model's curvature at the record's samples, shape (N, n) [rad], or None on divergence.

    Args:
        arm: the model (its actuator's own delay is replaced by ``delay``).
        record: the measured input and initial state.
        offset: added to every input, shape (m,).
        delay: the input's delay [s], >= 0.
        backend: the dynamics backend (``"auto"``, ``"compiled"``, ``"numpy"``).
    """
    actuator = arm.actuator
    if isinstance(actuator, PressureLag) and actuator.delay:
        actuator = dataclasses.replace(actuator, delay=0.0)
    model = SoftArm(segments=arm.segments, gravity=arm.gravity, actuator=actuator)
    plant = Plant(CurvatureDynamics(model, backend=backend))
    dt = record.period
    u = delayed_input(record.u + offset, delay, dt)
    q0, dq0 = initial_state(record)
    n_periods = record.t.shape[0] - 1
    zero = np.zeros(arm.n_segments)
    try:
        result = simulate(
            plant,
            InputReplay(u, dt),
            lambda t: zero,
            t_final=n_periods * dt,
            control_dt=dt,
            q0=q0,
            dq0=dq0,
            max_wall_time=None,
        )
    except SimulationDiverged:
        return None
    return result.q
