"""A small dense QP with box constraints only, as the MPCs pose it, solved by proxsuite.

    minimise ½ xᵀ P x − cᵀ x   subject to   low ≤ x ≤ high

with P symmetric positive definite. proxsuite's dense ProxQP solves box constraints
natively (proxsuite comes from Pinocchio's own ecosystem); the problem is scaled by P's
largest entry first, so ``eps_abs`` is a tolerance relative to the problem's scale.

Exactness. The solver's answer fixes the active set; :meth:`BoxQP.solve` then *polishes*
it: with the active entries at their bounds it solves the equality-constrained KKT system
for the free ones exactly and keeps that answer if it is feasible and its multipliers have
the right signs (the exact QP solution for that active set). Otherwise the solver's own
answer is used, clipped to the box only if it lies within the solver's tolerance of it;
anything further out, or any status other than solved, raises
:class:`~softmpc.errors.SolverError`. The answer never leaves the box.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc._validation import positive, positive_int
from softmpc.errors import SolverError

__all__ = ["BoxQP", "proxqp_module"]


def proxqp_module() -> Any:
    """The ``proxsuite.proxqp`` module (a required dependency), imported at first use so
    that importing the controllers does not load the solver."""
    from proxsuite import proxqp

    return proxqp


class BoxQP:
    """The box-constrained QP of one controller, re-solved every control period.

    Args:
        low: lower bounds, shape (size,), in the variables' unit.
        high: upper bounds, shape (size,), > low.
        owner: the controller's name, for error messages.
        unit: the variables' unit, for error messages (e.g. ``"N·m"``).
        eps_abs: the solver's tolerance on the KKT residuals of the scaled QP (> 0).
        max_iter: the solver's iteration limit (≥ 1).

    Attributes:
        last_iterations: the solver's iterations at the last solve, or None.
        qp: the proxsuite problem (None before the first solve).

    Raises:
        InvalidParameterError: eps_abs <= 0 or max_iter < 1.
    """

    def __init__(
        self,
        low: np.ndarray,
        high: np.ndarray,
        *,
        owner: str,
        unit: str,
        eps_abs: float = 1e-9,
        max_iter: int = 1000,
    ) -> None:
        self.low, self.high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        self.owner, self.unit = owner, unit
        self.eps_abs = positive(eps_abs, "eps_abs")
        self.max_iter = positive_int(max_iter, "max_iter")
        self._proxqp = proxqp_module()
        self.reset()

    def reset(self) -> None:
        """Forget the solver's problem (its next solve sets it up anew)."""
        self.qp: Any = None
        self.last_iterations: int | None = None

    def solve(self, hessian: np.ndarray, linear: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """The minimiser x within the box, starting the solver from ``x0``.

        Args:
            hessian: P, symmetric positive definite, shape (size, size).
            linear: c, shape (size,).
            x0: the solver's starting point (a warm start), shape (size,).

        Raises:
            SolverError: the solver did not solve the problem, or its answer lies
                outside the box by more than its tolerance.
        """
        proxqp = self._proxqp
        scale = float(np.abs(hessian).max())
        hessian, linear = hessian / scale, linear / scale
        qp = self.qp
        if qp is None:
            qp = proxqp.dense.QP(linear.shape[0], 0, 0, True)
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
            qp.settings.verbose = False
            qp.init(hessian, -linear, None, None, None, None, None, self.low, self.high)
            self.qp = qp
        else:
            qp.update(H=hessian, g=-linear, update_preconditioner=True)
        qp.solve(x0, None, None)  # proxsuite warm-starts from x; box multipliers start at 0
        info = qp.results.info
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            raise SolverError(
                f"{self.owner}: the QP solver (proxsuite ProxQP) returned status "
                f"{info.status.name} after {info.iter} iterations (primal residual "
                f"{info.pri_res:.3g}, dual residual {info.dua_res:.3g}, eps_abs "
                f"{self.eps_abs:g})"
            )
        x, z = np.array(qp.results.x), np.array(qp.results.z)
        self.last_iterations = int(info.iter)
        polished = self._polish(hessian, linear, x, z)
        return self._within_box(x) if polished is None else polished

    def _polish(
        self, hessian: np.ndarray, linear: np.ndarray, x: np.ndarray, z: np.ndarray
    ) -> np.ndarray | None:
        """The exact KKT solution for the active set that (x, z) suggests, or None.

        Entries within tolerance of a bound, or with a multiplier pushing them onto it, are
        fixed at the bound; the rest solve P_ff x_f = c_f − P_fa x_a. The result counts only
        if every free entry is within the box and every fixed one's multiplier
        λ = c − P x (the negative gradient of ½xᵀPx − cᵀx) points out of the box.
        """
        tol = 10.0 * self.eps_abs
        at_low = (x <= self.low + tol) | (z < -tol)
        at_high = ~at_low & ((x >= self.high - tol) | (z > tol))
        fixed = at_low | at_high
        result = np.where(at_low, self.low, np.where(at_high, self.high, 0.0))
        free = ~fixed
        if free.any():
            rhs = linear[free] - hessian[np.ix_(free, fixed)] @ result[fixed]
            result[free] = np.linalg.solve(hessian[np.ix_(free, free)], rhs)
        if np.any(result[free] < self.low[free]) or np.any(result[free] > self.high[free]):
            return None
        multipliers = linear - hessian @ result  # KKT: P x − c + λ = 0, λ = c − P x
        if np.any(multipliers[at_low] > 0.0) or np.any(multipliers[at_high] < 0.0):
            return None
        return result

    def _within_box(self, x: np.ndarray) -> np.ndarray:
        """Clip the solver's x to the box if it is within its tolerance of it."""
        tol = 10.0 * self.eps_abs * max(1.0, float(np.abs(x).max()))
        beyond = np.maximum(self.low - x, x - self.high)
        if np.any(beyond > tol):
            worst = int(np.argmax(beyond))
            raise SolverError(
                f"{self.owner}: the QP solver's input {worst} = {x[worst]:.12g} {self.unit} is "
                f"{beyond[worst]:.3g} {self.unit} outside the limits [{self.low[worst]:g}, "
                f"{self.high[worst]:g}] {self.unit}, beyond its tolerance {tol:.3g}"
            )
        result: np.ndarray = np.clip(x, self.low, self.high)
        return result
