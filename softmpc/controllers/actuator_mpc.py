"""An MPC whose prediction includes the chambers' pressure lag and the command's delay.

The paper's MPC (eqs. 7-29) predicts with the input torque applied at once; through a
pressure chamber the torque arrives only as fast as the pressure rises. This controller
commands pressures [Pa] to a :class:`~softmpc.model.actuators.PressureLag` plant and
predicts with the lag and delay included (docs/control.md, "The actuator-aware MPC").

Model. The state is x = (q, q̇, p) with p the chambers' gauge pressures (without a lag,
x = (q, q̇) and p = p_cmd). At each control step the plant is linearised at the measured
state x₀ (p from the pressure sensors ``z``, or from the controller's own estimate):

    q̈ ≈ q̈₀ + A_q (q − q₀) + A_q̇ (q̇ − q̇₀) + M⁻¹G (p − p₀),   G = ∂τ/∂p = (g + g_q q₀)

(on a spatial arm, k chambers per segment at angles: G the chambers' constant map,
eqs. (S14)-(S15), and q all the arm's coordinates (bx, by[, e]) per segment)
    ṗ = Λ (p_cmd − p),   Λ = diag(1 / T_i),  T_i = T_up if the last command > p_i else T_down

Tendons (:class:`~softmpc.Tendons`) take the same form with p their tensions [N]: G the
tension map ∂τ/∂T of eq. (T3) at q₀ and the friction states σ measured (or estimated, below),
Λ = 1/tau with a lag, p = the command without, and the box [0, tension_max] (a cable only
pulls). The friction states are held at σ₀ over the horizon (the Dahl model (T2) is not
smooth at rest, where the hysteresis lives); without a measured σ the controller steps
eq. (T2) itself from the measured q̇, σ⁺ = s + (σ − s) e^(−|v| Δt / δ), s = sign v, with
v = Gᵀq̇ the pull-in speeds held over the period.

with q̈₀ the forward dynamics at x₀ and A_q, A_q̇ their analytical Jacobians
(``forward_derivatives``, docs/derivatives.md; A_q with the actuator's ∂τ/∂q at the held
input, M⁻¹ ∂τ/∂q, where the chambers' gain bends with q or the tendons' wrap). This affine
system, ẋ = A (x − x₀) + B p_cmd + c, is discretised exactly for a held command (zero-order
hold, the exponential of the augmented matrix [[A, B, c], [0, 0, 0]]).

Prediction. The d commands already issued but not yet applied (the transport delay, d
control periods) are replayed first; from there the command issued now is held for one
control period Δt and the next N − 1 planned commands for ``step`` each (move blocking:
the horizon N·step looks several lag time constants ahead at a small QP). With the
stacked planned commands U = (u₀, …, u_{N−1}) the predicted bending angles at the end of
each interval are affine in U, Q = S U + f.

Objective. With the reference sampled at the same instants, Q_d, and u₋₁ the last command:

    J(U) = w_q ‖Q − Q_d‖² + w_Δ Σ_j ‖u_j − u_{j−1}‖² + w_u ‖U‖²,
    p_min ≤ u_j ≤ p_max   (0 ≤ u_j ≤ tension_max for tendons),

a box-constrained QP in U (:class:`~softmpc.controllers.box_qp.BoxQP`), warm-started from
the previous plan shifted by one interval. The controller applies u₀ and re-plans at the
next control period (receding horizon).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.linalg import expm

from softmpc._validation import as_real, as_vector, positive, positive_int
from softmpc.controllers.base import Reference, reference_samples
from softmpc.controllers.box_qp import BoxQP
from softmpc.controllers.registry import CONTROLLERS
from softmpc.errors import (
    InvalidParameterError,
    SoftMPCTypeError,
)
from softmpc.model.actuators import PressureLag, Tendons
from softmpc.model.plant import Plant, as_plant

__all__ = ["ActuatorMPC", "LinearModel"]


class LinearModel:
    """The affine model ẋ = A (x − x₀) + B u + c about x₀, and its zero-order-hold steps.

    Attributes:
        A: shape (n_x, n_x); B: shape (n_x, n_u); c: ẋ at x₀ with u = 0, shape (n_x,).
        x0: the linearisation point, shape (n_x,).
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, c: np.ndarray, x0: np.ndarray) -> None:
        self.A, self.B, self.c, self.x0 = A, B, c, x0

    def transition(self, duration: float) -> np.ndarray:
        """exp([[A, B, c], [0, 0, 0]] · duration): the step over ``duration`` [s], u held.

        Its blocks are (Φ, Γ, γ) of δx⁺ = Φ δx + Γ u + γ with δx = x − x₀; the step over
        k · duration is its k-th power (the held input is constant over both).
        """
        nx, nu = self.B.shape
        augmented = np.zeros((nx + nu + 1, nx + nu + 1))
        augmented[:nx, :nx] = self.A
        augmented[:nx, nx : nx + nu] = self.B
        augmented[:nx, -1] = self.c
        result: np.ndarray = expm(augmented * duration)
        return result

    def blocks(self, transition: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Φ, Γ, γ) of a :meth:`transition` matrix."""
        nx, nu = self.B.shape
        return transition[:nx, :nx], transition[:nx, nx : nx + nu], transition[:nx, -1]


class ActuatorMPC:
    """Receding-horizon pressure commands that account for the chambers' lag and delay.

    Every argument after ``plant`` is keyword-only. The objective and the model are in the
    module docstring.

    Args:
        plant: the controller's model of the plant: a :class:`~softmpc.Plant` (or a
            CurvatureDynamics whose arm carries one) with a
            :class:`~softmpc.model.actuators.PressureLag` or :class:`~softmpc.Tendons`
            actuator. It may differ from the
            simulated plant (mismatch studies).
        dt: control period Δt [s]; the actuator's delay must be a whole number of them.
        horizon: N, the number of planned commands (≥ 1).
        step: how long each planned command after the first is held in the prediction
            [s], a whole number of control periods.
        tracking_weight: w_q [1/rad²], > 0, or one weight per coordinate, shape (n,),
            each >= 0 and not all 0: J's first term is then Σ_j Σ_i w_i (Q_ji − Q_d,ji)².
            None: 1 on every angle and 0 on the elongations of spatial segments, which
            chambers that only push cannot hold apart from the bending (bending a
            segment needs a pressure difference, whose mean pressure stretches it).
        rate_weight: w_Δ [1/Pa²] (tendons: [1/N²]), ≥ 0. None: 1e-12 1/Pa² for chambers,
            1e-4 1/N² for tendons (the same weight on a change of 1 % of a typical command:
            10 kPa, 1 N).
        effort_weight: w_u [1/Pa²] (tendons: [1/N²]), ≥ 0 (w_Δ + w_u > 0 keeps the QP
            strictly convex). A w_u > 0 biases the hold (it trades curvature error for a
            lower command); it is for antagonistic chambers and tendons, to prefer no
            co-contraction. None: 0 for chambers, 1e-8 1/N² for tendons (the least-tension
            rule among the tensions that track equally well, at a hold bias ~1e-5 rad).
        eps_abs: the QP solver's tolerance (> 0), see :class:`BoxQP`.
        max_iter: the QP solver's iteration limit (≥ 1).

    Attributes:
        plant: the controller's model.
        n: number of segments.
        dt: control period [s].
        last_objective: J at the returned plan of the last step (constant terms included),
            or None before the first step.
        last_plan: the planned commands U of the last step, shape (N, n_u), [Pa] or [N],
            or None.
        pressure_estimate: the controller's estimate of p (pressures [Pa], tendons'
            tensions [N]) for the next step (used when it is called without ``z``), shape
            (n_u,).
        friction_estimate: tendons' friction states σ (eq. (T2)) for the next step (used
            when ``z`` does not give them), shape (m,); empty for chambers.

    Raises:
        SoftMPCTypeError: the plant's actuator is neither PressureLag nor Tendons.
        InvalidParameterError: a non-positive period, horizon, step or weight, a step or
            delay that is not a whole number of periods.
    """

    uses_actuator_state = True

    def __init__(
        self,
        plant: Plant | Any,
        *,
        dt: float = 1e-3,
        horizon: int = 20,
        step: float = 5e-3,
        tracking_weight: float | npt.ArrayLike | None = None,
        rate_weight: float | None = None,
        effort_weight: float | None = None,
        eps_abs: float = 1e-9,
        max_iter: int = 1000,
    ) -> None:
        self.plant = as_plant(plant)
        actuator = self.plant.actuator
        if not isinstance(actuator, PressureLag | Tendons):
            raise SoftMPCTypeError(
                "ActuatorMPC needs a plant with PressureLag chambers (pressure commands) or "
                f"Tendons (tension commands), got {type(actuator).__name__} (a valve: close a "
                "pressure loop around it and give this controller the loop's equivalent "
                "PressureLag)"
            )
        self.actuator: PressureLag | Tendons = actuator
        self._inputs: _Inputs = (
            _TendonInputs(actuator) if isinstance(actuator, Tendons) else _PressureInputs(actuator)
        )
        self.n = self.plant.n
        self.dt = positive(dt, "dt", "s")
        self.horizon = positive_int(horizon, "horizon")
        self.step = positive(step, "step", "s")
        self.blocking = _whole_periods(self.step, self.dt, "step")
        self.delay_periods = self.plant.delay_periods(self.dt)
        if tracking_weight is None:
            layout = getattr(self.plant.dynamics, "layout", None)
            stretch = np.zeros(self.n, dtype=bool) if layout is None else layout.elongations
            tracking_weight = (~stretch).astype(float) if stretch.any() else 1.0
        self.tracking_weight, self._weights = _tracking_weights(
            tracking_weight, self.n, self.horizon
        )
        inputs = self._inputs
        weight_unit = f"1/{inputs.unit}²"
        self.rate_weight = _non_negative(
            inputs.rate_weight if rate_weight is None else rate_weight, "rate_weight", weight_unit
        )
        self.effort_weight = _non_negative(
            inputs.effort_weight if effort_weight is None else effort_weight,
            "effort_weight",
            weight_unit,
        )
        if self.rate_weight + self.effort_weight <= 0.0:
            raise InvalidParameterError(
                f"rate_weight + effort_weight must be > 0 [{weight_unit}] (a strictly convex "
                f"QP), got rate_weight = {self.rate_weight!r} and effort_weight = "
                f"{self.effort_weight!r}"
            )
        n_u = actuator.n_inputs
        self._p_min, self._p_max = inputs.low, inputs.high
        self._t_up, self._t_down = inputs.t_up, inputs.t_down
        self._scale = float(np.max(self._p_max - self._p_min))  # QP variables in p / scale
        self._plan_min = np.tile(self._p_min, self.horizon)
        self._plan_max = np.tile(self._p_max, self.horizon)
        size = self.horizon * n_u
        difference = np.eye(size) - np.eye(size, k=-n_u)  # D: u_j − u_{j−1}
        self._regulariser = (
            self.rate_weight * difference.T @ difference + self.effort_weight * np.eye(size)
        )
        self._rate_first = self.rate_weight * difference.T[:, :n_u]  # w_Δ Dᵀ e₀
        self._box = BoxQP(
            self._plan_min / self._scale,
            self._plan_max / self._scale,
            owner="ActuatorMPC",
            unit=f"(scaled {inputs.quantity})",
            eps_abs=eps_abs,
            max_iter=max_iter,
        )
        self.reset()

    # ---- state --------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the plan, the issued commands and the pressure estimate."""
        n_u = self.actuator.n_inputs
        rest = np.clip(np.zeros(n_u), self._p_min, self._p_max)
        self._last = rest.copy()
        self._pending: deque[np.ndarray] = deque(rest.copy() for _ in range(self.delay_periods))
        self.pressure_estimate = rest.copy() if self._instant else self._inputs.initial_levels()
        self.friction_estimate = self._inputs.initial_friction()
        self._warm: np.ndarray | None = None
        self._box.reset()
        self.last_objective: float | None = None
        self.last_plan: np.ndarray | None = None

    @property
    def _instant(self) -> bool:
        return self._inputs.instant

    def _gain_matrix(self, q: np.ndarray) -> np.ndarray:
        """G = ∂τ/∂p at q, shape (n, n_u) [N·m/Pa] (the actuator's ``pressure_map``: on a
        spatial arm the chambers' constant map, eqs. (S14)-(S15)); for tendons ∂τ/∂T [m]
        of eq. (T3) at the friction states σ of :attr:`friction_estimate`."""
        return self._inputs.gain(q, self.friction_estimate)

    def linear_model(self, q: np.ndarray, dq: np.ndarray, p: np.ndarray) -> LinearModel:
        """The affine model at (q, q̇, p) (module docstring): x = (q, q̇[, p]), u = p_cmd.

        Args:
            q: bending angles, shape (n,), [rad].
            dq: bending rates, shape (n,), [rad/s].
            p: the chambers' pressures [Pa] or the tendons' tensions [N] (without a lag:
                the command applied last), shape (n_u,).
        """
        n, n_u = self.n, self.actuator.n_inputs
        sigma, inputs = self.friction_estimate, self._inputs
        tau = inputs.torque(q, p, sigma)
        # q̈₀ and its analytical Jacobians at the held input, the actuator's ∂τ/∂q added
        ddq0, d_q, d_dq, inverse_mass = self.plant.dynamics.backend.forward_derivatives(q, dq, tau)
        jac = np.hstack((d_q + inverse_mass @ inputs.torque_slope(q, p, sigma), d_dq))
        input_gain = inverse_mass @ self._gain_matrix(q)  # ∂q̈/∂p = M⁻¹ G
        size = 2 * n if self._instant else 2 * n + n_u
        A = np.zeros((size, size))
        A[:n, n : 2 * n] = np.eye(n)
        A[n : 2 * n, : 2 * n] = jac
        B = np.zeros((size, n_u))
        c = np.concatenate((dq, ddq0, np.zeros(size - 2 * n)))
        if self._instant:  # q̈ = q̈₀ + M⁻¹G (p_cmd − p)
            B[n : 2 * n] = input_gain
            c[n : 2 * n] -= input_gain @ p
            x0 = np.concatenate((q, dq))
        else:  # q̈ += M⁻¹G (p − p₀), ṗ = Λ (p_cmd − p)
            rates = 1.0 / np.where(self._last > p, self._t_up, self._t_down)
            A[n : 2 * n, 2 * n :] = input_gain
            A[2 * n :, 2 * n :] = -np.diag(rates)
            B[2 * n :] = np.diag(rates)
            c[2 * n :] = -rates * p
            x0 = np.concatenate((q, dq, p))
        return LinearModel(A, B, c, x0)

    # ---- the QP -------------------------------------------------------------------------

    def prediction_times(self, t: float) -> np.ndarray:
        """The instants [s] the prediction's bending angles are compared with the reference."""
        start = t + (self.delay_periods + 1) * self.dt
        return start + self.step * np.arange(self.horizon)

    def condensed(self, model: LinearModel) -> tuple[np.ndarray, np.ndarray]:
        """(S, f) with the predicted bending angles Q = S U + f, shapes (Nn, N n_u), (Nn,).

        U stacks the planned commands [Pa]; the pending (delayed) commands are replayed
        first.
        """
        n, n_u, N = self.n, self.actuator.n_inputs, self.horizon
        one = model.transition(self.dt)
        phi1, gamma1, offset1 = model.blocks(one)
        delta = np.zeros(model.A.shape[0])
        for u in self._pending:
            delta = phi1 @ delta + gamma1 @ u + offset1
        phi, gamma, offset = model.blocks(np.linalg.matrix_power(one, self.blocking))
        rows = np.zeros((model.A.shape[0], N * n_u))  # ∂x_j/∂U
        S = np.empty((N * n, N * n_u))
        f = np.empty(N * n)
        free = phi1 @ delta + offset1
        rows[:, :n_u] = gamma1
        for j in range(N):
            if j:
                free = phi @ free + offset
                rows = phi @ rows
                rows[:, j * n_u : (j + 1) * n_u] += gamma
            S[j * n : (j + 1) * n] = rows[:n]
            f[j * n : (j + 1) * n] = free[:n] + model.x0[:n]
        return S, f

    def qp_terms(
        self, S: np.ndarray, f: np.ndarray, q_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(P, c, r) with J(U) = UᵀPU − 2cᵀU + r (module docstring), U in Pa."""
        error = q_ref - f
        if self._weights is None:
            wq = float(self.tracking_weight)  # type: ignore[arg-type]
            P = wq * S.T @ S + self._regulariser
            c = wq * S.T @ error + self._rate_first @ self._last
            r = wq * float(error @ error)
        else:
            weighted = self._weights[:, None] * S
            P = S.T @ weighted + self._regulariser
            c = weighted.T @ error + self._rate_first @ self._last
            r = float(error @ (self._weights * error))
        r += self.rate_weight * float(self._last @ self._last)
        return 0.5 * (P + P.T), c, r

    def objective(self, plan: npt.ArrayLike, P: np.ndarray, c: np.ndarray, r: float) -> float:
        """J of a plan U [Pa] from :meth:`qp_terms`."""
        u = np.ravel(plan)
        return float(u @ P @ u - 2.0 * c @ u + r)

    # ---- the controller interface -------------------------------------------------------

    def __call__(
        self,
        t: float,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        reference: Reference,
        z: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """The command p_cmd(k), shape (n_u,): pressures [Pa] within [p_min, p_max], or
        tendons' tensions [N] within [0, tension_max].

        Args:
            t: time of step k [s].
            q: bending angles, shape (n,), [rad].
            dq: bending rates, shape (n,), [rad/s].
            reference: t -> q_d(t), shape (n,), [rad].
            z: the actuator's measured state, shape (n_states,): the chamber pressures
                [Pa], or the tendons' (T [N] with a lag, σ with friction); None to use the
                controller's own estimate (its model of the lag driven by its commands, and
                of σ driven by the measured q̇).

        Raises:
            ControllerError: the reference returned a wrong shape or a non-finite value.
            SolverError: the QP solver failed.
        """
        qv, dqv = as_vector(q, "q", self.n), as_vector(dq, "dq", self.n)
        n_u = self.actuator.n_inputs
        p = self.pressure_estimate
        if z is not None and self.actuator.n_states:
            measured = as_vector(z, "z", self.actuator.n_states)
            if not self._instant:
                p = measured[:n_u]
            sigma = self._inputs.measured_friction(measured, self.friction_estimate)
            self.friction_estimate = sigma
        model = self.linear_model(qv, dqv, p)
        S, f = self.condensed(model)
        q_ref = reference_samples(reference, self.prediction_times(t), self.n).ravel()
        P, c, r = self.qp_terms(S, f, q_ref)
        scale = self._scale
        x0 = np.tile(self._last, self.horizon) if self._warm is None else self._warm
        scaled = self._box.solve(P * scale * scale, c * scale, x0 / scale)
        plan = np.clip(
            scaled * scale, np.tile(self._p_min, self.horizon), np.tile(self._p_max, self.horizon)
        )
        self.last_objective = self.objective(plan, P, c, r)
        self.last_plan = plan.reshape(self.horizon, n_u).copy()
        self._warm = np.concatenate((plan[n_u:], plan[-n_u:]))
        command = plan[:n_u].copy()
        self._advance_estimate(p, command)
        self.friction_estimate = self._inputs.next_friction(self.friction_estimate, dqv, self.dt)
        self._last = command
        return command

    def _advance_estimate(self, p: np.ndarray, command: np.ndarray) -> None:
        """The pressure one period on, from the command applied over it (after the delay)."""
        applied = command
        if self.delay_periods:
            self._pending.append(command)
            applied = self._pending.popleft()
        if self._instant:
            self.pressure_estimate = applied.copy()
            return
        target = np.clip(applied, self._p_min, self._p_max)
        lag = np.where(target > p, self._t_up, self._t_down)
        self.pressure_estimate = target + (p - target) * np.exp(-self.dt / lag)

    def __repr__(self) -> str:
        return (
            f"ActuatorMPC(n={self.n}, dt={self.dt}, horizon={self.horizon}, step={self.step}, "
            f"delay_periods={self.delay_periods})"
        )


class _Inputs:
    """What the MPC needs of its actuator's inputs: the box, the lag, ∂τ/∂p and τ."""

    unit: str
    quantity: str
    rate_weight: float
    effort_weight: float
    low: np.ndarray
    high: np.ndarray
    t_up: np.ndarray
    t_down: np.ndarray
    instant: bool

    def initial_levels(self) -> np.ndarray:
        """The lagged levels p at rest."""
        raise NotImplementedError

    def initial_friction(self) -> np.ndarray:
        """The friction states at rest (empty without)."""
        return np.zeros(0)

    def measured_friction(self, z: np.ndarray, estimate: np.ndarray) -> np.ndarray:
        """The friction states from a measured actuator state z."""
        return estimate

    def next_friction(self, sigma: np.ndarray, dq: np.ndarray, dt: float) -> np.ndarray:
        """The friction states one period on."""
        return sigma

    def gain(self, q: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """∂τ/∂p at q, shape (n, n_u)."""
        raise NotImplementedError

    def torque(self, q: np.ndarray, p: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """τ at q with the levels p."""
        raise NotImplementedError

    def torque_slope(self, q: np.ndarray, p: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """∂τ/∂q at q with the levels p held, shape (n, n)."""
        raise NotImplementedError


class _PressureInputs(_Inputs):
    """Chambers: p the gauge pressures [Pa], T_up/T_down their lag."""

    unit, quantity, rate_weight, effort_weight = "Pa", "pressure", 1e-12, 0.0

    def __init__(self, actuator: PressureLag) -> None:
        self.actuator = actuator
        _, _, p_min, p_max = actuator.static_map_parameters()
        n_u = actuator.n_inputs
        self.low = np.broadcast_to(p_min, (n_u,)).astype(float)
        self.high = np.broadcast_to(p_max, (n_u,)).astype(float)
        self.t_up, self.t_down = actuator.time_constants()
        self.instant = actuator.instantaneous

    def initial_levels(self) -> np.ndarray:
        return self.actuator.initial_state()

    def gain(self, q: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        return self.actuator.pressure_map(q)

    def torque(self, q: np.ndarray, p: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        return self.actuator.torque(q, p, p)

    def torque_slope(self, q: np.ndarray, p: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        z = np.zeros(0) if self.instant else p
        return self.actuator.jacobians(q, np.zeros_like(q), z, p).dtau_dq


class _TendonInputs(_Inputs):
    """Tendons: p the tensions [N] in [0, tension_max], tau their lag, σ their friction."""

    unit, quantity, rate_weight, effort_weight = "N", "tension", 1e-4, 1e-8

    def __init__(self, actuator: Tendons) -> None:
        self.actuator = actuator
        m = actuator.n_tendons
        self.low = np.zeros(m)
        self.high = actuator.command(np.full(m, np.inf))
        self.t_up = self.t_down = np.full(m, actuator.tau)
        self.instant = not actuator.has_lag
        self._mu_active = np.asarray(actuator.friction, dtype=float) > 0.0
        self._G = actuator.moment_arms()

    def initial_levels(self) -> np.ndarray:
        return np.zeros(self.actuator.n_tendons)

    def initial_friction(self) -> np.ndarray:
        return np.zeros(self.actuator.n_tendons)

    def measured_friction(self, z: np.ndarray, estimate: np.ndarray) -> np.ndarray:
        return self.actuator.friction_state(z) if self.actuator.has_friction else estimate

    def next_friction(self, sigma: np.ndarray, dq: np.ndarray, dt: float) -> np.ndarray:
        if not self.actuator.has_friction:
            return sigma
        v = self._G.T @ dq  # the pull-in speeds −ℓ̇ [m/s], held over the period
        s = np.sign(v)
        decay = np.exp(-np.abs(v) * dt / self.actuator.slip_length)
        return np.where(self._mu_active, s + (sigma - s) * decay, sigma)

    def _state(self, p: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        parts = [p] if self.actuator.has_lag else []
        if self.actuator.has_friction:
            parts.append(sigma)
        return np.concatenate(parts) if parts else np.zeros(0)

    def gain(self, q: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        return self.actuator.tension_map(q, self._state(np.zeros(len(sigma)), sigma))

    def torque(self, q: np.ndarray, p: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        return self.actuator.torque(q, self._state(p, sigma), p)

    def torque_slope(self, q: np.ndarray, p: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        state = self._state(p, sigma)
        return self.actuator.jacobians(q, np.zeros_like(q), state, p).dtau_dq


def _tracking_weights(value: object, n: int, horizon: int) -> tuple[object, np.ndarray | None]:
    """(w_q as given, checked; None for a scalar, else the weights over the horizon)."""
    if np.ndim(value) == 0:  # type: ignore[arg-type]
        return positive(value, "tracking_weight", "1/rad²"), None
    weights = as_vector(value, "tracking_weight", n)  # type: ignore[arg-type]
    if np.any(weights < 0.0) or not np.any(weights > 0.0):
        raise InvalidParameterError(
            f"tracking_weight must be > 0 [1/rad²], or one weight >= 0 per coordinate, not all "
            f"0, got {weights.tolist()}"
        )
    return weights, np.tile(weights, horizon)


def _whole_periods(value: float, dt: float, name: str) -> int:
    ratio = value / dt
    periods = round(ratio)
    if periods < 1 or abs(ratio - periods) > 1e-9 * ratio:
        raise InvalidParameterError(
            f"{name} must be a whole number of control periods, got {name} = {value!r} s and "
            f"dt = {dt!r} s"
        )
    return periods


def _non_negative(value: object, name: str, unit: str) -> float:
    number = as_real(value, name)
    if number < 0.0:
        raise InvalidParameterError(f"{name} must be >= 0 [{unit}], got {number!r}")
    return number


CONTROLLERS.add(
    "actuator-mpc",
    label="ActuatorMPC",
    color="tab:brown",
    controller=ActuatorMPC,
    limits="refuse",
    tags=("model-based", "actuator"),
    description=(
        "MPC of the chamber pressures or tendon tensions whose prediction includes their "
        "lag and delay"
    ),
)
