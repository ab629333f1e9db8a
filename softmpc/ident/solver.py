"""The optimisation of a fit: trust-region least squares over x = (θ, ξ), multi-start, and
the statistical stopping rule (the Gauss-Newton step below a fraction of the standard
errors of every parameter the data determine)."""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any

import numpy as np
import scipy.optimize

from softmpc.errors import FitError
from softmpc.ident.data import sources
from softmpc.ident.problem import Problem
from softmpc.ident.uncertainty import RELATIVE_ERROR_LIMIT

__all__ = ["SETTLED", "minimise"]


def minimise(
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
    """Minimise ½ Σ ρ(r(x)²) from ``start`` (θ; the initial states from theirs) and
    ``n_starts − 1`` seeded random guesses (θ0 ± ln 1.5); the lowest cost wins.

    Args:
        problem: the residuals and Jacobian.
        start: θ to start from (None: the initial arm's).
        n_starts: optimisations.
        seed: seed of the random guesses.
        loss: ``scipy.optimize.least_squares``'s loss.
        f_scale: the residual [rad] where a robust loss starts to down-weight.
        limit: the most residual evaluations per start.
        executor: the worker processes of the Jacobian's columns (None: in process).
        progress: called with a short status after each residual evaluation.

    Returns:
        (the best start's ``OptimizeResult``, every start's final cost).

    Raises:
        FitError: the best start did not converge within ``limit`` evaluations.
    """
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
            f"the fit to {sources(problem.stretches)} did not converge: {best.message} (final "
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
