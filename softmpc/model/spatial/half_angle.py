"""The half-angle functions of a bending vector b = (bx, by), as jets in b.

With θ = |b| and w = θ² = bx² + by²,

    σ(w) = sin(θ/2)/θ            the half-sinc s(θ) of :mod:`softmpc.model.half_sinc`
    κ(w) = (1 − cos(θ/2))/θ²  = σ(w/4)²/2
    cos(θ/2)                  = 1 − w κ(w)
    sin θ/θ = 2 σ (1 − w κ),   (1 − cos θ)/θ² = 2 σ²

are even in θ, so they are smooth functions of w and of b, and every 1/θ of a spatial
segment (its chord, its frames, its chain's joint angles) is one of them. σ and its
derivatives by w come from the half-sinc module: below :data:`SQUARE_SERIES_THRESHOLD`
from its series (the polynomial in u = θ² of
:func:`~softmpc.model.half_sinc.series_coefficients`, differentiated in u), above from its
closed forms s, s′, s″, s‴ through

    σ_w = s′/(2θ),   σ_ww = (s″ − s′/θ)/(4θ²),   σ_www = (s‴ − 3 s″/θ + 3 s′/θ²)/(8θ³)

(f(θ) = σ(θ²) differentiated three times), so there is no 0/0 and no second copy of the
series.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from softmpc.model.half_sinc import half_sinc, half_sinc_third, series_coefficients
from softmpc.model.spatial.jet import Jet

__all__ = [
    "SQUARE_SERIES_THRESHOLD",
    "half_cosine",
    "half_sinc_of_square",
    "kappa",
    "sigma",
    "squared_bending",
]

SQUARE_SERIES_THRESHOLD = 1.0
"""Below this θ [rad], σ and its w-derivatives come from the half-sinc series in u = θ².

Higher than the half-sinc's own threshold: dividing s′, s″, s‴ by powers of θ cancels more
than s itself does (σ_www loses ~4e-8 of itself just above 0.25 rad), while the series,
whose first omitted term of σ_www is ~8e-13 of it at θ = 1, stays exact longer. At 1 rad
both sides agree with 50-digit mpmath to 1e-11 (σ_www), 1e-14 (σ_ww) and 1e-15 (σ, σ_w)
relative (docs/model.md; tests/model/spatial/test_spatial_kinematics.py checks it).
"""

_P = np.asarray(series_coefficients()[0])[::-1]  # σ(u) = Σ_j P_j u^j, lowest power first
_POWERS = np.arange(_P.shape[0])
_SERIES = np.zeros((4, _P.shape[0]))  # row k: the coefficients of d^kσ/du^k
_SERIES[0] = _P
for _k in range(1, 4):
    _SERIES[_k, :-1] = _SERIES[_k - 1, 1:] * _POWERS[1:]


def _series(w: np.ndarray) -> np.ndarray:
    """σ and its three w-derivatives from the series, shape (4,) + w.shape."""
    return np.moveaxis(np.power.outer(w, _POWERS) @ _SERIES.T, -1, 0)


def _closed(theta: np.ndarray) -> np.ndarray:
    """σ and its three w-derivatives from the closed forms of s(θ), for θ > 0."""
    s, ds, d2s = half_sinc(theta)
    d3s = half_sinc_third(theta)
    t = theta
    return np.stack(
        (
            s,
            ds / (2.0 * t),
            (d2s - ds / t) / (4.0 * t * t),
            (d3s - 3.0 * d2s / t + 3.0 * ds / (t * t)) / (8.0 * t**3),
        )
    )


def half_sinc_of_square(w: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """σ(w) = sin(√w/2)/√w and its first three derivatives by w, elementwise, exact at 0.

    Args:
        w: squared bending angles θ², any shape, >= 0, [rad²].

    Returns:
        (σ, dσ/dw, d²σ/dw², d³σ/dw³), each of the shape of ``w``.
    """
    w = np.asarray(w, dtype=float)
    small = w < SQUARE_SERIES_THRESHOLD**2
    if small.all():
        result = _series(w)
    elif not small.any():
        result = _closed(np.sqrt(w))
    else:  # each side by its own formula (the small side masked out of the closed forms)
        result = np.where(small, _series(w), _closed(np.sqrt(np.where(small, 1.0, w))))
    return result[0], result[1], result[2], result[3]


def squared_bending(rows: np.ndarray, order: int) -> Jet:
    """w = θ² = bx² + by² as a jet in (bx, by, e), from rows (bx, by, e) of shape (n, 3)."""
    n = rows.shape[0]
    grad = np.zeros((n, 3))
    grad[:, :2] = 2.0 * rows[:, :2]
    hess = third = None
    if order >= 2:
        hess = np.zeros((n, 3, 3))
        hess[:, 0, 0] = hess[:, 1, 1] = 2.0
    if order >= 3:
        third = np.zeros((n, 3, 3, 3))
    return Jet(rows[:, 0] ** 2 + rows[:, 1] ** 2, grad, hess, third)


def sigma(w: Jet) -> Jet:
    """σ = sin(θ/2)/θ as a jet, from the jet of w = θ²."""
    return w.compose(*half_sinc_of_square(w.value))


def kappa(w: Jet) -> Jet:
    """κ = (1 − cos(θ/2))/θ² = σ(w/4)²/2 as a jet, from the jet of w = θ²."""
    quarter = sigma(w * 0.25)
    return 0.5 * (quarter * quarter)


def half_cosine(w: Jet, kappa_w: Jet) -> Jet:
    """cos(θ/2) = 1 − w κ(w) as a jet, from the jets of w and of κ(w)."""
    return 1.0 - w * kappa_w
