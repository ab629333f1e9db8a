"""Data for identification tutorials and tests: a stabilising controller on a rich reference.

:func:`excite` runs a registered controller (the paper's MPC by default; through the
static inverse of the chambers' map for a PressureLag arm) on a reference rich in
frequencies and returns the run with Gaussian noise of standard deviation σ added to the
recorded curvature q (the rates q̇ and the inputs stay as simulated). Signals, per
coordinate i = 0..n−1 (a planar arm's segments; a spatial arm's bx, by[, e] of each
segment, the elongation's at :data:`~softmpc.model.layout.ELONGATION_SCALE` of the size)
with amplitude A [rad] around the offset q̄ [rad]:

- ``chirp``: q̄ + A sin(φ(t) + iπ/2), the frequency swept exponentially from f_min to
  f_max [Hz] over the record;
- ``multisine``: q̄ + A Σ_k sin(2π f_k t + φ_ik) / max|Σ|, 12 frequencies f_k log-spaced in
  [f_min, f_max] with Schroeder phases shifted per segment;
- ``steps``: q̄ + A · (levels drawn uniformly in [−1, 1], held 0.2-0.8 s, each step a
  ramp over :data:`STEP_TIME`), seeded.

Each fades in from q = 0 over the first :data:`FADE_IN` seconds (``fade_in``, a
smoothstep), so the record starts at rest; with ``fade_in = 0`` the reference starts at
its first value (the offset q̄ for the chirp's first segment and the multisine) while the
arm starts straight and at rest: a record that starts with a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from softmpc._validation import as_real, non_negative, non_negative_int, positive
from softmpc.controllers import CONTROLLERS
from softmpc.controllers.inverse_actuator import InverseActuator
from softmpc.controllers.registry import require_torque_input
from softmpc.errors import InvalidParameterError
from softmpc.model.actuators import PressureLag, Tendons
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.layout import CoordinateLayout
from softmpc.model.plant import Plant
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult

__all__ = ["SIGNALS", "ExcitationReference", "excitation", "excite", "excite_reference"]

SIGNALS = ("chirp", "multisine", "steps")
"""The reference signals :func:`excite` offers."""

_TONES = 12

STEP_TIME = 0.05
"""Each step of ``steps`` is a smooth transition over this time [s] (a moving average of
the held levels), so the stabilising controller is not asked for an impulse."""

FADE_IN = 1.0
"""The reference fades in from 0 over this time [s] (a smoothstep), so the record starts at
rest as a measurement should."""


@dataclass(frozen=True)
class ExcitationReference:
    """q_d(t) sampled from a precomputed table (linear interpolation), picklable.

    Attributes:
        t: table times, shape (K,), [s].
        q: table values, shape (K, n), [rad].
    """

    t: np.ndarray
    q: np.ndarray

    def __call__(self, t: float) -> np.ndarray:
        """q_d(t), shape (n,), [rad]."""
        return np.array([np.interp(t, self.t, column) for column in self.q.T])


def _smoothed(values: np.ndarray, width: int) -> np.ndarray:
    """A centred moving average over ``width`` samples (edges held)."""
    if width <= 1:
        return values
    padded = np.concatenate((np.full(width, values[0]), values, np.full(width, values[-1])))
    kernel = np.ones(width) / width
    result: np.ndarray = np.convolve(padded, kernel, mode="same")[width:-width]
    return result


def excitation(
    signal: str,
    n: int,
    t_final: float,
    *,
    amplitude: float = 0.25,
    offset: float = 0.2,
    f_min: float = 0.1,
    f_max: float = 4.0,
    seed: int = 0,
    dt: float = 1e-3,
    fade_in: float = FADE_IN,
) -> ExcitationReference:
    """The reference of ``signal`` for ``n`` coordinates (module docstring).

    Raises:
        InvalidParameterError: an unknown signal, f_max <= f_min, non-positive times, a
            negative fade-in.
    """
    if signal not in SIGNALS:
        raise InvalidParameterError(f"signal must be one of {', '.join(SIGNALS)}, got {signal!r}")
    positive(t_final, "t_final", "s")
    positive(dt, "dt", "s")
    amplitude, offset = positive(amplitude, "amplitude", "rad"), as_real(offset, "offset")
    lo, hi = positive(f_min, "f_min", "Hz"), positive(f_max, "f_max", "Hz")
    if hi <= lo:
        raise InvalidParameterError(f"f_max must be > f_min = {lo} Hz, got {hi} Hz")
    t = np.arange(round(t_final / dt) + 1) * dt
    q = np.empty((t.shape[0], n))
    rng = np.random.default_rng(non_negative_int(seed, "seed"))
    if signal == "chirp":
        rate = math.log(hi / lo) / t_final
        phase = 2.0 * math.pi * lo * np.expm1(rate * t) / rate
        for i in range(n):
            q[:, i] = np.sin(phase + i * math.pi / 2.0)
    elif signal == "multisine":
        freqs = np.geomspace(lo, hi, _TONES)
        k = np.arange(1, _TONES + 1)
        for i in range(n):
            phases = -math.pi * k * (k - 1) / _TONES + 2.0 * math.pi * i / (n + 1)
            wave = np.sin(2.0 * math.pi * np.outer(t, freqs) + phases).sum(axis=1)
            q[:, i] = wave / np.abs(wave).max()
    else:
        for i in range(n):
            edges = [0.0]
            while edges[-1] < t_final:
                edges.append(edges[-1] + rng.uniform(0.2, 0.8))
            levels = rng.uniform(-1.0, 1.0, len(edges))
            held = levels[np.searchsorted(edges, t, side="right") - 1]
            q[:, i] = _smoothed(held, round(STEP_TIME / dt))
    span = min(non_negative(fade_in, "fade_in", "s"), t_final)
    ramp = np.clip(t / span, 0.0, 1.0) if span > 0.0 else np.ones_like(t)
    fade = ramp * ramp * (3.0 - 2.0 * ramp)  # smoothstep: starts at rest, no jump
    return ExcitationReference(t, fade[:, None] * (offset + amplitude * q))


def excite_reference(
    signal: str, arm: SoftArm, t_final: float, **options: Any
) -> ExcitationReference:
    """:func:`excitation` on every coordinate of ``arm`` (a spatial arm's elongation columns
    scaled by :data:`~softmpc.model.layout.ELONGATION_SCALE`); ``options`` as
    :func:`excitation`'s."""
    reference = excitation(signal, arm.n_coordinates, t_final, **options)
    if not arm.is_spatial:
        return reference
    scale = CoordinateLayout([arm], [""]).motion_scale
    return ExcitationReference(reference.t, reference.q * scale)


