"""A chamber per segment filled and vented through a proportional valve (ISO 6358 flow).

The valve's command u ∈ [−1, 1] opens the chamber to the supply (u > 0) or to the
atmosphere (u < 0). The mass flow into the chamber follows ISO 6358 with sonic conductance
C and critical pressure ratio b, from the upstream pressure p_up to the downstream p_down:

    ṁ = |u| · C · ρ₀ · p_up · sqrt(T₀ / T) · φ(p_down / p_up),
    φ(r) = 1 for r ≤ b (choked),  φ(r) = sqrt(1 − ((r − b) / (1 − b))²) for r > b,

with ρ₀ = 1.185 kg/m³ and T₀ = 293.15 K (ISO 6358's reference), signed positive into the
chamber (air flows from the higher pressure to the lower, so the chamber is vented when it
is above the side it is open to and filled when below). The chamber is a polytropic gas
volume V(q) = V₀ + V_q · q at absolute pressure p:

    ṗ = (n / V) · (R T ṁ − p V̇),   V̇ = V_q · q̇,   R = 287 J/(kg·K),

n = 1 isothermal … 1.4 adiabatic. The state z is the gauge pressure p − p_atm [Pa], and
the generalized torque τ = g · (p − p_atm). docs/actuation.md gives the defaults and their
reasoning.

On a spatial arm (:meth:`ValveChamber.for_arm`) each segment carries k such chambers, each
behind its own valve, at the angles ``chamber_angles`` around its section and
``chamber_radius`` from its backbone: τ = G (p − p_atm) (eqs. (S14)-(S15),
:mod:`softmpc.model.actuators.chambers`), and chamber i's volume is V₀ + V_q s_i with
s_i = −(cos α_i, sin α_i) · b its own bending coordinate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from softmpc.errors import ControllerError, InvalidParameterError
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

__all__ = ["BENDING_RANGE", "GAS_CONSTANT", "ISO_DENSITY", "ISO_TEMPERATURE", "ValveChamber"]

GAS_CONSTANT = 287.0
"""Specific gas constant of air R [J/(kg·K)]."""

ISO_DENSITY = 1.185
"""ISO 6358's reference density of air ρ₀ [kg/m³]."""

ISO_TEMPERATURE = 293.15
"""ISO 6358's reference temperature T₀ [K]."""

BENDING_RANGE = 2.0 * math.pi
"""The bending angles |q| ≤ this [rad] over which the chamber's volume must stay > 0."""


