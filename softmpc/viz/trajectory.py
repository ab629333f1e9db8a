"""The motion of a result as the viewer plays it: validated, and resampled to a frame rate.

Both the HTML replay (:mod:`softmpc.viz.replay`) and the live viewer
(:mod:`softmpc.viz.live`) read a result through :class:`ReplayTrajectory`, so a result is
checked once, the same way, whichever shows it.

For a run through pressure chambers (:class:`~softmpc.model.actuators.PressureLag`,
:class:`~softmpc.model.actuators.ValveChamber`) the trajectory also holds each segment's
gauge pressure, which the scene shows as the segment's colour: the chamber's pressure z,
or, for an ideal pressure source (a PressureLag without lag, no state), the command that
reaches it, clip(u(t − d), p_min, p_max); for antagonistic chambers the net p₁ − p₂.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from softmpc._validation import as_matrix, as_vector
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators import Actuator, PressureLag, ValveChamber
from softmpc.model.arm import SoftArm

__all__ = ["ReplayTrajectory"]


@dataclass(frozen=True)
class ReplayTrajectory:
    """The validated motion of a result: times, bending angles and (optionally) reference.

    Attributes:
        t: sample times, strictly increasing, shape (N+1,), [s].
        q: bending angles, shape (N+1, n), [rad].
        q_ref: reference bending angles, shape (N+1, n), [rad], or None.
        pressure: each segment's gauge pressure (net p₁ − p₂ for antagonistic chambers),
            shape (N+1, n), [Pa], or None (an ideal torque input: no pressure to show).
        full_scale: the pressure each segment's colour saturates at, shape (n,), [Pa]
            (> 0): p_max for one-sided chambers (max(|p_min|, |p_max|)), p_max − p_min
            for antagonistic ones, the supply pressure for a valve; None with
            ``pressure``.
        two_sided: whether the pressure can be negative (antagonistic chambers, or a
            p_min below the atmosphere), so its colour map has two sides.
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None
    pressure: np.ndarray | None = None
    full_scale: np.ndarray | None = None
    two_sided: bool = False

    @classmethod
    def from_result(
        cls, result: Any, arm: SoftArm, actuator: Actuator | None = None
    ) -> ReplayTrajectory:
        """Read ``result.t``, ``result.q``, (if present) ``result.q_ref``, and the pressures.

        The pressures come from ``result.z`` (the chambers' state) or, for a PressureLag
        without lag, ``result.u`` (the commands, delayed by the actuator's ``delay`` as the
        loop delays them; with ``record_every`` > 1 the last recorded command before
        t − d); a result without them (``z`` and ``u`` None or absent), or an actuator that
        is not a PressureLag or ValveChamber, has none.

        Args:
            result: a :class:`~softmpc.sim.result.SimulationResult` or any object with the
                attributes ``t`` (N+1,) and ``q`` (N+1, n), and optionally ``q_ref``,
                ``z`` and ``u``.
            arm: the arm the result belongs to (fixes n).
            actuator: the actuator the run was driven through (None: the arm's own,
                ``arm.actuator``).

        Raises:
            SoftMPCTypeError: ``result`` lacks ``t`` or ``q``; ``actuator`` is not one.
            ShapeError: an array has the wrong shape for the arm or the actuator.
            InvalidParameterError: fewer than two samples, or ``t`` not strictly increasing.
        """
        for name in ("t", "q"):
            if not hasattr(result, name):
                raise SoftMPCTypeError(
                    f"result must have attribute {name!r} (a SimulationResult), "
                    f"got {type(result).__name__}"
                )
        t = as_vector(result.t, "result.t")
        if t.shape[0] < 2:
            raise InvalidParameterError(
                f"result.t must hold at least 2 samples to replay, got {t.shape[0]}"
            )
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise InvalidParameterError(
                f"result.t must be strictly increasing, got t[{k}]={t[k]!r} and "
                f"t[{k + 1}]={t[k + 1]!r}"
            )
        shape = (t.shape[0], arm.n_segments)
        q = as_matrix(result.q, "result.q", shape)
        q_ref_raw = getattr(result, "q_ref", None)
        q_ref = None if q_ref_raw is None else as_matrix(q_ref_raw, "result.q_ref", shape)
        if actuator is not None and not isinstance(actuator, Actuator):
            raise SoftMPCTypeError(
                f"actuator must implement the Actuator protocol or be None, got "
                f"{type(actuator).__name__}"
            )
        chambers = arm.actuator if actuator is None else actuator.for_segments(arm.n_segments)
        branches = sum(len(s.viscoelastic) for s in arm.segments)
        pressures = _segment_pressures(result, chambers, t, arm.n_segments, branches)
        if pressures is None:
            return cls(t=t, q=q, q_ref=q_ref)
        pressure, full_scale, two_sided = pressures
        return cls(t, q, q_ref, pressure=pressure, full_scale=full_scale, two_sided=two_sided)

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` [s]."""
        return float(self.t[-1] - self.t[0])

    def resampled(self, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Evenly spaced frames spanning the whole result, about ``fps`` per second.

        The frame spacing is duration / (m - 1) with m = ceil(duration·fps) + 1, so the
        first and last frames are the first and last samples and the spacing is at most
        1/fps (exactly 1/fps when duration·fps is an integer).

        Returns:
            (times (m,) [s], q (m, n) [rad], q_ref (m, n) [rad] or None), by linear
            interpolation of the samples.
        """
        m = math.ceil(self.duration * fps - 1e-9) + 1
        times = np.linspace(self.t[0], self.t[-1], max(m, 2))

        def interp(values: np.ndarray) -> np.ndarray:
            return np.column_stack(
                [np.interp(times, self.t, values[:, i]) for i in range(values.shape[1])]
            )

        q_ref = None if self.q_ref is None else interp(self.q_ref)
        return times, interp(self.q), q_ref

    @property
    def load(self) -> np.ndarray | None:
        """Each segment's pressure over its full scale, clipped to [−1, 1], shape (N+1, n).

        None without pressures. Negative for a net pressure towards negative bending (the
        second chamber of an antagonistic pair) or below the atmosphere.
        """
        if self.pressure is None or self.full_scale is None:
            return None
        return np.clip(self.pressure / self.full_scale, -1.0, 1.0)

    def load_at(self, times: np.ndarray) -> np.ndarray | None:
        """:attr:`load` at ``times`` [s] (m,), by linear interpolation: (m, n), or None."""
        load = self.load
        if load is None:
            return None
        return np.column_stack([np.interp(times, self.t, load[:, i]) for i in range(load.shape[1])])


def _recorded(result: Any, name: str, shape: tuple[int, int]) -> np.ndarray | None:
    """``result.<name>`` checked to ``shape``, or None when the result does not have it."""
    value = getattr(result, name, None)
    return None if value is None else as_matrix(value, f"result.{name}", shape)


def _actuator_state(
    result: Any, t: np.ndarray, actuator: Actuator, branches: int
) -> np.ndarray | None:
    """The actuator's state z_a at each sample: ``result.z``, checked to the actuator's
    states and the arm's ``branches`` viscoelastic states after them, without those."""
    z = _recorded(result, "z", (t.shape[0], actuator.n_states + branches))
    return None if z is None else z[:, : actuator.n_states]


def _segment_pressures(
    result: Any, actuator: Actuator | None, t: np.ndarray, n: int, branches: int = 0
) -> tuple[np.ndarray, np.ndarray, bool] | None:
    """(gauge pressure per segment (N+1, n) [Pa], full scale (n,) [Pa], two-sided), or None."""
    if isinstance(actuator, ValveChamber):
        z = _actuator_state(result, t, actuator, branches)
        scale = np.broadcast_to(np.asarray(actuator.supply_pressure, dtype=float), (n,))
        return None if z is None else (z, scale.copy(), False)
    if not isinstance(actuator, PressureLag):
        return None
    if actuator.instantaneous:
        u = _recorded(result, "u", (t.shape[0], actuator.n_inputs))
        if u is None:
            return None
        # The loop applies the command issued d earlier (zero before the first arrives);
        # the 1e-9 s absorbs the rounding of t - d onto a sample time.
        k = np.searchsorted(t, t - actuator.delay + 1e-9, side="right") - 1
        k[-1] = k[-2]  # the last sample keeps the last period's command (as the loop's τ does)
        arrived = np.where((k >= 0)[:, None], u[np.maximum(k, 0)], 0.0)
        p = actuator.pressure(np.zeros(0), arrived)  # clip(u, p_min, p_max), row by row
    else:
        z = _actuator_state(result, t, actuator, branches)
        if z is None:
            return None
        p = z
    low = np.broadcast_to(np.asarray(actuator.p_min, dtype=float), (n,))
    high = np.broadcast_to(np.asarray(actuator.p_max, dtype=float), (n,))
    if actuator.antagonistic:
        return p[:, :n] - p[:, n:], high - low, True
    return p, np.maximum(np.abs(low), np.abs(high)), bool(np.any(low < 0.0))
