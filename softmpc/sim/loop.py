"""The sampled-data loop: a controller at the control period, the plant at a finer step.

:func:`simulate` runs ``controller(t, q, dq, reference)`` once per control period Δt and
holds its τ (zero-order hold) while the plant M(q) q̈ + h(q, q̇) = τ + J_tipᵀ f_ext (eq. (2))
is integrated with fixed-step Dormand-Prince 5 at ``physics_dt``, which divides Δt.

The plant is the ``dyn`` passed to :func:`simulate`; a model-based controller carries its
own model (e.g. ``AnalyticMPC(CurvatureDynamics(other_arm))``), so a model-mismatch study
is one line: build the controller from a different arm than the plant.

Why the physics step is finer than Δt (PAPER-NOTES item 8): with Table III's point masses
the plant's fastest mode decays at ~8000 1/s when straight (damping over the smallest
eigenvalue of M), so one explicit DP5 step per millisecond (hλ ≈ -8, far outside the
stability region, which ends at hλ ≈ -3.3 on the real axis) blows up.
:func:`fastest_time_constant` and :func:`max_stable_step` report these numbers for any
arm; the default physics step (:data:`DEFAULT_PHYSICS_DT`) comes from the convergence
study in docs/control.md (scripts/convergence_study.py).

Divergence is checked after every physics step: the state must be finite, every
|q_i| <= :data:`Q_BOUND` (4π rad, two full turns, beyond any PCC actuator) and every
|q̇_i| <= :data:`DQ_BOUND` (1e4 rad/s); otherwise :class:`SimulationDiverged` is raised.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_real, as_vector, positive
from softmpc.controllers.base import Controller, Reference
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    NonFiniteError,
    ShapeError,
    SimulationDiverged,
    SoftMPCTypeError,
)
from softmpc.model import _dynamics_core
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.kinematics import tip_positions
from softmpc.sim.integrators import (
    DP5_NODES,
    dormand_prince5_step,
    dp5_stable_step,
    exponential_rosenbrock4_step,
    finite_difference_jacobian,
    reference_solution,
)
from softmpc.sim.result import SimulationResult

__all__ = [
    "DEFAULT_PHYSICS_DT",
    "DQ_BOUND",
    "Q_BOUND",
    "SimulationResult",
    "default_physics_step",
    "fastest_time_constant",
    "max_stable_step",
    "plant_eigenvalues",
    "simulate",
]

DEFAULT_PHYSICS_DT = 1.25e-4
"""Default plant step [s] (1/8 ms), from the convergence study (docs/control.md).

