"""The sampled-data loop: a controller at the control period, the plant between its calls.

:func:`simulate` calls ``controller(t, q, dq, reference)`` once per control period Δt and
holds its command u (zero-order hold; an actuator with a transport delay d receives it d
later, a whole number of periods) while an integrator advances the plant

    M(q) q̈ + h(q, q̇) = τ(q, z, u) + J_tipᵀ f_ext,   ż = f_z(q, q̇, z, u)      (eq. (2))

over the period. The loop never knows how the plant is integrated: it asks the integrator
(:mod:`softmpc.sim.integrators`) to advance one period at a time.

A controller with ``uses_actuator_state = True`` (a pressure loop, the actuator-aware MPC)
is called as ``controller(t, q, dq, reference, z=z)`` with the actuator's state z too (the
chamber pressures a pressure sensor gives).

The plant is the ``plant`` passed to :func:`simulate`; a model-based controller carries its
own model (e.g. ``AnalyticMPC(CurvatureDynamics(other_arm))``), so a model-mismatch study
is one line: build the controller from a different arm than the plant.

With ``estimator=`` the controller is fed by an estimator
(:class:`~softmpc.sim.estimated.EstimatedFeedback`): each period the estimator is given the
sample of q (with the sensor's noise) and the command of the period before, a controller
holding a model is given the estimator's adapted model (``update_model``), and the
controller is called with the estimate; the result carries the estimates.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from threadpoolctl import threadpool_limits

from softmpc._validation import as_real, as_vector, non_negative, positive, positive_int
from softmpc.controllers.base import Controller, Reference
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    SimulationDiverged,
    SoftMPCTypeError,
)
from softmpc.model.kinematics import tip_positions
from softmpc.model.plant import Plant, as_plant
from softmpc.sim.budget import (
    Projection,
    check_recording,
    check_run_cost,
    control_periods,
    run_cost,
)
from softmpc.sim.disturbances import tip_force
from softmpc.sim.estimated import EstimatedFeedback, estimate_columns
from softmpc.sim.integrators import default_integrator, integrator_class
from softmpc.sim.integrators.base import diverged
from softmpc.sim.integrators.selection import check_integrable
from softmpc.sim.result import SimulationResult

__all__ = ["simulate"]

MAX_WALL_TIME = 3600.0
"""Default limit [s] on a run's estimated wall time (``simulate(..., max_wall_time=...)``)."""


