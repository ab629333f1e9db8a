"""Fixed-step Dormand-Prince 5 (the plant's integrator) and a tight-tolerance reference.

The paper integrates its plant with fixed-step Dormand-Prince (Sec. IV).
:func:`dormand_prince5_step` is one step of the DP5(4) pair's fifth-order solution (the
embedded fourth-order estimate is not needed at a fixed step, so neither is the FSAL
seventh stage): six evaluations of the right-hand side per step.
:func:`reference_solution` integrates the same ODE with SciPy's implicit Radau method at
tight tolerances, for convergence studies. :func:`dp5_stability_function` and
:func:`dp5_stable_step` give the linear stability limit of the explicit step.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from scipy.linalg.lapack import dgeev, zgesv

from softmpc._validation import as_real, as_vector, positive
from softmpc.errors import InvalidParameterError, SolverError

__all__ = [
    "DP5_NODES",
    "dormand_prince5_step",
    "dp5_stability_function",
    "dp5_stable_step",
    "exponential_rosenbrock4_step",
    "finite_difference_jacobian",
    "phi_functions",
    "reference_solution",
]

RightHandSide = Callable[[float, np.ndarray], np.ndarray]
"""An ODE right-hand side ``f(t, x) -> dx/dt``, state and derivative of the same shape."""

# The Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Nørsett & Wanner,
# Solving ODEs I, Table II.5.2). B5 is the fifth-order solution (equal to the seventh
# row of A, hence FSAL).
_C2, _C3, _C4, _C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63, _A64, _A65 = (
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
)
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# Rows of the tableau as arrays: one dot product per stage instead of a chain of small
# array operations (half the step's overhead on the plant's 2n = 4 states).
_A3 = np.array([_A31, _A32])
_A4 = np.array([_A41, _A42, _A43])
_A5 = np.array([_A51, _A52, _A53, _A54])
_A6 = np.array([_A61, _A62, _A63, _A64, _A65])
_B = np.array([_B1, 0.0, _B3, _B4, _B5, _B6])

DP5_NODES = (0.0, _C2, _C3, _C4, _C5, 1.0)
"""The nodes c_i of the six stages of :func:`dormand_prince5_step`: stage i of a step from t
is evaluated at t + c_i h (what a time-dependent right-hand side, e.g. a tip force, sees)."""


def dormand_prince5_step(f: RightHandSide, t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One fixed step of Dormand-Prince 5 (fifth-order solution of the DP5(4) pair).

    This is the simulation's inner loop, so it does not validate its arguments and
    allocates only the (6, k) stage derivatives and a few temporaries.

    Args:
        f: right-hand side ``f(t, x) -> dx/dt``, returning shape (k,).
        t: time at the start of the step [s].
        x: state at ``t``, a float (or complex) array of shape (k,).
        h: step [s].

    Returns:
        The state at ``t + h``, shape (k,) (a new array).
    """
    k = np.empty((6, x.shape[0]), dtype=np.result_type(x.dtype, np.float64))
    k[0] = f(t, x)
    k[1] = f(t + _C2 * h, x + (h * _A21) * k[0])
    k[2] = f(t + _C3 * h, x + h * _A3.dot(k[:2]))
    k[3] = f(t + _C4 * h, x + h * _A4.dot(k[:3]))
    k[4] = f(t + _C5 * h, x + h * _A5.dot(k[:4]))
    k[5] = f(t + h, x + h * _A6.dot(k[:5]))
    result: np.ndarray = x + h * _B.dot(k)
    return result


def dp5_stability_function(z: npt.ArrayLike) -> np.ndarray:
    """The stability function R(z) of :func:`dormand_prince5_step` (complex, elementwise).

    One step applied to x' = λx gives x₁ = R(hλ) x₀ with
    R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 + z⁵/120 + z⁶/600.
    """
    zc = np.asarray(z, dtype=complex)
    coefficients = (1.0 / 600.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0)
    result = np.zeros_like(zc)
    for c in coefficients:  # Horner
        result = result * zc + c
    return result


