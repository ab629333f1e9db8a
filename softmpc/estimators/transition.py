"""One sample period of the plant with adapted values, discretised for a stiff plant: the
transition the EKF predicts with and the MHE's window is simulated by.

The state s = (x, v): x = (q, q̇, z) the plant's, v the adapted values (constant over a
period). With the command u held over Δt and J = [[A, F], [0, 0]] the Jacobian of
(f(x, u; v), 0) at s_k (its rows of x and f, [A | F | f], as one array from
:meth:`~softmpc.estimators.adapted.AdaptedModel.linearisation`), the local linearisation
(exponential Rosenbrock-Euler, second order) is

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
fast mode's |λ| Δt ≈ 4 and the exponential needs at most one squaring at Δt = 1 ms.

The exponential is the scaling-and-squaring [13/13] Padé approximant (Higham, SIAM J.
Matrix Anal. Appl. 26 (2005) 1179-1193, Algorithm 2.3), written for these small matrices
(:func:`_pade13_exponential`): with G the block above and s the least integer ≥ 0 with
‖G/2ˢ‖_F ≤ θ₁₃ = 5.37,

    e^G = r₁₃(G/2ˢ)^(2ˢ),   r₁₃(X) = (V − U)⁻¹ (V + U),
    U = X [X⁶ (b₁₃ X⁶ + b₁₁ X⁴ + b₉ X²) + b₇ X⁶ + b₅ X⁴ + b₃ X² + b₁ I],
    V = X⁶ (b₁₂ X⁶ + b₁₀ X⁴ + b₈ X²) + b₆ X⁶ + b₄ X⁴ + b₂ X² + b₀ I,

whose backward error is below the unit round-off 2⁻⁵³ for any consistent norm (Higham's
bound; the Frobenius norm is one, and costs one product). SciPy's ``expm`` evaluates the
same approximant with the same backward error, choosing s (and a lower degree for small
norms) from estimated norms of the powers; the two agree to round-off, and this one takes
a fraction of the NumPy calls.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dgesv

from softmpc.errors import SolverError
from softmpc.estimators.adapted import AdaptedModel

__all__ = ["PRESSURE_SCALE", "Transition", "model_error", "not_finite_error", "rate_scale"]

PRESSURE_SCALE = 1e5
"""The scale of a pressure [Pa] in the scaled state."""

_PADE13 = (
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
)
"""b₀ … b₁₃, the [13/13] Padé approximant's coefficients (Higham 2005)."""

_THETA13 = 5.371920351148152
"""θ₁₃: the largest ‖X‖ for which r₁₃(X)'s backward error is below 2⁻⁵³ (Higham
2005)."""

# The four sums of U and V above as one product with the stacked powers (I, X², X⁴, X⁶):
# rows b₁₃ X⁶ + b₁₁ X⁴ + b₉ X², b₁₂ X⁶ + b₁₀ X⁴ + b₈ X², b₇ X⁶ + … + b₁ I, b₆ X⁶ + … + b₀ I
# (for k × k matrices, the Kronecker product of this with I_k, :func:`_pade13_exponential`).
_b = _PADE13
_PADE13_SUMS = np.array(
    [
        [0.0, _b[9], _b[11], _b[13]],
        [0.0, _b[8], _b[10], _b[12]],
        [_b[1], _b[3], _b[5], _b[7]],
        [_b[0], _b[2], _b[4], _b[6]],
    ]
)
del _b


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
        # [A | F | f] (scaled): J_ij S_j / S_i Δt for A and F, f_i Δt / S_i
        self._x_scale = scale[:nx]
        self._j_scale = np.empty((nx, self.size + 1))
        self._j_scale[:, : self.size] = scale[None, :] / scale[:nx, None] * dt
        self._j_scale[:, self.size] = dt / scale[:nx]
        # Every entry outside the rows of x stays 0 (v is constant over a period); the
        # rows of x are overwritten each step.
        self._block = np.zeros((self.size + 1, self.size + 1))
        self._powers, self._sums = _pade13_work(self.size + 1)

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
            J = model.linearisation(x, u)
        except np.linalg.LinAlgError as exc:
            raise model_error(x[: model.n], str(exc)) from exc
        block = self._block
        np.multiply(J[:, : m + 1], self._j_scale, out=block[:nx])
        exponential = _pade13_exponential(block, self._powers, self._sums)
        if exponential is None:
            raise not_finite_error(x[: model.n])
        return s + exponential[:m, m], exponential[:m, :m]


