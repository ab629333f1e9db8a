"""Computed torque (feedback linearisation): the model-based baseline of soft-robot control.

Della Santina et al. (the paper's ref. [20]) control PCC soft arms through the augmented
rigid robot with the computed-torque law

    τ = M(q) (q̈_d + K_p e + K_d ė + K_i ∫e dt) + h(q, q̇),   e = q_d − q,

which, with a perfect model and no limits, turns the closed loop into the linear error
dynamics ë + K_d ė + K_p e + K_i ∫e = 0 on every segment (K_i = 0: ë + K_d ė + K_p e = 0).
It is implemented here in discrete time at the control period Δt (τ held between calls).

Reference derivatives: if the reference object has callable ``velocity(t)`` and
``acceleration(t)`` attributes they are used; otherwise central differences at Δt,
q̇_d ≈ (q_d(t+Δt) − q_d(t−Δt)) / 2Δt and q̈_d ≈ (q_d(t+Δt) − 2q_d(t) + q_d(t−Δt)) / Δt²
(exact for the piecewise-linear ramp away from its corners).

With limits, τ is clipped to [τ_min, τ_max] and the integral uses conditional integration
(anti-windup, :func:`~softmpc.controllers.saturation.integrate_within`): where the
unclipped τ is at or beyond a limit and the error pushes it further, the integral keeps
its previous value.

Compiled step: when the model is evaluated by the compiled core, a step is one call of the
core's ``ComputedTorqueLaw`` (``softmpc/model/_core/controllers.hpp``) with the reference
derivatives above, the same arithmetic on the core's own M(q), h(q, q̇); this module's NumPy
step is its reference (:attr:`ComputedTorque.fast_path`; ``compiled=False`` keeps it), and
:func:`softmpc.simulate` runs the law inside its compiled loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_array, as_vector, as_vectors, positive
from softmpc.controllers.base import Reference
from softmpc.controllers.compiled import CompiledStep, LoopLaw, grid_samples, model_law
from softmpc.controllers.prediction import DynamicsModel, dynamics_model
from softmpc.controllers.registry import CONTROLLERS
from softmpc.controllers.saturation import input_limits, integrate_within, limited
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    NonFiniteError,
    ShapeError,
    SoftMPCTypeError,
)

__all__ = ["ComputedTorque"]


class ComputedTorque(CompiledStep):
    """τ = M(q)(q̈_d + K_p e + K_d ė + K_i ∫e) + h(q, q̇), optionally saturated.

    Every argument after ``dyn`` is keyword-only. The default gains place both closed-loop
    poles of ë + K_d ė + K_p e = 0 at −ω with ω = 100 rad/s (K_p = ω², K_d = 2ω:
    critically damped, time constant 1/ω = 10 ms).

    Args:
        dyn: the controller's model (``n`` and ``mass_matrix_and_bias(q, dq)``), e.g. a
            :class:`~softmpc.CurvatureDynamics`; it may differ from the simulated plant.
        kp: proportional gain K_p [1/s²], scalar or shape (n,), > 0.
        kd: derivative gain K_d [1/s], scalar or shape (n,), ≥ 0.
        ki: integral gain K_i [1/s³], scalar or shape (n,), ≥ 0.
        tau_min: lower input limit [N·m], scalar or (n,), or None (give both or neither).
        tau_max: upper input limit [N·m], scalar or (n,), or None.
        dt: control period Δt [s] (the finite-difference step and the integration step).
        compiled: whether a step may run in the compiled core when the model has one
            (module docstring); False: always the NumPy step.

    Attributes:
        n, dt: number of segments, control period [s].
        kp, kd, ki: gains per segment, shape (n,).
        tau_min, tau_max: limits per segment, shape (n,), [N·m], or None.
        last_objective: always None (computed torque minimises nothing).
        fast_path: whether a step runs in the compiled core (read-only).

    Raises:
        SoftMPCTypeError: ``dyn`` lacks the dynamics interface.
        InvalidParameterError: a gain out of range, only one limit, tau_min >= tau_max.
        ShapeError, NonFiniteError: a gain or limit is malformed.
    """

    def __init__(
        self,
        dyn: DynamicsModel,
        *,
        kp: npt.ArrayLike = 1.0e4,
        kd: npt.ArrayLike = 200.0,
        ki: npt.ArrayLike = 0.0,
        tau_min: npt.ArrayLike | None = None,
        tau_max: npt.ArrayLike | None = None,
        dt: float = 1e-3,
        compiled: bool = True,
    ) -> None:
        self.model = dynamics_model(dyn)
        self.n = int(dyn.n)
        self.dt = positive(dt, "dt", "s")
        self.kp = self._gain(kp, "kp", "1/s²")
        self.kd = self._gain(kd, "kd", "1/s")
        self.ki = self._gain(ki, "ki", "1/s³")
        if np.any(self.kp <= 0.0):
            raise InvalidParameterError(f"kp must be > 0 [1/s²], got {self.kp.tolist()}")
        self.tau_min: np.ndarray | None = None
        self.tau_max: np.ndarray | None = None
        if limited(tau_min, tau_max) and tau_min is not None and tau_max is not None:
            self.tau_min, self.tau_max = input_limits(tau_min, tau_max, self.n)
        self.last_objective: float | None = None
        self._compiled = bool(compiled)
        self._law = self._compiled_law()
        self.reset()

    def _compiled_law(self) -> object | None:
        """The core's law of this controller on its model's core, or None."""
        if not self._compiled:
            return None
        limited = self.tau_min is not None and self.tau_max is not None
        return model_law(
            "computed_torque",
            self.model,
            kp=self.kp,
            kd=self.kd,
            ki=self.ki,
            dt=self.dt,
            limited=limited,
            low=self.tau_min if self.tau_min is not None else np.full(self.n, -np.inf),
            high=self.tau_max if self.tau_max is not None else np.full(self.n, np.inf),
        )

    def _gain(self, value: npt.ArrayLike, name: str, unit: str) -> np.ndarray:
        arr = np.atleast_1d(as_array(value, name))
        if arr.ndim != 1 or arr.shape[0] not in (1, self.n):
            raise ShapeError(f"{name} must be a scalar or have shape ({self.n},), got {arr.shape}")
        gain = as_vector(np.broadcast_to(arr, (self.n,)), name, self.n)
        if np.any(gain < 0.0):
            raise InvalidParameterError(f"{name} must be >= 0 [{unit}], got {gain.tolist()}")
        return gain

    def reset(self) -> None:
        """Clear the error integral before a new run."""
        self._integral = np.zeros(self.n)
        self._law_synced = False  # the compiled law holds _integral (set at its next step)

    def update_model(self, model: DynamicsModel) -> None:
        """Compute the torque with ``model`` from the next step on (e.g. the estimator's
        adapted arm); the error integral is kept (the loop runs on, with a better model).

        Raises:
            SoftMPCTypeError: not a dynamics model.
            ShapeError: a model with another number of coordinates.
        """
        self.model = dynamics_model(model, self.n, "model")
        self._law = self._compiled_law()
        self._law_synced = False

    @property
    def integral(self) -> np.ndarray:
        """The running integral ∫e dt [rad·s], shape (n,)."""
        return self._integral.copy()

    def reference_derivatives(
        self, t: float, reference: Reference
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d(t), q̇_d(t) and q̈_d(t), each shape (n,), [rad], [rad/s], [rad/s²].

        From the reference's ``velocity`` and ``acceleration`` if it has both, else by
        central differences at Δt (see the module docstring).

        Raises:
            ControllerError: the reference returned a wrong shape or a non-finite value.
        """
        velocity = getattr(reference, "velocity", None)
        acceleration = getattr(reference, "acceleration", None)
        try:
            q_d = as_vector(reference(t), "reference(t)", self.n)
            if callable(velocity) and callable(acceleration):
                dq_d = as_vector(velocity(t), "reference.velocity(t)", self.n)
                ddq_d = as_vector(acceleration(t), "reference.acceleration(t)", self.n)
            else:
                after = as_vector(reference(t + self.dt), "reference(t + dt)", self.n)
                before = as_vector(reference(t - self.dt), "reference(t - dt)", self.n)
                dq_d = (after - before) / (2.0 * self.dt)
                ddq_d = (after - 2.0 * q_d + before) / self.dt**2
        except (ShapeError, NonFiniteError, SoftMPCTypeError) as exc:
            raise ControllerError(f"ComputedTorque: {exc} at t = {t} s") from exc
        return q_d, dq_d, ddq_d

    def __call__(
        self, t: float, q: npt.ArrayLike, dq: npt.ArrayLike, reference: Reference
    ) -> np.ndarray:
        """The computed torque τ [N·m], shape (n,), for the state (q, dq) at time t [s].

        Raises:
            ControllerError: the reference returned a wrong shape or a non-finite value.
        """
        law: Any = self._law
        if law is not None:
            qv, dqv = as_vectors((q, dq), ("q", "dq"), self.n)
            row = np.concatenate(self.reference_derivatives(t, reference))
            if not self._law_synced:
                law.set_integral(self._integral)
                self._law_synced = True
            status, tau, _ = law.step(qv, dqv, row)
            if status == 0:
                self._integral = law.integral
                result: np.ndarray = tau
                return result
            # a failed compiled step: the NumPy step raises its error (or has none)
        return self._numpy_step(t, q, dq, reference)

    def _numpy_step(
        self, t: float, q: npt.ArrayLike, dq: npt.ArrayLike, reference: Reference
    ) -> np.ndarray:
        """The computed torque by NumPy (the reference of the compiled step)."""
        self._law_synced = False
        M, h = self.model.mass_matrix_and_bias(q, dq)  # validates q and dq
        q_d, dq_d, ddq_d = self.reference_derivatives(t, reference)
        error = q_d - np.asarray(q, dtype=float)
        error_rate = dq_d - np.asarray(dq, dtype=float)
        integral = self._integral + error * self.dt
        feedback = ddq_d + self.kp * error + self.kd * error_rate

        def law(integral_value: np.ndarray) -> np.ndarray:
            result: np.ndarray = M @ (feedback + self.ki * integral_value) + h
            return result

        if self.tau_min is not None and self.tau_max is not None:
            tau, integral = integrate_within(
                law, self._integral, integral, error, self.tau_min, self.tau_max
            )
        else:
            tau = law(integral)
        self._integral = integral
        return tau

    def loop_law(self, reference: Reference, times: np.ndarray, n: int) -> LoopLaw | None:
        """The compiled law and its reference rows (q_d, q̇_d, q̈_d)(t_k) for
        :func:`softmpc.simulate`'s compiled loop at the step times ``times`` [s], or None
        (no core, or a reference sample that is not a finite (n,) vector)."""
        law: Any = self._law
        if law is None or n != self.n:
            return None
        velocity = getattr(reference, "velocity", None)
        acceleration = getattr(reference, "acceleration", None)
        if callable(velocity) and callable(acceleration):
            parts = [grid_samples(f, times, n) for f in (reference, velocity, acceleration)]
        else:
            sampled = grid_samples(
                reference, np.stack([times, times + self.dt, times - self.dt], axis=1), n
            )
            parts = [None] if sampled is None else _differences(sampled, self.dt)
        if any(part is None for part in parts):
            return None
        law.set_integral(self._integral)

        def finished(q: np.ndarray, dq: np.ndarray, objective: float) -> None:
            del q, dq, objective  # computed torque keeps its integral only
            self._integral = law.integral

        return LoopLaw(law, np.concatenate(parts, axis=1), finished)  # type: ignore[arg-type]

    def __repr__(self) -> str:
        limits = (
            ""
            if self.tau_min is None or self.tau_max is None
            else f", tau_min={self.tau_min.tolist()}, tau_max={self.tau_max.tolist()}"
        )
        return (
            f"ComputedTorque(n={self.n}, kp={self.kp.tolist()}, kd={self.kd.tolist()}, "
            f"ki={self.ki.tolist()}{limits}, dt={self.dt})"
        )


def _differences(samples: np.ndarray, dt: float) -> list[np.ndarray | None]:
    """(q_d, q̇_d, q̈_d) from samples (q_d(t), q_d(t + Δt), q_d(t − Δt)) of shape (k, 3, n)
    by the central differences of :meth:`ComputedTorque.reference_derivatives`."""
    q_d, after, before = samples[:, 0], samples[:, 1], samples[:, 2]
    return [q_d, (after - before) / (2.0 * dt), (after - 2.0 * q_d + before) / dt**2]


CONTROLLERS.add(
    "computed-torque",
    label="ComputedTorque",
    color="tab:green",
    controller=ComputedTorque,
    limits="native",
    tags=("model-based",),
    description="computed torque (feedback linearisation, Della Santina et al.)",
)
