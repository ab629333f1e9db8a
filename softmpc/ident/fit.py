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
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.optimize

from softmpc._validation import non_negative_int, positive, positive_int
from softmpc.errors import (
    ConsistencyWarning,
    DataError,
    FitError,
    IdentifiabilityWarning,
    InvalidParameterError,
    SimulationDiverged,
)
from softmpc.ident.consistency import Consistency, check_consistency
from softmpc.ident.data import Record, as_records, check_sampling_period
from softmpc.ident.equation_error import equation_error_guess
from softmpc.ident.initial_state import INITIAL_STATES, InitialState, memory
from softmpc.ident.parameters import Parametrisation, parametrise
from softmpc.ident.problem import (
    MIN_MEMORY_SAMPLES,
    Problem,
    set_worker_problem,
    shooting_stretches,
)
from softmpc.ident.replay import DIVERGED_RESIDUAL, simulate_record
from softmpc.ident.uncertainty import covariance, interval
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

RELATIVE_ERROR_LIMIT = 0.1
"""A parameter whose standard error exceeds this fraction of its value is reported as not
identifiable from the data."""

CORRELATION_LIMIT = 0.99
"""Two parameters whose estimates correlate beyond ±this are reported as not separable."""

MIN_SAMPLES_PER_PARAMETER = 10
"""A fit needs at least this many residuals per fitted parameter (beyond the initial
states' values)."""

MAX_WALL_TIME = 3600.0
"""Default wall-time budget of a fit [s] (that of one :func:`softmpc.simulate` run)."""

LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
"""The loss functions ρ of ``scipy.optimize.least_squares`` a fit accepts."""

_REMEDIES = {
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
}


@dataclass(frozen=True)
class Curve:
    """A record and the fitted model's simulation of it, for figures.

    Attributes:
        source: the record's file name.
        t: sample times, shape (N,), [s].
        q_measured: measured curvature, shape (N, n), [rad].
        q_model: the fitted model's curvature, shape (N, n), [rad] (NaN if it diverged).
        split: samples before this index trained the fit, the rest validated it.
    """

    source: str
    t: np.ndarray
    q_measured: np.ndarray
    q_model: np.ndarray
    split: int