@dataclass(frozen=True)
class ValveChamber(SegmentActuator):
    """One chamber per segment behind a proportional valve between supply and atmosphere.

    Every per-segment parameter is a scalar (the same for every segment) or a sequence of
    one value per segment. z holds the chambers' gauge pressures [Pa] (0 at rest: the
    atmosphere); u holds the valve openings, each in [−1, 1] (a command outside is refused
    by :meth:`check_command`, which :func:`softmpc.simulate` calls every control period).

    Attributes:
        gain: torque per gauge pressure g [N·m/Pa].
        conductance: the valve's sonic conductance C [m³/(s·Pa)], > 0.
        critical_ratio: the valve's critical pressure ratio b, in [0, 1).
        supply_pressure: the supply's gauge pressure [Pa], > 0.
        volume: the chamber's volume straight, V₀ [m³], > 0.
        volume_slope: the volume's change with bending V_q [m³/rad]; V(q) must stay > 0
            for |q| ≤ :data:`BENDING_RANGE`.
        polytropic_index: n, 1 (isothermal) to 1.4 (adiabatic).
        temperature: the gas temperature T [K], > 0.
        atmosphere: the atmosphere's absolute pressure [Pa], > 0.
        chamber_angles: a spatial segment's chamber angles [rad] (None: 0, 2π/3, 4π/3),
            as :class:`~softmpc.model.actuators.PressureLag`'s.
        chamber_radius: a spatial segment's chambers' distance from the backbone [m]
            (None: half the segment's radius, by :meth:`for_arm`).
        segment_layout: (length [m], coordinates) of each spatial segment, set by
            :meth:`for_arm` (empty: a planar arm's chambers).
        n: number of segments it is sized for (0: not yet sized, see
            :meth:`for_segments`).
    """

    gain: SegmentValue = 1e-6
    conductance: SegmentValue = 1e-9
    critical_ratio: SegmentValue = 0.4
    supply_pressure: SegmentValue = 250e3
    volume: SegmentValue = 8e-6
    volume_slope: SegmentValue = 0.0
    polytropic_index: SegmentValue = 1.0
    temperature: SegmentValue = ISO_TEMPERATURE
    atmosphere: SegmentValue = 101325.0
    chamber_angles: tuple[float, ...] | None = None
    chamber_radius: SegmentValue | None = None
    segment_layout: tuple[tuple[float, int], ...] = ()
    n: int = 0
    _arrays: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _map: ChamberMap | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = segment_count(self.n, 0)
        checked = {
            "gain": segment_parameter(self.gain, "gain", n, "N·m/Pa"),
            "conductance": segment_parameter(
                self.conductance, "conductance", n, "m³/(s·Pa)", minimum=0.0, strict=True
            ),
            "critical_ratio": segment_parameter(
                self.critical_ratio, "critical_ratio", n, "1", minimum=0.0
            ),
            "supply_pressure": segment_parameter(
                self.supply_pressure, "supply_pressure", n, "Pa, gauge", minimum=0.0, strict=True
            ),
            "volume": segment_parameter(self.volume, "volume", n, "m³", minimum=0.0, strict=True),
            "volume_slope": segment_parameter(self.volume_slope, "volume_slope", n, "m³/rad"),
            "polytropic_index": segment_parameter(
                self.polytropic_index, "polytropic_index", n, "1", minimum=1.0
            ),
            "temperature": segment_parameter(
                self.temperature, "temperature", n, "K", minimum=0.0, strict=True
            ),
            "atmosphere": segment_parameter(
                self.atmosphere, "atmosphere", n, "Pa", minimum=0.0, strict=True
            ),
        }
        for name, value in checked.items():
            object.__setattr__(self, name, value)
        arrays = {k: segment_array(v) for k, v in checked.items()}
        _at_most(arrays["critical_ratio"], 1.0, "critical_ratio", "1", strict=True)
        _at_most(arrays["polytropic_index"], 1.4, "polytropic_index", "1", strict=False)
        v0, vq = arrays["volume"], arrays["volume_slope"]
        if v0.shape == vq.shape or v0.ndim == 0 or vq.ndim == 0:
            smallest = v0 - np.abs(vq) * BENDING_RANGE
            if np.any(smallest <= 0.0):
                raise InvalidParameterError(
                    f"volume + volume_slope · q must stay > 0 [m³] for |q| <= 2π rad, got "
                    f"volume = {v0.tolist()} and volume_slope = {vq.tolist()} (smallest "
                    f"volume {smallest.tolist()} m³)"
                )
        chambers = checked_chambers(self, n, arrays["gain"])
        values = tuple(arrays.values())
        if chambers is not None:  # every chamber of a segment has its parameters
            values = values[:1] + tuple(chambers.per_chamber(a) for a in values[1:])
        object.__setattr__(self, "_arrays", values)
        object.__setattr__(self, "_map", chambers)

    @property
    def chambers(self) -> int:
        """Chambers per segment: k at angles on a spatial arm, else 1."""
        return 1 if self._map is None else self._map.k

    @property
    def chamber_map(self) -> ChamberMap | None:
        """The spatial chambers' map τ = G (p − p_atm) (None for a planar arm's)."""
        return self._map

    @property
    def n_states(self) -> int:
        """One gauge pressure per chamber."""
        return self.chambers * self.n

    @property
    def n_inputs(self) -> int:
        """One valve opening per chamber."""
        return self.chambers * self.n

    def for_segments(self, n: int) -> ValveChamber:
        """These valves for an arm of ``n`` segments (see :func:`segment_parameter`).

        Raises:
            ShapeError, InvalidParameterError: a parameter of the wrong length; ``n`` < 1.
        """
        if self.segment_layout:
            return sized_again(self, n)
        return dataclasses.replace(self, n=segment_count(n, 1))

    def for_arm(self, arm: object) -> ValveChamber:
        """These valves sized for ``arm``: :meth:`for_segments` on a planar arm, k chambers
        per segment at ``chamber_angles`` on a spatial one.

        Raises:
            InvalidParameterError: chamber fields for a planar arm, or a parameter of the
                wrong length.
        """
        return chambers_for_arm(self, arm)

    def initial_state(self) -> np.ndarray:
        """Every chamber at the atmosphere: 0 Pa gauge, shape (n_states,)."""
        return np.zeros(self.n_states)

    def chamber_coordinates(self, q: np.ndarray) -> np.ndarray:
        """Each chamber's bending coordinate [rad]: q (planar), s = −(cos α, sin α) · b."""
        return q if self._map is None else self._map.chamber_coordinates(q)

    def command_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) valve opening [-]: −1 (open to the atmosphere) and 1 (to the
        supply), shape (n_inputs,) each."""
        return np.full(self.n_inputs, -1.0), np.full(self.n_inputs, 1.0)

    def check_command(self, u: np.ndarray) -> None:
        """Refuse a valve opening outside [−1, 1].

        Raises:
            ControllerError: names the entry, the bound and the value.
        """
        bad = np.flatnonzero(np.abs(u) > 1.0)
        if bad.size:
            i = int(bad[0])
            raise ControllerError(f"valve command u[{i}] must be in [-1, 1], got {float(u[i])!r}")

    def volume_at(self, q: np.ndarray) -> np.ndarray:
        """V(q) = V₀ + V_q · q [m³] (spatial: V₀ + V_q s), shape (n_states,)."""
        return self._arrays[4] + self._arrays[5] * self.chamber_coordinates(q)

    def mass_flow(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ṁ into each chamber [kg/s] (ISO 6358, module docstring), shape (n,)."""
        supply = self._arrays[3] + self._arrays[8]
        other = np.where(u > 0.0, supply, self._arrays[8])
        flow, _ = self._unit_flow(z + self._arrays[8], other)
        result: np.ndarray = np.abs(u) * flow
        return result

    def _unit_flow(self, p: np.ndarray, other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ṁ at a full opening between the chamber (absolute p [Pa]) and the side ``other``
        [Pa] it is open to, and its derivative by p [kg/(s·Pa)].

        ∂φ/∂r = −x / (φ (1 − b)) inside the subsonic range; 0 where choked (x = 0), and
        where x = 1 (p = other: no flow, the slope infinite) it is taken as 0.
        """
        ratio = self._arrays[2]
        above = p > other
        upstream, downstream = np.maximum(other, p), np.minimum(other, p)
        r = downstream / upstream
        x_raw = (r - ratio) / (1.0 - ratio)
        x = np.clip(x_raw, 0.0, 1.0)
        phi = np.sqrt(1.0 - x * x)
        d_up = above.astype(float)
        dr_dp = ((1.0 - d_up) * upstream - downstream * d_up) / (upstream * upstream)
        inside = (x_raw > 0.0) & (x_raw < 1.0)
        dphi_dp = np.where(inside, -x / np.where(inside, phi, 1.0) * dr_dp / (1.0 - ratio), 0.0)
        scale = np.sign(other - p) * self._flow_scale()
        return scale * upstream * phi, scale * (d_up * phi + upstream * dphi_dp)

    def jacobians(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> ActuatorJacobians:
        """The Jacobians of τ = g z and ṗ (module docstring), every block diagonal.

        ∂ṁ/∂u = ±(the full-opening flow of the side u selects); at u = 0, where |u| has a
        kink, the mean of the two sides' slopes (what central differences give).
        """
        atmosphere = self._arrays[8]
        p = z + atmosphere
        fill, dfill = self._unit_flow(p, self._arrays[3] + atmosphere)
        vent, dvent = self._unit_flow(p, np.broadcast_to(atmosphere, p.shape))
        opening = np.abs(u)
        mdot = opening * np.where(u > 0.0, fill, vent)
        dmdot_dz = opening * np.where(u > 0.0, dfill, dvent)
        dmdot_du = np.where(u > 0.0, fill, np.where(u < 0.0, -vent, 0.5 * (fill - vent)))
        rt, index, slope = GAS_CONSTANT * self._arrays[7], self._arrays[6], self._arrays[5]
        volume = self.volume_at(q)
        ds = self.chamber_coordinates(dq)
        rate = rt * mdot - p * slope * ds
        n, nc = q.shape[0], self.n_states
        slope_n = np.broadcast_to(slope, (nc,))
        dzdot_ds = np.diag(-index * slope_n * rate / volume**2)
        dzdot_dds = np.diag(-index / volume * p * slope_n)
        if self._map is None:
            dtau_dz = np.diag(np.broadcast_to(self._arrays[0], (n,)).astype(float))
        else:  # ∂s/∂q = Sᵀ
            dtau_dz = self._map.matrix.copy()
            dzdot_ds = dzdot_ds @ self._map.directions.T
            dzdot_dds = dzdot_dds @ self._map.directions.T
        return ActuatorJacobians(
            np.zeros((n, n)),
            dtau_dz,
            np.zeros((n, nc)),
            dzdot_ds,
            dzdot_dds,
            np.diag(index / volume * (rt * dmdot_dz - slope_n * ds)),
            np.diag(index / volume * rt * dmdot_du),
        )

    def _flow_scale(self) -> np.ndarray:
        """C · ρ₀ · sqrt(T₀ / T) of the mass flow [kg/(s·Pa)] (module docstring)."""
        scale: np.ndarray = (
            self._arrays[1] * ISO_DENSITY * np.sqrt(ISO_TEMPERATURE / self._arrays[7])
        )
        return scale

    def core_parameters(self) -> tuple[str, tuple[np.ndarray, ...]] | None:
        """These valves and chambers as the compiled core drives them
        (``_dynamics_core.Actuator``), each array per segment.

        Returns:
            (``"valve_chamber"``; (g [N·m/Pa], C ρ₀ sqrt(T₀/T) [kg/(s·Pa)], b [1], the
            supply's absolute pressure [Pa], V₀ [m³], V_q [m³/rad], n [1], R T [J/kg], the
            atmosphere [Pa])), each per segment. Chambers at angles around spatial segments
            give g empty, the other eight per chamber and two arrays more, the chamber map
            G [N·m/Pa] and the chamber directions S, each flattened row by row: τ = G p,
            chamber i's bending coordinate s_i = S[:, i] · q.

        Raises:
            InvalidParameterError: the actuator is not sized (``n = 0``, see
                :meth:`for_segments`).
        """
        n = segment_count(self.n, 1)
        gain, _, ratio, supply, volume, slope, index, temperature, atmosphere = self._arrays
        values = (
            gain,
            self._flow_scale(),
            ratio,
            supply + atmosphere,
            volume,
            slope,
            index,
            GAS_CONSTANT * temperature,
            atmosphere,
        )
        if self._map is None:
            return "valve_chamber", tuple(np.broadcast_to(v, (n,)).copy() for v in values)
        chambers = self.n_states
        per_chamber = tuple(np.broadcast_to(v, (chambers,)).copy() for v in values[1:])
        matrices = (self._map.matrix.ravel().copy(), self._map.directions.ravel().copy())
        return "valve_chamber", (np.zeros(0), *per_chamber, *matrices)

    def chamber_mass(self, q: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The gas in each chamber, m = p V / (R T) [kg] (absolute p), shape (n_states,)."""
        p = z + self._arrays[8]
        return p * self.volume_at(q) / (GAS_CONSTANT * self._arrays[7])

    def state_derivative(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """ṗ = (n / V) (R T ṁ − p V̇) [Pa/s] (module docstring)."""
        p = z + self._arrays[8]
        dV = self._arrays[5] * self.chamber_coordinates(dq)
        rt_mdot = GAS_CONSTANT * self._arrays[7] * self.mass_flow(z, u)
        return self._arrays[6] / self.volume_at(q) * (rt_mdot - p * dV)

    def torque(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ = g · (p − p_atm), or G (p − p_atm) on a spatial arm [N·m], shape
        (coordinates,)."""
        if self._map is not None:
            return self._map.torque(z)
        return self._arrays[0] * z


def _at_most(value: np.ndarray, bound: float, name: str, unit: str, *, strict: bool) -> None:
    bad = value >= bound if strict else value > bound
    if np.any(bad):
        sign = "<" if strict else "<="
        raise InvalidParameterError(
            f"{name} must be {sign} {bound:g} [{unit}], got {value.tolist()}"
        )
