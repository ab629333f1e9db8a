"""The moving-horizon estimator: the state and the adapted values from the last N samples
by output-error least squares, warm-started from the last window (docs/estimation.md).

Problem. Over the window of samples j = 0..N−1 (the newest last), the unknowns are the
scaled state at its start, w = s₀ = (x₀, v) (v the adapted values, constant over the
window). The window is simulated by the estimators' discretised period
(:mod:`~softmpc.estimators.transition`) with the commands that acted, s_{j+1} = s_j + Γ_j,
and w minimises

    ½ Σ_j ‖R^{-1/2} (y_j − H s_j)‖² + ½ ‖P̄^{-1/2} (w − w̄)‖²,

the output error of ``softmpc fit`` (:mod:`softmpc.ident.fit`: simulated minus measured
curvature, each sample weighted by the measurement noise) plus the arrival cost, which
summarises the samples before the window: w̄ and P̄ are the extended Kalman filter's
prediction for the window's first sample before its correction (the standard EKF arrival
cost; the filter runs alongside on every sample). The Jacobian is the chain of the
periods' sensitivities, ∂s_j/∂w = Φ_{j−1} ⋯ Φ₀ (the Gauss-Newton Jacobian of the
linearised flow). It is solved as the fit solves its problem: ``scipy.optimize.least_squares``
(trust-region reflective), the adapted values within the fit's bounds
(:class:`~softmpc.ident.parameters.Parametrisation`: ÷/× 10 of the model's own), here for
at most ``iterations`` evaluations per window, from the last window's solution moved to
the new window's start (the warm start: the solver starts at the optimum of the data it
has already seen).

Between solves (every ``every`` samples) the estimate is the last solution advanced by the
model with the commands (no correction). The estimate's covariance is the solution's,
S (JᵀJ)⁻¹ Sᵀ with S = ∂s_{N−1}/∂w, advanced like the filter's.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.optimize
from scipy.linalg import cho_factor, solve_triangular

from softmpc._validation import positive_int
from softmpc.errors import InvalidParameterError
from softmpc.estimators.adapted import AdaptedModel
from softmpc.estimators.base import Estimate
from softmpc.estimators.ekf import ExtendedKalmanFilter
from softmpc.estimators.registry import ESTIMATORS
from softmpc.model.plant import Plant

__all__ = ["EVERY", "ITERATIONS", "WINDOW", "MovingHorizonEstimator"]

WINDOW = 100
"""Default window N [samples] (0.1 s at 1 kHz: several of the arm's slowest time
constants, so the stiffness shows in the window's response)."""

EVERY = 10
"""Default number of samples between solves."""

ITERATIONS = 4
"""Default most residual evaluations per solve (warm-started, a few suffice)."""


class MovingHorizonEstimator:
    """The MHE of the module docstring on ``plant``.

    Every argument after ``plant`` is keyword-only; ``noise``, ``pressure_noise`` and the
    settings in ``filter_settings`` (``acceleration``, ``drift``, ``spread``, ...) are the
    alongside :class:`~softmpc.estimators.ekf.ExtendedKalmanFilter`'s, whose prediction
    gives the arrival cost.

    Args:
        plant: the model (a Plant or a CurvatureDynamics).
        dt: sample period Δt [s].
        noise: σ_q of the measured q [rad].
        pressure_noise: σ_z of the measured pressures [Pa], or None (not measured).
        adapt: parameter names to adapt (as the EKF's).
        window: N, the window's samples (>= 3).
        every: samples between solves (>= 1).
        iterations: the most residual evaluations per solve (>= 1).
        filter_settings: the EKF's other keyword arguments.

    Attributes:
        n, dt: size of q, the sample period [s].
        filter: the EKF alongside.
        window, every, iterations: the settings.
        solves: the number of windows solved so far.
        last_cost: the last solve's final cost (None before the first).

    Raises:
        InvalidParameterError: a window, every or iterations out of range, or what the
            EKF refuses.
    """

    def __init__(
        self,
        plant: Plant | object,
        *,
        dt: float,
        noise: float = 1e-3,
        pressure_noise: float | None = None,
        adapt: str | Sequence[str] | None = (),
        window: int = WINDOW,
        every: int = EVERY,
        iterations: int = ITERATIONS,
        **filter_settings: Any,
    ) -> None:
        self.filter = ExtendedKalmanFilter(
            plant, dt=dt, noise=noise, pressure_noise=pressure_noise, adapt=adapt,
            **filter_settings,
        )  # fmt: skip
        self.filter.keep_prior = True
        self.n, self.dt = self.filter.n, self.filter.dt
        self.window = positive_int(window, "window")
        if self.window < 3:
            raise InvalidParameterError(f"window must be >= 3 samples, got {window}")
        self.every = positive_int(every, "every")
        self.iterations = positive_int(iterations, "iterations")
        ekf = self.filter
        self._weight = 1.0 / np.sqrt(np.diag(ekf.measurement_covariance))
        lower = np.full(ekf.size, -np.inf)
        upper = np.full(ekf.size, np.inf)
        if ekf.adaptation is not None:
            scale = ekf.scale[ekf.nx :]
            lower[ekf.nx :] = ekf.adaptation.lower / scale
            upper[ekf.nx :] = ekf.adaptation.upper / scale
        self._bounds = (lower, upper)
        self.reset()

    # ---- the estimator interface ---------------------------------------------------------

    @property
    def labels(self) -> tuple[str, ...]:
        """The adapted parameters' labels (``stiffness1``, ...)."""
        return self.filter.labels

    @property
    def model(self) -> AdaptedModel:
        """The plant at the last solution's adapted values."""
        return self._model

    @property
    def measures_pressure(self) -> bool:
        """Whether the chambers' pressures are measured (``pressure_noise`` set)."""
        return self.filter.measures_pressure

    def reset(self) -> None:
        """Forget every sample."""
        self.filter.reset()
        ekf = self.filter
        self._samples: deque[tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]] = deque(
            maxlen=self.window
        )
        self._s = np.zeros(ekf.size)
        self._P = np.eye(ekf.size)
        self._model = AdaptedModel(ekf.plant, ekf.adaptation)
        self._trajectory: np.ndarray | None = None
        self._count = 0
        self.solves = 0
        self.last_cost: float | None = None

    def update(
        self, q: npt.ArrayLike, tau: npt.ArrayLike | None = None, *, z: npt.ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A new sample after the command ``tau`` was held over the last period (as the
        EKF's :meth:`~softmpc.estimators.ekf.ExtendedKalmanFilter.update`)."""
        ekf = self.filter
        ekf.update(q, tau, z=z)
        assert ekf.prior is not None  # kept: keep_prior is set
        prior_s, prior_P = ekf.prior
        self._samples.append((ekf.measurement, ekf.applied, prior_s, prior_P))
        self._count += 1
        if ekf.applied is None:  # the first sample: start from the filter
            self._s, self._P = ekf.scaled_state()
        else:
            self._advance(ekf.applied)
        if len(self._samples) == self.window and self._count % self.every == 0:
            self._solve()
        n = self.n
        state = self._s * ekf.scale
        return state[:n].copy(), state[n : 2 * n].copy()

    def predict(self, tau: npt.ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A period without a sample: the estimate advanced with the command held (the
        window restarts: its samples must be consecutive)."""
        ekf = self.filter
        ekf.predict(tau)
        self._samples.clear()
        self._trajectory = None
        if ekf.applied is not None or self._count:
            self._advance(ekf.applied if ekf.applied is not None else np.zeros(ekf.plant.n_u))
        n = self.n
        state = self._s * ekf.scale
        return state[:n].copy(), state[n : 2 * n].copy()

    @property
    def estimate(self) -> Estimate:
        """x̂, its covariance and the adapted values (physical units)."""
        ekf = self.filter
        n, nx = self.n, ekf.nx
        s = self._s * ekf.scale
        return Estimate(
            q=s[:n].copy(),
            dq=s[n : 2 * n].copy(),
            z=s[2 * n : nx].copy(),
            labels=self.labels,
            parameters=s[nx:].copy(),
            covariance=self._P * np.outer(ekf.scale, ekf.scale),
        )

    # ---- the window ----------------------------------------------------------------------

    def _advance(self, u: np.ndarray) -> None:
        ekf = self.filter
        self._s, phi = ekf.transition.step(self._model, self._s, u)
        self._P = ekf.propagate(phi, self._P)

    def _simulate(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, AdaptedModel]:
        """The window from s₀ = w: the scaled states (N, size) and their sensitivities
        ∂s_j/∂w (N, size, size), and the model at w's values."""
        ekf = self.filter
        nx = ekf.nx
        model = self._model.with_values(w[nx:] * ekf.scale[nx:]) if ekf.adaptation else self._model
        states = np.empty((self.window, ekf.size))
        sensitivity = np.empty((self.window, ekf.size, ekf.size))
        s, S = w.copy(), np.eye(ekf.size)
        for j, (_, u, _, _) in enumerate(self._samples):
            if j:
                assert u is not None  # every sample but a start has its command
                s, phi = ekf.transition.step(model, s, u)
                S = phi @ S
            states[j], sensitivity[j] = s, S
        return states, sensitivity, model

    def _solve(self) -> None:
        ekf = self.filter
        idx = ekf.measured
        _, _, prior, prior_P = self._samples[0]
        chol = cho_factor(prior_P, lower=True)[0]
        lower_chol = np.tril(chol)
        measured = np.array([y for y, _, _, _ in self._samples])
        cache: dict[bytes, tuple[np.ndarray, np.ndarray, Any]] = {}

        def evaluate(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any]:
            key = w.tobytes()
            if key not in cache:
                states, sens, model = self._simulate(w)
                r_out = ((states[:, idx] - measured) * self._weight).ravel()
                r_prior = solve_triangular(lower_chol, w - prior, lower=True)
                J_out = (sens[:, idx, :] * self._weight[None, :, None]).reshape(-1, ekf.size)
                J_prior = solve_triangular(lower_chol, np.eye(ekf.size), lower=True)
                residual = np.concatenate((r_out, r_prior))
                cache.clear()
                cache[key] = (residual, np.vstack((J_out, J_prior)), (states, sens, model))
            return cache[key]

        start = self._warm_start(prior)
        lower, upper = self._bounds
        margin = 1e-9 * np.abs(start) + 1e-12
        start = np.clip(start, lower + margin, upper - margin)
        result = scipy.optimize.least_squares(
            lambda w: evaluate(w)[0],
            start,
            jac=lambda w: evaluate(w)[1],
            bounds=(lower, upper),
            method="trf",
            max_nfev=self.iterations,
            x_scale=1.0,
        )
        if not math.isfinite(float(result.cost)):
            return  # keep the advanced estimate; the next window tries again
        _, J, (states, sens, model) = evaluate(result.x)
        self._model = model
        self._trajectory = states
        self._s = states[-1].copy()
        information = J.T @ J
        covariance = np.linalg.pinv(information)
        end = sens[-1]
        self._P = end @ covariance @ end.T
        self.solves += 1
        self.last_cost = float(result.cost)

    def _warm_start(self, prior: np.ndarray) -> np.ndarray:
        """The last solution's state at the new window's first sample (the solver's start),
        or the arrival cost's mean before the first solve."""
        if self._trajectory is None or self.every >= self.window:
            return prior.copy()
        return self._trajectory[self.every].copy()


ESTIMATORS.add_class(
    "mhe",
    MovingHorizonEstimator,
    label="MHE",
    adapts=True,
    description="moving-horizon estimator: output-error least squares over the last N "
    "samples (the EKF's prediction as arrival cost), warm-started",
)