@dataclass
class FitResult:
    """The outcome of :func:`fit`.

    Attributes:
        arm: the fitted arm (its actuator's delay rounded to whole sample periods).
        values: label -> fitted value (``stiffness1``, ``mass:shared`` a factor, ``delay``).
        stderr: label -> standard error of the value (same unit; inf: not determined).
        intervals: label -> 95 % confidence interval (lower, upper).
        initial: label -> value at the start (the initial arm).
        units: label -> unit of the value.
        labels: the parameters in order (rows and columns of ``correlation``).
        correlation: correlation matrix of the estimates, shape (p, p) (NaN for a
            parameter the data do not determine).
        nrmse: ``{"training": (n,), "validation": (n,)}``: RMSE of the curvature per
            segment over the standard deviation of the measured curvature (validation
            absent without held-out data).
        cost: the final cost ½ Σ ρ(r²) [rad²].
        rms_residual: root mean square training residual [rad].
        evaluations: residual evaluations (each one simulation per stretch).
        jacobians: Jacobian evaluations (each p more, and one simulation of its stretch
            per initial-state value).
        elapsed: wall time of the fit [s].
        message: the optimiser's termination message.
        starts: the final cost of every start.
        warnings: identifiability and consistency warnings (also issued as
            IdentifiabilityWarning and ConsistencyWarning).
        curves: the records with the fitted model's simulation of them.
        offset: the fitted input offset, shape (m,) (zeros when not fitted).
        initial_state: how the stretches' initial states were set (``"estimate"``,
            ``"rest"``, ``"data"``).
        initial_states: per training stretch: its source, first time [s], q0 [rad],
            q̇0 [rad/s] and z0, and whether they were estimated.
        consistency: the residual against the noise the data show; when it is not
            ``reliable`` the standard errors and intervals are not to be trusted.
    """

    arm: SoftArm
    values: dict[str, float]
    stderr: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    initial: dict[str, float]
    units: dict[str, str]
    labels: list[str]
    correlation: np.ndarray
    nrmse: dict[str, np.ndarray]
    cost: float
    rms_residual: float
    evaluations: int
    jacobians: int
    elapsed: float
    message: str
    starts: list[float]
    warnings: list[str] = field(default_factory=list)
    curves: list[Curve] = field(default_factory=list, repr=False)
    offset: np.ndarray = field(default_factory=lambda: np.zeros(0))
    initial_state: str = "estimate"
    initial_states: list[dict[str, Any]] = field(default_factory=list, repr=False)
    consistency: Consistency | None = None

    @property
    def reliable(self) -> bool:
        """Whether the residual is consistent with the noise, so the intervals hold."""
        return self.consistency is None or self.consistency.reliable

    def to_dict(self) -> dict[str, Any]:
        """Everything but the arm and the curves, as JSON-ready Python values."""
        return {
            "parameters": {
                label: {
                    "value": self.values[label],
                    "stderr": self.stderr[label],
                    "ci95": list(self.intervals[label]),
                    "ci95_reliable": self.reliable,
                    "initial": self.initial[label],
                    "unit": self.units[label],
                }
                for label in self.labels
            },
            "correlation": {"labels": self.labels, "matrix": self.correlation.tolist()},
            "nrmse": {k: v.tolist() for k, v in self.nrmse.items()},
            "cost": self.cost,
            "rms_residual": self.rms_residual,
            "reliable": self.reliable,
            "consistency": None if self.consistency is None else self.consistency.to_dict(),
            "evaluations": self.evaluations,
            "jacobians": self.jacobians,
            "time": self.elapsed,
            "message": self.message,
            "starts": self.starts,
            "warnings": self.warnings,
            "offset": self.offset.tolist(),
            "initial_state": {"mode": self.initial_state, "stretches": self.initial_states},
        }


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
            most the machine's cores).
        backend: the dynamics backend (``"auto"``: the compiled core when installed).
        max_evaluations: the most residual evaluations per start.
        max_wall_time: the fit's wall-time budget [s] (None: none); every replay gets
            what is left of it, as :func:`softmpc.simulate` would.
        initial: ``"equation-error"``: start from the linear equation-error estimate
            (:mod:`softmpc.ident.equation_error`) where it applies and simulates better
            than the arm; ``"arm"``: start from the arm.
        progress: called with a short status after each residual evaluation.

    Returns:
        The :class:`FitResult`.

    Raises:
        DataError: bad data (:func:`softmpc.ident.data.load_records`), a sampling period
            implausible for the arm (times in milliseconds), or too few samples for the
            parameters.
        InvalidParameterError: an unknown parameter (with a did-you-mean), bounds that
            exclude the initial guess, an unknown loss or initial-state mode, a bad
            option value.
        FitError: the model diverges on the data at the initial guess, the optimisation
            did not converge within ``max_evaluations`` (the message gives the final
            cost), the fitted model diverges, or the data determine none of the fitted
            parameters (no excitation).
        RunTooLongError: the fit would take longer than ``max_wall_time``.
    """
    started = time.perf_counter()
    if not isinstance(arm, SoftArm):
        raise InvalidParameterError(f"arm must be a SoftArm, got {type(arm).__name__}")
    if initial not in ("equation-error", "arm"):
        raise InvalidParameterError(f"initial must be 'equation-error' or 'arm', got {initial!r}")
    if initial_state not in INITIAL_STATES:
        raise InvalidParameterError(
            f"initial_state must be one of {', '.join(INITIAL_STATES)}, got {initial_state!r}"
        )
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
    problem = Problem(par, shooting_stretches(training, shooting), backend, initial_state, budget)
    p = len(par.parameters)
    needed = MIN_SAMPLES_PER_PARAMETER * p + problem.states.size
    if problem.size < needed:
        samples = sum(r.t.shape[0] for r in training)
        states = f" and {problem.states.size} initial-state values" if problem.states.size else ""
        raise DataError(
            f"the training data ({_sources(training)}) hold {samples} samples "
            f"({problem.size} residuals); "
            f"identifying {p} parameters{states} needs at least {needed} residuals: give a "
            "longer record"
            + (", longer shooting intervals" if shooting is not None and states else "")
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
        outcome, costs = _minimise(
            problem, start, n_starts, rng_seed, loss, f_scale, limit, executor, progress
        )
    finally:
        if executor is not None:
            executor.shutdown()
    return _result(par, problem, outcome, costs, records, splits, held_out, started, loss, shooting)


def _sources(records: Sequence[Record]) -> str:
    """The records' file names, for messages."""
    return ", ".join(dict.fromkeys(r.source for r in records))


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
    for index, stretch in enumerate(problem.stretches):
        try:
            problem.simulate(x, index)
        except SimulationDiverged as exc:
            raise FitError(
                f"{stretch.source}: the initial model diverges on the data (t = "
                f"{stretch.t[0]:.6g}-{stretch.t[-1]:.6g} s), so the fit could learn nothing "
                f"from them: {exc}. Check the record: its first samples (the initial "
                "state), an absurd input, the time unit (seconds); or give an initial arm "
                "closer to the truth"
            ) from exc


