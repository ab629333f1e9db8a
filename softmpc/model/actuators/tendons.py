"""Tendons: cables routed along the arm at constant offsets, pulled by motors at the base.

Tendon j runs from its motor at the arm's base through the segments, at its offset d_ji in
segment i (along the backbone where d_ji = 0), and is anchored at the far end of the last
segment where its offset is not zero. Under PCC a fibre at
a constant offset from the backbone has the length

    ℓ_ji = L_i − d_ji q_i                       (planar, d_ji signed [m])
    ℓ_ji = L_i (1 + e_i) − r_jiᵀ b_i             (spatial, r_ji in the section [m])    (T1)

(an arc of angle θ at the radius of curvature less the offset), so that, written as
ℓ̇_j = −Σ_i G_jiᵀ q̇_i, the tendon's moment arms on segment i's coordinates are
G_ji = d_ji (planar) and G_ji = (r_ji, −L_i) (spatial, the last entry with elongation:
a pulled tendon compresses the segment).

**Friction (the capstan law).** Through a bent segment the tendon slides over its guides,
and its tension falls by e^(−μ θ_i) over the segment's wrap angle θ_i = |q_i| (|b_i|
spatial) in the direction it slides: from the motor towards the anchor while it is pulled
in, the other way while it is paid out. Which of the two holds is the tendon's friction
state σ_j ∈ [−1, 1], a Dahl model over its pull-in speed v_j = −ℓ̇_j:

    σ̇_j = (v_j − |v_j| σ_j) / δ                                                   (T2)

(δ the pre-sliding length [m]: after sliding δ one way σ is within e^(−1) of ±1; at rest
σ keeps its value, which is the hysteresis: the equilibrium depends on whether it was
reached pulling in or paying out). The tension at arc length s from the motor is
T_j exp(−μ σ_j Θ_j(s)), Θ_j the wrap angle up to s, and segment i feels the mean tension
over its length (the PCC virtual work of the tendon's tension on a uniform change of
curvature, ∫ T(s) δκ d ds = d δθ · mean(T)):

    τ = Σ_j T_j Σ_i c_ji G_ji,   c_ji = e^(−a Θ_j,i−1) (1 − e^(−a θ_i)) / (a θ_i)      (T3)

with a = μ σ_j and Θ_j,i−1 the wrap before segment i (c_ji = 1 without friction). It assumes the
tendon's guides hold it at its offset (no shortcutting of the arc), a wrap angle equal to
the backbone's, and no tendon stretch.

**Command and state.** The command u_j is tendon j's tension at its motor [N], clipped to
[0, ``tension_max``]: a cable can only pull (a slack tendon is tension 0, never a push).
With ``tau`` > 0 the tension follows the clipped command with a first-order lag,
Ṫ = (clip(u) − T) / tau; without, T = clip(u). The state z is (T with a lag, then σ with
friction).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softmpc._validation import as_real
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.actuators.base import ActuatorJacobians, SegmentActuator

__all__ = ["DEFAULT_SLIP_LENGTH", "Tendons"]

DEFAULT_SLIP_LENGTH = 1e-4
"""δ of eq. (T2) [m]: a tendon develops its full sliding friction after 0.1 mm of slip."""

_SERIES = 1e-6  # below |a θ| the mean factor (1 − e^(−x))/x is its series 1 − x/2 + x²/6


def _mean_factor(x: np.ndarray) -> np.ndarray:
    """(1 − e^(−x)) / x, 1 at x = 0 (its series where |x| is small)."""
    small = np.abs(x) < _SERIES
    safe = np.where(small, 1.0, x)
    return np.where(small, 1.0 - 0.5 * x + x * x / 6.0, -np.expm1(-safe) / safe)


def _mean_factor_slope(x: np.ndarray) -> np.ndarray:
    """d/dx of (1 − e^(−x)) / x: (e^(−x) (1 + x) − 1) / x², −1/2 at x = 0."""
    small = np.abs(x) < 1e-4
    safe = np.where(small, 1.0, x)
    exact = (np.exp(-safe) * (1.0 + safe) - 1.0) / (safe * safe)
    return np.where(small, -0.5 + x / 3.0 - x * x / 8.0, exact)


def _offsets(value: object) -> tuple[np.ndarray, bool]:
    """The offsets as an array (m, segments) of signed scalars or (m, segments, 2) of
    section vectors, and whether they are vectors."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise SoftMPCTypeError(
            "Tendons offsets must be numbers [m]: offsets[j][i] a signed scalar (planar) or a "
            f"2-vector in the section (spatial), got {value!r}"
        ) from error
    if array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] != 2) or 0 in array.shape:
        raise ShapeError(
            "Tendons offsets must have shape (tendons, segments) of signed scalars (planar) or "
            f"(tendons, segments, 2) of section vectors (spatial), got {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise InvalidParameterError(f"Tendons offsets must be finite [m], got {array.tolist()}")
    distance = np.abs(array) if array.ndim == 2 else np.linalg.norm(array, axis=2)
    for j in range(array.shape[0]):
        if not np.any(distance[j] > 0.0):
            raise InvalidParameterError(
                f"Tendons offsets[{j}] passes no segment (every offset is 0): a tendon must "
                "run at a non-zero offset through at least one segment"
            )
    return array, array.ndim == 3


def _nested_tuple(array: np.ndarray) -> object:
    """An array as nested tuples of floats (a frozen dataclass's hashable field)."""
    if array.ndim == 1:
        return tuple(float(v) for v in array)
    return tuple(_nested_tuple(row) for row in array)


def _per_tendon(value: object, name: str, m: int, unit: str, minimum: float) -> np.ndarray:
    values = np.atleast_1d(np.asarray(value, dtype=float)) if not isinstance(value, str) else None
    if values is None or values.ndim != 1 or values.shape[0] not in (1, m):
        raise ShapeError(
            f"Tendons {name} must be a number [{unit}] or one per tendon ({m}), got {value!r}"
        )
    for v in values:
        as_real(float(v), name)
    if np.any(values < minimum):
        raise InvalidParameterError(
            f"Tendons {name} must be >= {minimum:g} [{unit}], got {values.tolist()}"
        )
    return np.broadcast_to(values, (m,)).copy()


@dataclass(frozen=True)
class Tendons(SegmentActuator):
    """m tendons at constant offsets, their tensions the command (eqs. (T1)-(T3)).

    Attributes:
        offsets: ``offsets[j][i]`` tendon j's offset from the backbone in segment i [m]: a
            signed scalar for a planar arm (positive on the side towards which a positive
            q bends), a 2-vector in the segment's section (its base frame's x, y) for a
            spatial one; 0 where it does not pass. Each tendon passes at least one segment,
            and every offset is within its segment's radius (checked when sized for an arm).
        friction: the capstan friction coefficient μ [-], >= 0 (scalar or per tendon).
        tension_max: the largest tension a motor gives [N], > 0 (scalar or per tendon).
        tau: the tension's first-order lag [s], >= 0 (0: the tension is the command).
        slip_length: δ of the friction state's Dahl model (T2) [m], > 0.
        segment_layout: (length [m], coordinates) of each segment, set when sized for an
            arm (:meth:`for_arm`).
        n: the number of the arm's coordinates it is sized for (0: not yet).
    """

    offsets: object
    friction: object = 0.0
    tension_max: object = 10.0
    tau: float = 0.0
    slip_length: float = DEFAULT_SLIP_LENGTH
    segment_layout: tuple[tuple[float, int], ...] = ()
    n: int = 0
    _d: np.ndarray = field(init=False, repr=False, compare=False)
    _spatial: bool = field(init=False, repr=False, compare=False)
    _mu: np.ndarray = field(init=False, repr=False, compare=False)
    _t_max: np.ndarray = field(init=False, repr=False, compare=False)
    _routed_mask: np.ndarray = field(init=False, repr=False, compare=False)
    _friction: bool = field(init=False, repr=False, compare=False)
    _G: np.ndarray = field(init=False, repr=False, compare=False)
    _rows: tuple[tuple[int, int], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        d, spatial = _offsets(self.offsets)
        m = d.shape[0]
        object.__setattr__(self, "offsets", _nested_tuple(d))
        object.__setattr__(self, "_d", d)
        object.__setattr__(self, "_spatial", spatial)
        mu = _per_tendon(self.friction, "friction", m, "-", 0.0)
        object.__setattr__(self, "_mu", mu)
        t_max = _per_tendon(self.tension_max, "tension_max", m, "N", 0.0)
        for name, values in (("friction", mu), ("tension_max", t_max)):
            given = getattr(self, name)
            scalar = np.ndim(given) == 0
            object.__setattr__(self, name, float(values[0]) if scalar else _nested_tuple(values))
        if np.any(t_max <= 0.0):
            raise InvalidParameterError(
                f"Tendons tension_max must be > 0 [N], got {t_max.tolist()}"
            )
        object.__setattr__(self, "_t_max", t_max)
        tau = as_real(self.tau, "tau")
        if tau < 0.0:
            raise InvalidParameterError(f"Tendons tau must be >= 0 [s], got {tau!r}")
        object.__setattr__(self, "tau", tau)
        delta = as_real(self.slip_length, "slip_length")
        if delta <= 0.0:
            raise InvalidParameterError(f"Tendons slip_length must be > 0 [m], got {delta!r}")
        object.__setattr__(self, "slip_length", delta)
        if self.segment_layout and len(self.segment_layout) != d.shape[1]:
            raise ShapeError(
                f"Tendons offsets must give one offset per segment ({len(self.segment_layout)}), "
                f"got {d.shape[1]}"
            )
        passes = (np.linalg.norm(d, axis=2) if spatial else np.abs(d)) > 0.0
        object.__setattr__(self, "_routed_mask", np.cumsum(passes[:, ::-1], axis=1)[:, ::-1] > 0)
        object.__setattr__(self, "_friction", bool(np.any(mu > 0.0)))
        rows, row = [], 0
        for _, coordinates in self.segment_layout:
            rows.append((row, row + coordinates))
            row += coordinates
        object.__setattr__(self, "_rows", tuple(rows))
        object.__setattr__(self, "_G", self._moment_arms() if self.n else np.zeros((0, m)))

    @property
    def n_tendons(self) -> int:
        """The number of tendons m."""
        return int(self._d.shape[0])

    @property
    def has_lag(self) -> bool:
        """Whether the tensions lag their commands (tau > 0)."""
        return self.tau > 0.0

    @property
    def has_friction(self) -> bool:
        """Whether any tendon has capstan friction (μ > 0): then z holds σ."""
        return self._friction

    @property
    def n_inputs(self) -> int:
        """One tension command per tendon."""
        return self.n_tendons

    @property
    def n_states(self) -> int:
        """m tensions with a lag, and m friction states with friction."""
        return self.n_tendons * (int(self.has_lag) + int(self.has_friction))

    def for_arm(self, arm: object) -> Tendons:
        """These tendons sized for ``arm`` (a :class:`~softmpc.model.arm.SoftArm`).

        Raises:
            ShapeError: not one offset per segment, or scalars for a spatial arm (vectors
                for a planar one).
            InvalidParameterError: an offset beyond its segment's radius.
        """
        segments = arm.segments  # type: ignore[attr-defined]
        spatial = bool(arm.is_spatial)  # type: ignore[attr-defined]
        if self._d.shape[1] != len(segments):
            raise ShapeError(
                f"Tendons offsets must give one offset per segment ({len(segments)}) for each "
                f"tendon, got {self._d.shape[1]}"
            )
        if spatial != self._spatial:
            want = "2-vectors in the section" if spatial else "signed scalars"
            raise ShapeError(
                f"Tendons offsets must be {want} on a {'spatial' if spatial else 'planar'} arm, "
                f"got shape {self._d.shape}"
            )
        distance = np.abs(self._d) if not spatial else np.linalg.norm(self._d, axis=2)
        for j in range(distance.shape[0]):
            for i, segment in enumerate(segments):
                if distance[j, i] > segment.radius:
                    raise InvalidParameterError(
                        f"Tendons offsets[{j}][{i}] is {distance[j, i]:.6g} m from the backbone, "
                        f"outside segment {i + 1}'s radius {segment.radius:g} m"
                    )
        layout = tuple((float(s.length), int(s.n_coordinates)) for s in segments)
        return Tendons(
            self.offsets, self.friction, self.tension_max, self.tau, self.slip_length,
            layout, int(arm.n_coordinates),  # type: ignore[attr-defined]
        )  # fmt: skip

    def for_segments(self, n: int) -> Tendons:
        """Sized for a planar arm of n segments (lengths unknown: only a planar arm's
        moment arms, which do not need them); itself when already sized for n coordinates.

        Raises:
            ShapeError: offsets not of n segments, or vectors (a spatial arm: use
                :meth:`for_arm`).
        """
        if self.n and n == self.n:
            return self  # already sized (for_arm): the same coordinates
        if self._spatial or self._d.shape[1] != n:
            raise ShapeError(
                f"Tendons for_segments({n}) needs planar offsets of shape (tendons, {n}), got "
                f"{self._d.shape} (size spatial tendons with for_arm)"
            )
        return Tendons(
            self.offsets, self.friction, self.tension_max, self.tau, self.slip_length,
            tuple((0.0, 1) for _ in range(n)), n,
        )  # fmt: skip

    # The map of eq. (T1)-(T3) -------------------------------------------------------

    def moment_arms(self) -> np.ndarray:
        """G: each tendon's frictionless moment arms on the coordinates, shape (n, m) [m]
        (τ = G T without friction; column j is tendon j's)."""
        return self._G.copy()

    def _moment_arms(self) -> np.ndarray:
        G, row, routed = np.zeros((self.n, self.n_tendons)), 0, self._routed_mask
        for i, (length, coordinates) in enumerate(self.segment_layout):
            if self._spatial:
                G[row : row + 2] = self._d[:, i, :].T
                if coordinates == 3:
                    G[row + 2] = np.where(routed[:, i], -length, 0.0)
            else:
                G[row] = self._d[:, i]
            row += coordinates
        return G

    def wrap_angles(self, q: np.ndarray) -> np.ndarray:
        """θ_i of each segment: |q_i| (planar) or |b_i| (spatial) [rad], shape (segments,)."""
        angles, row = np.zeros(len(self.segment_layout)), 0
        for i, (_, coordinates) in enumerate(self.segment_layout):
            if self._spatial:
                angles[i] = float(np.hypot(q[row], q[row + 1]))
            else:
                angles[i] = abs(float(q[row]))
            row += coordinates
        return angles

    def routed(self) -> np.ndarray:
        """Whether tendon j runs through segment i: up to its anchor, the far end of the
        last segment where its offset is not 0 (along the backbone where it is), shape
        (m, segments)."""
        return self._routed_mask.copy()

    def friction_state(self, z: np.ndarray) -> np.ndarray:
        """σ of eq. (T2) per tendon (0 without friction), shape (m,)."""
        if not self.has_friction:
            return np.zeros(self.n_tendons)
        return np.asarray(z[self.n_tendons * int(self.has_lag) :], dtype=float)

    def factors(self, q: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(c, f): each tendon's mean tension over each segment and its tension at each
        segment's far end, as fractions of its motor's tension (eq. (T3)), shapes
        (m, segments) each; 0 beyond its anchor."""
        routed = self._routed_mask
        wrap = np.where(routed, self.wrap_angles(q)[None, :], 0.0)
        a = (self._mu * np.clip(sigma, -1.0, 1.0))[:, None]
        before = np.cumsum(wrap, axis=1) - wrap
        mean = np.exp(-a * before) * _mean_factor(a * wrap)
        far = np.exp(-a * (before + wrap))
        return np.where(routed, mean, 0.0), np.where(routed, far, 0.0)

    def command_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(0, tension_max) [N] per tendon, shape (m,) each: the commands are clipped to it."""
        return np.zeros(self.n_tendons), self._t_max.copy()

    def command(self, u: np.ndarray) -> np.ndarray:
        """The tensions the motors aim at, clip(u, 0, tension_max) [N], shape (m,)."""
        return np.clip(np.asarray(u, dtype=float), 0.0, self._t_max)

    def tensions(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The motors' tensions T [N]: the lagged state, or the clipped command."""
        if self.has_lag:
            return np.asarray(z[: self.n_tendons], dtype=float)
        return self.command(u)

    def far_tensions(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Each tendon's tension at the far end of each segment [N], shape (m, segments)
        (0 beyond its anchor): T_j e^(−μ σ_j Θ_ji)."""
        far = self.factors(q, self.friction_state(z))[1]
        return self.tensions(z, u)[:, None] * far

    def tension_map(self, q: np.ndarray, z: np.ndarray) -> np.ndarray:
        """∂τ/∂T at (q, z): shape (n, m) [m], G with each segment's mean factor (T3)."""
        if not self._friction:
            return self._G.copy()
        return self._G * self._per_coordinate(self.factors(q, self.friction_state(z))[0])

    def _per_coordinate(self, per_segment: np.ndarray) -> np.ndarray:
        """A (m, segments) array repeated over each segment's coordinates, (n, m)."""
        out = np.empty((self.n, self.n_tendons))
        for i, (start, stop) in enumerate(self._rows):
            out[start:stop] = per_segment[:, i]
        return out

    def core_parameters(self) -> tuple[str, tuple[np.ndarray, ...]]:
        """These tendons as the compiled core drives them (``_dynamics_core.Actuator``):
        ``"tendons"`` and (G (n x m) flattened row by row, the routing (m x segments, 0 or
        1) flattened, each segment's number of coordinates, μ and tension_max per tendon,
        (tau, slip_length)).

        Raises:
            InvalidParameterError: the actuator is not sized (see :meth:`for_arm`).
        """
        return "tendons", (
            self._G.ravel().copy(),
            self._routed_mask.astype(float).ravel(),
            np.array([float(c) for _, c in self.segment_layout]),
            self._mu.copy(),
            self._t_max.copy(),
            np.array([self.tau, self.slip_length]),
        )

    # The actuator protocol --------------------------------------------------------

    def initial_state(self) -> np.ndarray:
        """Slack tendons (T = 0) and a neutral friction state (σ = 0), shape (n_states,)."""
        return np.zeros(self.n_states)

    def torque(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ of eq. (T3) [N·m] (a spatial elongation's entry [N]), shape (n,)."""
        result: np.ndarray = self.tension_map(q, z) @ self.tensions(z, u)
        return result

    def torque_samples(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ of eq. (T3) at many samples at once: rows of q (S, n), z (S, n_states) and
        u (S, m); shape (S, n), each row :meth:`torque` of its sample's."""
        q, z, u = (np.asarray(a, dtype=float) for a in (q, z, u))
        m = self.n_tendons
        T = z[:, :m] if self.has_lag else np.clip(u, 0.0, self._t_max)
        if not self._friction:
            result: np.ndarray = T @ self._G.T
            return result
        theta = np.empty((q.shape[0], len(self._rows)))
        for i, (start, _) in enumerate(self._rows):
            theta[:, i] = (
                np.hypot(q[:, start], q[:, start + 1]) if self._spatial else np.abs(q[:, start])
            )
        routed = self._routed_mask[None]  # (1, m, segments)
        wrap = np.where(routed, theta[:, None, :], 0.0)
        sigma = z[:, m * int(self.has_lag) :]
        a = (self._mu[None] * np.clip(sigma, -1.0, 1.0))[:, :, None]
        before = np.cumsum(wrap, axis=2) - wrap
        mean = np.where(routed, np.exp(-a * before) * _mean_factor(a * wrap), 0.0)
        out = np.empty((q.shape[0], self.n))
        for i, (start, stop) in enumerate(self._rows):  # rows of segment i: G (mean_i T)
            out[:, start:stop] = (mean[:, :, i] * T) @ self._G[start:stop].T
        return out

    def state_derivative(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """ż: the tensions' lag and the friction states' Dahl model (T2)."""
        parts = []
        if self.has_lag:
            parts.append((self.command(u) - z[: self.n_tendons]) / self.tau)
        if self.has_friction:
            v = self._G.T @ np.asarray(dq, dtype=float)  # pull-in speeds −ℓ̇
            sigma = self.friction_state(z)
            parts.append(np.where(self._mu > 0.0, (v - np.abs(v) * sigma) / self.slip_length, 0.0))
        return np.concatenate(parts) if parts else np.zeros(0)

    def jacobians(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> ActuatorJacobians:
        """The analytical Jacobians of τ (T3) and ż ((T2) and the lag) at (q, q̇, z, u).

        The wrap angles' derivatives are those of |q_i| and |b_i| (0 at the straight
        segment, where they kink), the clip's 1 on the closed range [0, tension_max] (a
        command at a bound, slack at 0, still moves the tension from inside) and 0 outside, the
        Dahl rate's |v| that of its sign (0 at v = 0); the mean factor's slope is
        (e^(−x) (1 + x) − 1) / x².
        """
        n, m = self.n, self.n_tendons
        lag, friction = self.has_lag, self._friction
        T = self.tensions(z, u)
        sigma = self.friction_state(z)
        clip_slope = ((u >= 0.0) & (u <= self._t_max)).astype(float)
        dtau_dq = np.zeros((n, n))
        dtau_dsigma = np.zeros((n, m))
        M = self._G.copy()
        if friction:
            routed = self._routed_mask
            theta = self.wrap_angles(q)
            wrap = np.where(routed, theta[None, :], 0.0)
            a = (self._mu * np.clip(sigma, -1.0, 1.0))[:, None]
            before = np.cumsum(wrap, axis=1) - wrap
            lead = np.exp(-a * before)
            phi, slope = _mean_factor(a * wrap), _mean_factor_slope(a * wrap)
            mean = np.where(routed, lead * phi, 0.0)
            M = self._G * self._per_coordinate(mean)
            # ∂c_ji/∂θ_k: −a c_ji for routed k < i, e^(−a B_i) a φ'(a θ_i) for k = i
            own = np.where(routed, lead * a * slope, 0.0)  # (m, segments)
            grad_theta = np.zeros((n, len(theta)))  # ∂θ_k/∂q
            for k, (start, _) in enumerate(self._rows):
                if self._spatial:
                    b = q[start : start + 2]
                    norm = float(np.hypot(b[0], b[1]))
                    if norm > 0.0:
                        grad_theta[start : start + 2, k] = b / norm
                else:
                    grad_theta[start, k] = float(np.sign(q[start]))
            for i, (start, stop) in enumerate(self._rows):
                for k in range(i + 1):
                    dc = own[:, i] if k == i else np.where(routed[:, k], -a[:, 0] * mean[:, i], 0.0)
                    # rows of segment i: G_ji dc_j T_j, times ∂θ_k/∂q
                    weight = self._G[start:stop] * (dc * T)[None, :]  # (coords, m)
                    dtau_dq[start:stop] += weight.sum(axis=1)[:, None] * grad_theta[:, k][None, :]
            dc_da = np.where(routed, -before * mean + lead * wrap * slope, 0.0)
            dtau_dsigma = self._G * self._per_coordinate(dc_da) * (self._mu * T)[None, :]
            dtau_dsigma[:, np.abs(sigma) > 1.0] = 0.0  # the clip of σ
        dtau_dz = np.zeros((n, self.n_states))
        dtau_du = np.zeros((n, m))
        if lag:
            dtau_dz[:, :m] = M
        else:
            dtau_du = M * clip_slope[None, :]
        if friction:
            dtau_dz[:, m * int(lag) :] = dtau_dsigma
        nz = self.n_states
        dzdot_dq, dzdot_ddq = np.zeros((nz, n)), np.zeros((nz, n))
        dzdot_dz, dzdot_du = np.zeros((nz, nz)), np.zeros((nz, m))
        if lag:
            dzdot_dz[:m, :m] = -np.eye(m) / self.tau
            dzdot_du[:m] = np.diag(clip_slope) / self.tau
        if friction:
            rows = slice(m * int(lag), nz)
            v = self._G.T @ np.asarray(dq, dtype=float)
            active = (self._mu > 0.0).astype(float)
            dzdot_ddq[rows] = ((1.0 - np.sign(v) * sigma) * active / self.slip_length)[:, None] * (
                self._G.T
            )
            dzdot_dz[rows, rows] = np.diag(-np.abs(v) * active / self.slip_length)
        return ActuatorJacobians(dtau_dq, dtau_dz, dtau_du, dzdot_dq, dzdot_ddq, dzdot_dz, dzdot_du)