def _checked_output(value: object, n: int, what: str, k: int, t: float) -> np.ndarray:
    """A controller's or reference's output as a finite (n,) float array, else ControllerError."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (n,):
        # One reduction for the common case: a finite dot product means every entry is
        # finite (a NaN or inf entry makes it non-finite; overflow falls through to the
        # exact check below).
        if math.isfinite(value.dot(value)):
            return value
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


def _check_interfaces(controller: object, reference: object) -> None:
    if not callable(controller) or not hasattr(controller, "reset"):
        raise SoftMPCTypeError(
            f"controller must be callable as controller(t, q, dq, reference) and have "
            f"reset(), got {type(controller).__name__}"
        )
    if not callable(reference):
        raise SoftMPCTypeError(
            f"reference must be a callable t -> q_d, got {type(reference).__name__}"
        )


def simulate(
    plant: Plant | object,
    controller: Controller,
    reference: Reference,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    integrator: str | None = None,
    physics_dt: float | None = None,
    q0: npt.ArrayLike | None = None,
    dq0: npt.ArrayLike | None = None,
    *,
    f_ext: npt.ArrayLike | Callable[[float], npt.ArrayLike] | None = None,
    z0: npt.ArrayLike | None = None,
    record_every: int = 1,
    max_wall_time: float | None = MAX_WALL_TIME,
    estimator: object | None = None,
    sensor_noise: float = 0.0,
    seed: int = 0,
) -> SimulationResult:
    """Run a controller against a plant from t = 0 to t_final.

    At each t_k = k Δt the controller is called once as ``controller(t_k, q, dq,
    reference)`` (with copies of the state) and its command is held over [t_k, t_{k+1});
    the integrator advances the plant over the period. The controller is reset first.

    Args:
        plant: the PLANT: a :class:`~softmpc.model.plant.Plant` (dynamics + actuator), or a
            :class:`~softmpc.model.dynamics.CurvatureDynamics` (its arm's actuator; the ideal
            torque input for an arm without one), or a
            :class:`~softmpc.model.hybrid.HybridRobot` (q = (q_rigid, q_soft); the rigid
            joints take torques clipped at their effort limits, the soft joints the arm's
            actuator's commands). The controller carries its own model, so a
            model-mismatch study passes a controller built on another arm.
        controller: the controller; if it has an attribute ``dt`` it must equal
            ``control_dt``. It returns the actuator's command u, shape (n_u,); with
            ``uses_actuator_state = True`` it is also given ``z=`` the actuator's state.
        reference: callable t -> q_d, shape (n,), [rad].
        t_final: duration [s]; a whole number of control periods (to within 1e-9).
        control_dt: control period Δt [s].
        integrator: a name of :data:`softmpc.sim.integrators.INTEGRATORS`, or None for the
            default (:func:`softmpc.sim.integrators.default_integrator`: exprb43).
        physics_dt: the integrator's step [s] (None: its default; the coarsest substep
            for exprb43, must be None for radau); must divide control_dt.
        q0: initial bending angles, shape (n,), [rad] (default straight, 0).
        dq0: initial bending rates, shape (n,), [rad/s] (default at rest, 0).
        f_ext: optional planar tip force [N] in the world frame: a constant (2,) or a
            function t -> (2,) (an arm alone: a robot takes none).
        z0: the actuator's initial state, shape (n_z,) (default its rest state, e.g.
            every chamber at the atmosphere).
        record_every: record one sample every this many control periods (a long run's
            recording then fits in memory); must divide the number of periods.
        max_wall_time: refuse a run whose estimated wall time exceeds this [s] (None: no
            limit): up front from the plant's evaluations, and on the way from the time
            the periods so far took.
        estimator: an estimator (the seam of :mod:`softmpc.estimators.base`, e.g.
            ``ESTIMATORS.build("ekf", plant, dt=control_dt, adapt="stiffness")``) at the
            control period, or None (the controller is given the true state). With one,
            the controller is given its estimate from the samples of q, and, when it
            adapts, its model each period (``controller.update_model``).
        sensor_noise: σ of the Gaussian noise added to each sample of q given to the
            estimator [rad] (0: exact samples); unused without an estimator.
        seed: the sensor noise's seed.

    Returns:
        The recorded :class:`~softmpc.sim.result.SimulationResult`.

    Raises:
        SoftMPCTypeError: a plant, controller or reference of the wrong kind.
        InvalidParameterError: non-positive times, physics_dt not dividing control_dt,
            t_final not a whole number of periods, controller.dt or estimator.dt !=
            control_dt, a negative sensor_noise, an actuator delay that is not a whole
            number of periods, an unknown integrator, a recording that would not fit in
            memory, or a plant whose mass matrix is too ill-conditioned to integrate (each
            message gives the numbers and a remedy).
        RunTooLongError: the run is estimated, up front or on the way, to take longer
            than ``max_wall_time`` (the message gives the estimate and a remedy).
        ControllerError: the controller, reference or f_ext returned a wrong shape or a
            non-finite value, or a command outside the actuator's range (the message names
            the step and time).
        SimulationDiverged: the state left the finite / physical range (the message
            names the time, the state and the remedy).
    """
    _check_interfaces(controller, reference)
    feedback = None
    if estimator is not None:
        noise = non_negative(sensor_noise, "sensor_noise", "rad")
        feedback = EstimatedFeedback(controller, estimator, noise=noise, seed=seed)
        _check_period(getattr(estimator, "dt", None), control_dt, "estimator.dt")
        controller = feedback
    the_plant = as_plant(plant)
    n, n_u, n_z = the_plant.n, the_plant.n_u, the_plant.n_z
    dt = positive(control_dt, "control_dt", "s")
    n_steps = control_periods(positive(t_final, "t_final", "s"), dt)
    every = positive_int(record_every, "record_every")
    if n_steps % every:
        raise InvalidParameterError(
            f"record_every must divide the number of control periods, got record_every = "
            f"{every} and {n_steps} periods"
        )
    _check_period(getattr(controller, "dt", None), dt, "controller.dt")
    q_init = np.zeros(n) if q0 is None else as_vector(q0, "q0", n)
    dq_init = np.zeros(n) if dq0 is None else as_vector(dq0, "dq0", n)
    x = the_plant.initial_state(q_init, dq_init)
    if z0 is not None:
        x[2 * n :] = as_vector(z0, "z0", n_z)
    check_integrable(the_plant, q_init)
    name = default_integrator(the_plant, dt, q_init) if integrator is None else integrator
    stepper = integrator_class(name)(the_plant, dt, physics_dt, x)
    if f_ext is not None and the_plant.n_rigid:
        raise InvalidParameterError(
            "f_ext is a planar tip force on an arm alone; a robot carrying the arm "
            f"({the_plant.n_rigid} rigid joints) takes no f_ext, got {f_ext!r}"
        )
    force = tip_force(f_ext)
    lag = the_plant.delay_periods(dt)
    pending: deque[np.ndarray] = deque(np.zeros(n_u) for _ in range(lag))
    with_z = bool(getattr(controller, "uses_actuator_state", False))
    observing: Callable[..., object] = controller  # called with z= too when with_z

    samples = check_recording(the_plant, n_steps, every)
    remedy = (
        "Remedy: a shorter t_final; for a stiff plant (softmpc info shows its fastest "
        "time constant) the default integrator (exprb43) rather than dp5, or a less stiff "
        "mass distribution (rotational inertia per segment, fewer and longer segments); or "
        "pass max_wall_time=None to run anyway"
    )
    limit = None if max_wall_time is None else positive(max_wall_time, "max_wall_time", "s")
    if limit is not None:
        try:
            cost = run_cost(the_plant, stepper, n_steps, x)
        except np.linalg.LinAlgError as exc:
            raise diverged(0.0, x, n, "the initial state", str(exc)) from exc
        check_run_cost(cost, limit, remedy)
    projection = Projection(n_steps, limit, remedy)

    t = np.arange(samples) * (every * dt)
    q_log = np.empty((samples, n))
    dq_log = np.empty((samples, n))
    z_log = np.empty((samples, n_z))
    q_ref = np.empty((samples, n))
    u_log = np.empty((samples, n_u))
    tau_log = np.empty((samples, n))
    controller_time = np.empty(samples - 1)
    objective: np.ndarray | None = None
    torque = the_plant.actuator.torque
    clipped, limited = the_plant.n_rigid > 0, the_plant.limited

    controller.reset()
    perf_counter = time.perf_counter
    with threadpool_limits(limits=1, user_api="blas"):  # tiny matrices: threads only cost
        for k in range(n_steps):
            tk = k * dt
            row, recorded = divmod(k, every)
            reference_now = _checked_output(reference(tk), n, "reference", k, tk)
            q, dq, z = x[:n], x[n : 2 * n], x[2 * n :]
            start = perf_counter()
            if with_z:
                output = observing(tk, q.copy(), dq.copy(), reference, z=z.copy())
            else:
                output = controller(tk, q.copy(), dq.copy(), reference)
            elapsed = perf_counter() - start
            u = _checked_output(output, n_u, "controller", k, tk)
            try:
                the_plant.check_command(u)
            except ControllerError as exc:
                raise ControllerError(f"controller: {exc} at step {k} (t = {tk:.6g} s)") from exc
            applied = u
            if lag:  # the command issued d periods ago arrives now
                pending.append(u)
                applied = pending.popleft()
            if clipped:  # a robot's rigid torques at their effort limits, for every path
                applied = limited(applied)
            value = getattr(controller, "last_objective", None)
            if k == 0 and value is not None:
                objective = np.empty(samples)
            checked = None if objective is None else _checked_objective(value, k, tk)
            if recorded == 0:
                q_log[row], dq_log[row], z_log[row] = q, dq, z
                q_ref[row], u_log[row], tau_log[row] = reference_now, u, torque(q, z, applied)
                controller_time[row] = elapsed
                if objective is not None:
                    objective[row] = checked
            try:
                x = stepper.advance(x, applied, tk, force)
            except SimulationDiverged as exc:
                raise SimulationDiverged(
                    f"{exc}; the period started at t = {tk:.6g} s from q = {q.tolist()} rad, "
                    f"dq = {dq.tolist()} rad/s. {stepper.remedy(q_init)}"
                ) from exc.__cause__
            projection.check(k + 1, tk + dt)

    last = samples - 1
    q_log[last], dq_log[last], z_log[last] = x[:n], x[n : 2 * n], x[2 * n :]
    q_ref[last] = _checked_output(reference(float(t[-1])), n, "reference", n_steps, t[-1])
    u_log[last] = u_log[last - 1]
    tau_log[last] = torque(q_log[last], z_log[last], applied)
    if the_plant.ideal_torque:
        tau_log[last] = tau_log[last - 1]
    if objective is not None:
        objective[last] = objective[last - 1]
    arm, rigid = the_plant.arm, the_plant.n_rigid
    return SimulationResult(
        t=t,
        q=q_log,
        dq=dq_log,
        q_ref=q_ref,
        tau=tau_log,
        tip=tip_positions(q_log[:, rigid:], arm),
        tip_ref=tip_positions(q_ref[:, rigid:], arm),
        objective=objective,
        controller_time=controller_time,
        control_dt=dt,
        physics_dt=stepper.step,
        integrator=name,
        u=None if the_plant.ideal_torque else u_log,
        z=None if n_z == 0 else z_log,
        record_every=every,
        n_rigid=rigid,
        tip_world=None if not rigid else _world_tips(the_plant.dynamics, q_log),
        estimates=None
        if feedback is None
        else estimate_columns(feedback.estimates, range(0, n_steps, every)),
    )


def _check_period(value: object, control_dt: float, what: str) -> None:
    """``what`` (a controller's or estimator's dt, or None) equals control_dt [s]."""
    dt = positive(control_dt, "control_dt", "s")
    if value is not None and abs(as_real(value, what) - dt) > 1e-12 * dt:
        raise InvalidParameterError(
            f"{what} must equal control_dt, got {what} = {value!r} s and control_dt = {dt!r} s"
        )


def _world_tips(robot: object, q: np.ndarray) -> np.ndarray:
    """The soft arm's tip in the world frame at every sample, shape (N+1, 3), [m]."""
    position = robot.tip_position  # type: ignore[attr-defined]  # a RobotDynamics
    return np.array([position(qk) for qk in q])