def _start(problem: Problem, training: list[Record]) -> np.ndarray | None:
    """The equation-error estimate, if it applies and simulates better than the arm."""
    guess = equation_error_guess(problem.parametrisation, training)
    if guess is None:
        return None
    r_guess = problem.residuals(problem.start(guess))
    r_arm = problem.residuals(problem.start(problem.parametrisation.theta0()))
    return guess if float(r_guess @ r_guess) < float(r_arm @ r_arm) else None


def _minimise(
    problem: Problem,
    start: np.ndarray | None,
    n_starts: int,
    seed: int,
    loss: str,
    f_scale: float,
    limit: int,
    executor: Executor | None,
    progress: Callable[[str], None] | None,
) -> tuple[Any, list[float]]:
    par = problem.parametrisation
    lower, upper = problem.bounds()
    p = problem.p
    theta0 = par.theta0() if start is None else start
    rng = np.random.default_rng(seed)
    guesses = [theta0]
    logs = np.array([prm.log for prm in par.parameters])

    def determined(sigma: np.ndarray) -> np.ndarray:
        """The parameters (not the initial states) the data determine: a positive one
        to :data:`RELATIVE_ERROR_LIMIT` (θ's standard error), the others always."""
        check = np.zeros(sigma.shape[0], dtype=bool)
        check[:p] = ~logs | (sigma[:p] <= RELATIVE_ERROR_LIMIT)
        return check

    for _ in range(n_starts - 1):
        shift = rng.uniform(-math.log(1.5), math.log(1.5), theta0.shape)
        spread = np.where(logs, shift, shift * np.maximum(np.abs(theta0), 1e-3))
        guesses.append(np.clip(theta0 + spread, lower[:p], upper[:p]))
    count = [0]
    cache: dict[bytes, np.ndarray] = {}
    jacobians = [0]

    def residuals(x: np.ndarray) -> np.ndarray:
        r = problem.residuals(x)
        cache.clear()
        cache[x.tobytes()] = r
        count[0] += 1
        if progress is not None:
            progress(f"evaluation {count[0]}, cost {0.5 * float(r @ r):.4g}")
        return r

    def jacobian(x: np.ndarray) -> np.ndarray:
        r0 = cache.get(x.tobytes())
        if r0 is None:
            r0 = residuals(x)
        J = problem.jacobian(x, r0, upper, executor)
        jacobians[0] += 1
        if loss == "linear" and _settled(x, r0, J, lower, upper, determined):
            raise _Converged(x, r0, J)
        return J

    best: Any = None
    costs: list[float] = []
    for guess in guesses:
        count[0] = jacobians[0] = 0
        try:
            res = scipy.optimize.least_squares(
                residuals,
                problem.start(guess),
                jac=jacobian,
                bounds=(lower, upper),
                method="trf",
                loss=loss,
                f_scale=f_scale,
                max_nfev=limit,
                x_scale=1.0,
            )
        except _Converged as done:
            res = done.result(count[0], jacobians[0])
        costs.append(float(res.cost))
        if best is None or res.cost < best.cost:
            best = res
    if best.status <= 0 or not math.isfinite(best.cost):
        raise FitError(
            f"the fit to {_sources(problem.stretches)} did not converge: {best.message} (final "
            f"cost {best.cost:.6g} rad² after "
            f"{best.nfev} evaluations); raise max_evaluations, give a better initial arm, use "
            "more starts or multiple shooting"
        )
    return best, costs