def model_error(q: np.ndarray, reason: str) -> SolverError:
    """The error of a model that cannot be evaluated at the estimate q [rad]."""
    return SolverError(
        f"the estimator's model cannot be evaluated at q = {q.tolist()} rad: {reason}; the "
        "estimate has diverged (check the noise settings and the model)"
    )


def not_finite_error(q: np.ndarray) -> SolverError:
    """The error of a model whose rate or Jacobian is not finite at the estimate q [rad]."""
    return SolverError(
        f"the estimator's model is not finite at q = {q.tolist()} rad (its rate or Jacobian "
        "is NaN or infinite); the estimate has diverged (check the noise settings and the "
        "model)"
    )


def _pade13_work(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The work arrays of :func:`_pade13_exponential` for k × k matrices: the stacked powers
    (I, X², X⁴, X⁶), shape (4k, k), and the sums' matrix (:data:`_PADE13_SUMS` ⊗ I_k),
    shape (4k, 4k)."""
    powers = np.zeros((4 * k, k))
    powers[:k] = np.eye(k)
    return powers, np.kron(_PADE13_SUMS, np.eye(k))


def _pade13_exponential(G: np.ndarray, powers: np.ndarray, sums: np.ndarray) -> np.ndarray | None:
    """e^G by the scaling-and-squaring Padé approximant of the module docstring.

    Args:
        G: a square matrix, shape (k, k) (unchanged).
        powers, sums: the work arrays of :func:`_pade13_work` for k (the powers' last 3k
            rows are overwritten with X², X⁴, X⁶).

    Returns:
        e^G, shape (k, k), or None when G is not finite.
    """
    squared_norm = float(np.vdot(G, G))  # ‖G‖_F²
    if not math.isfinite(squared_norm):
        return None
    squarings = 0
    if squared_norm > _THETA13 * _THETA13:
        squarings = math.ceil(0.5 * math.log2(squared_norm / (_THETA13 * _THETA13)))
        G = G * 0.5**squarings
    # Few calls on small matrices (their cost is the calls'): np.dot rather than @ (a third
    # cheaper), the four sums as one product, and X⁶ L = L X⁶ (polynomials in X commute)
    # for both brackets at once.
    k = G.shape[0]
    x2, x4, x6 = powers[k : 2 * k], powers[2 * k : 3 * k], powers[3 * k :]
    np.dot(G, G, out=x2)
    np.dot(x2, x2, out=x4)
    np.dot(x4, x2, out=x6)
    stacked = np.dot(sums, powers)
    inner = np.dot(stacked[: 2 * k], x6)  # X⁶ (…) of U's bracket and of V
    inner += stacked[2 * k :]
    u = np.dot(G, inner[:k])
    v = inner[k:]
    # V − U is nonsingular for ‖X‖ ≤ θ₁₃ (its eigenvalues are the Padé denominator's
    # values at X's, away from 0), so dgesv's info is 0 here
    _, _, result, _ = dgesv(v - u, v + u)
    for _ in range(squarings):
        result = np.dot(result, result)
    return result


def rate_scale(model: AdaptedModel, x: np.ndarray) -> float:
    """ω₀ = √max|∂q̈/∂q| at the state x [rad/s] (at least 1): the scale of q̇ that
    balances the exponential's matrix (module docstring)."""
    _, A, _, _ = model.jacobians(x, np.zeros(model.n_u))
    n = model.n
    return float(max(np.sqrt(np.max(np.abs(A[n : 2 * n, :n]))), 1.0))
