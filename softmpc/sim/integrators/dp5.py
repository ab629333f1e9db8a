"""Fixed-step Dormand-Prince 5: the paper's plant integrator (Sec. IV).

:func:`dormand_prince5_step` is one step of the DP5(4) pair's fifth-order solution (the
embedded estimate is not needed at a fixed step, nor the FSAL seventh stage): six
evaluations of the right-hand side. The explicit step is stable only for hλ inside
:func:`dp5_stability_function`'s region, so :func:`default_physics_step` takes the largest
step dividing the control period that is within both :data:`DEFAULT_PHYSICS_DT` (the
convergence study's choice for the paper's arm, docs/control.md) and half the plant's
largest stable step (:func:`max_stable_step`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from softmpc.model.backends.base import PeriodStatus
from softmpc.model.linearisation import fastest_time_constant, plant_eigenvalues
from softmpc.model.plant import Plant
from softmpc.sim.integrators.base import (
    DIVIDES_RTOL,
    DQ_BOUND,
    Q_BOUND,
    Force,
    Integrator,
    check_state,
    diverged,
    steps_per_period,
)

__all__ = [
    "DEFAULT_PHYSICS_DT",
    "DP5_NODES",
    "DormandPrince5",
    "default_physics_step",
    "dormand_prince5_step",
    "dp5_stability_function",
    "dp5_stable_step",
    "max_stable_step",
]

RightHandSide = Callable[[float, np.ndarray], np.ndarray]
"""An ODE right-hand side ``f(t, x) -> dx/dt``, state and derivative of the same shape."""

DEFAULT_PHYSICS_DT = 1.25e-4
"""The largest DP5 step [s] (1/8 ms): the convergence study's choice for the paper's arm
(docs/control.md)."""

STABILITY_MARGIN = 0.5
"""The default step is at most this fraction of :func:`max_stable_step` at q0."""

# The Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Nørsett & Wanner,
# Solving ODEs I, Table II.5.2). B5 is the fifth-order solution (equal to the seventh
# row of A, hence FSAL).
_C2, _C3, _C4, _C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63, _A64, _A65 = (
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
)
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# Rows of the tableau as arrays, one dot product per stage.
_A3 = np.array([_A31, _A32])
_A4 = np.array([_A41, _A42, _A43])
_A5 = np.array([_A51, _A52, _A53, _A54])
_A6 = np.array([_A61, _A62, _A63, _A64, _A65])
_B = np.array([_B1, 0.0, _B3, _B4, _B5, _B6])

DP5_NODES = (0.0, _C2, _C3, _C4, _C5, 1.0)
"""The nodes c_i of the six stages of :func:`dormand_prince5_step`: stage i of a step from t
is evaluated at t + c_i h (what a time-dependent right-hand side, e.g. a tip force, sees)."""


def dormand_prince5_step(f: RightHandSide, t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One fixed step of Dormand-Prince 5 (fifth-order solution of the DP5(4) pair).

    The NumPy path of :class:`DormandPrince5`; its arguments are not validated.

    Args:
        f: right-hand side ``f(t, x) -> dx/dt``, returning shape (k,).
        t: time at the start of the step [s].
        x: state at ``t``, a float (or complex) array of shape (k,).
        h: step [s].

    Returns:
        The state at ``t + h``, shape (k,) (a new array).
    """
    k = np.empty((6, x.shape[0]), dtype=np.result_type(x.dtype, np.float64))
    k[0] = f(t, x)
    k[1] = f(t + _C2 * h, x + (h * _A21) * k[0])
    k[2] = f(t + _C3 * h, x + h * _A3.dot(k[:2]))
    k[3] = f(t + _C4 * h, x + h * _A4.dot(k[:3]))
    k[4] = f(t + _C5 * h, x + h * _A5.dot(k[:4]))
    k[5] = f(t + h, x + h * _A6.dot(k[:5]))
    result: np.ndarray = x + h * _B.dot(k)
    return result


