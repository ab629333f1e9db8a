"""The measured input replayed into a model: the open-loop simulation a fit compares.

The input of each sample is held until the next (zero-order hold, as a controller's
command is in :func:`softmpc.simulate`), shifted by the delay d: with d = (k + f) Δt, the
command held over [t_j, t_j+1) is (1 − f) u_{j−k} + f u_{j−k−1} (the mean over the period
of the exactly delayed hold, so the simulated curvature is continuous in d; exact when d is
a whole number of periods), with u = 0 before the record starts. The model is
:func:`softmpc.simulate` itself (its default integrator, the compiled fast path for an
ideal-torque arm, its wall-time budget), run from the stretch's initial state
(:mod:`softmpc.ident.initial_state`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from softmpc.errors import SimulationDiverged, SoftMPCError
from softmpc.ident.data import Record
from softmpc.ident.initial_state import InitialState
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.sim.loop import simulate
from softmpc.sim.sensitivity import FieldDifference, LinearField, rollout

__all__ = [
    "InputReplay",
    "delay_derivative",
    "delayed_input",
    "replay_plant",
    "rollout_record",
    "simulate_record",
]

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


def delay_derivative(u: np.ndarray, delay: float, dt: float) -> np.ndarray:
    """∂/∂d of :func:`delayed_input` at ``delay`` = d [s]: (u_{j−k−1} − u_{j−k}) / Δt, the
    derivative from above where d is a whole number of periods; shape as ``u``."""
    k = math.floor(max(delay, 0.0) / dt)
    padded = np.vstack((np.zeros((k + 1, u.shape[1])), u))
    n = u.shape[0]
    result: np.ndarray = (padded[:n] - padded[1 : n + 1]) / dt
    return result


def replay_plant(arm: SoftArm, backend: str = "auto") -> Plant:
    """The plant a record is replayed into: ``arm`` with its actuator's own delay removed
    (the replay shifts the input by the fitted delay instead, :func:`delayed_input`).

    Args:
        arm: the model.
        backend: the dynamics backend (``"auto"``, ``"compiled"``, ``"numpy"``).
    """
    actuator = arm.actuator
    if isinstance(actuator, PressureLag) and actuator.delay:
        actuator = dataclasses.replace(actuator, delay=0.0)
    model = SoftArm(segments=arm.segments, gravity=arm.gravity, actuator=actuator)
    return Plant(CurvatureDynamics(model, backend=backend))


def simulate_record(
    plant: Plant,
    record: Record,
    offset: np.ndarray,
    delay: float,
    state: InitialState,
    *,
    max_wall_time: float | None = None,
) -> np.ndarray:
    """The model's curvature at the record's samples, shape (N, n) [rad].

    Args:
        plant: the model (:func:`replay_plant`).
        record: the measured input.
        offset: added to every input, shape (m,).
        delay: the input's delay [s], >= 0.
        state: the initial state.
        max_wall_time: the simulation's wall-time budget [s] (None: none).

    Raises:
        SimulationDiverged: the model left the finite or physical range.
        RunTooLongError: the simulation would take longer than ``max_wall_time``.
        SoftMPCError: what else :func:`softmpc.simulate` refuses (e.g. an initial state
            whose mass matrix cannot be integrated), the message naming the record.
    """
    dt = record.period
    u = delayed_input(record.u + offset, delay, dt)
    n_periods = record.t.shape[0] - 1
    zero = np.zeros(plant.n)
    # A trial model (or an absurd input) may overflow: the loop's divergence check turns
    # the state it leaves into SimulationDiverged, which the fit handles.
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            result = simulate(
                plant,
                InputReplay(u, dt),
                lambda t: zero,
                t_final=n_periods * dt,
                control_dt=dt,
                q0=state.q,
                dq0=state.dq,
                z0=state.z,
                max_wall_time=max_wall_time,
            )
    except SimulationDiverged:
        raise
    except SoftMPCError as exc:
        raise type(exc)(
            f"replaying {record.source} (t = {record.t[0]:.6g}-{record.t[-1]:.6g} s, "
            f"{record.t.shape[0]} samples): {exc}"
        ) from exc
    return result.q


def rollout_record(
    plant: Plant,
    record: Record,
    offset: np.ndarray,
    delay: float,
    state: InitialState,
    *,
    s0: np.ndarray | None = None,
    du: np.ndarray | None = None,
    fields: Sequence[tuple[int, FieldDifference | LinearField]] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """The model's curvature at the record's samples by the implicit-midpoint rollout of
    :mod:`softmpc.sim.sensitivity` (the replay's input as :func:`simulate_record`'s), and
    its sensitivities.

    Args:
        plant: the model (:func:`replay_plant`; :func:`~softmpc.sim.sensitivity.supports`).
        record: the measured input.
        offset: added to every input, shape (m,).
        delay: the input's delay [s], >= 0.
        state: the initial state.
        s0: ∂x0/∂p, shape (nx, P) (None: no sensitivities).
        du: ∂u_k/∂p of the replayed input, shape (N − 1, m, P) (None: zero).
        fields: (column, field) of each parameter of the model.

    Returns:
        (q (N, n) [rad], ∂q/∂p (N, n, P)).

    Raises:
        SimulationDiverged: the model diverged on the record.
    """
    u = delayed_input(record.u + offset, delay, record.period)[:-1]
    x0 = np.concatenate((state.q, state.dq, state.z))
    with np.errstate(over="ignore", invalid="ignore"):
        x, S = rollout(plant, u, x0, record.period, s0=s0, du=du, fields=fields)
    return x[:, : plant.n], S[:, : plant.n]