def excite(
    arm: SoftArm,
    signal: str = "steps",
    t_final: float = 10.0,
    *,
    noise: float = 1e-3,
    seed: int = 0,
    control_dt: float = 1e-3,
    controller: str = "mpc",
    amplitude: float = 0.25,
    offset: float = 0.2,
    f_min: float = 0.1,
    f_max: float = 4.0,
    fade_in: float = FADE_IN,
) -> SimulationResult:
    """A run of ``arm`` under a stabilising controller on an exciting reference, q noisy.

    Args:
        arm: the arm (ideal torque, or PressureLag chambers; a spatial arm: torques on
            every coordinate).
        signal: ``"steps"``, ``"chirp"`` or ``"multisine"`` (module docstring); steps
            accelerate the arm most, which the masses need (docs/identification.md).
        t_final: duration [s].
        noise: standard deviation σ of the noise added to q [rad] (0: none).
        seed: seed of the noise and of the steps.
        control_dt: the control (and sampling) period [s].
        controller: a registered torque controller (``mpc``, ``pid``, ...).
        amplitude: the reference's amplitude A [rad].
        offset: the reference's mean q̄ [rad].
        f_min: the lowest frequency of chirp and multisine [Hz].
        f_max: the highest frequency [Hz].
        fade_in: the reference fades in from 0 over this time [s]; 0: it starts at its
            first value, a step from rest (a record that starts with a step).

    Returns:
        The run, its ``q`` with the noise added.

    Raises:
        InvalidParameterError: bad options, an unknown controller or signal, an arm with
            an actuator other than PressureLag or Tendons.
        SimulationDiverged, ControllerError: from :func:`softmpc.simulate`.
    """
    sigma = non_negative(noise, "noise", "rad")
    reference = excite_reference(
        signal,
        arm,
        t_final,
        amplitude=amplitude,
        offset=offset,
        f_min=f_min,
        f_max=f_max,
        seed=seed,
        dt=control_dt,
        fade_in=fade_in,
    )
    if not isinstance(arm.actuator, PressureLag | Tendons | None):
        require_torque_input(arm)
    dyn = CurvatureDynamics(arm)
    plant = Plant(dyn)
    ctrl = CONTROLLERS.build(controller, dyn, dt=control_dt)
    if arm.actuator is not None:
        ctrl = InverseActuator(ctrl, plant)
    result = simulate(plant, ctrl, reference, t_final, control_dt=control_dt)
    rng = np.random.default_rng(non_negative_int(seed, "seed"))
    return replace(result, q=result.q + sigma * rng.standard_normal(result.q.shape))
