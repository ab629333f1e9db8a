"""``softmpc.fit``: an arm's (and actuator's) parameters identified from measured data.

Output-error least squares: θ minimises ½ Σ ρ(r_k(θ)²) with r the simulated minus the
measured curvature (:mod:`softmpc.ident.problem`), the measured input replayed through a
zero-order hold at the data's own sample times (:mod:`softmpc.ident.replay`), by
``scipy.optimize.least_squares`` (trust-region reflective, which keeps θ within its
bounds). Uncertainty from the Jacobian J at the optimum: cov(θ) = s² (JᵀJ)⁻¹ with
s² = Σ r² / (m − p) the residual variance; docs/identification.md justifies each choice.
"""

from __future__ import annotations

import math
import multiprocessing
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.optimize

from softmpc._validation import positive_int
from softmpc.errors import DataError, FitError, IdentifiabilityWarning, InvalidParameterError
from softmpc.ident.data import Record, as_records
from softmpc.ident.equation_error import equation_error_guess
from softmpc.ident.parameters import Parametrisation, parametrise
from softmpc.ident.problem import Problem, set_worker_problem, shooting_stretches
from softmpc.ident.replay import simulate_record
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import SoftArm

__all__ = ["CORRELATION_LIMIT", "RELATIVE_ERROR_LIMIT", "Curve", "FitResult", "fit"]

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal distribution."""

RELATIVE_ERROR_LIMIT = 0.1
"""A parameter whose standard error exceeds this fraction of its value is reported as not
identifiable from the data."""

CORRELATION_LIMIT = 0.99
"""Two parameters whose estimates correlate beyond ±this are reported as not separable."""

MIN_SAMPLES_PER_PARAMETER = 10
"""A fit needs at least this many residuals per fitted parameter."""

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
        stderr: label -> standard error of the value (same unit).
        intervals: label -> 95 % confidence interval (lower, upper).
        initial: label -> value at the start (the initial arm).
        units: label -> unit of the value.
        labels: the parameters in order (rows and columns of ``correlation``).
        correlation: correlation matrix of the estimates, shape (p, p).
        nrmse: ``{"training": (n,), "validation": (n,)}``: RMSE of the curvature per
            segment over the standard deviation of the measured curvature (validation
            absent without held-out data).
        cost: the final cost ½ Σ ρ(r²) [rad²].
        rms_residual: root mean square training residual [rad].
        evaluations: residual evaluations (each one simulation per stretch).
        jacobians: Jacobian evaluations (each p more).
        elapsed: wall time of the fit [s].
        message: the optimiser's termination message.
        starts: the final cost of every start.
        warnings: identifiability warnings (also issued as IdentifiabilityWarning).
        curves: the records with the fitted model's simulation of them.
        offset: the fitted input offset, shape (m,) (zeros when not fitted).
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

    def to_dict(self) -> dict[str, Any]:
        """Everything but the arm and the curves, as JSON-ready Python values."""
        return {
            "parameters": {
                label: {
                    "value": self.values[label],
                    "stderr": self.stderr[label],
                    "ci95": list(self.intervals[label]),
                    "initial": self.initial[label],
                    "unit": self.units[label],
                }
                for label in self.labels
            },
            "correlation": {"labels": self.labels, "matrix": self.correlation.tolist()},
            "nrmse": {k: v.tolist() for k, v in self.nrmse.items()},
            "cost": self.cost,
            "rms_residual": self.rms_residual,
            "evaluations": self.evaluations,
            "jacobians": self.jacobians,
            "time": self.elapsed,
            "message": self.message,
            "starts": self.starts,
            "warnings": self.warnings,
            "offset": self.offset.tolist(),
        }


def fit(
    data: object,
    arm: SoftArm,
    parameters: Sequence[str] = ("stiffness", "damping", "mass"),
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    validation: float | object = 0.3,
    shooting: float | None = None,
    loss: str = "linear",
    f_scale: float = 1e-3,
    starts: int = 1,
    seed: int = 0,
    workers: int = 1,
    backend: str = "auto",
    max_evaluations: int = 60,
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
        shooting: re-initialise the simulation from the measured state every this many
            seconds [s] (multiple shooting, for long or unstable records); None: each
            record in one run.
        loss: ``scipy.optimize.least_squares``'s loss (``"soft_l1"``, ``"huber"``, ...
            are robust to outliers).
        f_scale: the residual [rad] where a robust loss starts to down-weight.
        starts: optimisations from the initial guess and ``starts − 1`` random guesses
            (θ0 ± ln 1.5 for positive parameters); the lowest cost wins.
        seed: seed of the random starts.
        workers: processes evaluating the Jacobian's columns in parallel (1: none).
        backend: the dynamics backend (``"auto"``: the compiled core when installed).
        max_evaluations: the most residual evaluations per start.
        initial: ``"equation-error"``: start from the linear equation-error estimate
            (:mod:`softmpc.ident.equation_error`) where it applies and simulates better
            than the arm; ``"arm"``: start from the arm.
        progress: called with a short status after each residual evaluation.

    Returns:
        The :class:`FitResult`.

    Raises:
        DataError: bad data (:func:`softmpc.ident.data.load_records`), or too few samples
            for the parameters.
        InvalidParameterError: an unknown parameter (with a did-you-mean), bounds that
            exclude the initial guess, an unknown loss, a bad option value.
        FitError: the optimisation did not converge within ``max_evaluations`` (the
            message gives the final cost).
    """
    started = time.perf_counter()
    if not isinstance(arm, SoftArm):
        raise InvalidParameterError(f"arm must be a SoftArm, got {type(arm).__name__}")
    if initial not in ("equation-error", "arm"):
        raise InvalidParameterError(f"initial must be 'equation-error' or 'arm', got {initial!r}")
    if loss not in LOSSES:
        raise InvalidParameterError(f"loss must be one of {', '.join(LOSSES)}, got {loss!r}")
    n_starts = positive_int(starts, "starts")
    n_workers = positive_int(workers, "workers")
    limit = positive_int(max_evaluations, "max_evaluations")
    par = parametrise(arm, parameters, bounds)
    records = as_records(data, arm)
    training, held_out, splits = _split(records, validation, arm)
    if shooting is not None and not (isinstance(shooting, (int, float)) and shooting > 0):
        raise InvalidParameterError(f"shooting must be a time > 0 [s] or None, got {shooting!r}")
    problem = Problem(par, shooting_stretches(training, shooting), backend)
    p = len(par.parameters)
    needed = MIN_SAMPLES_PER_PARAMETER * p
    if problem.size < needed:
        samples = sum(r.t.shape[0] for r in training)
        raise DataError(
            f"the training data hold {samples} samples ({problem.size} residuals); "
            f"identifying {p} parameters needs at least {needed} residuals: give a longer record"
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
        start = _start(problem, training) if initial == "equation-error" else None
        outcome, costs = _minimise(
            problem, start, n_starts, seed, loss, f_scale, limit, executor, progress
        )
    finally:
        if executor is not None:
            executor.shutdown()
    return _result(par, problem, outcome, costs, records, splits, held_out, started, loss)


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


def _start(problem: Problem, training: list[Record]) -> np.ndarray | None:
    """The equation-error estimate, if it applies and simulates better than the arm."""
    guess = equation_error_guess(problem.parametrisation, training)
    if guess is None:
        return None
    r_guess = problem.residuals(guess)
    r_arm = problem.residuals(problem.parametrisation.theta0())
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
    lower, upper = par.bounds()
    theta0 = par.theta0() if start is None else start
    rng = np.random.default_rng(seed)
    guesses = [theta0]
    logs = np.array([p.log for p in par.parameters])
    for _ in range(n_starts - 1):
        shift = rng.uniform(-math.log(1.5), math.log(1.5), theta0.shape)
        spread = np.where(logs, shift, shift * np.maximum(np.abs(theta0), 1e-3))
        guesses.append(np.clip(theta0 + spread, lower, upper))
    count = [0]
    cache: dict[bytes, np.ndarray] = {}
    jacobians = [0]

    def residuals(theta: np.ndarray) -> np.ndarray:
        r = problem.residuals(theta)
        cache.clear()
        cache[theta.tobytes()] = r
        count[0] += 1
        if progress is not None:
            progress(f"evaluation {count[0]}, cost {0.5 * float(r @ r):.4g}")
        return r

    def jacobian(theta: np.ndarray) -> np.ndarray:
        r0 = cache.get(theta.tobytes())
        if r0 is None:
            r0 = residuals(theta)
        J = problem.jacobian(theta, r0, upper, executor)
        jacobians[0] += 1
        if loss == "linear" and _settled(theta, r0, J, lower, upper):
            raise _Converged(theta, r0, J)
        return J

    best: Any = None
    costs: list[float] = []
    for guess in guesses:
        count[0] = jacobians[0] = 0
        try:
            res = scipy.optimize.least_squares(
                residuals,
                guess,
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
            f"the fit did not converge: {best.message} (final cost {best.cost:.6g} rad² after "
            f"{best.nfev} evaluations); raise max_evaluations, give a better initial arm, use "
            "more starts or multiple shooting"
        )
    return best, costs


SETTLED = 0.2
"""A fit has converged when the Gauss-Newton step is below this many standard errors of
every parameter: further iterations would move the estimates by less than their
uncertainty (and cost one Jacobian, p simulations, each)."""


class _Converged(Exception):
    """Raised from the Jacobian to stop least_squares once the estimates have settled."""

    def __init__(self, theta: np.ndarray, r: np.ndarray, J: np.ndarray) -> None:
        super().__init__("settled")
        self.theta, self.r, self.J = theta.copy(), r, J

    def result(self, evaluations: int, jacobians: int) -> Any:
        return scipy.optimize.OptimizeResult(
            x=self.theta,
            fun=self.r,
            jac=self.J,
            cost=0.5 * float(self.r @ self.r),
            nfev=evaluations,
            njev=jacobians,
            status=1,
            message=f"the Gauss-Newton step is below {SETTLED:g} standard errors of every "
            "parameter",
        )


def _settled(
    theta: np.ndarray, r: np.ndarray, J: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> bool:
    """Whether the Gauss-Newton step from θ is below :data:`SETTLED` standard errors."""
    m, p = J.shape
    normal = J.T @ J
    try:
        step = -np.linalg.solve(normal, J.T @ r)
        inverse = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        return False
    step = np.where((theta <= lower) & (step < 0.0) | (theta >= upper) & (step > 0.0), 0.0, step)
    sigma = np.sqrt(max(float(r @ r) / max(m - p, 1), 0.0) * np.maximum(np.diag(inverse), 0.0))
    return bool(np.all(np.abs(step) <= SETTLED * sigma))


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
) -> FitResult:
    theta = res.x
    labels = par.labels
    m, p = res.fun.shape[0], theta.shape[0]
    if loss == "linear":  # least_squares's last Jacobian is the one at the optimum
        r, J = res.fun, res.jac
    else:  # least_squares's are scaled by the loss: the plain ones here
        r = problem.residuals(theta)
        J = problem.jacobian(theta, r, par.bounds()[1])
    variance = float(r @ r) / max(m - p, 1)
    cov_theta = variance * np.linalg.pinv(J.T @ J)
    sigma = np.sqrt(np.maximum(np.diag(cov_theta), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        correlation = cov_theta / np.outer(sigma, sigma)
    correlation = np.nan_to_num(correlation)
    values, stderr, intervals, initial, units = {}, {}, {}, {}, {}
    for k, prm in enumerate(par.parameters):
        value = prm.to_value(float(theta[k]))
        label = prm.label
        values[label] = value
        initial[label] = prm.initial
        units[label] = prm.unit
        if prm.log:
            stderr[label] = value * float(sigma[k])
            intervals[label] = (value * math.exp(-Z95 * sigma[k]), value * math.exp(Z95 * sigma[k]))
        else:
            stderr[label] = float(sigma[k])
            intervals[label] = (value - Z95 * sigma[k], value + Z95 * sigma[k])
    notes = _identifiability(par, values, stderr, sigma, correlation, problem.stretches)
    for note in notes:
        warnings.warn(note, IdentifiabilityWarning, stacklevel=3)
    arm, offset, delay = par.build(theta)
    if isinstance(arm.actuator, PressureLag):  # the arm file's delay: whole sample periods
        period = records[0].period
        arm = replace(arm, actuator=replace(arm.actuator, delay=round(delay / period) * period))
    curves, nrmse = _validate(arm, offset, delay, records, splits, held_out, problem.backend)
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
        warnings=notes,
        curves=curves,
        offset=offset,
    )


def _identifiability(
    par: Parametrisation,
    values: dict[str, float],
    stderr: dict[str, float],
    sigma: np.ndarray,
    correlation: np.ndarray,
    stretches: list[Record],
) -> list[str]:
    """The warnings: a standard error above :data:`RELATIVE_ERROR_LIMIT` of the value (of
    the input's RMS for an offset, of max(delay, one period) for the delay), and pairs of
    the other parameters correlated beyond :data:`CORRELATION_LIMIT`."""
    notes = []
    flagged = set()
    prms = par.parameters
    u = np.vstack([s.u for s in stretches])
    for k, prm in enumerate(prms):
        if prm.log:
            relative, of = float(sigma[k]), "its value"
        elif prm.name == "offset":
            channel = u if prm.index is None else u[:, prm.index]
            scale = max(float(np.sqrt(np.mean(channel**2))), 1e-300)
            relative, of = stderr[prm.label] / scale, "the input's RMS"
        else:
            scale = max(abs(values[prm.label]), stretches[0].period)
            relative, of = stderr[prm.label] / scale, "max(delay, one sample period)"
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


def _validate(
    arm: SoftArm,
    offset: np.ndarray,
    delay: float,
    records: list[Record],
    splits: list[int],
    held_out: list[Record],
    backend: str,
) -> tuple[list[Curve], dict[str, np.ndarray]]:
    """The fitted model run over every record (training part and held-out rest)."""
    curves = []
    for record, split in [*zip(records, splits, strict=True), *((h, 0) for h in held_out)]:
        q = simulate_record(arm, record, offset, delay, backend)
        q_model = np.full_like(record.q, np.nan) if q is None else q
        curves.append(Curve(record.source, record.t, record.q, q_model, split))
    nrmse = {"training": _nrmse([(c.q_measured[: c.split], c.q_model[: c.split]) for c in curves])}
    tails = [(c.q_measured[c.split :], c.q_model[c.split :]) for c in curves]
    if any(t[0].shape[0] > 0 for t in tails):
        nrmse["validation"] = _nrmse(tails)
    return curves, nrmse


def _nrmse(pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """RMSE / standard deviation of the measurement, per segment, over all pairs."""
    pairs = [(a, b) for a, b in pairs if a.shape[0] > 0]
    measured = np.vstack([a for a, _ in pairs])
    model = np.vstack([b for _, b in pairs])
    rmse = np.sqrt(np.mean((model - measured) ** 2, axis=0))
    spread = np.maximum(np.std(measured, axis=0), 1e-12)
    result: np.ndarray = rmse / spread
    return result
