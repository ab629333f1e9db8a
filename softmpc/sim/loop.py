"""The sampled-data loop: a controller at the control period, the plant between its calls.

:func:`simulate` calls ``controller(t, q, dq, reference)`` once per control period Δt,
checks its output and hands its command u to the plant's
:class:`~softmpc.sim.session.PlantSession`, which holds it over the period (zero-order
hold; an actuator with a transport delay d receives it d later, a whole number of
periods) while an integrator advances the plant

    M(q) q̈ + h(q, q̇) = τ(q, z, u) + J_tipᵀ f_ext,   ż = f_z(q, q̇, z, u)      (eq. (2))

over the period; the loop records each period and makes the result. It never knows how
the plant is integrated: the session asks the integrator (:mod:`softmpc.sim.integrators`)
to advance one period at a time.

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

When every part of the loop is compiled (the ideal-torque plant advanced by the compiled
core, no tip force or estimator, a controller with a compiled law: the paper's MPC, the PID
or computed torque), the loop runs in the core without a call into Python per period
(:mod:`softmpc.sim.compiled_loop`), with the same result; ``AnalyticMPC(...,
compiled=False)`` (or the PID's and computed torque's ``compiled=False``) keeps it here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np
import numpy.typing as npt
from threadpoolctl import threadpool_limits

from softmpc._validation import as_real, as_vector, non_negative, positive, positive_int
from softmpc.controllers.base import (
    Controller,
    Reference,
    controller_dt,
    objective_of,
    uses_actuator_state,
)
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
from softmpc.sim.compiled_loop import run_compiled
from softmpc.sim.disturbances import tip_force
from softmpc.sim.estimated import EstimatedFeedback, estimate_columns
from softmpc.sim.integrators.base import Force, Integrator, diverged
from softmpc.sim.integrators.selection import check_integrable
from softmpc.sim.result import ContactRecord, SimulationResult
from softmpc.sim.session import PlantSession

__all__ = ["PreparedRun", "prepare_run", "simulate"]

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
    environment: object = None,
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
        f_ext: optional tip force [N] in the world frame: a constant (2,) or a function
            t -> (2,) (a spatial arm's (3,); an arm alone: a robot takes none).
        z0: the plant's initial internal state, shape (n_z,) (default its rest state, e.g.
            every chamber at the atmosphere, every viscoelastic branch relaxed at q0); for
            an arm with viscoelastic segments also the actuator's state alone, shape
            (n_za,), the branches then relaxed at q0.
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
        environment: what the arm's body touches: fixed obstacles (Plane, Sphere,
            Cylinder, Box) and free objects (RigidObject; docs/contact.md), added to the
            plant (:meth:`Plant.with_environment`); None: the plant's own (free space
            unless it was built with one). The result then records the contacts and the
            objects' poses (``result.contacts``).

    Returns:
        The recorded :class:`~softmpc.sim.result.SimulationResult`.

    Raises:
        SoftMPCTypeError: a plant, controller or reference of the wrong kind.
        InvalidParameterError: non-positive times, physics_dt not dividing control_dt,
            t_final not a whole number of periods, controller.dt or estimator.dt !=
            control_dt, a negative sensor_noise, an actuator delay that is not a whole
            number of periods, an unknown integrator, a recording that would not fit in
            memory, a plant whose mass matrix is too ill-conditioned to integrate (each
            message gives the numbers and a remedy), an environment given to a plant that
            has one, or an arm starting inside an obstacle or an object.
        RunTooLongError: the run is estimated, up front or on the way, to take longer
            than ``max_wall_time`` (the message gives the estimate and a remedy).
        ControllerError: the controller, reference or f_ext returned a wrong shape or a
            non-finite value, or a command outside the actuator's range (the message names
            the step and time).
        SimulationDiverged: the state left the finite / physical range (the message
            names the time, the state and the remedy).
    """
    run = prepare_run(
        plant, controller, reference, t_final, control_dt, integrator, physics_dt, q0, dq0,
        f_ext=f_ext, z0=z0, record_every=record_every, max_wall_time=max_wall_time,
        estimator=estimator, sensor_noise=sensor_noise, seed=seed, environment=environment,
    )  # fmt: skip
    return run.run()