def dp5_stable_step(eigenvalues: npt.ArrayLike) -> float:
    """The largest step h for which every hλ lies in the DP5 stability region.

    For each eigenvalue λ the ray {hλ : h > 0} is followed from the origin to its first
    exit from {|R(z)| ≤ 1}; the smallest exit step over all λ is returned. Zero and
    growing modes (Re λ > 0, which no step makes decay) are skipped. On the negative
    real axis the limit is hλ ≈ -3.307.

    Args:
        eigenvalues: eigenvalues of the linearised system [1/s], any shape.

    Returns:
        The step [s]; ``inf`` when no eigenvalue bounds it.
    """
    lam = np.asarray(eigenvalues, dtype=complex).reshape(-1)
    lam = lam[(lam.real <= 0.0) & (np.abs(lam) > 0.0)]
    if lam.size == 0:
        return float("inf")
    # |R| along each ray, sampled on r = |hλ| in (0, 8]; the region lies inside |z| < 4.
    radii = np.linspace(1e-3, 8.0, 8001)
    best = float("inf")
    for value in lam:
        direction = value / abs(value)
        # Near the origin |R| = 1 - O(r⁶) can round to just above 1 on the imaginary
        # axis; only a clear exit counts.
        outside = np.abs(dp5_stability_function(radii * direction)) > 1.0 + 1e-12
        first = int(np.argmax(outside)) if outside.any() else -1
        if first < 0:
            continue
        lo, hi = (radii[first - 1] if first > 0 else 0.0), radii[first]
        for _ in range(60):  # bisection to the exit radius
            mid = 0.5 * (lo + hi)
            if abs(dp5_stability_function(mid * direction)) > 1.0 + 1e-12:
                hi = mid
            else:
                lo = mid
        best = min(best, lo / abs(value))
    return best


def reference_solution(
    f: RightHandSide,
    t0: float,
    t1: float,
    x0: npt.ArrayLike,
    rtol: float = 1e-12,
    atol: float = 1e-14,
) -> np.ndarray:
    """Integrate x' = f(t, x) from t0 to t1 with SciPy's Radau (implicit, order 5).

    A reference for convergence studies: over one control interval, with the input held,
    it gives the exact plant response to within the tolerances.

    Args:
        f: right-hand side ``f(t, x) -> dx/dt`` on a 1-D state.
        t0: start time [s].
        t1: end time [s], > t0.
        x0: state at t0, shape (k,).
        rtol: relative tolerance.
        atol: absolute tolerance.

    Returns:
        The state at t1, shape (k,).

    Raises:
        InvalidParameterError: t1 <= t0 or non-positive tolerances.
        SolverError: solve_ivp failed.
    """
    from scipy.integrate import solve_ivp

    start, end = as_real(t0, "t0"), as_real(t1, "t1")
    if end <= start:
        raise InvalidParameterError(f"t1 must be > t0 = {start} s, got {end} s")
    x = as_vector(x0, "x0")
    sol = solve_ivp(
        f,
        (start, end),
        x,
        method="Radau",
        rtol=positive(rtol, "rtol"),
        atol=positive(atol, "atol"),
    )
    if not sol.success:
        raise SolverError(f"solve_ivp (Radau) failed from t = {start} s to {end} s: {sol.message}")
    result: np.ndarray = sol.y[:, -1].copy()
    return result


# ---- exponential Rosenbrock (exprb43): the stiff-aware plant integrator --------------------

_PHI_BLOCKS = 5  # φ0..φ4: exprb43 needs φ1, φ3 and φ4
_TAYLOR_DEGREE = 12
_TAYLOR_NORM = 0.25  # 1-norm of the scaled Taylor argument: truncation below 1e-16 relative
_EIGENVECTOR_CONDITION = 1e6  # above: the eigenvector route loses digits, use the augmented one
_SERIES_RADIUS = 0.5  # below |z|: φ_k(z) from its power series (the recurrence cancels)
_INV_FACTORIAL = [1.0 / math.factorial(k) for k in range(24)]

