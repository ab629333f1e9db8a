"""The extended Kalman filter on the plant's state x = (q, q̇, z), optionally augmented with
slowly varying parameters v (docs/estimation.md).

Model. s = (x, v) with ẋ = f(x, u; v) the plant with the adapted values
(:class:`~softmpc.estimators.adapted.AdaptedModel`) and v̇ = w_v a random walk, driven by
white noise of spectral density Q_c = diag(0, σ_a² I, σ_ż² I, σ_v² S_v²): σ_a the
acceleration's model error [rad/(s²·√Hz)], σ_ż the pressure rate's [Pa/(s·√Hz)] and σ_v
each value's relative drift [1/√s] (S_v its scale). Measurements y = (q, z where sensed) +
noise of standard deviation σ_q [rad] (σ_z [Pa]).

Prediction over one period Δt, the command u held (zero-order hold), by the local
linearisation of :mod:`~softmpc.estimators.transition` (the plant's fastest mode, ~0.1 ms
for the paper's arm, is ten times faster than Δt = 1 ms, so an explicit Euler step is
unstable; the exponential propagates every mode exactly for the linearised plant):

    s_{k+1|k} = s_k + Γ,   P_{k+1|k} = Φ P_k Φᵀ + Q_d,   Q_d = ½ (Φ Q_c Φᵀ + Q_c) Δt,

Q_d the trapezoidal rule of ∫ e^{Jτ} Q_c e^{Jᵀτ} dτ, in the scaled state (q [rad],
q̇ over ω₀, z [10⁵ Pa], v / S_v).

Update with y: the innovation e = y − H s, S = H P Hᵀ + R, K = P Hᵀ S⁻¹, s ← s + K e and
P ← P − K H P, symmetrised. The adapted values
are then kept within the fit's default bounds (÷/× 10 of the model's own).

For the ideal torque input (u = τ, x = (q, q̇): no actuator state, elastic segments, q
alone measured) on the compiled backend, adapting any of the stiffness, damping and offset
(or nothing), one call of the compiled core performs the whole update above (predict and
correct, the same Padé exponential; ``softmpc/model/_core/ekf.hpp``); this module's
NumPy steps are its reference and run for every other plant.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.linalg.lapack import dposv

from softmpc._validation import as_vector, non_negative, positive
from softmpc.errors import InvalidParameterError, SolverError
from softmpc.estimators.adapted import AdaptedModel
from softmpc.estimators.base import Estimate
from softmpc.estimators.parameters import Adaptation, adaptation, parse_adapt
from softmpc.estimators.registry import ESTIMATORS
from softmpc.estimators.transition import (
    PRESSURE_SCALE,
    Transition,
    model_error,
    not_finite_error,
    rate_scale,
)
from softmpc.model.actuators import PressureLag
from softmpc.model.plant import Plant, as_plant

__all__ = [
    "ACCELERATION",
    "DRIFT",
    "PRESSURE_RATE",
    "SPREAD",
    "ExtendedKalmanFilter",
]

ACCELERATION = 0.5
"""Default σ_a, the model's acceleration error [rad/(s²·√Hz)] (docs/estimation.md)."""

PRESSURE_RATE = 1e3
"""Default σ_ż, the pressure rate's model error [Pa/(s·√Hz)]."""

DRIFT = 0.1
"""Default σ_v, an adapted value's relative drift [1/√s]: a random walk that moves it by
about 30 % in a second, fast enough to follow a drift of 20 % in a second."""

SPREAD = 0.2
"""Default relative standard deviation of the adapted values at the start."""

RATE_SPREAD = 1.0
"""Standard deviation of q̇ at the first sample [rad/s] (the rate is not measured)."""

PRESSURE_SPREAD = 1e4
"""Standard deviation of an unmeasured pressure at the first sample [Pa]."""