def prepare_run(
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
    environment: object = None,
) -> PreparedRun:
    """:func:`simulate`'s arguments checked and its run set up, its controller not yet reset
    (:func:`softmpc.sim.batched_loop.simulate_batch` prepares each item so).

    Raises:
        SoftMPCError: each error :func:`simulate` raises before its first period.
    """
    _check_interfaces(controller, reference)
    feedback = None
    if estimator is not None:
        noise = non_negative(sensor_noise, "sensor_noise", "rad")
        feedback = EstimatedFeedback(controller, estimator, noise=noise, seed=seed)
        _check_period(getattr(estimator, "dt", None), control_dt, "estimator.dt")
        controller = feedback
    the_plant = as_plant(plant)
    if environment is not None:
        the_plant = the_plant.with_environment(environment)
    dt = positive(control_dt, "control_dt", "s")
    n_steps = control_periods(positive(t_final, "t_final", "s"), dt)
    every = _record_every(record_every, n_steps)
    _check_period(controller_dt(controller), dt, "controller.dt")
    x, q_init = _initial_state(the_plant, q0, dq0, z0)
    if the_plant.environment is not None:
        the_plant.environment.check_start(q_init, x[x.shape[0] - the_plant.n_o :])
    check_integrable(the_plant, q_init)
    session = PlantSession(the_plant, integrator, dt, physics_dt)
    session.reset(x)
    force = _tip_force(the_plant, f_ext)
    log = _Recording(the_plant, check_recording(the_plant, n_steps, every), every, dt)
    stepper = cast(Integrator, session.integrator)  # made from a name: an Integrator
    projection = _projection(the_plant, stepper, x, n_steps, max_wall_time)
    return PreparedRun(
        the_plant, controller, reference, session, log, projection, n_steps, q_init, force,
        feedback,
    )  # fmt: skip


@dataclass
class PreparedRun:
    """A run of :func:`simulate` set up (:func:`prepare_run`): its parts, the compiled or
    the Python loop to run, and the result to make of the final state."""

    plant: Plant
    controller: Controller
    reference: Reference
    session: PlantSession
    log: _Recording
    projection: Projection
    periods: int
    q_init: np.ndarray
    force: Force | None
    feedback: EstimatedFeedback | None

    @property
    def compilable(self) -> bool:
        """Whether the compiled loop may take the run (no estimator, tip force or
        actuator-state feedback; :mod:`softmpc.sim.compiled_loop` decides the rest)."""
        return (
            self.feedback is None
            and self.force is None
            and not uses_actuator_state(self.controller)
        )

    def run(self) -> SimulationResult:
        """Reset the controller, run every period (in the compiled core when it can take
        the whole loop, :mod:`softmpc.sim.compiled_loop`, else from Python) and return the
        result.

        Raises:
            SoftMPCError: each error :func:`simulate` raises in its periods.
        """
        self.controller.reset()
        x = None
        if self.compilable:
            x = run_compiled(
                self.plant, self.controller, self.reference, self.session, self.log,
                self.projection, self.periods,
            )  # fmt: skip
        return self.finish(self.python_loop() if x is None else x)

    def python_loop(self) -> np.ndarray:
        """Run every period with the controller called from Python (reset by the caller);
        returns the final state.

        Raises:
            SoftMPCError: each error :func:`simulate` raises in its periods.
        """
        return _python_loop(
            self.plant, self.controller, self.reference, self.session, self.log,
            self.projection, self.periods, self.q_init, self.force,
        )  # fmt: skip

    def finish(self, x: np.ndarray) -> SimulationResult:
        """The result of the run that ended in the state x."""
        log, n, periods = self.log, self.plant.n, self.periods
        end = _checked_output(self.reference(float(log.t[-1])), n, "reference", periods, log.t[-1])
        feedback = self.feedback
        return log.result(
            x,
            end,
            self.session.applied,
            cast(Integrator, self.session.integrator),
            estimates=None
            if feedback is None
            else estimate_columns(feedback.estimates, range(0, periods, log.every)),
        )


