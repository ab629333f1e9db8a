"""State estimators: q̇ (and a filtered q) from noisy curvature sampled every period Δt.

* :class:`FiniteDifference`: the baseline, a backward difference of q low-pass filtered
  by a first-order filter of cutoff f_c,
  q̇ₖ = (1 − α) q̇ₖ₋₁ + α (qₖ − qₖ₋₁)/Δt, α = Δt / (Δt + 1/(2π f_c)).
* :class:`KalmanEstimator`: a Kalman filter on a discrete linear model
  xₖ₊₁ = A_d xₖ + B_d (τₖ − τ_eq) (+ the equilibrium), x = (q, q̇), with measurement
  qₖ + noise. :meth:`KalmanEstimator.linearised` builds the model from the arm's dynamics
  linearised about rest at q_lin (:func:`softmpc.model.linearisation.state_matrix`, input
  matrix [0; M⁻¹], discretised exactly for a held input); :meth:`KalmanEstimator.kinematic`
  a constant-rate model for when the input's torque is unknown (an actuator between
  command and torque). The model's error away from q_lin is covered by the process noise,
  a white acceleration of standard deviation σ_a.

Both have ``update(q, tau=None) -> (q_hat, dq_hat)`` for a new sample and
``predict(tau=None)`` for a period without one, and ``reset()``.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.linalg import expm

from softmpc._validation import as_vector, positive
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.linearisation import state_matrix

__all__ = ["ESTIMATORS", "FiniteDifference", "KalmanEstimator"]


class FiniteDifference:
    """Backward difference + first-order low-pass (module docstring).

    Args:
        n: number of segments.
        dt: sampling period Δt [s].
        cutoff: the low-pass filter's cutoff f_c [Hz] (on q̇; q is passed through).
    """

    def __init__(self, n: int, dt: float, cutoff: float = 30.0) -> None:
        self.n = n
        self.dt = positive(dt, "dt", "s")
        fc = positive(cutoff, "cutoff", "Hz")
        self.alpha = self.dt / (self.dt + 1.0 / (2.0 * math.pi * fc))
        self.reset()

    def reset(self) -> None:
        """Forget the past samples."""
        self._q: np.ndarray | None = None
        self._dq = np.zeros(self.n)
        self._missed = 0

    def update(
        self, q: npt.ArrayLike, tau: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A new sample q [rad]; returns (q_hat [rad], dq_hat [rad/s]). ``tau`` is unused."""
        del tau
        q_now = as_vector(q, "q", self.n)
        if self._q is not None:
            raw = (q_now - self._q) / ((1 + self._missed) * self.dt)
            self._dq = self._dq + self.alpha * (raw - self._dq)
        self._q, self._missed = q_now, 0
        return q_now.copy(), self._dq.copy()

    def predict(self, tau: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A period without a sample: q extrapolated at the last rate."""
        del tau
        self._missed += 1
        q = np.zeros(self.n) if self._q is None else self._q + self._missed * self.dt * self._dq
        return q, self._dq.copy()


class KalmanEstimator:
    """A Kalman filter on x = (q, q̇) with measurement q (module docstring).

    Args:
        A: discrete state matrix A_d, shape (2n, 2n).
        B: discrete input matrix B_d, shape (2n, n) (None: no input).
        dt: sampling period Δt [s].
        noise: measurement noise σ of q [rad].
        acceleration: process noise, white acceleration σ_a [rad/s²].
        x_eq: the linearisation's state, shape (2n,) (default 0).
        tau_eq: the torque holding it there [N·m], shape (n,) (default 0).
    """

    def __init__(
        self,
        A: np.ndarray,
        B: np.ndarray | None,
        dt: float,
        *,
        noise: float = 1e-3,
        acceleration: float = 50.0,
        x_eq: np.ndarray | None = None,
        tau_eq: np.ndarray | None = None,
    ) -> None:
        self.A = np.asarray(A, float)
        n = self.A.shape[0] // 2
        self.n = n
        self.B = None if B is None else np.asarray(B, float)
        self.dt = positive(dt, "dt", "s")
        sa2 = positive(acceleration, "acceleration", "rad/s²") ** 2
        block = np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]]) * sa2
        self.Q = np.kron(block, np.eye(n))
        self.R = np.eye(n) * positive(noise, "noise", "rad") ** 2
        self.H = np.hstack((np.eye(n), np.zeros((n, n))))
        self.x_eq = np.zeros(2 * n) if x_eq is None else np.asarray(x_eq, float)
        self.tau_eq = np.zeros(n) if tau_eq is None else np.asarray(tau_eq, float)
        self.reset()

    @classmethod
    def linearised(
        cls,
        dynamics: CurvatureDynamics,
        dt: float,
        *,
        q_lin: npt.ArrayLike | None = None,
        noise: float = 1e-3,
        acceleration: float = 50.0,
    ) -> KalmanEstimator:
        """The filter on the arm's dynamics linearised about rest at ``q_lin`` (default 0).

        ẋ = A (x − x_eq) + B (τ − τ_eq), A from
        :func:`~softmpc.model.linearisation.state_matrix`, B = [0; M(q_lin)⁻¹], τ_eq =
        h(q_lin, 0); discretised with the input held over Δt (matrix exponential).
        """
        n = dynamics.n
        q0 = np.zeros(n) if q_lin is None else as_vector(q_lin, "q_lin", n)
        A = state_matrix(dynamics, q0)
        B = np.vstack((np.zeros((n, n)), np.linalg.inv(dynamics.mass_matrix(q0))))
        block = np.zeros((3 * n, 3 * n))
        block[: 2 * n, : 2 * n], block[: 2 * n, 2 * n :] = A, B
        discrete = expm(block * dt)
        return cls(
            discrete[: 2 * n, : 2 * n],
            discrete[: 2 * n, 2 * n :],
            dt,
            noise=noise,
            acceleration=acceleration,
            x_eq=np.concatenate((q0, np.zeros(n))),
            tau_eq=dynamics.bias(q0, np.zeros(n)),
        )

    @classmethod
    def kinematic(
        cls, n: int, dt: float, *, noise: float = 1e-3, acceleration: float = 50.0
    ) -> KalmanEstimator:
        """The filter on the constant-rate model qₖ₊₁ = qₖ + Δt q̇ₖ (no input)."""
        A = np.block([[np.eye(n), dt * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
        return cls(A, None, dt, noise=noise, acceleration=acceleration)

    def reset(self) -> None:
        """Start again from x = x_eq with a wide covariance."""
        self.x = self.x_eq.copy()
        self.P = np.eye(2 * self.n)
        self._started = False
        self._steady: np.ndarray | None = None

    def _advance(self, tau: np.ndarray | None, covariance: bool) -> None:
        x = self.x_eq + self.A @ (self.x - self.x_eq)
        if self.B is not None and tau is not None:
            x = x + self.B @ (np.asarray(tau, float) - self.tau_eq)
        self.x = x
        if covariance:
            self.P = self.A @ self.P @ self.A.T + self.Q

    def predict(self, tau: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Advance one period with the torque τ held [N·m] (None: no input term)."""
        self._steady = None  # a period without a sample: the covariance grows again
        self._advance(tau, True)
        return self.x[: self.n].copy(), self.x[self.n :].copy()

    def update(
        self, q: npt.ArrayLike, tau: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A new sample q [rad] after the torque ``tau`` was held over the last period.

        Once the covariance has converged (two updates in a row agree to 1e-12), the gain
        is kept (the steady-state filter: the same estimates, a fraction of the cost)
        until a period without a sample.

        Returns:
            (q_hat [rad], dq_hat [rad/s]).
        """
        q_now = as_vector(q, "q", self.n)
        n = self.n
        if not self._started:  # the first sample sets q; the rate starts at 0
            self.x = np.concatenate((q_now, np.zeros(n)))
            self.P = np.diag(np.concatenate((np.diag(self.R), np.full(n, 1.0))))
            self._started = True
            return q_now.copy(), np.zeros(n)
        if self._steady is not None:
            self._advance(tau, False)
            self.x = self.x + self._steady @ (q_now - self.x[:n])
            return self.x[:n].copy(), self.x[n:].copy()
        before = self.P
        self._advance(tau, True)
        innovation = q_now - self.x[:n]
        S = self.P[:n, :n] + self.R
        K = np.linalg.solve(S, self.P[:n, :]).T
        self.x = self.x + K @ innovation
        self.P = self.P - K @ self.H @ self.P
        if np.allclose(self.P, before, rtol=1e-12, atol=0.0):
            self._steady = K
        return self.x[:n].copy(), self.x[n:].copy()


ESTIMATORS = ("kalman", "finite-difference")
"""The estimator names the runner and the command line accept."""
