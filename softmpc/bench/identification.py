"""The bench's identification row: ``softmpc.fit`` against a plain finite-difference fit.

Data: the paper's arm with its stiffness, damping and mass scaled by 1.3, 0.75 and 1.2,
smoothed steps (``softmpc excite``) with σ = 1e-3 rad noise, over the bench's record length (10 s
in the full bench). Both fits start from the nominal arm and fit the six per-segment
parameters on the first 70 % of the record. ``softmpc.fit`` runs as it ships (compiled
backend, equation-error start, its own convergence test); the baseline is
``scipy.optimize.least_squares`` with its default finite-difference Jacobian (``"2-point"``)
and tolerances over the NumPy backend, from the nominal arm, stopped at a wall-time budget
(then its time is a lower bound).

:func:`bench_fit_jacobian` times ``softmpc.fit`` on the same data twice in one run, with
``jacobian="sensitivity"`` and ``jacobian="fd"``, and compares the two estimates in
standard errors.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.optimize

from softmpc.ident.data import as_records
from softmpc.ident.excite import excite
from softmpc.ident.fit import fit
from softmpc.ident.parameters import parametrise
from softmpc.ident.problem import Problem
from softmpc.model.arm import PAPER_ARM

__all__ = ["BASELINE_BUDGET", "FACTORS", "bench_fit_jacobian", "bench_identification"]

FACTORS = {"stiffness": 1.3, "damping": 0.75, "mass": 1.2}
"""The true arm: the paper's with these factors."""

BASELINE_BUDGET = 300.0
"""The most wall time the baseline fit may take [s]."""

_NAMES = ("stiffness", "damping", "mass")


class _OverBudget(Exception):
    pass


def bench_identification(record_time: float = 10.0) -> dict[str, Any]:
    """Time both fits on one generated record; the worst relative error of each.

    Args:
        record_time: the record's length [s].

    Returns:
        ``{"record_s", "softmpc": {...}, "baseline": {...}, "speedup"}``; each fit's
        ``wall_s``, ``evaluations``, ``worst_error`` (relative, over the six parameters)
        and, for the baseline, ``converged`` (False: stopped at the budget).
    """
    true = PAPER_ARM.scaled(**FACTORS)
    data = excite(true, "steps", record_time, noise=1e-3, seed=1)
    truth = np.array([getattr(s, k) for k in _NAMES for s in true.segments])
    start = time.perf_counter()
    ours = fit(data, PAPER_ARM, _NAMES)
    ours_s = time.perf_counter() - start
    ours_values = np.array(list(ours.values.values()))

    par = parametrise(PAPER_ARM, _NAMES)
    records = as_records(data, PAPER_ARM)
    training = [r.part(0, int(np.ceil(0.7 * r.t.shape[0]))) for r in records]
    problem = Problem(par, training, backend="numpy")
    count = [0]
    last = [par.theta0()]
    start = time.perf_counter()

    def residuals(theta: np.ndarray) -> np.ndarray:
        if time.perf_counter() - start > BASELINE_BUDGET:
            raise _OverBudget
        count[0] += 1
        last[0] = theta.copy()
        return problem.residuals(theta)

    converged = True
    try:
        res = scipy.optimize.least_squares(residuals, par.theta0(), bounds=par.bounds())
        theta = res.x
    except _OverBudget:
        converged, theta = False, last[0]
    base_s = time.perf_counter() - start
    base_values = np.exp(theta)
    return {
        "record_s": record_time,
        "softmpc": {
            "wall_s": ours_s,
            "evaluations": ours.evaluations + ours.jacobians * len(ours.labels),
            "worst_error": float(np.max(np.abs(ours_values / truth - 1.0))),
        },
        "baseline": {
            "wall_s": base_s,
            "evaluations": count[0],
            "worst_error": float(np.max(np.abs(base_values / truth - 1.0))),
            "converged": converged,
        },
        "speedup": base_s / ours_s,
    }


def bench_fit_jacobian(record_time: float = 3.0) -> dict[str, Any]:
    """``softmpc.fit`` of the six per-segment parameters with the sensitivity Jacobian and
    with finite differences, on one generated record (the data of
    :func:`bench_identification`), in one run.

    Args:
        record_time: the record's length [s].

    Returns:
        ``{"record_s", "sensitivity": {...}, "fd": {...}, "speedup",
        "max_difference_in_stderr"}``: each fit's ``wall_s``, ``evaluations`` and
        ``jacobians``; the speed-up fd / sensitivity; the largest |difference| of the two
        estimates over the six parameters in units of the fd fit's standard error.
    """
    # Both fits warm: the equation-error start's one-time import (about 1.6 s) done first.
    import scipy.signal  # noqa: F401

    true = PAPER_ARM.scaled(**FACTORS)
    data = excite(true, "steps", record_time, noise=1e-3, seed=1)
    figures: dict[str, Any] = {"record_s": record_time}
    results = {}
    for method in ("sensitivity", "fd"):
        start = time.perf_counter()
        result = fit(data, PAPER_ARM, _NAMES, jacobian=method)
        figures[method] = {
            "wall_s": time.perf_counter() - start,
            "evaluations": result.evaluations,
            "jacobians": result.jacobians,
        }
        results[method] = result
    ours, theirs = results["sensitivity"], results["fd"]
    difference = [abs(ours.values[k] - theirs.values[k]) / theirs.stderr[k] for k in theirs.values]
    figures["speedup"] = figures["fd"]["wall_s"] / figures["sensitivity"]["wall_s"]
    figures["max_difference_in_stderr"] = float(max(difference))
    return figures