The largest step dividing 1 ms whose tip trajectory stays within 1 µm of a 4× finer run
for both paper scenarios and both paper controllers (worst: PID on the sine, 0.81 µm).
"""

STABILITY_MARGIN = 0.5
"""The default step is at most this fraction of :func:`max_stable_step` at q0."""

Q_BOUND = 4.0 * math.pi
"""Largest |q_i| [rad] a simulation accepts before it reports divergence."""

DQ_BOUND = 1e4
"""Largest |q̇_i| [rad/s] a simulation accepts before it reports divergence."""

_DIVIDES_RTOL = 1e-9

INTEGRATORS = ("dp5", "radau", "exprb43")
"""``integrator=`` choices: fixed-step DP5 at physics_dt, Radau (rtol 1e-12) per period, or
the exponential Rosenbrock exprb43 with error-controlled substeps (:data:`EXPRB_TOLERANCE`)."""

EXPRB_TOLERANCE = 1e-8
"""exprb43: the largest error estimate of q [rad] a substep may have; a control period whose
substeps exceed it is integrated again with twice as many (docs/performance.md: at 1e-8 the
paper's ramp and sine stay within ~1e-9 m of the DP5 default and of a 4x finer run)."""


def _plant(dyn: object) -> CurvatureDynamics:
    """``dyn`` if it is a CurvatureDynamics, else SoftMPCTypeError (not an AttributeError later)."""
    if not isinstance(dyn, CurvatureDynamics):
        raise SoftMPCTypeError(
            f"dyn must be a CurvatureDynamics (the plant), got {type(dyn).__name__}"
        )
    return dyn


# ---- the plant's time scales --------------------------------------------------------------


def plant_eigenvalues(dyn: CurvatureDynamics, q: npt.ArrayLike) -> np.ndarray:
    """Eigenvalues of the plant linearised about rest at q, with τ holding it there.

    The state is x = (q, q̇); τ = h(q, 0) (gravity and elasticity balanced), so the
    linearisation is A = [[0, I], [−M⁻¹ ∂h/∂q, −M⁻¹ D]], computed by central differences
    of :meth:`CurvatureDynamics.forward`.

    Args:
        dyn: the plant's dynamics.
        q: bending angles, shape (n,), [rad].

    Returns:
        The 2n eigenvalues [1/s], complex, sorted by decreasing magnitude.
    """
    n = _plant(dyn).n
    qv = as_vector(q, "q", n)
    zero = np.zeros(n)
    _, tau_eq = dyn.mass_matrix_and_bias(qv, zero)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    eps = 1e-7
    for j in range(2 * n):
        dx = np.zeros(2 * n)
        dx[j] = eps
        plus = dyn.forward(qv + dx[:n], dx[n:], tau_eq)
        minus = dyn.forward(qv - dx[:n], -dx[n:], tau_eq)
        A[n:, j] = (plus - minus) / (2.0 * eps)
    eigenvalues = np.linalg.eigvals(A)
    result: np.ndarray = eigenvalues[np.argsort(-np.abs(eigenvalues))]
    return result


def fastest_time_constant(dyn: CurvatureDynamics, q: npt.ArrayLike) -> float:
    """1 / max|λ| over the linearised plant's eigenvalues at rest at q [s].

    For the paper's arm this is the decay time of the damped fast mode (0.125 ms when
    straight).
    """
    return float(1.0 / np.max(np.abs(plant_eigenvalues(dyn, q))))


def max_stable_step(dyn: CurvatureDynamics, q: npt.ArrayLike) -> float:
    """Largest fixed DP5 step [s] that is linearly stable for the plant at rest at q.

    Every hλ of :func:`plant_eigenvalues` must lie in the DP5 stability region
    (:func:`softmpc.sim.integrators.dp5_stable_step`). The closed loop adds the controller's
    feedback, but that acts only at the control period (zero-order hold), so within a
    period the plant's own eigenvalues decide.
    """
    return dp5_stable_step(plant_eigenvalues(dyn, q))


def default_physics_step(
    dyn: CurvatureDynamics, control_dt: float = 1e-3, q0: npt.ArrayLike | None = None
) -> float:
    """The physics step :func:`simulate` uses when ``physics_dt`` is None [s].

    The largest control_dt / m (m a whole number) that is at most both
    :data:`DEFAULT_PHYSICS_DT` (the convergence study's choice for the paper's arm) and
    :data:`STABILITY_MARGIN` × :func:`max_stable_step` at q0 (so lighter or stiffer arms
    get a smaller step).
    """
    dt = positive(control_dt, "control_dt", "s")
    q = np.zeros(dyn.n) if q0 is None else as_vector(q0, "q0", dyn.n)
    target = min(DEFAULT_PHYSICS_DT, STABILITY_MARGIN * max_stable_step(dyn, q))
    steps = max(1, math.ceil(dt / target * (1.0 - _DIVIDES_RTOL)))
    return dt / steps


# ---- the loop -----------------------------------------------------------------------------


def _steps_per_period(control_dt: float, physics_dt: float) -> int:
    ratio = control_dt / physics_dt
    steps = round(ratio)
    if steps < 1 or abs(ratio - steps) > _DIVIDES_RTOL * ratio:
        raise InvalidParameterError(
            f"physics_dt must divide control_dt into a whole number of steps (to within "
            f"{_DIVIDES_RTOL:g} relative), got physics_dt = {physics_dt!r} s and "
            f"control_dt = {control_dt!r} s (ratio {ratio:.12g})"
        )
    return steps


def _external_force(f_ext: object) -> Callable[[float], np.ndarray] | None:
    """f_ext as a function of time returning a checked (2,) force, or None."""
    if f_ext is None:
        return None
    if callable(f_ext):
        fn = f_ext

        def force(t: float) -> np.ndarray:
            value = np.asarray(fn(t), dtype=float)
            if value.shape != (2,) or not np.isfinite(value).all():
                raise ControllerError(
                    f"f_ext(t) must return a finite force of shape (2,) [N], got "
                    f"{value.tolist()} (shape {value.shape}) at t = {t} s"
                )
            return value

        return force
    constant = as_vector(f_ext, "f_ext", 2)  # type: ignore[arg-type]
    return lambda t: constant


def _checked_output(value: object, n: int, what: str, k: int, t: float) -> np.ndarray:
    """A controller's or reference's output as a finite (n,) float array, else ControllerError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ControllerError(
            f"{what} must return a float array of shape ({n},), got {type(value).__name__} "
            f"at step {k} (t = {t:.6g} s)"
        ) from exc
    if arr.shape != (n,):
        raise ControllerError(
            f"{what} must return shape ({n},), got {arr.shape} at step {k} (t = {t:.6g} s)"
        )
    if not np.isfinite(arr).all():
        raise ControllerError(
            f"{what} returned a non-finite value {arr.tolist()} at step {k} (t = {t:.6g} s)"
        )
    return arr


def simulate(
    dyn: CurvatureDynamics,
    controller: Controller,
    reference: Reference,
    t_final: float,
    control_dt: float = 1e-3,
    physics_dt: float | None = None,
    q0: npt.ArrayLike | None = None,
    dq0: npt.ArrayLike | None = None,
    f_ext: npt.ArrayLike | Callable[[float], npt.ArrayLike] | None = None,
    integrator: str = "dp5",
) -> SimulationResult:
    """Run a controller against the plant ``dyn`` from t = 0 to t_final.

    At each t_k = k Δt the controller is called once as ``controller(t_k, q, dq,
    reference)`` (with copies of the state) and its τ is held over [t_k, t_{k+1}); the
    plant is integrated over the period with ``Δt / physics_dt`` fixed DP5 steps. The
    controller is reset first (``controller.reset()``).

    Args:
        dyn: the PLANT's dynamics. The controller carries its own model, so a
            model-mismatch study passes a controller built on another arm.
        controller: the controller; if it has an attribute ``dt`` it must equal
            ``control_dt``.
        reference: callable t -> q_d, shape (n,), [rad].
        t_final: duration [s]; a whole number of control periods (to within 1e-9).
        control_dt: control period Δt [s].
        physics_dt: plant step [s], dividing control_dt; None for
            :func:`default_physics_step`.
        q0: initial bending angles, shape (n,), [rad]; default straight (zeros).
        dq0: initial bending rates, shape (n,), [rad/s]; default at rest (zeros).
        f_ext: planar tip force [N]: None, a constant (2,) array, or a callable
            t -> (2,) evaluated at every integrator stage.
        integrator: "dp5" (fixed-step, the default), "radau" (SciPy Radau with
            rtol 1e-12, atol 1e-14 over each control period; physics_dt is ignored) or
            "exprb43" (exponential Rosenbrock, order 4, exact on the linearised plant so
            the fast damped mode does not limit its step; substeps per period doubled
            from control_dt / physics_dt (default 1) until the error estimate of q is
            within :data:`EXPRB_TOLERANCE`; about 2x faster than "dp5" at its default
            step for the paper's scenarios, at equal or better accuracy).

    "dp5" (with or without a tip force) and "exprb43" without a tip force integrate each
    control period in one call of the plant's compiled core (``CurvatureDynamics(arm)``,
    the default); exprb43 with a tip force and ``compiled=False`` dynamics take the Python
    integrators (same methods, same results to round-off).

    Returns:
        The recorded :class:`SimulationResult`.

    Raises:
        InvalidParameterError: non-positive times, physics_dt not dividing control_dt,
            t_final not a whole number of periods, controller.dt != control_dt, or an
            unknown integrator.
        ControllerError: the controller, reference or f_ext returned a wrong shape or a
            non-finite value (the message names the step and time).
        SimulationDiverged: the state left the finite / physical range (the message
            names the time, the state and the remedy).
    """
    if integrator not in INTEGRATORS:
        raise InvalidParameterError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if not callable(controller) or not hasattr(controller, "reset"):
        raise SoftMPCTypeError(
            f"controller must be callable as controller(t, q, dq, reference) and have "
            f"reset(), got {type(controller).__name__}"
        )
    if not callable(reference):
        raise SoftMPCTypeError(
            f"reference must be a callable t -> q_d, got {type(reference).__name__}"
        )
    n = _plant(dyn).n
    dt = positive(control_dt, "control_dt", "s")
    duration = positive(t_final, "t_final", "s")
    n_steps = round(duration / dt)
    if n_steps < 1 or abs(duration / dt - n_steps) > _DIVIDES_RTOL * duration / dt:
        raise InvalidParameterError(
            f"t_final must be a whole number of control periods, got t_final = {duration!r} s "
            f"and control_dt = {dt!r} s"
        )
    controller_dt = getattr(controller, "dt", None)
    if controller_dt is not None and abs(as_real(controller_dt, "controller.dt") - dt) > 1e-12 * dt:
        raise InvalidParameterError(
            f"controller.dt must equal control_dt, got controller.dt = {controller_dt!r} s "
            f"and control_dt = {dt!r} s"
        )
    q_init = np.zeros(n) if q0 is None else as_vector(q0, "q0", n)
    dq_init = np.zeros(n) if dq0 is None else as_vector(dq0, "dq0", n)
    if integrator == "radau":
        h: float | None = None
        substeps = 1
    elif integrator == "exprb43":
        # The step is error-controlled: physics_dt (default: the control period) is only
        # the coarsest substep; a 4x finer reference is physics_dt = control_dt / 4.
        h_value = dt if physics_dt is None else positive(physics_dt, "physics_dt", "s")
        substeps = _steps_per_period(dt, h_value)
        h = dt / substeps
    else:
        h_value = (
            default_physics_step(dyn, dt, q_init)
            if physics_dt is None
            else positive(physics_dt, "physics_dt", "s")
        )
        substeps = _steps_per_period(dt, h_value)
        h = dt / substeps
    force = _external_force(f_ext)

    mass_matrix_and_bias = dyn.mass_matrix_and_bias
    external_torque = dyn.external_torque
    solve = np.linalg.solve
    concatenate = np.concatenate
    tau_held = np.zeros(n)
    # CurvatureDynamics' unchecked evaluation (one CRBA + one RNEA, no input validation):
    # the state is the loop's own float array, so checking it at every stage is wasted.
    forward_unchecked = getattr(dyn, "_forward_unchecked", None)
    # DP5 periods (with a tip force too) and exprb43 periods without one run in the plant's
    # compiled core: one call per control period, with the same method, error control and
    # divergence checks.
    core = getattr(dyn, "_core", None)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        q, dq = x[:n], x[n:]
        if force is None and forward_unchecked is not None:
            return concatenate((dq, forward_unchecked(q, dq, tau_held)))
        M, bias = mass_matrix_and_bias(q, dq)
        generalized = tau_held - bias
        if force is not None:
            generalized += external_torque(q, force(t))
        return concatenate((dq, solve(M, generalized)))

    def jacobian(t: float, x: np.ndarray, fx: np.ndarray) -> np.ndarray:
        """∂f/∂x = [[0, I], [∂q̈/∂q, ∂q̈/∂q̇]] (lower blocks by forward differences)."""
        A = finite_difference_jacobian(rhs, t, x, fx)
        A[:n] = identity_rows  # the kinematic rows are exact
        return A

    identity_rows = np.eye(n, 2 * n, n)
    exponential_substeps = substeps

    t = np.arange(n_steps + 1) * dt
    q_log = np.empty((n_steps + 1, n))
    dq_log = np.empty((n_steps + 1, n))
    q_ref = np.empty((n_steps + 1, n))
    tau_log = np.empty((n_steps + 1, n))
    controller_time = np.empty(n_steps)
    objective: np.ndarray | None = None
    x = concatenate((q_init, dq_init))
    q_log[0], dq_log[0] = q_init, dq_init

    controller.reset()
    perf_counter = time.perf_counter
    for k in range(n_steps):
        tk = float(t[k])
        q_ref[k] = _checked_output(reference(tk), n, "reference", k, tk)
        start = perf_counter()
        output = controller(tk, x[:n].copy(), x[n:].copy(), reference)
        controller_time[k] = perf_counter() - start
        tau_held[:] = _checked_output(output, n, "controller", k, tk)
        tau_log[k] = tau_held
        value = getattr(controller, "last_objective", None)
        if k == 0 and value is not None:
            objective = np.empty(n_steps + 1)
        if objective is not None:
            objective[k] = _checked_objective(value, k, tk)
        try:
            if integrator == "exprb43":
                # Start from half the last period's substeps: coarse again after a transient.
                start_with = max(substeps, exponential_substeps // 2)
                if core is not None and force is None:
                    x, exponential_substeps = _advance_exponential_compiled(
                        core, x, tau_held, tk, dt, start_with, n
                    )
                else:
                    x, exponential_substeps = _advance_exponential(
                        rhs, jacobian, x, tk, dt, start_with, n
                    )
            elif core is not None and h is not None:  # DP5 (Radau has no fixed step h)
                x = _advance_compiled(core, x, tau_held, tk, h, substeps, n, force)
            else:
                x = _advance(rhs, x, tk, dt, h, substeps, n)
        except SimulationDiverged as exc:
            raise SimulationDiverged(f"{exc}. {_limits(dyn, dt, q_init, h)}") from exc.__cause__
        q_log[k + 1], dq_log[k + 1] = x[:n], x[n:]

    q_ref[n_steps] = _checked_output(reference(float(t[-1])), n, "reference", n_steps, t[-1])
    tau_log[n_steps] = tau_log[n_steps - 1]
    if objective is not None:
        objective[n_steps] = objective[n_steps - 1]
    arm = dyn.arm
    tip = tip_positions(q_log, arm)
    tip_ref = tip_positions(q_ref, arm)
    return SimulationResult(
        t=t,
        q=q_log,
        dq=dq_log,
        q_ref=q_ref,
        tau=tau_log,
        tip=tip,
        tip_ref=tip_ref,
        objective=objective,
        controller_time=controller_time,
        control_dt=dt,
        physics_dt=h,
        integrator=integrator,
    )


def _checked_objective(value: object, k: int, t: float) -> float:
    try:
        result = float(value)  # type: ignore[arg-type]  # checked by the except
    except (TypeError, ValueError) as exc:
        raise ControllerError(
            f"controller.last_objective must be a float once set, got {value!r} at step {k} "
            f"(t = {t:.6g} s)"
        ) from exc
    if not math.isfinite(result):
        raise ControllerError(
            f"controller.last_objective is not finite ({result}) at step {k} (t = {t:.6g} s)"
        )
    return result


def _advance(
    rhs: Callable[[float, np.ndarray], np.ndarray],
    x: np.ndarray,
    t0: float,
    dt: float,
    h: float | None,
    substeps: int,
    n: int,
) -> np.ndarray:
    """Integrate one control period (fixed DP5 substeps, or Radau when h is None)."""
    with np.errstate(over="ignore", invalid="ignore"):
        if h is None:
            try:
                x = reference_solution(rhs, t0, t0 + dt, x)
            except (NonFiniteError, ShapeError, np.linalg.LinAlgError) as exc:
                raise _diverged(t0 + dt, x, None, n, str(exc)) from exc
            _check_bounds(x, t0 + dt, None, n)
            return x
        for j in range(substeps):
            tj = t0 + j * h
            try:
                x = dormand_prince5_step(rhs, tj, x, h)
            except (NonFiniteError, np.linalg.LinAlgError) as exc:
                raise _diverged(tj + h, x, h, n, str(exc)) from exc
            _check_bounds(x, tj + h, h, n)
    return x


def _advance_compiled(
    core: _dynamics_core.DynamicsCore,
    x: np.ndarray,
    tau: np.ndarray,
    t0: float,
    h: float,
    substeps: int,
    n: int,
    force: Callable[[float], np.ndarray] | None = None,
) -> np.ndarray:
    """:func:`_advance` with DP5 in the compiled core: one call per control period.

    A tip force is evaluated here at every stage time of the period (as the Python
    integrator would, t_j + c_i h) and passed to the core as one (6 substeps, 2) array.
    """
    forces = None
    if force is not None:
        forces = np.array(
            [force(tj + c * h) for tj in (t0 + j * h for j in range(substeps)) for c in DP5_NODES]
        )
    y, status, failed = core.advance_dp5(x, tau, h, substeps, Q_BOUND, DQ_BOUND, forces)
    if status == _dynamics_core.NOT_POSITIVE_DEFINITE:
        raise _diverged(t0 + (failed + 1) * h, y, h, n, "M(q) is not positive definite")
    if status != _dynamics_core.OK:
        raise _diverged(t0 + (failed + 1) * h, y, h, n, None)
    return y


_MAX_EXPRB_SUBSTEPS = 4096


def _advance_exponential(
    rhs: Callable[[float, np.ndarray], np.ndarray],
    jacobian: Callable[[float, np.ndarray, np.ndarray], np.ndarray],
    x: np.ndarray,
    t0: float,
    dt: float,
    substeps: int,
    n: int,
) -> tuple[np.ndarray, int]:
    """One control period with exprb43 substeps, doubled until each substep's error
    estimate of q is within :data:`EXPRB_TOLERANCE`; returns the state and the substeps."""
    with np.errstate(over="ignore", invalid="ignore"):
        while True:
            h = dt / substeps
            y = x
            accepted = True
            for j in range(substeps):
                tj = t0 + j * h
                try:
                    y, error = exponential_rosenbrock4_step(rhs, tj, y, h, jacobian)
                except (NonFiniteError, np.linalg.LinAlgError, ValueError) as exc:
                    raise _diverged(tj + h, y, h, n, str(exc)) from exc
                _check_bounds(y, tj + h, h, n)
                if not np.abs(error[:n]).max() <= EXPRB_TOLERANCE:
                    accepted = False
                    break
            if accepted:
                return y, substeps
            if substeps >= _MAX_EXPRB_SUBSTEPS:
                raise _diverged(
                    t0 + dt,
                    y,
                    h,
                    n,
                    f"exprb43 error estimate above {EXPRB_TOLERANCE:g} rad "
                    f"with {substeps} substeps per period",
                )
            substeps *= 2


def _advance_exponential_compiled(
    core: _dynamics_core.DynamicsCore,
    x: np.ndarray,
    tau: np.ndarray,
    t0: float,
    dt: float,
    substeps: int,
    n: int,
) -> tuple[np.ndarray, int]:
    """:func:`_advance_exponential` in the compiled core: one call per control period (the
    same step, Jacobian, error control and divergence checks; the same messages)."""
    y, status, used, failed, stage_q = core.advance_exprb43(
        x, tau, dt, substeps, EXPRB_TOLERANCE, _MAX_EXPRB_SUBSTEPS, Q_BOUND, DQ_BOUND
    )
    if status == _dynamics_core.OK:
        return y, used
    h = dt / used
    t_failed = t0 + failed * h + h  # as _advance_exponential's tj + h
    if status == _dynamics_core.NOT_POSITIVE_DEFINITE:
        # The message of CurvatureDynamics._forward_unchecked's LinAlgError on this path.
        detail = f"M(q) is not positive definite, at q = {stage_q.tolist()}"
        raise _diverged(t_failed, y, h, n, detail)
    if status == _dynamics_core.ABOVE_TOLERANCE:
        raise _diverged(
            t0 + dt,
            y,
            h,
            n,
            f"exprb43 error estimate above {EXPRB_TOLERANCE:g} rad with {used} substeps per period",
        )
    raise _diverged(t_failed, y, h, n, None)


def _check_bounds(x: np.ndarray, t: float, h: float | None, n: int) -> None:
    a = np.abs(x)
    # Written so that NaN fails the test too.
    if not (a[:n].max() <= Q_BOUND and a[n:].max() <= DQ_BOUND):
        raise _diverged(t, x, h, n, None)


def _diverged(
    t: float, x: np.ndarray, h: float | None, n: int, detail: str | None
) -> SimulationDiverged:
    step = "Radau" if h is None else f"physics_dt = {h:.6g} s"
    why = f" ({detail})" if detail else ""
    return SimulationDiverged(
        f"simulation diverged at t = {t:.6g} s with {step}: q = {x[:n].tolist()} rad, "
        f"dq = {x[n:].tolist()} rad/s left the range (finite, |q| <= 4π rad, "
        f"|dq| <= {DQ_BOUND:g} rad/s){why}"
    )


def _limits(dyn: CurvatureDynamics, control_dt: float, q0: np.ndarray, h: float | None) -> str:
    """The remedy part of a divergence message, with this plant's numbers at q0.

    A step well inside the plant's stable DP5 step points at the closed loop rather than
    the integrator (e.g. the paper's MPC on a plant with much less damping than its model
    diverges at any physics step), so the message says which of the two is more likely.
    """
    stable = max_stable_step(dyn, q0)
    text = (
        f"Remedy: use a smaller physics_dt, e.g. the default (physics_dt=None, here "
        f"{default_physics_step(dyn, control_dt, q0):.6g} s); at q0 the plant's fastest time "
        f"constant is {fastest_time_constant(dyn, q0):.3g} s and the largest stable DP5 step "
        f"is {stable:.3g} s"
    )
    if h is None or h <= 0.5 * stable:
        text += (
            ". The step used is well inside that limit, so the closed loop itself is more "
            "likely unstable (a controller tuned for another plant, e.g. less damping than "
            "its model): if a smaller physics_dt diverges at the same time, retune the "
            "controller"
        )
    return text