def _python_loop(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    session: PlantSession,
    log: _Recording,
    projection: Projection,
    n_steps: int,
    q_init: np.ndarray,
    force: Force | None,
) -> np.ndarray:
    """The loop of :func:`simulate` calling the controller from Python each period; returns
    the final state."""
    n, n_u, dt = plant.n, plant.n_u, session.control_dt
    x = session.x
    stepper = cast(Integrator, session.integrator)
    with_z = uses_actuator_state(controller)
    observing: Callable[..., object] = controller  # called with z= too when with_z
    za_end = 2 * n + plant.n_za  # a controller is given the actuator's state z_a
    perf_counter = time.perf_counter
    with threadpool_limits(limits=1, user_api="blas"):  # tiny matrices: threads only cost
        for k in range(n_steps):
            tk = k * dt
            reference_now = _checked_output(reference(tk), n, "reference", k, tk)
            q, dq, z = x[:n], x[n : 2 * n], x[2 * n : za_end]
            start = perf_counter()
            if with_z:
                output = observing(tk, q.copy(), dq.copy(), reference, z=z.copy())
            else:
                output = controller(tk, q.copy(), dq.copy(), reference)
            elapsed = perf_counter() - start
            u = _checked_output(output, n_u, "controller", k, tk)
            try:
                after = session.step(u, tk, force)
            except SimulationDiverged as exc:
                raise SimulationDiverged(
                    f"{exc}; the period started at t = {tk:.6g} s from q = {q.tolist()} rad, "
                    f"dq = {dq.tolist()} rad/s. {stepper.remedy(q_init)}"
                ) from exc.__cause__
            value = objective_of(controller)
            log.record(k, tk, x, reference_now, u, session.applied, elapsed, value)
            x = after
            projection.check(k + 1, tk + dt)
    return x


def _record_every(record_every: int, periods: int) -> int:
    """``record_every`` checked: a whole number dividing the run's periods."""
    every = positive_int(record_every, "record_every")
    if periods % every:
        raise InvalidParameterError(
            f"record_every must divide the number of control periods, got record_every = "
            f"{every} and {periods} periods"
        )
    return every


def _tip_force(
    plant: Plant, f_ext: npt.ArrayLike | Callable[[float], npt.ArrayLike] | None
) -> Force | None:
    """The tip force f_ext of :func:`simulate` as a function of time (an arm alone's)."""
    if f_ext is not None and plant.n_rigid:
        raise InvalidParameterError(
            "f_ext is a planar tip force on an arm alone; a robot carrying the arm "
            f"({plant.n_rigid} rigid joints) takes no f_ext, got {f_ext!r}"
        )
    return tip_force(f_ext, plant.dynamics.layout.tip_force_size)


def _initial_state(
    plant: Plant, q0: npt.ArrayLike | None, dq0: npt.ArrayLike | None, z0: npt.ArrayLike | None
) -> tuple[np.ndarray, np.ndarray]:
    """(x0 = (q0, q̇0, z0), q0) from the arguments of :func:`simulate` (defaults: rest)."""
    n = plant.n
    q_init = np.zeros(n) if q0 is None else as_vector(q0, "q0", n)
    dq_init = np.zeros(n) if dq0 is None else as_vector(dq0, "dq0", n)
    x = plant.initial_state(q_init, dq_init)
    if z0 is not None:
        actuator_only = plant.viscoelastic is not None and np.ndim(z0) == 1
        if actuator_only and np.shape(z0)[0] == plant.n_za:
            x[2 * n : 2 * n + plant.n_za] = as_vector(z0, "z0", plant.n_za)
        else:
            x[2 * n :] = as_vector(z0, "z0", plant.n_z)
    return x, q_init


def _projection(
    plant: Plant, stepper: Integrator, x: np.ndarray, periods: int, max_wall_time: float | None
) -> Projection:
    """The run's wall time checked up front (against ``max_wall_time`` [s], None: no limit)
    and the projection that checks it on the way."""
    remedy = (
        "Remedy: a shorter t_final; for a stiff plant (softmpc info shows its fastest "
        "time constant) the default integrator (exprb43) rather than dp5, or a less stiff "
        "mass distribution (rotational inertia per segment, fewer and longer segments); or "
        "pass max_wall_time=None to run anyway"
    )
    limit = None if max_wall_time is None else positive(max_wall_time, "max_wall_time", "s")
    if limit is not None:
        try:
            cost = run_cost(plant, stepper, periods, x)
        except np.linalg.LinAlgError as exc:
            raise diverged(0.0, x, plant.n, "the initial state", str(exc)) from exc
        check_run_cost(cost, limit, remedy)
    return Projection(periods, limit, remedy)