class ExtendedKalmanFilter:
    """The EKF of the module docstring on ``plant``, one update per sample period.

    Every argument after ``plant`` is keyword-only.

    Args:
        plant: the model (a :class:`~softmpc.model.plant.Plant` or a
            :class:`~softmpc.CurvatureDynamics`): its parameters are the adapted values'
            starting point v₀.
        dt: sample period Δt [s].
        noise: σ_q, the standard deviation of the measured q [rad].
        pressure_noise: σ_z of the measured pressures [Pa], or None: z is not measured
            (estimated from q and the commands).
        acceleration: σ_a [rad/(s²·√Hz)].
        pressure_rate: σ_ż [Pa/(s·√Hz)].
        adapt: parameter names to adapt (``"stiffness,gain"`` or a sequence,
            :data:`~softmpc.estimators.parameters.ADAPTABLE`); empty: the state only.
        drift: σ_v, the adapted values' relative drift [1/√s].
        spread: the adapted values' relative standard deviation at the start.
        offset_scale: the scale S_v of an adapted offset [command units] (default: the
            torque that bends the stiffest segment by 0.1 rad, or 1 % of a chamber's
            pressure range).
        compiled: whether :meth:`update` may run in the compiled core where it applies
            (module docstring); False: the NumPy steps, its reference.

    Attributes:
        n: size of q.
        dt: sample period [s].
        plant: the model's plant.
        adaptation: the adapted parameters, or None.
        delay_periods: the actuator's transport delay in periods; the filter holds the
            commands it was given that long before they act.
        transition: the discretised period (scaled state, :attr:`scale`).
        scale: the scale of each entry of s = (q, q̇, z, v).
        measured: the entries of s that are measured (q's, and z's with pressure noise).
        measurement_covariance: R in the scaled state, shape (len(measured),) * 2.
        keep_prior: whether to keep :attr:`prior` (False: not kept, as it costs two copies
            per sample; the MHE sets it).
        prior: (s, P) predicted for the last sample before its correction (scaled; at the
            first sample, the starting values): the MHE's arrival cost.
        applied: the command that acted over the last period (the given one, delayed), or
            None at the first sample.
        measurement: the last sample in the scaled state's units.

    Raises:
        InvalidParameterError: a non-positive period or noise, pressure noise for a plant
            without pressures, an unknown or unavailable parameter name.
    """

    def __init__(
        self,
        plant: Plant | object,
        *,
        dt: float,
        noise: float = 1e-3,
        pressure_noise: float | None = None,
        acceleration: float = ACCELERATION,
        pressure_rate: float = PRESSURE_RATE,
        adapt: str | Sequence[str] | None = (),
        drift: float = DRIFT,
        spread: float = SPREAD,
        offset_scale: float | None = None,
        compiled: bool = True,
    ) -> None:
        self.plant = as_plant(plant)
        self.dt = positive(dt, "dt", "s")
        self.n = self.plant.n
        n, nz = self.n, self.plant.n_z
        self.nx = 2 * n + nz
        names = parse_adapt(adapt)
        self.adaptation: Adaptation | None = adaptation(self.plant, names) if names else None
        p = 0 if self.adaptation is None else self.adaptation.size
        self.size = self.nx + p
        self._model = AdaptedModel(self.plant, self.adaptation)
        sigma_q = positive(noise, "noise", "rad")
        measured = [*range(n)]
        r = [sigma_q**2] * n
        if pressure_noise is not None:
            if nz == 0:
                raise InvalidParameterError(
                    "pressure_noise is for a plant whose actuator has pressures (a PressureLag "
                    "with a lag), but this plant has no actuator state"
                )
            sigma_z = positive(pressure_noise, "pressure_noise", "Pa") / PRESSURE_SCALE
            measured += list(range(2 * n, 2 * n + nz))
            r += [sigma_z**2] * nz
        self.measured = np.array(measured)
        # q alone is measured: a slice (a view) instead of an index array (a copy)
        self._rows: slice | np.ndarray = slice(0, n) if len(measured) == n else self.measured
        self.measurement_covariance = np.diag(r)
        self.measures_pressure = pressure_noise is not None
        self.scale = np.ones(self.size)
        rest = self.plant.initial_state(np.zeros(n), np.zeros(n))
        self.scale[n : 2 * n] = rate_scale(self._model, rest)
        self.scale[2 * n : self.nx] = PRESSURE_SCALE
        spectral = np.zeros(self.size)
        spectral[n : 2 * n] = (
            positive(acceleration, "acceleration", "rad/(s²·√Hz)") / self.scale[n]
        ) ** 2
        spectral[2 * n : self.nx] = (
            non_negative(pressure_rate, "pressure_rate", "Pa/(s·√Hz)") / PRESSURE_SCALE
        ) ** 2
        self._spread0 = np.zeros(p)
        if self.adaptation is not None:
            a = self.adaptation
            value_scale = np.abs(a.initial)
            is_offset = np.array([prm.name == "offset" for prm in a.parametrisation.parameters])
            if is_offset.any():
                default = _offset_scale(self.plant)
                chosen = default if offset_scale is None else positive(offset_scale, "offset_scale")
                value_scale = np.where(is_offset, chosen, value_scale)
            self.scale[self.nx :] = value_scale
            spectral[self.nx :] = non_negative(drift, "drift", "1/√s") ** 2
            self._spread0[:] = positive(spread, "spread")
        self._half_qc = np.diag(spectral) * (0.5 * self.dt)
        self.transition = Transition(self.nx, self.scale, self.dt)
        self.delay_periods = self.plant.delay_periods(self.dt)
        self.keep_prior = False
        self.prior: tuple[np.ndarray, np.ndarray] | None = None
        self.applied: np.ndarray | None = None
        self.measurement = np.zeros(0)
        self._compiled: Any = self._compiled_update() if compiled else None
        self._model_stale = self._compiled_synced = False  # (reset() says what they are)
        self.reset()

    # ---- the estimator interface ---------------------------------------------------------

    @property
    def labels(self) -> tuple[str, ...]:
        """The adapted parameters' labels (``stiffness1``, ...)."""
        return () if self.adaptation is None else self.adaptation.labels

    @property
    def model(self) -> AdaptedModel:
        """The plant with the current adapted values (the plant itself without adaptation)."""
        if self._model_stale:  # the compiled update has moved the values
            self._model = self._model.with_values(self._compiled.values)
            self._model_stale = False
        return self._model

    @property
    def fast_path(self) -> bool:
        """Whether :meth:`update` runs in the compiled core (module docstring)."""
        return self._compiled is not None

    def reset(self) -> None:
        """Forget every sample: the next update starts from it, q̇ = 0, z at rest."""
        self._s = np.zeros(self.size)  # the scaled state
        self._P = np.eye(self.size)
        self._started = False
        self._pending: deque[np.ndarray] = deque(
            np.zeros(self.plant.n_u) for _ in range(self.delay_periods)
        )
        self._model = AdaptedModel(self.plant, self.adaptation)
        self._model_stale = False  # the compiled update moved the values after _model's
        self._compiled_synced = False  # the compiled update holds _model's values

    def update(
        self, q: npt.ArrayLike, tau: npt.ArrayLike | None = None, *, z: npt.ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A new sample after the command ``tau`` was held over the last period.

        Args:
            q: measured bending angles, shape (n,), [rad].
            tau: the command u issued at the previous sample, shape (n_u,) (torques
                [N·m] or the actuator's commands); the filter delays it by the
                actuator's transport delay. Ignored at the first sample.
            z: the measured pressures, shape (n_z,), [Pa] (with ``pressure_noise``).

        Returns:
            (q̂ [rad], q̇̂ [rad/s]).

        Raises:
            InvalidParameterError: no command after the first sample, or pressures missing
                (or given when they are not measured).
            ShapeError, NonFiniteError: a malformed q, command or z.
            SolverError: the model could not be evaluated at the estimate (M(q) not
                positive definite) or the estimate left the finite range.
        """
        if self._compiled is not None and self._started and z is None and not self.keep_prior:
            return self._compiled_step(q, tau)
        n = self.n
        y = as_vector(q, "q", n)
        if self.measures_pressure != (z is not None):
            raise InvalidParameterError(
                "z (the measured pressures) must be given exactly when pressure_noise is set"
                f" (pressure_noise {'set' if self.measures_pressure else 'not set'}, z "
                f"{'missing' if z is None else 'given'})"
            )
        if z is not None:
            y = np.concatenate((y, as_vector(z, "z", self.plant.n_z) / PRESSURE_SCALE))
        if not self._started:
            self._start(y)
            self.applied = None
        else:
            self.applied = self._command(tau)
            self._advance(self.applied)
        if self.keep_prior:
            self.prior = (self._s.copy(), self._P.copy())
        self.measurement = y
        if self.applied is not None:
            self._correct(y)
        return self._output()

    def predict(self, tau: npt.ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A period without a sample: the estimate advanced with the command held."""
        if self._started:
            self._advance(self._command(tau))
        return self._output()

    @property
    def estimate(self) -> Estimate:
        """x̂, its covariance and the adapted values (physical units)."""
        n, nx = self.n, self.nx
        s = self._s * self.scale
        covariance = self._P * np.outer(self.scale, self.scale)
        return Estimate(
            q=s[:n].copy(),
            dq=s[n : 2 * n].copy(),
            z=s[2 * n : nx].copy(),
            labels=self.labels,
            parameters=s[nx:].copy(),
            covariance=covariance,
        )

    # ---- the filter's steps --------------------------------------------------------------

    def _command(self, tau: npt.ArrayLike | None) -> np.ndarray:
        if tau is None:
            raise InvalidParameterError(
                "the EKF's model needs the command held over the period: give update(q, u)"
            )
        u = as_vector(tau, "command", self.plant.n_u)
        if not self.delay_periods:
            return u
        self._pending.append(u)
        return self._pending.popleft()

    def _start(self, y: np.ndarray) -> None:
        n, nx = self.n, self.nx
        s = np.zeros(self.size)
        s[:n] = y[:n]
        s[2 * n : nx] = self.plant.actuator.initial_state() / PRESSURE_SCALE
        spread = np.zeros(self.size)
        spread[:n] = np.sqrt(self.measurement_covariance[0, 0])
        spread[n : 2 * n] = RATE_SPREAD / self.scale[n : 2 * n]
        spread[2 * n : nx] = PRESSURE_SPREAD / PRESSURE_SCALE
        if self.measures_pressure:
            s[2 * n : nx] = y[n:]
            spread[2 * n : nx] = np.sqrt(self.measurement_covariance[-1, -1])
        if self.adaptation is not None:
            s[nx:] = self.adaptation.initial / self.scale[nx:]
            spread[nx:] = self._spread0
        self._s, self._P, self._started = s, np.diag(spread**2), True

    def propagate(self, phi: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Φ P Φᵀ + Q_d with Q_d = ½ (Φ Q_c Φᵀ + Q_c) Δt (scaled state): one period's
        covariance transition."""
        half = self._half_qc
        result: np.ndarray = np.dot(np.dot(phi, P + half), phi.T) + half
        return result

    def scaled_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(s, P): the estimate and its covariance in the scaled state (copies)."""
        return self._s.copy(), self._P.copy()

    def _advance(self, u: np.ndarray) -> None:
        self._s, phi = self.transition.step(self.model, self._s, u)
        self._P = self.propagate(phi, self._P)

    def _correct(self, y: np.ndarray) -> None:
        rows = self._rows
        P = self._P
        ph = P[:, rows]
        _, gain_t, info = dposv(ph[rows] + self.measurement_covariance, ph.T)
        if info != 0:  # a covariance that is not positive: the filter has diverged
            raise _innovation_error(f"LAPACK info {info}")
        s = self._s + np.dot(y - self._s[rows], gain_t)
        P = P - np.dot(ph, gain_t)
        P += P.T  # symmetrised: ½ (P + Pᵀ)
        P *= 0.5
        self._P = P
        if not math.isfinite(s.sum() + P.sum()):
            raise _diverged_error(s * self.scale)
        if self.adaptation is not None:
            nx, a, value_scale = self.nx, self.adaptation, self.scale[self.nx :]
            values = np.minimum(np.maximum(s[nx:] * value_scale, a.lower), a.upper)
            s[nx:] = values / value_scale
            self._model = self.model.with_values(values)
            self._compiled_synced = False
        self._s = s

    # ---- the compiled update -------------------------------------------------------------

    def _compiled_update(self) -> Any:
        """The compiled core's update for this filter (module docstring), or None."""
        plant, a = self.plant, self.adaptation
        core = getattr(plant.dynamics.backend, "core", None)
        if (
            core is None
            or not plant.ideal_torque
            or plant.n_z
            or plant.viscoelastic is not None
            or plant.environment is not None  # the core's update has no contacts
            or self.measures_pressure
            or (a is not None and a.uses("gain"))
        ):
            return None
        from softmpc.model.backends.compiled import core_ekf

        n, p = self.n, 0 if a is None else a.size
        none = np.zeros((n, p))
        return core_ekf(
            core,
            dt=self.dt,
            scale=self.scale,
            half_qc=np.diag(self._half_qc).copy(),
            measurement=self.measurement_covariance,
            stiffness=none if a is None else a.stiffness,
            damping=none if a is None else a.damping,
            offset=none if a is None else a.offset,
            initial=np.zeros(0) if a is None else a.initial,
            lower=np.zeros(0) if a is None else a.lower,
            upper=np.zeros(0) if a is None else a.upper,
        )

    def _compiled_step(
        self, q: npt.ArrayLike, tau: npt.ArrayLike | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` after the first sample, in one call of the compiled core."""
        n = self.n
        # a float vector of the right shape is taken as it is (the core checks that it is
        # finite); anything else goes through the full checks
        if type(q) is np.ndarray and q.shape == (n,) and q.dtype == np.float64:
            y = q.copy()
        else:
            y = as_vector(q, "q", n)
        if self.delay_periods or not (
            type(tau) is np.ndarray and tau.shape == (n,) and tau.dtype == np.float64
        ):
            if self.delay_periods:  # checked before the command enters the queue
                y = as_vector(y, "q", n)
            u = self._command(tau)
        else:
            u = tau.copy()
        compiled = self._compiled
        if not self._compiled_synced:
            compiled.set_values(self.model.values)
            self._compiled_synced = True
        status = compiled.update(self._s, self._P, y, u)
        if status:
            self._compiled_error(status, y, u)
        self.applied, self.measurement = u, y
        self._model_stale = self.adaptation is not None
        return self._output()

    def _compiled_error(self, status: int, y: np.ndarray, u: np.ndarray) -> None:
        """Raise the error of a compiled update's status (the NumPy path's errors)."""
        from softmpc.model.backends.compiled import EkfStatus

        q = self._s[: self.n] * self.scale[: self.n]
        if status == EkfStatus.INPUT:
            as_vector(y, "q", self.n)
            as_vector(u, "command", self.plant.n_u)
        if status == EkfStatus.MODEL:
            raise model_error(q, "M(q) is not positive definite")
        if status == EkfStatus.NOT_FINITE:
            raise not_finite_error(q)
        if status == EkfStatus.INNOVATION:
            raise _innovation_error("its Cholesky factorisation failed")
        if status == EkfStatus.DIVERGED:
            raise _diverged_error(self._compiled.state * self.scale)
        raise SolverError(f"the compiled EKF update failed with status {status}")  # a bug

    def _output(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        return self._s[:n].copy(), self._s[n : 2 * n] * self.scale[n : 2 * n]


def _innovation_error(detail: str) -> SolverError:
    return SolverError(
        f"the EKF's innovation covariance is not positive definite ({detail}); check the "
        "noise settings and the model"
    )


def _diverged_error(state: np.ndarray) -> SolverError:
    return SolverError(
        f"the EKF's estimate left the finite range: state {state.tolist()}; check the noise "
        "settings and the model"
    )


def _offset_scale(plant: Plant) -> float:
    """The default scale of an offset: 1 % of a chamber's pressure range, or the torque
    that bends the stiffest segment by 0.1 rad."""
    actuator = plant.soft_actuator
    if isinstance(actuator, PressureLag):
        _, _, p_min, p_max = actuator.static_map_parameters()
        return float(0.01 * np.max(np.asarray(p_max) - np.asarray(p_min)))
    return float(0.1 * max(np.max(plant.arm.stiffness), 1e-6))


ESTIMATORS.add_class(
    "ekf",
    ExtendedKalmanFilter,
    label="EKF",
    adapts=True,
    description="extended Kalman filter on (q, q̇, z) with the plant's analytical Jacobians, "
    "optionally adapting parameters (random walk)",
)
