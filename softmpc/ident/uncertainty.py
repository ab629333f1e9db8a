"""A fit's uncertainty from its Jacobian: the covariance, the 95 % intervals, and which
parameters the data determine.

At the optimum, cov(x) = s² (JᵀJ)⁻¹ (:func:`covariance` gives (JᵀJ)⁻¹; the caller scales
by the residual variance s²). A direction of x the data do not determine, a zero column
of J or a combination of columns that cancels, has an infinite variance: the data say
nothing about it, which a pseudo-inverse would report as a zero uncertainty instead.
:func:`interval` turns a standard error of θ into the value's standard error and 95 %
interval (exp(θ ± 1.96 σ) for a positive parameter fitted in log space), unbounded where
the bound is too large to represent. :func:`identifiability` words the parameters the data
hardly determine (with the excitation that would), and :func:`check_learned` refuses a fit
in which they determine none.
"""

from __future__ import annotations

import numpy as np

from softmpc.errors import FitError
from softmpc.ident.data import Record, sources
from softmpc.ident.parameters import Parameter, Parametrisation

__all__ = [
    "CORRELATION_LIMIT",
    "RELATIVE_ERROR_LIMIT",
    "REMEDIES",
    "Z95",
    "check_learned",
    "covariance",
    "identifiability",
    "interval",
    "relative_error",
]

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal distribution."""

RELATIVE_ERROR_LIMIT = 0.1
"""A parameter whose standard error exceeds this fraction of its value is reported as not
identifiable from the data."""

CORRELATION_LIMIT = 0.99
"""Two parameters whose estimates correlate beyond ±this are reported as not separable."""

REMEDIES = {
    "stiffness": "hold several bending angles over the range of use (slow steps)",
    "damping": "move faster: a chirp or multisine up to the arm's natural frequency",
    "mass": "accelerate the arm: a chirp or multisine up to its natural frequency, with "
    "large bending so that gravity's torque changes",
    "inertia": "accelerate the arm: a chirp or multisine up to and above its natural frequency",
    "gain": "inputs of several sizes",
    "tau_up": "pressure steps up (inflation), sampled faster than the time constant",
    "tau_down": "pressure steps down (deflation), sampled faster than the time constant",
    "delay": "sharp input changes (steps), sampled faster than the delay",
    "offset": "inputs of both signs, or a return to rest",
    "relaxation_stiffness": "hold steps of bending for several branch time constants (slow "
    "steps), or fit without relaxation if the BIC prefers the elastic arm",
    "relaxation_time": "hold steps of bending for several branch time constants, and move "
    "at rates near 1/τ; a branch of negligible stiffness has no time constant to determine",
}
"""What excitation determines each parameter (the identifiability warnings' remedies)."""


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
    """(standard error, 95 % interval) of a value whose θ has standard error ``sigma``.

    Args:
        value: the fitted value.
        sigma: the standard error of its θ (of ln(value) when ``log``), may be inf.
        log: θ = ln(value): the interval is value · exp(±1.96 σ), else value ± 1.96 σ.

    An interval too wide to represent is unbounded (inf), never an overflow.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        if log:
            stderr = float(value * np.float64(sigma))
            return stderr, (
                float(value * np.exp(-Z95 * np.float64(sigma))),
                float(value * np.exp(Z95 * np.float64(sigma))),
            )
        return sigma, (value - Z95 * sigma, value + Z95 * sigma)


def relative_error(
    prm: Parameter, sigma: float, stderr: float, value: float, u: np.ndarray, period: float
) -> tuple[float, str]:
    """A parameter's standard error relative to its scale, and what the scale is: its
    value (θ's own standard error for a positive one), the input's RMS for an offset,
    max(delay, one sample period) for the delay."""
    if prm.log:
        return sigma, "its value"
    if prm.name == "offset":
        channel = u if prm.index is None else u[:, prm.index]
        with np.errstate(over="ignore"):
            scale = max(float(np.sqrt(np.mean(np.square(channel)))), 1e-300)
        return stderr / scale, "the input's RMS"
    return stderr / max(abs(value), period), "max(delay, one sample period)"


def identifiability(
    par: Parametrisation,
    values: dict[str, float],
    stderr: dict[str, float],
    sigma: np.ndarray,
    why: np.ndarray,
    correlation: np.ndarray,
    stretches: list[Record],
) -> list[str]:
    """The warnings: a standard error above :data:`RELATIVE_ERROR_LIMIT` of the value (of
    the input's RMS for an offset, of max(delay, one period) for the delay) or none at all
    (the data do not determine it), and pairs of the other parameters correlated beyond
    :data:`CORRELATION_LIMIT`."""
    notes = []
    flagged = set()
    prms = par.parameters
    u, period = np.vstack([s.u for s in stretches]), stretches[0].period
    for k, prm in enumerate(prms):
        if why[k]:
            flagged.add(k)
            reason = (
                "the simulated curvature does not depend on it (its column of the Jacobian is zero)"
                if why[k] == 1
                else "its effect on the simulated curvature is that of a combination of the "
                "other unknowns (the Jacobian's columns are dependent)"
            )
            notes.append(
                f"{prm.label} is not identifiable from these data: {reason}, so its "
                f"standard error is unbounded; to determine it, {REMEDIES[prm.name]}"
            )
            continue
        label = prm.label
        relative, of = relative_error(prm, sigma[k], stderr[label], values[label], u, period)
        if not relative <= RELATIVE_ERROR_LIMIT:
            flagged.add(k)
            notes.append(
                f"{prm.label} is not identifiable from these data (standard error "
                f"{100 * relative:.3g} % of {of}); to determine it, {REMEDIES[prm.name]}"
            )
    for i in range(len(prms)):
        for j in range(i + 1, len(prms)):
            if abs(correlation[i, j]) > CORRELATION_LIMIT and not {i, j} & flagged:
                notes.append(
                    f"{prms[i].label} and {prms[j].label} are not separable from these data "
                    f"(correlation {correlation[i, j]:+.4f}); to separate them, "
                    f"{REMEDIES[prms[j].name]}"
                )
    return notes


def check_learned(
    par: Parametrisation,
    why: np.ndarray,
    sigma: np.ndarray,
    stderr: dict[str, float],
    values: dict[str, float],
    stretches: list[Record],
) -> None:
    """Refuse a fit in which no parameter is determined to better than its own size.

    Raises:
        FitError: every parameter's standard error is at least its scale (or unbounded):
            the data hold no excitation the parameters act on.
    """
    u, period = np.vstack([s.u for s in stretches]), stretches[0].period
    shown = []
    for k, prm in enumerate(par.parameters):
        label = prm.label
        relative, _ = relative_error(prm, sigma[k], stderr[label], values[label], u, period)
        if relative < 1.0:
            return
        shown.append(
            f"{label} {'unbounded: no effect' if why[k] == 1 else f'{100 * relative:.3g} %'}"
            if why[k] != 2
            else f"{label} unbounded: dependent"
        )
    raise FitError(
        f"the fit learned nothing from {sources(stretches)}: the data determine none of the "
        f"fitted parameters (standard errors relative to their values: {', '.join(shown)}); "
        "the records hold no motion these parameters act on. Record one that excites them "
        "(softmpc excite), or check the input columns"
    )