def dp5_stability_function(z: npt.ArrayLike) -> np.ndarray:
    """The stability function R(z) of :func:`dormand_prince5_step` (complex, elementwise).

    One step applied to x' = λx gives x₁ = R(hλ) x₀ with
    R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 + z⁵/120 + z⁶/600.
    """
    zc = np.asarray(z, dtype=complex)
    coefficients = (1.0 / 600.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0)
    result = np.zeros_like(zc)
    for c in coefficients:  # Horner
        result = result * zc + c
    return result


def dp5_stable_step(eigenvalues: npt.ArrayLike) -> float:
    """The largest step h for which every hλ lies in the DP5 stability region.

    For each eigenvalue λ the ray {hλ : h > 0} is followed from the origin to its first
    exit from {|R(z)| ≤ 1}; the smallest exit step over all λ is returned. Zero and
    growing modes (Re λ > 0, which no step makes decay) are skipped. On the negative
    real axis the limit is hλ ≈ -3.307.

    Args:
        eigenvalues: eigenvalues of the linearised system [1/s], any shape.

    Returns:
        The step [s]; ``inf`` when no eigenvalue bounds it.
    """
    lam = np.asarray(eigenvalues, dtype=complex).reshape(-1)
    lam = lam[(lam.real <= 0.0) & (np.abs(lam) > 0.0)]
    if lam.size == 0:
        return float("inf")
    # |R| along each ray, sampled on r = |hλ| in (0, 8]; the region lies inside |z| < 4.
    radii = np.linspace(1e-3, 8.0, 8001)
    best = float("inf")
    for value in lam:
        direction = value / abs(value)
        # Near the origin |R| = 1 - O(r⁶) can round to just above 1 on the imaginary
        # axis; only a clear exit counts.
        outside = np.abs(dp5_stability_function(radii * direction)) > 1.0 + 1e-12
        first = int(np.argmax(outside)) if outside.any() else -1
        if first < 0:
            continue
        lo, hi = (radii[first - 1] if first > 0 else 0.0), radii[first]
        for _ in range(60):  # bisection to the exit radius
            mid = 0.5 * (lo + hi)
            if abs(dp5_stability_function(mid * direction)) > 1.0 + 1e-12:
                hi = mid
            else:
                lo = mid
        best = min(best, lo / abs(value))
    return best


def max_stable_step(plant: object, q: npt.ArrayLike) -> float:
    """Largest fixed DP5 step [s] that is linearly stable for the plant at rest at q.

    Every hλ of :func:`~softmpc.model.linearisation.plant_eigenvalues` must lie in the DP5
    stability region (:func:`dp5_stable_step`). The controller acts only at the control
    period (zero-order hold), so within a period the plant's own eigenvalues decide.

    Args:
        plant: a Plant or CurvatureDynamics.
        q: bending angles, shape (n,), [rad].
    """
    return dp5_stable_step(plant_eigenvalues(plant, q))  # type: ignore[arg-type]  # checked there


def default_physics_step(
    plant: object, control_dt: float = 1e-3, q0: npt.ArrayLike | None = None
) -> float:
    """The DP5 step [s] used when ``physics_dt`` is None.

    The largest control_dt / m (m a whole number) that is at most both
    :data:`DEFAULT_PHYSICS_DT` and :data:`STABILITY_MARGIN` × :func:`max_stable_step` at q0
    (so lighter or stiffer arms get a smaller step).
    """
    from softmpc._validation import as_vector, positive

    dt = positive(control_dt, "control_dt", "s")
    n = int(plant.n)  # type: ignore[attr-defined]
    q = np.zeros(n) if q0 is None else as_vector(q0, "q0", n)
    target = min(DEFAULT_PHYSICS_DT, STABILITY_MARGIN * max_stable_step(plant, q))
    steps = max(1, math.ceil(dt / target * (1.0 - DIVIDES_RTOL)))
    return dt / steps