PhiMatrices = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""φ1(hA/2), φ1(hA), φ3(hA), φ4(hA), each (d, d)."""


def _phi_scalars(z: complex) -> tuple[complex, complex, complex]:
    """φ1(z), φ3(z), φ4(z) of one complex z; φ_{k+1}(z) = (φ_k(z) − 1/k!)/z, φ0 = e^z."""
    if abs(z) < _SERIES_RADIUS:
        # φ4(z) = Σ_j z^j/(j+4)! by Horner (16 terms: < 1e-20 at |z| = 0.5), then downwards
        # φ_k = z φ_{k+1} + 1/k!, which is stable for small z.
        p4: complex = _INV_FACTORIAL[20]
        for j in range(15, -1, -1):
            p4 = p4 * z + _INV_FACTORIAL[4 + j]
        p3 = z * p4 + _INV_FACTORIAL[3]
        return z * (z * p3 + 0.5) + 1.0, p3, p4
    p1 = (cmath.exp(z) - 1.0) / z
    p3 = ((p1 - 1.0) / z - 0.5) / z
    return p1, p3, (p3 - _INV_FACTORIAL[3]) / z


def _phi_by_augmented_exponential(matrix: np.ndarray, h: float) -> PhiMatrices:
    """The φ matrices from exp of one augmented matrix (robust: any A, defective too).

    With Ã = [[hA, I, 0, 0, 0], [0, 0, I, 0, 0], …, [0, 0, 0, 0, 0]] (five blocks), the top
    block row of exp(tÃ) is [e^{thA}, t φ1(thA), t² φ2(thA), t³ φ3(thA), t⁴ φ4(thA)]
    (Sidje, ACM TOMS 24 (1998), Expokit), so exp(Ã/2) gives φ1(hA/2) and one more
    squaring gives the rest. exp by scaling and squaring of a degree-12 Taylor polynomial.
    """
    d = matrix.shape[0]
    size = d * _PHI_BLOCKS
    big = np.zeros((size, size))
    big[:d, :d] = h * matrix
    for k in range(_PHI_BLOCKS - 1):
        big[d * k : d * (k + 1), d * (k + 1) : d * (k + 2)] = np.eye(d)
    norm = float(np.abs(big).sum(axis=0).max())
    squarings = max(1, math.ceil(math.log2(norm / _TAYLOR_NORM)))
    scaled = big / 2.0**squarings
    identity = np.eye(size)
    expo = identity + scaled / _TAYLOR_DEGREE
    for j in range(_TAYLOR_DEGREE - 1, 0, -1):
        expo = identity + scaled.dot(expo) / j
    for _ in range(squarings - 1):
        expo = expo.dot(expo)
    half_phi1 = 2.0 * expo[:d, d : 2 * d]
    expo = expo.dot(expo)
    return half_phi1, expo[:d, d : 2 * d], expo[:d, 3 * d : 4 * d], expo[:d, 4 * d :]


def phi_functions(matrix: npt.ArrayLike, h: float) -> PhiMatrices:
    """φ1(hA/2), φ1(hA), φ3(hA), φ4(hA) of a real square matrix A (exprb43's matrices).

    φ0(z) = e^z, φ_{k+1}(z) = (φ_k(z) − 1/k!)/z (so φ1(z) = (e^z − 1)/z). Through the
    eigendecomposition A = V Λ V⁻¹ (LAPACK dgeev; scalar φ's, by series near 0), which is
    the cheapest for the plant's 2n × 2n Jacobian; when V is ill-conditioned (a nearly
    defective A) or dgeev fails, by one augmented matrix exponential instead.

    Args:
        matrix: A, shape (d, d).
        h: step [s].

    Returns:
        The four (d, d) real matrices.
    """
    A = np.asarray(matrix, dtype=float)
    d = A.shape[0]
    wr, wi, _, vr, info = dgeev(A, compute_vl=0)
    if info == 0:
        V = vr.astype(complex)
        imaginary = wi.tolist()
        j = 0
        while j < d:  # dgeev stores a conjugate pair as (re, im) columns
            if imaginary[j] != 0.0:
                V[:, j] = vr[:, j] + 1j * vr[:, j + 1]
                V[:, j + 1] = V[:, j].conj()
                j += 2
            else:
                j += 1
        _, _, V_inv, solved = zgesv(V, np.eye(d, dtype=complex))
        condition = np.abs(V).sum(axis=0).max() * np.abs(V_inv).sum(axis=0).max()
        if solved == 0 and condition < _EIGENVECTOR_CONDITION:
            scalars = np.empty((4, d), dtype=complex)
            j = 0
            while j < d:
                lam = complex(wr[j], imaginary[j])
                scalars[0, j] = _phi_scalars(0.5 * h * lam)[0]
                scalars[1:, j] = _phi_scalars(h * lam)
                if imaginary[j] != 0.0:  # the conjugate eigenvalue: conjugate φ's
                    scalars[:, j + 1] = scalars[:, j].conj()
                    j += 2
                else:
                    j += 1
            # φ(hA) = V diag(φ(hλ)) V⁻¹, the four matrices in one contraction.
            half_phi1, phi1, phi3, phi4 = np.matmul(V * scalars[:, None, :], V_inv).real
            return half_phi1, phi1, phi3, phi4
    return _phi_by_augmented_exponential(A, h)


def exponential_rosenbrock4_step(
    f: RightHandSide,
    t: float,
    x: np.ndarray,
    h: float,
    jacobian: Callable[[float, np.ndarray, np.ndarray], np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """One step of the exponential Rosenbrock method exprb43, with an error estimate.

    Hochbruck, Ostermann & Schweitzer, SIAM J. Numer. Anal. 47 (2009) 786-803. With
    A = ∂f/∂x at (t, x) and the remainder D(U) = f(U) − f(x) − A (U − x):

        U₂ = x + (h/2) φ1(hA/2) f(x)
        U₃ = x + h φ1(hA) f(x) + h φ1(hA) D(U₂)
        x₁ = x + h φ1(hA) f(x) + h (16φ3 − 48φ4)(hA) D(U₂) + h (−2φ3 + 12φ4)(hA) D(U₃)

    Order 4; the embedded order-3 solution drops the φ4 terms, so x₁ minus it,
    h φ4(hA) (12 D(U₃) − 48 D(U₂)), is the error estimate. The linearised dynamics are
    integrated exactly, so a stiff, nearly linear mode (the plant's fast damped mode)
    does not limit the step: three evaluations of f and one Jacobian per step. Stages are
    evaluated at t, t + h/2 and t + h (an explicitly time-dependent f, such as a
    time-varying tip force, is then integrated to lower order).

    Args:
        f: right-hand side f(t, x) -> dx/dt.
        t: time at the start of the step [s].
        x: state, shape (d,).
        h: step [s].
        jacobian: (t, x, f(t, x)) -> ∂f/∂x, shape (d, d).

    Returns:
        (the state at t + h, the error estimate), each of shape (d,).
    """
    fx = f(t, x)
    A = jacobian(t, x, fx)
    half_phi1, phi1, phi3, phi4 = phi_functions(A, h)
    u2 = x + (0.5 * h) * half_phi1.dot(fx)
    d2 = f(t + 0.5 * h, u2) - fx - A.dot(u2 - x)
    linear = x + h * phi1.dot(fx)
    u3 = linear + h * phi1.dot(d2)
    d3 = f(t + h, u3) - fx - A.dot(u3 - x)
    error = h * phi4.dot(12.0 * d3 - 48.0 * d2)
    x1: np.ndarray = linear + h * phi3.dot(16.0 * d2 - 2.0 * d3) + error
    return x1, error


def finite_difference_jacobian(
    f: RightHandSide, t: float, x: np.ndarray, fx: np.ndarray, relative_step: float = 1.5e-8
) -> np.ndarray:
    """∂f/∂x by forward differences (one evaluation of f per state), shape (d, d).

    Column j is (f(t, x + δ_j e_j) − f(t, x)) / δ_j with δ_j = relative_step · max(1, |x_j|)
    (√ε of float64 by default: about 8 correct digits, which exprb43 needs only to that
    accuracy, since its remainder D(U) absorbs the rest).
    """
    d = x.shape[0]
    jac = np.empty((d, d))
    for j in range(d):
        step = relative_step * max(1.0, abs(float(x[j])))
        shifted = x.copy()
        shifted[j] += step
        jac[:, j] = (f(t, shifted) - fx) / step
    return jac
