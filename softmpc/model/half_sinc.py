"""s(q) = sin(q/2)/q and its derivatives: the one home of the half-sinc series.

L·s(q) is half the chord of a segment of length L bent by q (eq. (4)); the kinematics,
the mapping and both dynamics backends (the compiled core receives
:func:`series_coefficients`) evaluate it through this module, so every part of softmpc is
exact at q = 0 in the same way: below :data:`SERIES_THRESHOLD` by its Taylor series, above
by the closed forms.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
import numpy.typing as npt

__all__ = ["SERIES_THRESHOLD", "half_sinc", "half_sinc_third", "series_coefficients"]

SERIES_THRESHOLD = 0.25
"""Below this |q| [rad], sin(q/2)/q and its derivatives come from their Taylor series.

At 0.25 the series truncated after q^14 is exact to ~1e-29, while the closed forms of the
derivatives cancel (s'' most); docs/model.md gives the error on each side of the switch,
which tests/model/test_kinematics.py checks.
"""

_N_TERMS = 8
# sin(q/2)/q = sum_k c_k q^(2k), c_k = (-1)^k / (2^(2k+1) (2k+1)!); with u = q² the series
# and its derivatives are polynomials in u, evaluated by Horner (highest power first).
_COEFFS = [(-1) ** k / (2 ** (2 * k + 1) * math.factorial(2 * k + 1)) for k in range(_N_TERMS)]
_S_HORNER = _COEFFS[::-1]
# ds/dq = q * sum_{k>=1} 2k c_k u^(k-1);  d²s/dq² = sum_{k>=1} 2k (2k-1) c_k u^(k-1)
_DS_HORNER = [2 * k * _COEFFS[k] for k in range(1, _N_TERMS)][::-1]
_D2S_HORNER = [2 * k * (2 * k - 1) * _COEFFS[k] for k in range(1, _N_TERMS)][::-1]
# d³s/dq³ = d/dq P_d2s(q²) = 2q P_d2s'(u) = q * sum_{k>=2} 2k (2k-1) (2k-2) c_k u^(k-2): the
# s'' polynomial differentiated, which is how the compiled core builds it too.
_D3S_HORNER = [2 * k * (2 * k - 1) * (2 * k - 2) * _COEFFS[k] for k in range(2, _N_TERMS)][::-1]

_Number = TypeVar("_Number", float, np.ndarray)


def _horner(coefficients: list[float], u: _Number) -> _Number:
    result: Any = coefficients[0]
    for c in coefficients[1:]:
        result = result * u + c
    return cast(_Number, result)


def _half_sinc_series(q: _Number) -> tuple[_Number, _Number, _Number]:
    """The Taylor series of s, s', s'' (floats or arrays), for |q| < SERIES_THRESHOLD."""
    u = q * q
    return _horner(_S_HORNER, u), q * _horner(_DS_HORNER, u), _horner(_D2S_HORNER, u)


def _half_sinc_closed(
    q: _Number, sin: Callable[[_Number], _Number], cos: Callable[[_Number], _Number]
) -> tuple[_Number, _Number, _Number]:
    """The closed forms of s, s', s'' (q != 0), with math's or NumPy's sin and cos."""
    half = 0.5 * q
    sn, cs = sin(half), cos(half)
    s = sn / q
    ds = cs / (2.0 * q) - sn / (q * q)
    d2s = -sn / (4.0 * q) - cs / (q * q) + 2.0 * sn / (q * q * q)
    return s, ds, d2s


def half_sinc(q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(q) = sin(q/2)/q and its first two derivatives, elementwise, exact near 0.

    L·s(q) is the length of each prismatic joint of the RPPR chain (eq. (4)), i.e. half the
    chord of a segment of length L bent by q.

    Args:
        q: bending angles, any shape, [rad].

    Returns:
        (s, ds/dq, d²s/dq²), each of the shape of ``q``.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim == 0:
        s0, ds0, d2s0 = half_sinc(q.reshape(1))
        return s0.reshape(()), ds0.reshape(()), d2s0.reshape(())
    small = np.abs(q) < SERIES_THRESHOLD
    if not small.any():
        return _half_sinc_closed(q, np.sin, np.cos)
    # Closed forms on the large side (the small side is masked out, so no 0/0 is used);
    # the series only on the small side.
    s, ds, d2s = _half_sinc_closed(np.where(small, 1.0, q), np.sin, np.cos)
    s_ser, ds_ser, d2s_ser = _half_sinc_series(q[small])
    s[small], ds[small], d2s[small] = s_ser, ds_ser, d2s_ser
    return s, ds, d2s


def half_sinc_third(q: npt.ArrayLike) -> np.ndarray:
    """d³s/dq³ of s(q) = sin(q/2)/q, elementwise, exact near 0.

    The derivatives of the dynamics need it: ξ̈ holds L s''(q) q̇², whose q-derivative is
    L s'''(q) q̇². Above :data:`SERIES_THRESHOLD` the closed form

        s''' = −cos(q/2)/(8q) + 3 sin(q/2)/(4q²) + 3 cos(q/2)/q³ − 6 sin(q/2)/q⁴,

    below it q·P(q²), P the s'' series' polynomial differentiated (as :func:`half_sinc`).

    Args:
        q: bending angles, any shape, [rad].

    Returns:
        d³s/dq³ [1/rad³], the shape of ``q``.
    """
    q = np.asarray(q, dtype=float)
    small = np.abs(q) < SERIES_THRESHOLD
    big = np.where(small, 1.0, q)
    half = 0.5 * big
    sn, cs = np.sin(half), np.cos(half)
    q2 = big * big
    closed = -cs / (8.0 * big) + 0.75 * sn / q2 + 3.0 * cs / (q2 * big) - 6.0 * sn / (q2 * q2)
    series = q * _horner(_D3S_HORNER, q * q)
    result: np.ndarray = np.where(small, series, closed)
    return result


def series_coefficients() -> tuple[list[float], list[float], list[float]]:
    """The Horner coefficients (highest power of u = q² first) of s, s'/q and s''.

    s(q) = P_s(u), s'(q) = q·P_ds(u), s''(q) = P_d2s(u) for |q| < :data:`SERIES_THRESHOLD`;
    the compiled core evaluates the same polynomials.
    """
    return list(_S_HORNER), list(_DS_HORNER), list(_D2S_HORNER)
