"""The motion of a result as the viewer plays it: validated, and resampled to a frame rate.

Both the HTML replay (:mod:`softmpc.viz.replay`) and the live viewer
(:mod:`softmpc.viz.live`) read a result through :class:`ReplayTrajectory`, so a result is
checked once, the same way, whichever shows it.

For a run through pressure chambers (:class:`~softmpc.model.actuators.PressureLag`,
:class:`~softmpc.model.actuators.ValveChamber`) the trajectory also holds each segment's
gauge pressure, which the scene shows as the segment's colour: the chamber's pressure z,
or, for an ideal pressure source (a PressureLag without lag, no state), the command that
reaches it, clip(u(t − d), p_min, p_max); for antagonistic chambers the net p₁ − p₂.

For a run among obstacles (``result.contacts``, a
:class:`~softmpc.sim.result.ContactRecord`) it holds the obstacles and each contact pair's
force, point and activity (:class:`ReplayContacts`), which the scene draws as the
obstacles and the force arrows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from softmpc._validation import as_matrix, as_vector
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.actuators import Actuator, PressureLag, ValveChamber
from softmpc.model.arm import SoftArm
from softmpc.viz.environment import check_obstacles

__all__ = ["ReplayContacts", "ReplayTrajectory"]


@dataclass(frozen=True)
class ReplayContacts:
    """The contacts of a run, as the viewer draws them: the obstacles and each pair's force.

    Attributes:
        environment: the fixed obstacles (Plane, Sphere, Cylinder, Box), in the arm's frame.
        force: each pair's force on the arm, world frame, shape (N+1, k, 3), [N].
        point: each pair's contact point, shape (N+1, k, 3), [m] (meaningful where active).
        active: whether each pair touches, shape (N+1, k), bool.
        objects: each free object's pose, shape (N+1, m, 3) in a planar world (x [m], y
            [m], θ [rad]: its centre in the arm's plane and its turn about z from its start)
            or (N+1, m, 7) in a spatial one (its centre [m] and the unit quaternion (w, x,
            y, z) of its rotation); the last m items of ``environment`` are their shapes
            where they started. None: no free objects.
    """

    environment: tuple[Any, ...]
    force: np.ndarray
    point: np.ndarray
    active: np.ndarray
    objects: np.ndarray | None = None

    @classmethod
    def from_record(cls, record: Any, samples: int) -> ReplayContacts:
        """Read a :class:`~softmpc.sim.result.ContactRecord` of ``samples`` samples.

        Raises:
            SoftMPCTypeError: ``record`` lacks ``force``, ``point``, ``active`` or
                ``environment``, or an obstacle is not a Plane, Sphere, Cylinder or Box.
            ShapeError: an array does not have the shapes above for N+1 = ``samples``.
            InvalidParameterError: a force or a point that is not finite.
        """
        for name in ("force", "point", "active", "environment"):
            if not hasattr(record, name):
                raise SoftMPCTypeError(
                    f"result.contacts must have attribute {name!r} (a ContactRecord), "
                    f"got {type(record).__name__}"
                )
        force = np.asarray(record.force, dtype=float)
        point = np.asarray(record.point, dtype=float)
        active = np.asarray(record.active)
        k = force.shape[1] if force.ndim == 3 else -1
        for name, value, expected, shape in (
            ("force", force, "(N+1, k, 3)", (samples, k, 3)),
            ("point", point, "(N+1, k, 3)", (samples, k, 3)),
            ("active", active, "(N+1, k)", (samples, k)),
        ):
            if value.shape != shape:
                raise ShapeError(
                    f"result.contacts.{name} must have shape {expected} with N+1 = {samples} "
                    f"(the samples of result.t) and k the pairs of result.contacts.force, "
                    f"got {value.shape}"
                )
        if not (np.all(np.isfinite(force)) and np.all(np.isfinite(point))):
            raise InvalidParameterError(
                "result.contacts.force and result.contacts.point must be finite, got NaN or inf"
            )
        environment = check_obstacles(record.environment, "result.contacts.environment")
        objects = getattr(record, "objects", None)
        if objects is not None:
            objects = np.asarray(objects, dtype=float)
            m = objects.shape[1] if objects.ndim == 3 else -1
            width = objects.shape[2] if objects.ndim == 3 else -1
            if (
                objects.shape != (samples, m, width)
                or width not in (3, 7)
                or not 1 <= m <= len(environment)
            ):
                raise ShapeError(
                    f"result.contacts.objects must have shape (N+1, m, 3) (planar poses) or "
                    f"(N+1, m, 7) (spatial ones) with N+1 = {samples} and 1 <= m <= "
                    f"{len(environment)} (the obstacles and objects of "
                    f"result.contacts.environment), got {objects.shape}"
                )
            if not np.all(np.isfinite(objects)):
                raise InvalidParameterError(
                    "result.contacts.objects must be finite, got NaN or inf"
                )
        return cls(environment, force, point, active.astype(bool), objects)

    @property
    def n_pairs(self) -> int:
        """Number of contact pairs k."""
        return int(self.force.shape[1])

    @property
    def n_moving(self) -> int:
        """Number of free objects m (the last m items of ``environment``)."""
        return 0 if self.objects is None else int(self.objects.shape[1])

    def objects_at(self, t: np.ndarray, times: np.ndarray) -> np.ndarray | None:
        """The free objects' poses at ``times`` (m,) [s], linear between the samples at
        ``t`` (N+1,) [s] (a spatial pose's quaternion normalised after): shape
        (m_times, m, 3) or (m_times, m, 7), or None without free objects."""
        if self.objects is None:
            return None
        flat = self.objects.reshape(self.objects.shape[0], -1)
        out = np.column_stack([np.interp(times, t, flat[:, i]) for i in range(flat.shape[1])])
        poses = out.reshape(times.shape[0], *self.objects.shape[1:])
        if poses.shape[2] == 7:
            poses[..., 3:] /= np.linalg.norm(poses[..., 3:], axis=2, keepdims=True)
        return poses

    def at(self, t: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pairs at ``times`` (m,) [s], from samples at ``t`` (N+1,) [s].

        A pair is active at a time where its nearest sample is; its force and point are
        interpolated linearly between the two samples around that time where both are
        active, and are the nearest sample's otherwise (a point is meaningless where the
        pair was inactive, so it is never mixed in).

        Returns:
            (force (m, k, 3) [N], point (m, k, 3) [m], active (m, k) bool).
        """
        right = np.clip(np.searchsorted(t, times, side="right"), 1, t.shape[0] - 1)
        left = right - 1
        weight = np.clip((times - t[left]) / (t[right] - t[left]), 0.0, 1.0)
        nearest = np.where(weight < 0.5, left, right)
        active = self.active[nearest]
        both = self.active[left] & self.active[right]
        w = np.where(both, weight[:, None], np.where(nearest == right, 1.0, 0.0)[:, None])

        def blend(values: np.ndarray) -> np.ndarray:
            out: np.ndarray = (1.0 - w[..., None]) * values[left] + w[..., None] * values[right]
            return out

        return blend(self.force), blend(self.point), active


@dataclass(frozen=True)
class ReplayTrajectory:
    """The validated motion of a result: times, bending angles and (optionally) reference.

    Attributes:
        t: sample times, strictly increasing, shape (N+1,), [s].
        q: bending angles, shape (N+1, n), [rad].
        q_ref: reference bending angles, shape (N+1, n), [rad], or None.
        pressure: each segment's gauge pressure (net p₁ − p₂ for antagonistic chambers,
            the most-filled chamber's for chambers at angles around a spatial segment),
            shape (N+1, n), [Pa], or None (an ideal torque input: no pressure to show).
        full_scale: the pressure each segment's colour saturates at, shape (n,), [Pa]
            (> 0): p_max for one-sided chambers (max(|p_min|, |p_max|)), p_max − p_min
            for antagonistic ones, the supply pressure for a valve; None with
            ``pressure``.
        two_sided: whether the pressure can be negative (antagonistic chambers, or a
            p_min below the atmosphere), so its colour map has two sides.
        contacts: the obstacles and the contact forces of a run among obstacles, or None
            (free space).
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None
    pressure: np.ndarray | None = None
    full_scale: np.ndarray | None = None
    two_sided: bool = False
    contacts: ReplayContacts | None = None

    @classmethod
    def from_result(
        cls, result: Any, arm: SoftArm, actuator: Actuator | None = None
    ) -> ReplayTrajectory:
        """Read ``result.t``, ``result.q``, (if present) ``result.q_ref``, the pressures and
        the contacts (``result.contacts``, None or absent in free space).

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
        shape = (t.shape[0], arm.n_coordinates)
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
        record = getattr(result, "contacts", None)
        contacts = None if record is None else ReplayContacts.from_record(record, t.shape[0])
        if pressures is None:
            return cls(t=t, q=q, q_ref=q_ref, contacts=contacts)
        pressure, full_scale, two_sided = pressures
        return cls(
            t, q, q_ref, pressure=pressure, full_scale=full_scale, two_sided=two_sided,
            contacts=contacts,
        )  # fmt: skip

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

    def contacts_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """:meth:`ReplayContacts.at` of :attr:`contacts` at ``times`` [s] (m,), or None."""
        return None if self.contacts is None else self.contacts.at(self.t, times)

    def objects_at(self, times: np.ndarray) -> np.ndarray | None:
        """:meth:`ReplayContacts.objects_at` at ``times`` [s] (m,), or None (no free objects)."""
        return None if self.contacts is None else self.contacts.objects_at(self.t, times)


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
    chambers = actuator.chamber_map
    if chambers is not None:  # k chambers at angles per segment: the most-filled one's
        _, _, p_min, p_max = actuator.static_map_parameters()
        low = np.broadcast_to(np.asarray(p_min, dtype=float), (n * chambers.k,))
        high = np.broadcast_to(np.asarray(p_max, dtype=float), (n * chambers.k,))
        scale = np.maximum(np.abs(low), np.abs(high)).reshape(n, chambers.k).max(axis=1)
        return p.reshape(-1, n, chambers.k).max(axis=2), scale, bool(np.any(low < 0.0))
    low = np.broadcast_to(np.asarray(actuator.p_min, dtype=float), (n,))
    high = np.broadcast_to(np.asarray(actuator.p_max, dtype=float), (n,))
    if actuator.antagonistic:
        return p[:, :n] - p[:, n:], high - low, True
    return p, np.maximum(np.abs(low), np.abs(high)), bool(np.any(low < 0.0))