SETTLED = 0.2
"""A fit has converged when the Gauss-Newton step is below this many standard errors of
every determined parameter: further iterations would move the estimates by less than
their uncertainty (and cost one Jacobian, p simulations and one per initial-state value,
each)."""


class _Converged(Exception):
    """Raised from the Jacobian to stop least_squares once the estimates have settled."""

    def __init__(self, x: np.ndarray, r: np.ndarray, J: np.ndarray) -> None:
        super().__init__("settled")
        self.x, self.r, self.J = x.copy(), r, J

    def result(self, evaluations: int, jacobians: int) -> Any:
        return scipy.optimize.OptimizeResult(
            x=self.x,
            fun=self.r,
            jac=self.J,
            cost=0.5 * float(self.r @ self.r),
            nfev=evaluations,
            njev=jacobians,
            status=1,
            message=f"the Gauss-Newton step is below {SETTLED:g} standard errors of every "
            "determined parameter",
        )


def _settled(
    x: np.ndarray,
    r: np.ndarray,
    J: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    determined: Callable[[np.ndarray], np.ndarray],
) -> bool:
    """Whether the Gauss-Newton step from x is below :data:`SETTLED` standard errors of
    every determined parameter (``determined(sigma)``: the entries of x to check).

    The step is the joint one, so the parameters' part of it includes what the initial
    states still move them by; a parameter the data do not determine (its standard error
    above :data:`RELATIVE_ERROR_LIMIT` of its value) may wander along a flat valley
    without end and is left out (it is reported as not identifiable).
    """
    m, p = J.shape
    normal = J.T @ J
    try:
        step = -np.linalg.solve(normal, J.T @ r)
        inverse = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        return False
    step = np.where((x <= lower) & (step < 0.0) | (x >= upper) & (step > 0.0), 0.0, step)
    sigma = np.sqrt(max(float(r @ r) / max(m - p, 1), 0.0) * np.maximum(np.diag(inverse), 0.0))
    check = determined(sigma)
    return bool(np.all(np.abs(step[check]) <= SETTLED * sigma[check]))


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
    notes = _identifiability(par, values, stderr, sigma, why, correlation, problem.stretches)
    _learned_something(par, notes, sigma, stderr, values, problem.stretches)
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
    curves, nrmse = _validate(problem, theta, states, records, splits, held_out)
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
    )


def _check_fitted(problem: Problem, r: np.ndarray) -> None:
    """Refuse a fitted model that diverges on a stretch (its residual is the constant)."""
    for rows, stretch in zip(problem.rows, problem.stretches, strict=True):
        if np.all(r[rows] == DIVERGED_RESIDUAL):
            raise FitError(
                f"{stretch.source}: the fitted model diverges on the data (t = "
                f"{stretch.t[0]:.6g}-{stretch.t[-1]:.6g} s); give an initial arm closer to "
                "the truth, tighter bounds, or multiple shooting (--shooting)"
            )