class DormandPrince5(Integrator):
    """Fixed-step DP5 at ``physics_dt`` (default :func:`default_physics_step`).

    Fast path: on the compiled backend, a plant the core can advance
    (:meth:`~softmpc.model.plant.Plant.compiled`: the ideal torque, a
    :class:`~softmpc.model.actuators.PressureLag` with or without a lag, a
    :class:`~softmpc.model.actuators.ValveChamber`) runs each whole period in one C++ call
    (a tip force is evaluated here at every stage time, t_j + c_i h, and passed as one
    array); :attr:`fast_path` says whether it is taken. The step is chosen from the arm's
    eigenvalues either way (:func:`default_physics_step`).
    """

    name = "dp5"
    description = "fixed-step Dormand-Prince 5 (the paper's), step from the plant's stiffness"

    def __init__(
        self, plant: Plant, control_dt: float, physics_dt: float | None, x0: np.ndarray
    ) -> None:
        from softmpc._validation import positive

        super().__init__(plant, control_dt, physics_dt, x0)
        h = (
            default_physics_step(plant, self.control_dt, x0[: plant.n])
            if physics_dt is None
            else positive(physics_dt, "physics_dt", "s")
        )
        self.substeps = steps_per_period(self.control_dt, h)
        self.step = self.control_dt / self.substeps
        self._compiled = plant.compiled()

    @property
    def fast_path(self) -> bool:
        """Whether :meth:`advance` runs each period in one call of the compiled core (a plant
        the core can advance, :meth:`~softmpc.model.plant.Plant.compiled`, on the compiled
        backend; a tip force too), read-only."""
        return self._compiled is not None

    def evaluations_per_period(self) -> float:
        return 6.0 * self.substeps

    def remedy(self, q0: np.ndarray) -> str:
        stable = max_stable_step(self.plant, q0)
        text = (
            f"Remedy: use a smaller physics_dt, e.g. the default (physics_dt=None, here "
            f"{default_physics_step(self.plant, self.control_dt, q0):.6g} s); at q0 the "
            f"plant's fastest time constant is {fastest_time_constant(self.plant, q0):.3g} s "
            f"and the largest stable DP5 step is {stable:.3g} s"
        )
        if self.step is not None and self.step <= 0.5 * stable:
            text += (
                ". The step used is well inside that limit, so the closed loop itself is more "
                "likely unstable (a controller tuned for another plant, e.g. less damping than "
                "its model): if a smaller physics_dt diverges at the same time, retune the "
                "controller"
            )
        return text

    def advance(self, x: np.ndarray, u: np.ndarray, t0: float, force: Force | None) -> np.ndarray:
        h, n = self.control_dt / self.substeps, self.plant.n
        if self._compiled is not None:
            forces = None
            if force is not None:
                forces = np.array(
                    [force(t0 + j * h + c * h) for j in range(self.substeps) for c in DP5_NODES]
                )
            core, actuator, branches, contacts = self._compiled
            y, status, failed = core.advance_dp5(
                x, u, h, self.substeps, Q_BOUND, DQ_BOUND, forces, actuator, branches, contacts
            )
            if status == PeriodStatus.OK:
                return y
            detail = (
                "M(q) is not positive definite"
                if status == PeriodStatus.NOT_POSITIVE_DEFINITE
                else None
            )
            raise diverged(t0 + (failed + 1) * h, y, n, self._step_text(), detail)
        rhs = self._rhs(u, force)
        with np.errstate(over="ignore", invalid="ignore"):
            for j in range(self.substeps):
                tj = t0 + j * h
                try:
                    x = dormand_prince5_step(rhs, tj, x, h)
                except np.linalg.LinAlgError as exc:
                    raise diverged(tj + h, x, n, self._step_text(), str(exc)) from exc
                check_state(x, tj + h, n, self._step_text())
        return x