class _Recording:
    """The samples of a run, one every ``every`` periods, and the result they make."""

    def __init__(self, plant: Plant, samples: int, every: int, dt: float) -> None:
        n, n_u, n_z = plant.n, plant.n_u, plant.n_z
        self.plant, self.every, self.dt = plant, every, dt
        self.t = np.arange(samples) * (every * dt)
        self.q, self.dq, self.z = (
            np.empty((samples, n)),
            np.empty((samples, n)),
            np.empty((samples, n_z)),
        )
        self.q_ref, self.tau = np.empty((samples, n)), np.empty((samples, n))
        self.u = np.empty((samples, n_u))
        self.controller_time = np.empty(samples - 1)
        self.objective: np.ndarray | None = None
        self.applied = np.empty((samples, n_u))  # the command applied from each sample on
        self._torque = plant.actuator.torque
        self._torques = getattr(plant.actuator, "torque_samples", None)  # all samples at once
        self._za = plant.n_za

    def record(
        self,
        k: int,
        t: float,
        x: np.ndarray,
        reference_now: np.ndarray,
        u: np.ndarray,
        applied: np.ndarray,
        elapsed: float,
        objective: object,
    ) -> None:
        """Period k from t [s]: the state x at t, the reference, the command u issued and
        the one applied, the controller's time [s] and its objective (checked each period)."""
        if k == 0 and objective is not None:
            self.objective = np.empty(self.t.shape[0])
        checked = None if self.objective is None else _checked_objective(objective, k, t)
        row, recorded = divmod(k, self.every)
        if recorded:
            return
        n = self.plant.n
        q, dq, z = x[:n], x[n : 2 * n], x[2 * n :]
        self.q[row], self.dq[row], self.z[row] = q, dq, z
        self.q_ref[row], self.u[row] = reference_now, u
        self.applied[row] = applied  # τ of every sample is evaluated once, in result()
        self.controller_time[row] = elapsed
        if self.objective is not None:
            self.objective[row] = checked

    def result(
        self,
        x: np.ndarray,
        reference_now: np.ndarray,
        applied: np.ndarray,
        stepper: Integrator,
        estimates: dict[str, np.ndarray] | None,
    ) -> SimulationResult:
        """The result, with the final state x and reference at the last sample's time, the
        command applied over the last period and the run's integrator (the command issued
        last repeated)."""
        plant, n, last = self.plant, self.plant.n, self.t.shape[0] - 1
        self.q[last], self.dq[last], self.z[last] = x[:n], x[n : 2 * n], x[2 * n :]
        invalid = plant.dynamics.layout.first_invalid(self.q)  # a spatial arm's |b| < 2π
        if invalid is not None:
            k, why = invalid
            state = np.concatenate((self.q[k], self.dq[k], self.z[k]))
            raise diverged(float(self.t[k]), state, n, f"control_dt = {self.dt:g} s", why)
        self.q_ref[last] = reference_now
        self.u[last] = self.u[last - 1]
        self.applied[last] = applied
        z_a = self.z[:, : self._za]
        if self._torques is not None:
            self.tau[:] = self._torques(self.q, z_a, self.applied)
        else:
            for row in range(self.t.shape[0]):
                self.tau[row] = self._torque(self.q[row], z_a[row], self.applied[row])
        if plant.ideal_torque:
            self.tau[last] = self.tau[last - 1]
        if self.objective is not None:
            self.objective[last] = self.objective[last - 1]
        arm, rigid = plant.arm, plant.n_rigid
        own = plant.dynamics.layout.blocks[0].q_slice  # the (first) arm's segments
        return SimulationResult(
            t=self.t,
            q=self.q,
            dq=self.dq,
            q_ref=self.q_ref,
            tau=self.tau,
            tip=tip_positions(self.q[:, own], arm),
            tip_ref=tip_positions(self.q_ref[:, own], arm),
            objective=self.objective,
            controller_time=self.controller_time,
            control_dt=self.dt,
            physics_dt=stepper.step,
            integrator=stepper.name,
            u=None if plant.ideal_torque else self.u,
            z=None if plant.n_z == 0 else self.z,
            record_every=self.every,
            n_rigid=rigid,
            tip_world=None if not rigid else _world_tips(plant.dynamics, self.q),
            estimates=estimates,
            coordinate_names=tuple(plant.dynamics.coordinate_names) if arm.is_spatial else None,
            contacts=None
            if plant.environment is None
            else ContactRecord.sampled(
                plant.environment, self.q, self.dq, self.z[:, plant.n_z - plant.n_o :]
            ),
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
