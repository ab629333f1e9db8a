"""NonlinearMPC: multiple-shooting nonlinear MPC by real-time-iteration SQP.

Every control period the controller poses the problem (N1)-(N4) of
:mod:`~softmpc.controllers.nonlinear_mpc.problem` at the measured state, makes one
Gauss-Newton SQP iteration (:mod:`~softmpc.controllers.nonlinear_mpc.sqp`: one QP) from the
previous plan shifted by one control period, and applies the first command (real-time
iteration: the plan converges over the periods while the state moves). A QP that fails
leaves the previous plan, shifted, in force: the controller applies it and says so in
``last_status`` and its counters, never raising inside the loop. docs/control.md,
"NonlinearMPC", has the formulation and the defaults' reasoning.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_real, as_vector, positive, positive_int
from softmpc.controllers.base import Controller, Reference, reference_samples
from softmpc.controllers.nonlinear_mpc.problem import (
    OcpData,
    OcpSolution,
    ocp_cost,
    rollout,
    step_matrix,
)
from softmpc.controllers.nonlinear_mpc.settings import (
    ConstraintSettings,
    CostSettings,
    NonlinearMPCSettings,
    ShootingSettings,
    SolverSettings,
)
from softmpc.controllers.nonlinear_mpc.sqp import RtiSolver
from softmpc.controllers.registry import CONTROLLERS, refuse_limits
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    SolverError,
)
from softmpc.model.plant import as_plant

__all__ = ["NonlinearMPC"]

_LOG = logging.getLogger(__name__)


class NonlinearMPC:
    """Nonlinear MPC of the plant's own commands, by real-time-iteration SQP.

    Every argument after ``dyn_or_plant`` is keyword-only; the defaults are the settings
    groups' (:mod:`~softmpc.controllers.nonlinear_mpc.settings`), and
    :meth:`from_settings` builds from a :class:`NonlinearMPCSettings`. With none of them,
    ``NonlinearMPC(dyn)`` tracks the curvature reference it is called with (a drop-in for
    the paper's controllers); ``tip_target`` puts the tip on a point instead.

    Args:
        dyn_or_plant: the controller's model: a :class:`~softmpc.CurvatureDynamics` (the
            arm's own actuator, u = τ without one) or a :class:`~softmpc.Plant`.
        dt: control period Δt [s].
        horizon: N, the number of shooting intervals (:class:`ShootingSettings`).
        interval: h, the length of each [s] (:class:`ShootingSettings`).
        tip_target: p* = (x, y) [m] on a planar arm, (x, y, z) [m] on a spatial one (tip
            mode), or None (:class:`CostSettings`).
        tracking_weight: w [1/rad²] (tip mode: [1/m²]), or None (:class:`CostSettings`).
        velocity_weight: w_q̇ [s²/rad²] (:class:`CostSettings`).
        effort_weight: w_u [1/(command unit)²], or None (:class:`CostSettings`).
        rate_weight: w_Δ [1/(command unit)²], or None (:class:`CostSettings`).
        terminal_weight: w_N, or None (:class:`CostSettings`).
        u_min: lower command bound, or None (:class:`ConstraintSettings`).
        u_max: upper command bound, or None (:class:`ConstraintSettings`).
        q_min: lower curvature bound [rad], or None (:class:`ConstraintSettings`).
        q_max: upper curvature bound [rad], or None (:class:`ConstraintSettings`).
        obstacles: circles (spheres) and half-planes (half-spaces) in the arm's world
            (:class:`ConstraintSettings`).
        point_fractions: the constrained points on each segment (:class:`ConstraintSettings`).
        slack_weight: ρ₁ [cost/m] (:class:`ConstraintSettings`).
        slack_quadratic: ρ₂ [cost/m²] (:class:`ConstraintSettings`).
        eps_abs: the QP solver's tolerance (:class:`SolverSettings`).
        qp_max_iter: the QP solver's iteration limit (:class:`SolverSettings`).
        initial_iterations: SQP iterations after a reset (:class:`SolverSettings`).

    Attributes:
        plant: the controller's model.
        n: number of segments.
        dt: control period [s].
        settings: every other setting, by group (:class:`NonlinearMPCSettings`).
        last_status: ``"solved"``, ``"slack"`` (a state constraint relaxed: infeasible
            as posed), ``"fallback"`` (the QP failed; the previous plan, shifted, was
            applied) or None before the first step.
        fallback_count: steps that fell back since the last reset.
        slack_count: steps with a relaxed state constraint since the last reset.
        last_slack: the largest relaxation at the last step [m or rad].
        last_plan: the commands U of the last step, shape (N, nu).
        last_states: the predicted nodes X of the last step, shape (N+1, nx).
        last_objective: J of (N2) at the last step's plan, or None.

    Raises:
        SoftMPCTypeError: a model or obstacle of the wrong type.
        InvalidParameterError: a weight, horizon, interval, bound or obstacle out of
            range (an obstacle containing the base), a tip target or obstacle whose
            dimension is not the arm's world's (2 planar, 3 spatial), or a model with free
            objects.
        ShapeError: a bound or target of the wrong shape.
    """

    def __init__(
        self,
        dyn_or_plant: Any,
        *,
        dt: float = 1e-3,
        horizon: int = ShootingSettings.horizon,
        interval: float = ShootingSettings.interval,
        tip_target: npt.ArrayLike | None = CostSettings.tip_target,
        tracking_weight: float | None = CostSettings.tracking_weight,
        velocity_weight: float = CostSettings.velocity_weight,
        effort_weight: float | None = CostSettings.effort_weight,
        rate_weight: float | None = CostSettings.rate_weight,
        terminal_weight: float | None = CostSettings.terminal_weight,
        u_min: npt.ArrayLike | None = ConstraintSettings.u_min,
        u_max: npt.ArrayLike | None = ConstraintSettings.u_max,
        q_min: npt.ArrayLike | None = ConstraintSettings.q_min,
        q_max: npt.ArrayLike | None = ConstraintSettings.q_max,
        obstacles: Sequence[Any] = ConstraintSettings.obstacles,
        point_fractions: Sequence[float] = ConstraintSettings.point_fractions,
        slack_weight: float = ConstraintSettings.slack_weight,
        slack_quadratic: float = ConstraintSettings.slack_quadratic,
        eps_abs: float = SolverSettings.eps_abs,
        qp_max_iter: int = SolverSettings.qp_max_iter,
        initial_iterations: int = SolverSettings.initial_iterations,
    ) -> None:
        self.plant = as_plant(dyn_or_plant)
        plant = self.plant
        if plant.n_o:
            raise InvalidParameterError(
                "NonlinearMPC's model cannot hold free objects yet (their state is not fed "
                "back to it): build it on the plant without them, or with fixed obstacles only"
            )
        self.n = plant.n
        self.dt = positive(dt, "dt", "s")
        self.settings = settings = NonlinearMPCSettings(
            shooting=ShootingSettings(horizon=horizon, interval=interval),
            cost=CostSettings(
                tip_target=tip_target,
                tracking_weight=tracking_weight,
                velocity_weight=velocity_weight,
                effort_weight=effort_weight,
                rate_weight=rate_weight,
                terminal_weight=terminal_weight,
            ),
            constraints=ConstraintSettings(
                u_min=u_min,
                u_max=u_max,
                q_min=q_min,
                q_max=q_max,
                obstacles=obstacles,
                point_fractions=point_fractions,
                slack_weight=slack_weight,
                slack_quadratic=slack_quadratic,
            ),
            solver=SolverSettings(
                eps_abs=eps_abs, qp_max_iter=qp_max_iter, initial_iterations=initial_iterations
            ),
        )
        N, h = settings.shooting.horizon, settings.shooting.interval
        cost, constraints = settings.cost, settings.constraints
        self.uses_actuator_state = plant.n_z > 0
        self.delay_periods = plant.delay_periods(self.dt)
        if (cost.tip_mode or constraints.obstacles) and (plant.n_rigid or len(plant.arms) > 1):
            raise InvalidParameterError(
                "NonlinearMPC's tip target and obstacles are an arm alone's (its tip and body in "
                f"its base frame), got a model with {plant.n_rigid} rigid joints and "
                f"{len(plant.arms)} arm(s): track the curvatures (no tip_target, no obstacles)"
            )
        self._target = cost.target(plant)
        obstacles = constraints.world_obstacles(plant)
        self.weights = cost.weights(plant)
        u_lo, u_hi = constraints.command_box(plant)
        q_lo, q_hi = constraints.curvature_box(self.n)
        self.initial_iterations = settings.solver.initial_iterations
        nx = 2 * self.n + plant.n_z
        self._template = OcpData(
            plant=plant,
            x0=np.zeros(nx),
            N=N,
            h=h,
            step_matrix=np.zeros((nx, nx)),
            t0=0.0,
            weights=self.weights,
            reference=None if self._target is not None else np.zeros((N + 1, self.n)),
            tip_target=self._target,
            u_min=u_lo,
            u_max=u_hi,
            q_min=q_lo,
            q_max=q_hi,
            obstacles=obstacles,
            point_fractions=tuple(constraints.point_fractions),
            u_prev=np.zeros(plant.n_u),
        )
        self._solver_settings: dict[str, Any] = {
            "slack_weight": constraints.slack_weight,
            "slack_quadratic": constraints.slack_quadratic,
            "eps_abs": settings.solver.eps_abs,
            "qp_max_iter": settings.solver.qp_max_iter,
        }
        self.solver = RtiSolver(self._template, **self._solver_settings)
        self.N, self.h = N, h
        self._node_offsets = h * np.arange(N + 1)
        self._shift = self.dt / h
        self.reset()

    @classmethod
    def from_settings(
        cls, dyn_or_plant: Any, settings: NonlinearMPCSettings, *, dt: float = 1e-3
    ) -> NonlinearMPC:
        """The NonlinearMPC of ``settings`` on ``dyn_or_plant`` at the control period ``dt`` [s].

        Args:
            dyn_or_plant: the controller's model (as the constructor's).
            settings: every other setting, by group.
            dt: control period Δt [s].

        Raises:
            SoftMPCTypeError, InvalidParameterError, ShapeError: as the constructor.
        """
        return cls(dyn_or_plant, dt=dt, **settings.keywords())

    def reset(self) -> None:
        """Forget the plan, the warm start, the counters and the pending commands."""
        self.solver.reset()
        self._X: np.ndarray | None = None
        self._U: np.ndarray | None = None
        self._last = np.clip(np.zeros(self.plant.n_u), self._template.u_min, self._template.u_max)
        self._pending: deque[np.ndarray] = deque(
            self._last.copy() for _ in range(self.delay_periods)
        )
        self._z_estimate: np.ndarray | None = None  # set from the first sample
        self.last_status: str | None = None
        self.fallback_count = 0
        self.slack_count = 0
        self.last_slack = 0.0
        self.last_plan: np.ndarray | None = None
        self.last_states: np.ndarray | None = None
        self._objective: float | None = None
        self._objective_of: tuple[OcpData, np.ndarray, np.ndarray] | None = None

    @property
    def last_objective(self) -> float | None:
        """J of (N2) at the last step's plan (the plan applied; shifted on fallback), or None
        before the first step. Evaluated when first read, after the step has returned its
        command, so that the step's latency does not include it."""
        if self._objective is None and self._objective_of is not None:
            self._objective = ocp_cost(*self._objective_of)
        return self._objective

    # ---- the problem ----------------------------------------------------------------------

    def ocp(
        self,
        t: float,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        reference: Reference | None = None,
        z: npt.ArrayLike | None = None,
    ) -> OcpData:
        """The problem (N1)-(N4) this controller poses at time t for the state (q, q̇, z).

        The pending commands of the actuator's delay are replayed first (the problem
        starts where they leave the state, at t + d·Δt).

        Args:
            t: time [s].
            q: bending angles, shape (n,), [rad].
            dq: bending rates, shape (n,), [rad/s].
            reference: t -> q_d(t), shape (n,) [rad] (curvature mode; ignored in tip mode).
            z: the actuator's state, shape (n_za,) (None: the controller's own estimate;
                a viscoelastic plant's branch states are always its own estimate).

        Raises:
            ShapeError, NonFiniteError: a state of the wrong shape or not finite.
            ControllerError: no reference in curvature mode, or one that returned a wrong
                shape or a non-finite value.
        """
        t0, x0, phi = self._initial_state(as_real(t, "t"), q, dq, z)
        return self._problem(t0, x0, phi, reference)

    def _initial_state(
        self, t: float, q: npt.ArrayLike, dq: npt.ArrayLike, z: npt.ArrayLike | None
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """(t₀, x₀, Φ): the problem's start (after the pending commands) and its Φ."""
        n, plant = self.n, self.plant
        qv, dqv = as_vector(q, "q", n), as_vector(dq, "dq", n)
        if self._z_estimate is None:  # at rest, any viscoelastic branch relaxed at q
            self._z_estimate = plant.initial_state(qv, dqv)[2 * n :]
        zv = self._z_estimate
        if z is not None and plant.n_za:  # the actuator's state, measured
            zv = np.concatenate((as_vector(z, "z", plant.n_za), zv[plant.n_za :]))
        x0 = np.concatenate((qv, dqv, zv))
        if self._pending:  # the delayed commands still to arrive
            phi_dt = step_matrix(plant, x0, self._last, self.dt)
            for u in self._pending:
                x0 = x0 + phi_dt @ plant.derivative(x0, u)
        phi = step_matrix(plant, x0, self._last, self.h)
        return t + self.delay_periods * self.dt, x0, phi

    def _problem(
        self, t0: float, x0: np.ndarray, phi: np.ndarray, reference: Reference | None
    ) -> OcpData:
        samples = None
        if self._target is None:
            if reference is None:
                raise ControllerError(
                    "NonlinearMPC in curvature mode needs a reference (t -> q_d), got None"
                )
            samples = reference_samples(reference, t0 + self._node_offsets, self.n)
        template = self._template
        return OcpData(
            plant=template.plant,
            x0=x0,
            N=template.N,
            h=template.h,
            step_matrix=phi,
            t0=t0,
            weights=template.weights,
            reference=samples,
            tip_target=template.tip_target,
            u_min=template.u_min,
            u_max=template.u_max,
            q_min=template.q_min,
            q_max=template.q_max,
            obstacles=template.obstacles,
            point_fractions=template.point_fractions,
            u_prev=self._last.copy(),
        )

    def solve_converged(self, ocp: OcpData, max_iter: int = 50, tol: float = 1e-10) -> OcpSolution:
        """Repeated SQP iterations on a frozen problem until the step is below ``tol``.

        Starts from the controller's current plan if it has one for this problem's size,
        else from u_prev held and its rollout. The controller's own plan is not changed.

        Args:
            ocp: a problem (from :meth:`ocp`, or one with the same structure).
            max_iter: the iteration limit (≥ 1).
            tol: the convergence tolerance on the scaled step and the gaps (> 0).

        Returns:
            The solution; status ``"converged"``, ``"slack"``, ``"max_iter"`` or
            ``"qp_failed"``.
        """
        limit = positive_int(max_iter, "max_iter")
        tolerance = positive(tol, "tol")
        solver = RtiSolver(ocp, **self._solver_settings)
        shape = (ocp.N, ocp.u_prev.shape[0])
        own = self._U is not None and self._U.shape == shape
        U = self._U.copy() if own else np.tile(ocp.u_prev, (ocp.N, 1))  # type: ignore[union-attr]
        X = rollout(ocp, U)
        status, slack, iterations = "max_iter", 0.0, 0
        for iterations in range(1, limit + 1):  # noqa: B007 (used after the loop)
            try:
                result = solver.iterate_ocp(ocp, X, U)
            except SolverError:
                status = "qp_failed"
                break
            X, U, slack = result.X, result.U, result.slack
            if result.step <= tolerance and result.gap <= tolerance:
                status = "slack" if slack > 1e-8 else "converged"
                break
        return OcpSolution(U, X, ocp_cost(ocp, X, U), iterations, status, slack)

    # ---- the controller -------------------------------------------------------------------

    def __call__(
        self,
        t: float,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        reference: Reference | None = None,
        z: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """The command u(k), shape (nu,): τ [N·m] or the actuator's command.

        Args:
            t: time of step k [s].
            q: bending angles, shape (n,), [rad].
            dq: bending rates, shape (n,), [rad/s].
            reference: t -> q_d(t) (curvature mode).
            z: the actuator's state (pressure sensors), or None for the own estimate.

        Raises:
            ShapeError, NonFiniteError, ControllerError: bad state or reference (the QP's
                failure never raises: see ``last_status``).
        """
        t0, x0, phi = self._initial_state(as_real(t, "t"), q, dq, z)
        ocp = self._problem(t0, x0, phi, reference)
        first = self._U is None
        if first:
            self._U = np.tile(self._last, (self.N, 1))
            self._X = rollout(ocp, self._U)
        assert self._X is not None
        assert self._U is not None
        X, U = self._X, self._U
        status = "solved"
        try:
            for _ in range(self.initial_iterations if first else 1):
                result = self.solver.iterate_ocp(ocp, X, U)
                X, U = result.X, result.U
            self.last_slack = result.slack
            if result.slack > 1e-8:
                status = "slack"
                self.slack_count += 1
                _LOG.info(
                    "NonlinearMPC at t = %.6g s: a state constraint is relaxed by %.3g (it "
                    "cannot be met from this state)",
                    t,
                    result.slack,
                )
        except SolverError as exc:
            status = "fallback"
            self.fallback_count += 1
            self.solver.reset()
            _LOG.warning("NonlinearMPC at t = %.6g s: %s; the previous plan applies", t, exc)
        self.last_status = status
        command = np.clip(U[0], ocp.u_min, ocp.u_max)
        self.last_plan, self.last_states = U, X
        self._objective, self._objective_of = None, (ocp, X, U)  # last_objective's inputs
        self._X, self._U = _shifted(X, self._shift), _shifted(U, self._shift)
        self._advance(x0, command)
        return command

    def _advance(self, x0: np.ndarray, command: np.ndarray) -> None:
        """Remember the command; step the own estimate of z over one period."""
        applied = command
        if self.delay_periods:
            self._pending.append(command)
            applied = self._pending.popleft()
        if self.plant.n_z:
            phi_dt = step_matrix(self.plant, x0, applied, self.dt)
            nxt = x0 + phi_dt @ self.plant.derivative(x0, applied)
            self._z_estimate = nxt[2 * self.n :]
        self._last = command

    def __repr__(self) -> str:
        mode = "curvature" if self._target is None else f"tip {self._target.tolist()}"
        return (
            f"NonlinearMPC(n={self.n}, dt={self.dt}, horizon={self.N}, interval={self.h}, "
            f"{mode}, obstacles={len(self._template.obstacles)})"
        )


# ---- helpers --------------------------------------------------------------------------------


def _shifted(values: np.ndarray, fraction: float) -> np.ndarray:
    """The plan ``values`` (rows at t₀ + k h) resampled at t₀ + Δt + k h, the last held."""
    result = np.empty_like(values)
    if fraction >= 1.0:
        steps = min(round(fraction), values.shape[0])
        result[: values.shape[0] - steps] = values[steps:]
        result[values.shape[0] - steps :] = values[-1]
        return result
    np.multiply(values[:-1], 1.0 - fraction, out=result[:-1])
    result[:-1] += fraction * values[1:]
    result[-1] = (1.0 - fraction) * values[-1] + fraction * values[-1]  # as the rows above
    return result


def _build(
    model: Any, *, dt: float, tau_min: Any = None, tau_max: Any = None, **settings: Any
) -> Controller:
    """NonlinearMPC on ``model``; tau_min/tau_max are its command box for a torque input.

    Its own builder because its limit policy depends on the model: native (the command box
    u_min/u_max) on an ideal-torque plant, refused on an actuated one.

    Raises:
        InvalidParameterError: torque limits given for a plant whose commands are not
            torques (its actuator's box limits it).
    """
    plant = as_plant(model)
    if not plant.ideal_torque:
        refuse_limits("nonlinear-mpc", tau_min, tau_max)
    if tau_min is not None or tau_max is not None:
        settings.setdefault("u_min", tau_min)
        settings.setdefault("u_max", tau_max)
    return NonlinearMPC(plant, dt=dt, **settings)


CONTROLLERS.add(
    "nonlinear-mpc",
    label="NonlinearMPC",
    color="tab:orange",
    controller=NonlinearMPC,
    limits="native",
    build=_build,
    tags=("model-based", "actuator"),
    description="multiple-shooting nonlinear MPC (RTI-SQP, proxsuite) of the plant's commands",
)