def _relative(
    prm: Any, sigma: float, stderr: float, value: float, u: np.ndarray, period: float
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


def _identifiability(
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
                f"standard error is unbounded; to determine it, {_REMEDIES[prm.name]}"
            )
            continue
        label = prm.label
        relative, of = _relative(prm, sigma[k], stderr[label], values[label], u, period)
        if not relative <= RELATIVE_ERROR_LIMIT:
            flagged.add(k)
            notes.append(
                f"{prm.label} is not identifiable from these data (standard error "
                f"{100 * relative:.3g} % of {of}); to determine it, {_REMEDIES[prm.name]}"
            )
    for i in range(len(prms)):
        for j in range(i + 1, len(prms)):
            if abs(correlation[i, j]) > CORRELATION_LIMIT and not {i, j} & flagged:
                notes.append(
                    f"{prms[i].label} and {prms[j].label} are not separable from these data "
                    f"(correlation {correlation[i, j]:+.4f}); to separate them, "
                    f"{_REMEDIES[prms[j].name]}"
                )
    return notes


def _learned_something(
    par: Parametrisation,
    notes: list[str],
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
    relative = [
        _relative(prm, sigma[k], stderr[prm.label], values[prm.label], u, period)[0]
        for k, prm in enumerate(par.parameters)
    ]
    if all(not r < 1.0 for r in relative):
        raise FitError(
            f"the fit learned nothing from {_sources(stretches)}: the data determine none of "
            "the fitted parameters (every "
            "standard error is at least 100 % of its value, or unbounded): "
            + "; ".join(notes[: len(par.parameters)])
            + ". Record a motion that excites them (softmpc excite), or check the input "
            "columns"
        )


def _validate(
    problem: Problem,
    theta: np.ndarray,
    states: list[InitialState],
    records: list[Record],
    splits: list[int],
    held_out: list[Record],
) -> tuple[list[Curve], dict[str, np.ndarray]]:
    """The fitted model run over every record (training part and held-out rest), each
    from its first stretch's initial state (a held-out record's estimated from its
    start with the parameters fixed, or set by the mode)."""
    plant, offset, delay = problem.model(theta)
    starts = {
        (s.source, float(s.t[0])): state for s, state in zip(problem.stretches, states, strict=True)
    }
    curves = []
    entries = [*zip(records, splits, strict=True), *((h, 0) for h in held_out)]
    for record, split in entries:
        state = starts.get((record.source, float(record.t[0])))
        if state is None:
            state = _held_out_state(problem, theta, record)
        try:
            q_model = simulate_record(
                plant, record, offset, delay, state, max_wall_time=problem.remaining()
            )
        except SimulationDiverged:
            q_model = np.full_like(record.q, np.nan)
        curves.append(Curve(record.source, record.t, record.q, q_model, split))
    nrmse = {"training": _nrmse([(c.q_measured[: c.split], c.q_model[: c.split]) for c in curves])}
    tails = [(c.q_measured[c.split :], c.q_model[c.split :]) for c in curves]
    if any(t[0].shape[0] > 0 for t in tails):
        nrmse["validation"] = _nrmse(tails)
    return curves, nrmse


def _held_out_state(problem: Problem, theta: np.ndarray, record: Record) -> InitialState:
    """A held-out record's initial state: set by the mode, or estimated with θ fixed from
    its start, the initial state's memory (:func:`~softmpc.ident.initial_state.memory`)."""
    arm, _, _ = problem.parametrisation.build(theta)
    length = memory(arm)
    count = record.t.shape[0] if not math.isfinite(length) else math.ceil(length / record.period)
    prefix = record.part(0, min(record.t.shape[0], max(count, MIN_MEMORY_SAMPLES)))
    local = Problem(
        problem.parametrisation,
        [prefix],
        problem.backend,
        problem.states.mode,
        problem.remaining(),
    )
    if local.states.size == 0:
        return local.states.fixed[0]
    p = local.p

    def residuals(xi: np.ndarray) -> np.ndarray:
        return local.residuals(np.concatenate((theta, xi)))

    def jacobian(xi: np.ndarray) -> np.ndarray:
        x = np.concatenate((theta, xi))
        J = local.jacobian(x, local.residuals(x), local.bounds()[1], columns=range(p, local.width))
        return J[:, p:]

    res = scipy.optimize.least_squares(
        residuals, local.states.start(), jac=jacobian, method="trf", max_nfev=10
    )
    return local.states.state(res.x, 0)


def _nrmse(pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """RMSE / standard deviation of the measurement, per segment, over all pairs."""
    pairs = [(a, b) for a, b in pairs if a.shape[0] > 0]
    measured = np.vstack([a for a, _ in pairs])
    model = np.vstack([b for _, b in pairs])
    rmse = np.sqrt(np.mean((model - measured) ** 2, axis=0))
    spread = np.maximum(np.std(measured, axis=0), 1e-12)
    result: np.ndarray = rmse / spread
    return result
