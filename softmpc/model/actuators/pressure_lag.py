"""A pressure-commanded chamber per segment with first-order pressure dynamics.

Each chamber's gauge pressure p [Pa] follows its saturated command with separate
inflation and deflation time constants, and pushes its segment with a generalized torque
proportional to the pressure:

    p_cmd(t) = clip(u(t − d), p_min, p_max),
    ṗ = (p_cmd − p) / T,   T = T_up if p_cmd > p else T_down,
    τ = (g + g_q q) p                (one chamber per segment)
    τ = (g + g_q q) (p₁ − p₂)        (antagonistic: two chambers per segment)

with g [N·m/Pa] the effective area times the moment arm, g_q [N·m/(Pa·rad)] its change
with bending and d ≥ 0 [s] the transport delay of the command (the loop delays the command
by d, a whole number of control periods; :func:`softmpc.simulate`). With T_up = T_down = 0
the chambers are an ideal pressure source, p = p_cmd at once: no state, τ = (g + g_q q)
p_cmd. docs/actuation.md gives the defaults and their reasoning.

On a spatial arm (:meth:`PressureLag.for_arm`) each segment carries k chambers at the
angles ``chamber_angles`` around its section, ``chamber_radius`` from its backbone, and
τ = G p (:mod:`softmpc.model.actuators.chambers`, eqs. (S14)-(S15)) with g = A r the
torque per pressure of each chamber; the lag is the same per chamber.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from softmpc._validation import as_real
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.actuators.base import ActuatorJacobians, SegmentActuator
from softmpc.model.actuators.chambers import (
    ChamberMap,
    chambers_for_arm,
    checked_chambers,
    sized_again,
)
from softmpc.model.actuators.parameters import (
    SegmentValue,
    segment_array,
    segment_count,
    segment_parameter,
)

__all__ = ["PressureLag"]


@dataclass(frozen=True)
class PressureLag(SegmentActuator):
    """Chamber pressures [Pa] that follow their commands with a first-order lag.

    Every parameter is a scalar (the same for every segment) or a sequence of one value
    per segment. The state z holds the chambers' gauge pressures [Pa] (0 at rest: the
    atmosphere); the command u holds their pressure commands [Pa], clipped to
    [p_min, p_max] by the valve. With ``antagonistic``, z and u hold the n chambers that
    bend the segments towards positive q, then the n that bend them back.

    Attributes:
        gain: torque per pressure g [N·m/Pa] (effective area × moment arm).
        gain_q: change of the gain with bending g_q [N·m/(Pa·rad)].
        p_min: lowest pressure command the valve gives [Pa] (gauge).
        p_max: highest pressure command the valve gives [Pa] (gauge), > p_min.
        tau_up: inflation time constant T_up [s], > 0 (or 0 with tau_down = 0: no lag).
        tau_down: deflation time constant T_down [s], > 0 (or 0 with tau_up = 0).
        delay: transport delay d of every command [s], >= 0 (the same for every chamber).
        antagonistic: two chambers per segment, τ = (g + g_q q)(p₁ − p₂) (planar).
        chamber_angles: a spatial segment's chamber angles α_i in its section [rad], the
            same for every segment (None: three at 0, 2π/3, 4π/3); see
            :func:`~softmpc.model.actuators.chambers.check_chamber_angles`.
        chamber_radius: a spatial segment's chambers' distance r from the backbone [m],
            > 0, scalar or per segment (None: half the segment's radius, by
            :meth:`for_arm`); the axial force of a chamber is (g / r) p (eq. (S15)).
        segment_layout: (length [m], coordinates) of each spatial segment, set by
            :meth:`for_arm` (empty: a planar arm's chambers).
        n: number of segments it is sized for (0: not yet sized, see
            :meth:`for_segments`).
    """

    gain: SegmentValue = 1e-6
    gain_q: SegmentValue = 0.0
    p_min: SegmentValue = 0.0
    p_max: SegmentValue = 150e3
    tau_up: SegmentValue = 0.03
    tau_down: SegmentValue = 0.05
    delay: float = 0.0
    antagonistic: bool = False
    chamber_angles: tuple[float, ...] | None = None
    chamber_radius: SegmentValue | None = None
    segment_layout: tuple[tuple[float, int], ...] = ()
    n: int = 0
    _arrays: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _instantaneous: bool = field(init=False, repr=False, compare=False)
    _map: ChamberMap | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.antagonistic, bool):
            raise SoftMPCTypeError(
                f"antagonistic must be a bool, got {type(self.antagonistic).__name__} "
                f"{self.antagonistic!r}"
            )
        n = segment_count(self.n, 0)
        checked = {
            "gain": segment_parameter(self.gain, "gain", n, "N·m/Pa"),
            "gain_q": segment_parameter(self.gain_q, "gain_q", n, "N·m/(Pa·rad)"),
            "p_min": segment_parameter(self.p_min, "p_min", n, "Pa"),
            "p_max": segment_parameter(self.p_max, "p_max", n, "Pa"),
            "tau_up": segment_parameter(self.tau_up, "tau_up", n, "s", minimum=0.0),
            "tau_down": segment_parameter(self.tau_down, "tau_down", n, "s", minimum=0.0),
        }
        delay = as_real(self.delay, "delay")
        if delay < 0.0:
            raise InvalidParameterError(f"delay must be >= 0 [s], got {delay!r}")
        object.__setattr__(self, "delay", delay)
        for name, value in checked.items():
            object.__setattr__(self, name, value)
        p_min, p_max = segment_array(checked["p_min"]), segment_array(checked["p_max"])
        if p_min.shape == p_max.shape or p_min.ndim == 0 or p_max.ndim == 0:
            if np.any(p_min >= p_max):
                raise InvalidParameterError(
                    f"p_min must be < p_max [Pa], got p_min = {p_min.tolist()} and "
                    f"p_max = {p_max.tolist()}"
                )
        constants = np.concatenate(
            [np.ravel(segment_array(checked[k])) for k in ("tau_up", "tau_down")]
        )
        if np.any(constants == 0.0) and np.any(constants > 0.0):
            raise InvalidParameterError(
                "tau_up and tau_down must be all > 0 [s] (a lag) or all 0 (an ideal pressure "
                f"source), got tau_up = {checked['tau_up']} and tau_down = {checked['tau_down']}"
            )
        arrays = tuple(segment_array(checked[k]) for k in checked)
        chambers = checked_chambers(self, n, arrays[0])
        if chambers is not None:
            if self.antagonistic or np.any(arrays[1] != 0.0):
                raise InvalidParameterError(
                    "antagonistic and gain_q are a planar segment's: a spatial segment's "
                    f"chambers are at chamber_angles with a constant gain, got antagonistic = "
                    f"{self.antagonistic} and gain_q = {checked['gain_q']}"
                )
            arrays = arrays[:2] + tuple(chambers.per_chamber(a) for a in arrays[2:])
        if self.antagonistic:  # both chambers of a segment share its parameters
            arrays = arrays[:2] + tuple(np.concatenate((a, a)) if a.ndim else a for a in arrays[2:])
        object.__setattr__(self, "_map", chambers)
        object.__setattr__(self, "_arrays", arrays)
        # Read at every evaluation of the plant: decided once.
        object.__setattr__(self, "_instantaneous", bool(np.all(arrays[4] == 0.0)))

    @property
    def chambers(self) -> int:
        """Chambers per segment: k at angles on a spatial arm, 2 if antagonistic, else 1."""
        if self._map is not None:
            return self._map.k
        return 2 if self.antagonistic else 1

    @property
    def chamber_map(self) -> ChamberMap | None:
        """The spatial chambers' map τ = G p (None for a planar arm's or unsized)."""
        return self._map

    @property
    def instantaneous(self) -> bool:
        """Whether the chambers have no lag (T_up = T_down = 0): p = p_cmd, no state."""
        return self._instantaneous

    @property
    def n_states(self) -> int:
        """One gauge pressure per chamber (none without a lag)."""
        return 0 if self.instantaneous else self.chambers * self.n

    @property
    def n_inputs(self) -> int:
        """One pressure command per chamber."""
        return self.chambers * self.n

    def for_segments(self, n: int) -> PressureLag:
        """These chambers for an arm of ``n`` segments (see :func:`segment_parameter`).

        On an actuator sized for a spatial arm (:meth:`for_arm`), itself when ``n`` is its
        number of segments or of its arm's coordinates.

        Raises:
            ShapeError, InvalidParameterError: a parameter of the wrong length; ``n`` < 1.
        """
        if self.segment_layout:
            return sized_again(self, n)
        return dataclasses.replace(self, n=segment_count(n, 1))

    def for_arm(self, arm: object) -> PressureLag:
        """These chambers sized for ``arm``: :meth:`for_segments` on a planar arm, k
        chambers per segment at ``chamber_angles`` on a spatial one.

        Raises:
            InvalidParameterError: chamber fields for a planar arm, or a parameter of the
                wrong length.
        """
        return chambers_for_arm(self, arm)

    def initial_state(self) -> np.ndarray:
        """Every chamber at the atmosphere: 0 Pa gauge, shape (n_states,)."""
        return np.zeros(self.n_states)

    def time_constants(self) -> tuple[np.ndarray, np.ndarray]:
        """(T_up, T_down) [s] per chamber, shape (n_inputs,) each (0 without a lag)."""
        size = self.n_inputs
        return (
            np.broadcast_to(self._arrays[4], (size,)).copy(),
            np.broadcast_to(self._arrays[5], (size,)).copy(),
        )

    def pressure(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The chambers' gauge pressures p [Pa]: z, or p_cmd without a lag."""
        return self.command(u) if self.instantaneous else z

    def pressure_map(self, q: np.ndarray) -> np.ndarray:
        """∂τ/∂p at q [N·m/Pa], shape (n_coordinates, n_inputs): diag(g + g_q q) (planar),
        [diag, −diag] (antagonistic) or the spatial chambers' G (eqs. (S14)-(S15))."""
        if self._map is not None:
            return self._map.matrix
        g = np.diag(np.broadcast_to(self._arrays[0] + self._arrays[1] * q, (self.n,)))
        return np.hstack((g, -g)) if self.antagonistic else g

    def static_map_parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(g [N·m/Pa], g_q [N·m/(Pa·rad)], p_min [Pa], p_max [Pa]) of τ = (g + g_q q) p.

        g and g_q per segment, the limits per chamber (scalars stay scalars, broadcast).
        """
        return self._arrays[0], self._arrays[1], self._arrays[2], self._arrays[3]

    def command_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_min, p_max) [Pa] per chamber, shape (n_inputs,) each: the commands are
        clipped to it."""
        size = self.n_inputs
        return (
            np.broadcast_to(self._arrays[2], (size,)).astype(float),
            np.broadcast_to(self._arrays[3], (size,)).astype(float),
        )

    def core_parameters(self) -> tuple[str, tuple[np.ndarray, ...]] | None:
        """These chambers as the compiled core drives them (``_dynamics_core.Actuator``).

        Returns:
            (``"pressure_lag"``, or ``"pressure_source"`` without a lag; (g [N·m/Pa],
            g_q [N·m/(Pa·rad)]) per segment, then (p_min [Pa], p_max [Pa], T_up [s],
            T_down [s]) per chamber), every array broadcast to its size. Chambers at angles
            around spatial segments give g and g_q empty and a seventh array, the chamber
            map G [N·m/Pa] (:meth:`pressure_map`) flattened row by row: τ = G p.

        Raises:
            InvalidParameterError: the actuator is not sized (``n = 0``, see
                :meth:`for_segments`).
        """
        n = segment_count(self.n, 1)
        kind = "pressure_source" if self.instantaneous else "pressure_lag"
        per_chamber = tuple(np.broadcast_to(a, (self.n_inputs,)).copy() for a in self._arrays[2:])
        if self._map is not None:
            empty = np.zeros(0)
            return kind, (empty, empty, *per_chamber, self._map.matrix.ravel().copy())
        per_segment = tuple(np.broadcast_to(a, (n,)).copy() for a in self._arrays[:2])
        return kind, per_segment + per_chamber

    def command(self, u: np.ndarray) -> np.ndarray:
        """The pressure the valve aims at, clip(u, p_min, p_max) [Pa], shape (n_inputs,)."""
        return np.clip(u, self._arrays[2], self._arrays[3])

    def state_derivative(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """ṗ = (p_cmd − p) / T [Pa/s] with T = T_up while inflating, else T_down."""
        if self.instantaneous:
            return np.zeros(0)
        error = self.command(u) - z
        return error / np.where(error > 0.0, self._arrays[4], self._arrays[5])

    def torque(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ = (g + g_q q) p, (g + g_q q)(p₁ − p₂) if antagonistic, or G p on a spatial
        arm (eqs. (S14)-(S15)) [N·m], shape (coordinates,)."""
        p = self.pressure(z, u)
        if self._map is not None:
            return self._map.torque(p)
        gain = self._arrays[0] + self._arrays[1] * q
        if self.antagonistic:
            return gain * (p[: self.n] - p[self.n :])
        return gain * p

    def jacobians(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> ActuatorJacobians:
        """The Jacobians of τ and ṗ, with the lag's branch (T_up or T_down) of this state.

        The clip's derivative is taken as 1 on the closed range [p_min, p_max] (a command
        at a bound still moves the pressure from inside), 0 outside it.
        """
        n, size = q.shape[0], self.n_inputs
        dtau_dp = np.zeros((n, size))
        if self._map is not None:  # τ = G p, G constant
            dtau_dp, dtau_dq = self._map.matrix.copy(), np.zeros((n, n))
            return self._lag_jacobians(n, dtau_dq, dtau_dp, z, u)
        gain = self._arrays[0] + self._arrays[1] * q
        p = self.pressure(z, u)
        slope = np.broadcast_to(self._arrays[1], (n,))
        if self.antagonistic:
            dtau_dp[:, :n] = np.diag(gain)
            dtau_dp[:, n:] = -np.diag(gain)
            dtau_dq = np.diag(slope * (p[:n] - p[n:]))
        else:
            dtau_dp[:, :n] = np.diag(gain)
            dtau_dq = np.diag(slope * p)
        return self._lag_jacobians(n, dtau_dq, dtau_dp, z, u)

    def _lag_jacobians(
        self, n: int, dtau_dq: np.ndarray, dtau_dp: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> ActuatorJacobians:
        """The Jacobians of :meth:`jacobians` from ∂τ/∂q and ∂τ/∂p (n coordinates)."""
        size = self.n_inputs
        inside = ((u >= self._arrays[2]) & (u <= self._arrays[3])).astype(float)
        if self.instantaneous:
            empty = np.zeros((0, n))
            return ActuatorJacobians(
                dtau_dq,
                np.zeros((n, 0)),
                dtau_dp * inside,
                empty,
                empty,
                np.zeros((0, 0)),
                np.zeros((0, size)),
            )
        error = self.command(u) - z
        lag = np.where(error > 0.0, self._arrays[4], self._arrays[5])
        zero = np.zeros((size, n))
        return ActuatorJacobians(
            dtau_dq,
            dtau_dp,
            np.zeros((n, size)),
            zero,
            zero.copy(),
            np.diag(-1.0 / lag),
            np.diag(inside / lag),
        )
