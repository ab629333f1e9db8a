"""One sample period of the plant with adapted values, discretised for a stiff plant: the
transition the EKF predicts with and the MHE's window is simulated by.

The state s = (x, v): x = (q, q̇, z) the plant's, v the adapted values (constant over a
period). With the command u held over Δt and J = [[A, F], [0, 0]] the Jacobian of
(f(x, u; v), 0) at s_k (:meth:`~softmpc.estimators.adapted.AdaptedModel.jacobians`), the
local linearisation (exponential Rosenbrock-Euler, second order) is

    expm([[J Δt, (f, 0) Δt], [0, 0]]) = [[Φ, Γ], [0, 1]],   s_{k+1} = s_k + Γ,

the exact solution of the plant linearised at s_k, so every mode, however fast, is
propagated by its own exponential (an explicit step f Δt is unstable once a mode is
faster than Δt/2; the paper's arm has one of ~0.1 ms at Δt = 1 ms). Φ = e^{JΔt} is the
sensitivity ∂s_{k+1}/∂s_k of the linearised flow: the EKF's covariance transition and the
MHE's Gauss-Newton Jacobian (the derivative of J itself, a second-order term, is left
out). The exponential is taken of the scaled state s / S (:attr:`Transition.scale`: q
[rad], q̇ over ω₀ [rad/s], z [10⁵ Pa], v over its scale). ω₀ = √max|∂q̈/∂q| at rest
(:func:`rate_scale`, ~300 rad/s for the paper's arm) balances the matrix: the blocks
∂q̇/∂q̇-coupling I and ∂q̈/∂q become of the same size, so its norm falls from ~10² to the
fast mode's |λ| Δt ≈ 4 and the exponential needs no squaring.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from softmpc.errors import SolverError
from softmpc.estimators.adapted import AdaptedModel

__all__ = ["PRESSURE_SCALE", "Transition", "rate_scale"]

PRESSURE_SCALE = 1e5
"""The scale of a pressure [Pa] in the scaled state."""


class Transition:
    """The discretised period of the module docstring, in scaled coordinates.

    Args:
        nx: size of the plant's state x.
        scale: S, the scale of every entry of s = (x, v), shape (nx + p,).
        dt: the period Δt [s].

    Attributes:
        nx, size: sizes of x and of s.
        scale: S, shape (size,).
        dt: the period [s].
    """

    def __init__(self, nx: int, scale: np.ndarray, dt: float) -> None:
        self.nx, self.size = nx, scale.shape[0]
        self.scale = scale
        self.dt = dt
        j_scale = scale[None, :] / scale[:, None] * dt
        self._j_xx, self._j_xv = j_scale[:nx, :nx], j_scale[:nx, nx:]
        self._x_scale, self._f_scale = scale[:nx], dt / scale[:nx]
        # Every entry outside the rows of x stays 0 (v is constant over a period); the
        # rows of x are overwritten each step.
        self._block = np.zeros((self.size + 1, self.size + 1))

    def step(
        self, model: AdaptedModel, s: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(s_{k+1}, Φ) from the scaled state s_k with the command u held over the period.

        Raises:
            SolverError: the model cannot be evaluated at s_k (M(q) not positive definite,
                an estimate that has left the physical range).
        """
        nx, m = self.nx, self.size
        x = s[:nx] * self._x_scale
        try:
            f, A, _, F = model.jacobians(x, u)
        except np.linalg.LinAlgError as exc:
            raise SolverError(
                f"the estimator's model cannot be evaluated at q = {x[: model.n].tolist()} rad: "
                f"{exc}; the estimate has diverged (check the noise settings and the model)"
            ) from exc
        block = self._block
        block[:nx, :nx] = A * self._j_xx
        if m > nx:
            block[:nx, nx:m] = F * self._j_xv
        block[:nx, m] = f * self._f_scale
        exponential = expm(block)
        return s + exponential[:m, m], exponential[:m, :m]


def rate_scale(model: AdaptedModel, x: np.ndarray) -> float:
    """ω₀ = √max|∂q̈/∂q| at the state x [rad/s] (at least 1): the scale of q̇ that
    balances the exponential's matrix (module docstring)."""
    _, A, _, _ = model.jacobians(x, np.zeros(model.n_u))
    n = model.n
    return float(max(np.sqrt(np.max(np.abs(A[n : 2 * n, :n]))), 1.0))
