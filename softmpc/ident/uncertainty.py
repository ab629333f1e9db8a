"""A fit's uncertainty from its Jacobian: the covariance and the 95 % intervals.

At the optimum, cov(x) = s² (JᵀJ)⁻¹ (:func:`covariance` gives (JᵀJ)⁻¹; the caller scales
by the residual variance s²). A direction of x the data do not determine, a zero column
of J or a combination of columns that cancels, has an infinite variance: the data say
nothing about it, which a pseudo-inverse would report as a zero uncertainty instead.
:func:`interval` turns a standard error of θ into the value's standard error and 95 %
interval (exp(θ ± 1.96 σ) for a positive parameter fitted in log space), unbounded where
the bound is too large to represent.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Z95", "covariance", "interval"]

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal distribution."""


def covariance(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((JᵀJ)⁻¹ with an infinite variance along every direction J does not determine,
    why each unknown is undetermined: 0 determined, 1 a zero column, 2 dependent columns).

    The columns are normalised first (their scales differ by orders of magnitude); a
    singular value below the rank tolerance of numpy.linalg.matrix_rank marks a dependent
    direction, and every unknown with a share in it is undetermined.
    """
    width = J.shape[1]
    norms = np.linalg.norm(J, axis=0)
    live = np.isfinite(norms) & (norms > 0.0)
    why = np.where(live, 0, 1)
    cov = np.full((width, width), np.nan)
    if np.any(live):
        scaled = J[:, live] / norms[live]
        _, s, vt = np.linalg.svd(scaled, full_matrices=False)
        good = s > s.max() * max(scaled.shape) * np.finfo(float).eps
        inner = (vt[good].T / s[good] ** 2) @ vt[good]
        index = np.flatnonzero(live)
        cov[np.ix_(index, index)] = inner / np.outer(norms[live], norms[live])
        if not np.all(good):
            share = np.max(np.abs(vt[~good]), axis=0) > 1e-6
            why[index[share]] = 2
    undetermined = why > 0
    cov[undetermined, :] = np.nan
    cov[:, undetermined] = np.nan
    cov[undetermined, undetermined] = np.inf
    return cov, why


def interval(value: float, sigma: float, log: bool) -> tuple[float, tuple[float, float]]:
    """(standard error, 95 % interval) of a value whose θ has standard error ``sigma``;
    an interval too wide to represent is unbounded (inf), never an overflow."""
    with np.errstate(over="ignore", invalid="ignore"):
        if log:
            stderr = float(value * np.float64(sigma))
            return stderr, (
                float(value * np.exp(-Z95 * np.float64(sigma))),
                float(value * np.exp(Z95 * np.float64(sigma))),
            )
        return sigma, (value - Z95 * sigma, value + Z95 * sigma)
