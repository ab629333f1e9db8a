"""Radau IIA (order 5, implicit, error-controlled) per control period, through SciPy.

The stiff-capable reference: every period is integrated by ``scipy.integrate.solve_ivp``
with method Radau at tight tolerances (:func:`reference_solution`), so it resolves any
stiffness, at a cost of many evaluations per period. Convergence studies use it as the
exact plant response over a period.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_real, as_vector, positive
from softmpc.errors import InvalidParameterError, NonFiniteError, ShapeError, SolverError
from softmpc.model.plant import Plant
from softmpc.sim.integrators.base import Force, Integrator, check_state, diverged

__all__ = ["Radau", "reference_solution"]

RightHandSide = Callable[[float, np.ndarray], np.ndarray]


def reference_solution(
    f: RightHandSide,
    t0: float,
    t1: float,
    x0: npt.ArrayLike,
    rtol: float = 1e-12,
    atol: float = 1e-14,
) -> np.ndarray:
    """Integrate x' = f(t, x) from t0 to t1 with SciPy's Radau (implicit, order 5).

    A reference for convergence studies: over one control interval, with the input held,
    it gives the exact plant response to within the tolerances.

    Args:
        f: right-hand side ``f(t, x) -> dx/dt`` on a 1-D state.
        t0: start time [s].
        t1: end time [s], > t0.
        x0: state at t0, shape (k,).
        rtol: relative tolerance.
        atol: absolute tolerance.

    Returns:
        The state at t1, shape (k,).

    Raises:
        InvalidParameterError: t1 <= t0 or non-positive tolerances.
        SolverError: solve_ivp failed.
    """
    from scipy.integrate import solve_ivp

    start, end = as_real(t0, "t0"), as_real(t1, "t1")
    if end <= start:
        raise InvalidParameterError(f"t1 must be > t0 = {start} s, got {end} s")
    x = as_vector(x0, "x0")
    sol = solve_ivp(
        f,
        (start, end),
        x,
        method="Radau",
        rtol=positive(rtol, "rtol"),
        atol=positive(atol, "atol"),
    )
    if not sol.success:
        raise SolverError(f"solve_ivp (Radau) failed from t = {start} s to {end} s: {sol.message}")
    result: np.ndarray = sol.y[:, -1].copy()
    return result


class Radau(Integrator):
    """Radau per control period at rtol 1e-12, atol 1e-14 (no fixed step: ``step`` is None)."""

    name = "radau"
    description = "implicit Radau IIA per period (SciPy), tight tolerances: stiff-proof, slow"

    def __init__(
        self, plant: Plant, control_dt: float, physics_dt: float | None, x0: np.ndarray
    ) -> None:
        super().__init__(plant, control_dt, physics_dt, x0)
        if physics_dt is not None:
            raise InvalidParameterError(
                f"integrator 'radau' chooses its own steps; physics_dt must be None, got "
                f"{physics_dt!r} s"
            )

    def evaluations_per_period(self) -> float:
        return 200.0  # typical of the paper's arm at these tolerances

    def remedy(self, q0: np.ndarray) -> str:
        del q0
        return (
            "Remedy: Radau resolves any stiffness, so the closed loop itself is likely "
            "unstable (retune the controller)"
        )

    def advance(self, x: np.ndarray, u: np.ndarray, t0: float, force: Force | None) -> np.ndarray:
        n, t1 = self.plant.n, t0 + self.control_dt
        with np.errstate(over="ignore", invalid="ignore"):
            try:
                y = reference_solution(self._rhs(u, force), t0, t1, x)
            except (NonFiniteError, ShapeError, SolverError, np.linalg.LinAlgError) as exc:
                raise diverged(t1, x, n, "Radau", str(exc)) from exc
        check_state(y, t1, n, "Radau")
        return y
