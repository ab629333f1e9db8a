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

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from softmpc.errors import InvalidParameterError, SolverError
from softmpc.validation import as_real, as_vector, positive

__all__ = [
    "dormand_prince5_step",
    "dp5_stability_function",
    "dp5_stable_step",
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
