"""A first estimate by equation error, for the output-error fit to start from.

For an ideal-torque arm, eq. (2) is linear in every segment parameter: the stiffness and
damping enter h through K q and D q̇, the masses and inertias enter M and h linearly (the
rigid equivalent's inertia is linear in each link's mass at a fixed lever). With q, q̇ and
q̈ estimated from the measured curvature by a Savitzky-Golay filter (the input filtered the
same way), the residual of eq. (2),

    e(p) = M(q; p) q̈ + h(q, q̇; p) − u = e(p0) + A (p − p0),

is linear in the parameter values p, so one linear least-squares solve gives p. Each column
of A is the change of e when one value (or shared factor) is doubled. The estimate is
biased by the filter and the noise of q̈; it serves only as the output-error fit's start,
which :func:`softmpc.ident.fit.fit` keeps only if it simulates better than the initial arm.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from softmpc.ident.data import Record
from softmpc.ident.parameters import SEGMENT_PARAMETERS, Parametrisation
from softmpc.model.dynamics import CurvatureDynamics

__all__ = ["WINDOW", "equation_error_guess"]

WINDOW = 0.1
"""The span of the Savitzky-Golay filter (cubic) that estimates q, q̇ and q̈ [s]: long
enough to average the noise out of q̈ (a 1e-3 rad noise at 1 kHz ruins q̈ over 0.03 s),
short against the periods of the motion (`softmpc excite`'s chirp ends at 4 Hz)."""


def equation_error_guess(par: Parametrisation, records: list[Record]) -> np.ndarray | None:
    """θ from equation error, or None when it does not apply.

    It applies to an ideal-torque arm whose fitted parameters are all segment parameters
    (stiffness, damping, mass, inertia, per segment or shared) and to records of at least
    three filter windows (:data:`WINDOW`).
    """
    from scipy.signal import savgol_filter

    if par.arm.actuator is not None or any(
        p.name not in SEGMENT_PARAMETERS for p in par.parameters
    ):
        return None
    samples = []
    for record in records:
        dt = record.period
        size = max(2 * round(WINDOW / dt / 2) + 1, 7)
        half = size // 2
        if record.t.shape[0] < 3 * size:
            continue
        filtered = [savgol_filter(record.q, size, 3, deriv=k, delta=dt, axis=0) for k in range(3)]
        u = savgol_filter(record.u, size, 3, axis=0)
        keep = slice(half, -half)
        samples.append((*(f[keep] for f in filtered), u[keep]))
    if not samples:
        return None
    q, dq, ddq, u = (np.vstack(parts) for parts in zip(*samples, strict=True))
    theta0 = par.theta0()
    base = _residual(par, theta0, q, dq, ddq, u)
    columns = []
    for j, prm in enumerate(par.parameters):
        value = prm.to_value(float(theta0[j]))
        doubled = theta0.copy()
        doubled[j] = prm.to_theta(2.0 * value)
        columns.append((_residual(par, doubled, q, dq, ddq, u) - base) / value)
    A = np.column_stack(columns)
    change, *_ = np.linalg.lstsq(A, -base, rcond=None)
    lower, upper = par.bounds()
    guess = []
    for j, prm in enumerate(par.parameters):
        value = prm.to_value(float(theta0[j])) + float(change[j])
        if not np.isfinite(value) or value <= 0.0:
            return None
        guess.append(prm.to_theta(value))
    return np.clip(np.array(guess), lower, upper)


def _residual(
    par: Parametrisation,
    theta: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    u: np.ndarray,
) -> np.ndarray:
    """M q̈ + h − u over every sample, flattened, for the arm of θ [N·m]."""
    arm, _, _ = par.build(theta)
    backend = CurvatureDynamics(dataclasses.replace(arm, actuator=None)).backend
    out = np.empty_like(u)
    for k in range(q.shape[0]):
        M, h = backend.mass_matrix_and_bias(q[k], dq[k])
        out[k] = M @ ddq[k] + h - u[k]
    return out.ravel()
