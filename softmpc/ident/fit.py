"""``softmpc.fit``: an arm's (and actuator's) parameters identified from measured data.

Output-error least squares: x = (θ, ξ) minimises ½ Σ ρ(r_k(x)²) with r the simulated minus
the measured curvature (:mod:`softmpc.ident.problem`), the measured input replayed through
a zero-order hold at the data's own sample times (:mod:`softmpc.ident.replay`) from each
stretch's initial state, estimated as the nuisance parameters ξ by default
(:mod:`softmpc.ident.initial_state`), by ``scipy.optimize.least_squares``
(trust-region reflective, which keeps θ within its bounds). Uncertainty from the Jacobian
J at the optimum: cov(x) = s² (JᵀJ)⁻¹ with s² = Σ r² / (m − p − p_ξ) the residual variance,
of which the θ block is the parameters' covariance (the initial states' uncertainty
included); a direction of x the data do not determine (a zero or dependent column of J)
has an infinite variance, never zero. The residual is checked against the noise the data
show (:mod:`softmpc.ident.consistency`); docs/identification.md justifies each choice.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import replace
from typing import Any

import numpy as np

from softmpc._validation import non_negative_int, positive, positive_int
from softmpc.errors import (
    ConsistencyWarning,
    DataError,
    FitError,
    IdentifiabilityWarning,
    InvalidParameterError,
    SimulationDiverged,
)
from softmpc.ident.consistency import check_consistency
from softmpc.ident.data import Record, as_records, check_sampling_period, sources
from softmpc.ident.equation_error import equation_error_guess
from softmpc.ident.initial_state import check_mode, memory
from softmpc.ident.parameters import Parametrisation, parametrise
from softmpc.ident.problem import (
    Problem,
    check_jacobian,
    set_worker_problem,
    shooting_stretches,
)
from softmpc.ident.replay import DIVERGED_RESIDUAL
from softmpc.ident.result import Curve, FitResult, ModelComparison
from softmpc.ident.solver import minimise
from softmpc.ident.uncertainty import (
    CORRELATION_LIMIT,
    RELATIVE_ERROR_LIMIT,
    check_learned,
    covariance,
    identifiability,
    interval,
)
from softmpc.ident.validation import validate
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import SoftArm

__all__ = [
    "CORRELATION_LIMIT",
    "MAX_WALL_TIME",
    "RELATIVE_ERROR_LIMIT",
    "Curve",
    "FitResult",
    "fit",
]

MIN_SAMPLES_PER_PARAMETER = 10
"""A fit needs at least this many residuals per fitted parameter (beyond the initial
states' values)."""

MAX_WALL_TIME = 3600.0
"""Default wall-time budget of a fit [s] (that of one :func:`softmpc.simulate` run)."""

LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
"""The loss functions ρ of ``scipy.optimize.least_squares`` a fit accepts."""


def fit(
    data: object,
    arm: SoftArm,
    parameters: Sequence[str] = ("stiffness", "damping", "mass"),
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    validation: float | object = 0.3,
    shooting: float | None = None,
    initial_state: str = "estimate",
    loss: str = "linear",
    f_scale: float = 1e-3,
    starts: int = 1,
    seed: int = 0,
    workers: int = 1,
    backend: str = "auto",
    max_evaluations: int = 60,
    max_wall_time: float | None = MAX_WALL_TIME,
    initial: str = "equation-error",
    jacobian: str = "sensitivity",
    progress: Callable[[str], None] | None = None,
) -> FitResult:
    """Identify ``parameters`` of ``arm`` from measured data (output-error least squares).

    Args:
        data: a data file (CSV or NPZ, :mod:`softmpc.ident.data`), a
            :class:`~softmpc.ident.data.Record`, a :class:`~softmpc.SimulationResult`, or a
            sequence of them, fitted jointly.
        arm: the initial arm: the initial guess and every parameter not fitted.
        parameters: names of :data:`softmpc.ident.parameters.PARAMETERS`, per segment
            (``"stiffness"``) or one factor for all (``"stiffness:shared"``).
        bounds: ``{name: (lower, upper)}`` on values (factors when shared); default a
            positive parameter within ÷/× 10 of its initial value, delay in [0, 0.5] s.
        validation: the fraction of each record held out at its end (0: none), or
            held-out data (as ``data``), simulated with the fitted model.
        shooting: restart the simulation every this many seconds [s] (multiple shooting,
            for long or unstable records), each interval from its own initial state;
            None: each record in one run.
        initial_state: how each simulated stretch's initial state (q0, q̇0 and the
            actuator's z0) is set: ``"estimate"`` (fitted with the parameters),
            ``"rest"`` or ``"data"`` (:mod:`softmpc.ident.initial_state`).
        loss: ``scipy.optimize.least_squares``'s loss (``"soft_l1"``, ``"huber"``, ...
            are robust to outliers).
        f_scale: the residual [rad] where a robust loss starts to down-weight.
        starts: optimisations from the initial guess and ``starts − 1`` random guesses
            (θ0 ± ln 1.5 for positive parameters); the lowest cost wins.
        seed: seed of the random starts, >= 0.
        workers: processes evaluating the Jacobian's columns in parallel (1: none; at
            most the machine's cores); finite-difference columns only (the sensitivity
            rollouts run in this process).
        backend: the dynamics backend (``"auto"``: the compiled core when installed).
        max_evaluations: the most residual evaluations per start.
        max_wall_time: the fit's wall-time budget [s] (None: none); every replay gets
            what is left of it, as :func:`softmpc.simulate` would.
        initial: ``"equation-error"``: start from the linear equation-error estimate
            (:mod:`softmpc.ident.equation_error`) where it applies and simulates better
            than the arm; ``"arm"``: start from the arm.
        jacobian: ``"sensitivity"``: the Jacobian from the rollout's forward
            sensitivities, r from the same implicit-midpoint rollout (a model or parameter they
            do not cover falls back to forward differences); ``"fd"``: forward
            differences of :func:`softmpc.simulate` (:mod:`softmpc.ident.problem`).
        progress: called with a short status after each residual evaluation.

    Returns:
        The :class:`FitResult`; for a fit of ``relaxation`` (viscoelastic branches) its
        ``comparison`` holds the elastic fit of the other parameters on the same data and
        which of the two the BIC prefers (:class:`~softmpc.ident.result.ModelComparison`).

    Raises:
        DataError: bad data (:func:`softmpc.ident.data.load_records`), a sampling period
            implausible for the arm (times in milliseconds), or too few samples for the
            parameters.
        InvalidParameterError: an unknown parameter (with a did-you-mean), bounds that
            exclude the initial guess, an unknown loss, initial-state mode or Jacobian, a
            bad option value.
        FitError: the model diverges on the data at the initial guess, the optimisation
            did not converge within ``max_evaluations`` (the message gives the final
            cost), the fitted model diverges, or the data determine none of the fitted
            parameters (no excitation).
        RunTooLongError: the fit would take longer than ``max_wall_time``.
    """
    # The keywords as given, for the elastic fit beside a fit of relaxation.
    options = {k: v for k, v in locals().items() if k not in ("data", "arm", "parameters")}
    started = time.perf_counter()
    if not isinstance(arm, SoftArm):
        raise InvalidParameterError(f"arm must be a SoftArm, got {type(arm).__name__}")
    if initial not in ("equation-error", "arm"):
        raise InvalidParameterError(f"initial must be 'equation-error' or 'arm', got {initial!r}")
    check_mode(initial_state)
    check_jacobian(jacobian)
    if loss not in LOSSES:
        raise InvalidParameterError(f"loss must be one of {', '.join(LOSSES)}, got {loss!r}")
    n_starts = positive_int(starts, "starts")
    n_workers = _workers(workers)
    limit = positive_int(max_evaluations, "max_evaluations")
    rng_seed = non_negative_int(seed, "seed")
    budget = None if max_wall_time is None else positive(max_wall_time, "max_wall_time", "s")
    par = parametrise(arm, parameters, bounds)
    records = as_records(data, arm)
    check_sampling_period(records, arm)
    training, held_out, splits = _split(records, validation, arm)
    if held_out:
        check_sampling_period(held_out, arm)
    if shooting is not None and not (
        isinstance(shooting, (int, float)) and math.isfinite(shooting) and shooting > 0
    ):
        raise InvalidParameterError(f"shooting must be a time > 0 [s] or None, got {shooting!r}")
    problem = Problem(
        par, shooting_stretches(training, shooting), backend, initial_state, budget, jacobian
    )
    p = len(par.parameters)
    needed = MIN_SAMPLES_PER_PARAMETER * p + problem.states.size
    if problem.size < needed:
        samples = sum(r.t.shape[0] for r in training)
        states = f" and {problem.states.size} initial-state values" if problem.states.size else ""
        longer = ", longer shooting intervals" if shooting is not None and states else ""
        raise DataError(
            f"the training data ({sources(training)}) hold {samples} samples "
            f"({problem.size} residuals); identifying {p} parameter{'s' if p != 1 else ''}"
            f"{states} needs at least {needed} residuals: give a longer record{longer}"
        )
    executor: Executor | None = None
    if n_workers > 1:
        # fork where there is one: spawn and forkserver re-import the caller's main module
        # in every worker (``python -m softmpc`` would run the command again there, a
        # script without a main guard would rerun itself). Each worker rebuilds its
        # compiled models from the pickled arm.
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else None
        executor = ProcessPoolExecutor(
            n_workers,
            mp_context=multiprocessing.get_context(method),
            initializer=set_worker_problem,
            initargs=(problem,),
        )
    try:
        problem.choose_starts(par.theta0())
        _check_start(problem)
        start = _start(problem, training) if initial == "equation-error" else None
        outcome, costs = minimise(
            problem, start, n_starts, rng_seed, loss, f_scale, limit, executor, progress
        )
    finally:
        if executor is not None:
            executor.shutdown()
    result = _result(
        par, problem, outcome, costs, records, splits, held_out, started, loss, shooting
    )
    if any(p.name.startswith("relaxation") for p in par.parameters):
        result = _compare_elastic(result, data, arm, parameters, options)
    return result


def _workers(value: object) -> int:
    count = positive_int(value, "workers")
    cores = os.cpu_count() or 1
    if count > cores:
        raise InvalidParameterError(
            f"workers must be at most the machine's {cores} cores, got {count}"
        )
    return count


def _split(
    records: list[Record], validation: object, arm: SoftArm
) -> tuple[list[Record], list[Record], list[int]]:
    """(training stretches, held-out records, split index per record)."""
    if isinstance(validation, bool) or not isinstance(validation, (int, float)):
        return records, as_records(validation, arm), [r.t.shape[0] for r in records]
    fraction = float(validation)
    if not 0.0 <= fraction < 1.0:
        raise InvalidParameterError(
            f"validation must be a fraction in [0, 1) or held-out data, got {validation!r}"
        )
    splits = [max(3, math.ceil((1.0 - fraction) * r.t.shape[0])) for r in records]
    return [r.part(0, s) for r, s in zip(records, splits, strict=True)], [], splits


def _check_start(problem: Problem) -> None:
    """Refuse data on which the initial model diverges: the fit could learn nothing.

    Raises:
        FitError: naming the stretch, where the model diverged and the likely causes.
    """
    x = problem.start(problem.parametrisation.theta0())
    r = problem.residuals(x)
    for index, (rows, stretch) in enumerate(zip(problem.rows, problem.stretches, strict=True)):
        if not np.all(r[rows] == DIVERGED_RESIDUAL):
            continue
        try:  # again, for the divergence's message
            problem.simulate(x, index)
        except SimulationDiverged as exc:
            raise FitError(
                f"{stretch.source}: the initial model diverges on the data (t = "
                f"{stretch.t[0]:.6g}-{stretch.t[-1]:.6g} s), so the fit could learn nothing "
                f"from them: {str(exc).split(' Remedy:')[0]} Check the record: its first "
                "samples (the initial state), an absurd input, the time unit (seconds); or "
                "give an initial arm closer to the truth"
            ) from exc


def _start(problem: Problem, training: list[Record]) -> np.ndarray | None:
    """The equation-error estimate, if it applies and simulates better than the arm."""
    guess = equation_error_guess(problem.parametrisation, training)
    if guess is None:
        return None
    r_guess = problem.residuals(problem.start(guess))
    r_arm = problem.residuals(problem.start(problem.parametrisation.theta0()))
    return guess if float(r_guess @ r_guess) < float(r_arm @ r_arm) else None


def _result(
    par: Parametrisation,
    problem: Problem,
    res: Any,
    costs: list[float],
    records: list[Record],
    splits: list[int],
    held_out: list[Record],
    started: float,
    loss: str,
    shooting: float | None,
) -> FitResult:
    x = res.x
    p = problem.p
    theta = x[:p]
    labels = par.labels
    if loss == "linear":  # least_squares's last Jacobian is the one at the optimum
        r, J = res.fun, res.jac
    else:  # least_squares's are scaled by the loss: the plain ones here
        r = problem.residuals(x)
        J = problem.jacobian(x, r, problem.bounds()[1])
    _check_fitted(problem, r)
    m = r.shape[0]
    variance = float(r @ r) / max(m - problem.width, 1)
    full, why_all = covariance(J)
    cov_theta, why = full[:p, :p], why_all[:p]
    with np.errstate(invalid="ignore"):
        sigma = np.sqrt(variance * np.diag(cov_theta))
        correlation = variance * cov_theta / np.outer(sigma, sigma)
    correlation[np.isinf(correlation)] = np.nan
    np.fill_diagonal(correlation, 1.0)
    values, stderr, intervals, initial, units = {}, {}, {}, {}, {}
    for k, prm in enumerate(par.parameters):
        value = prm.to_value(float(theta[k]))
        label = prm.label
        values[label] = value
        initial[label] = prm.initial
        units[label] = prm.unit
        stderr[label], intervals[label] = interval(value, float(sigma[k]), prm.log)
    notes = identifiability(par, values, stderr, sigma, why, correlation, problem.stretches)
    check_learned(par, why, sigma, stderr, values, problem.stretches)
    for note in notes:
        warnings.warn(note, IdentifiabilityWarning, stacklevel=3)
    consistency = check_consistency(
        problem.stretches,
        problem.split(r),
        initial_state=problem.states.mode,
        memory=memory(par.build(theta)[0]),
        shooting=shooting is not None,
    )
    for note in consistency.notes:
        warnings.warn(note, ConsistencyWarning, stacklevel=3)
    arm, offset, delay = par.build(theta)
    if isinstance(arm.actuator, PressureLag):  # the arm file's delay: whole sample periods
        period = records[0].period
        arm = replace(arm, actuator=replace(arm.actuator, delay=round(delay / period) * period))
    states = problem.states.states(x[p:])
    curves, nrmse = validate(problem, theta, states, records, splits, held_out)
    return FitResult(
        arm=arm,
        values=values,
        stderr=stderr,
        intervals=intervals,
        initial=initial,
        units=units,
        labels=labels,
        correlation=correlation,
        nrmse=nrmse,
        cost=float(res.cost),
        rms_residual=math.sqrt(float(r @ r) / m),
        evaluations=int(res.nfev),
        jacobians=int(res.njev or 0),
        elapsed=time.perf_counter() - started,
        message=str(res.message),
        starts=costs,
        warnings=notes + list(consistency.notes),
        curves=curves,
        offset=offset,
        initial_state=problem.states.mode,
        initial_states=[
            {
                "source": stretch.source,
                "t0": float(stretch.t[0]),
                "q0": state.q.tolist(),
                "dq0": state.dq.tolist(),
                "z0": state.z.tolist(),
                "estimated": problem.states.mode == "estimate",
            }
            for stretch, state in zip(problem.stretches, states, strict=True)
        ],
        consistency=consistency,
        residual_count=m,
        unknowns=problem.width,
    )


def _compare_elastic(
    result: FitResult,
    data: object,
    arm: SoftArm,
    parameters: Sequence[str],
    options: dict[str, Any],
) -> FitResult:
    """``result`` (a fit of ``relaxation``) with the elastic fit beside it: the other
    parameters (or, with ``relaxation`` alone, ``stiffness`` and ``damping``) fitted on the
    arm without its viscoelastic branches, by the same options (:class:`ModelComparison`)."""
    others = [name for name in parameters if str(name).partition(":")[0].strip() != "relaxation"]
    elastic_arm = replace(arm, segments=tuple(replace(s, viscoelastic=()) for s in arm.segments))
    with warnings.catch_warnings():  # the elastic fit's own warnings are not this fit's
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        warnings.simplefilter("ignore", ConsistencyWarning)
        elastic = fit(data, elastic_arm, others or ["stiffness", "damping"], **options)
    part = "validation" if "validation" in result.nrmse else "training"
    result.comparison = ModelComparison(
        rms={"viscoelastic": result.rms_residual, "elastic": elastic.rms_residual},
        nrmse={
            "viscoelastic": result.nrmse[part].tolist(),
            "elastic": elastic.nrmse[part].tolist(),
        },
        unknowns={"viscoelastic": result.unknowns, "elastic": elastic.unknowns},
        bic={"viscoelastic": result.bic, "elastic": elastic.bic},
        elastic_values=elastic.values,
        elastic_arm=elastic.arm,
    )
    return result


def _check_fitted(problem: Problem, r: np.ndarray) -> None:
    """Refuse a fitted model that diverges on a stretch (its residual is the constant)."""
    for rows, stretch in zip(problem.rows, problem.stretches, strict=True):
        if np.all(r[rows] == DIVERGED_RESIDUAL):
            raise FitError(
                f"{stretch.source}: the fitted model diverges on the data (t = "
                f"{stretch.t[0]:.6g}-{stretch.t[-1]:.6g} s); give an initial arm closer to "
                "the truth, tighter bounds, or multiple shooting (--shooting)"
            )
