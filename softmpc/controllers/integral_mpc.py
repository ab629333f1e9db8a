"""The paper's proposed "MPC plus integrator": integral action on the MPC's reference.

The analytic MPC leaves a steady-state error for two reasons: its model differs from the
plant (mass and stiffness mismatch change h(q, 0) at the target), and objective (16)
penalises the absolute input ‖Ψ_τ T‖², so even with a perfect model the optimum holds the
arm a little short of the reference (where the elastic and gravity torque it must supply is
smaller). :class:`IntegralMPC` removes both with the integral of the curvature error,
added to the reference the MPC tracks:

    w_k = w_{k−1} + K_i Δt e_k,   e_k = q_d(t_k) − q_k   (w_{−1} = 0, rectangle rule)
    τ_k = MPC(t_k, q_k, q̇_k, t ↦ q_d(t) + w_k)

At a steady state the integral is constant only if e = 0, so whatever the MPC's offset
(mismatch or input penalty), w settles at the reference shift that cancels it. K_i [1/s] is
the rate of the outer loop: since the MPC tracks its (shifted) reference with a static gain
close to 1 and a bandwidth far above K_i, the error decays roughly like exp(−K_i t) once
the reference is constant.

Why on the reference and not as a torque K_i ∫e added to τ: the MPC's own output stays the
minimiser of objective (16) for the shifted reference, so with input limits the inner
:class:`~softmpc.controllers.constrained_mpc.ConstrainedMPC` still guarantees them (an
added torque would have to be clipped after the QP), and K_i is in [1/s], independent of
the MPC's torque scale. Anti-windup with limits: clamping, decided on the previous input so
that each step costs one QP: while any τ_i(k−1) sits at a limit, the whole w holds its
value. The per-segment rule of :class:`~softmpc.PID` (hold w_i only where τ_i is at a limit
and e_i pushes further) is too weak here: the QP couples the segments, and in the first
0.14 s of the limited ramp its answer jumps between both limits, so w kept integrating the
0.1 rad step; on the ramp with ±0.1 N·m the tip error at 0.2 s was 0.20 mm with that rule
and is 0.06 mm with clamping (docs/control.md, "Beyond the paper").

Tuning (docs/control.md, "Beyond the paper"): K_i = 10 1/s (time constant ~0.1 s, ten
times slower than the MPC's own settling of the 0.1 rad step, ~10 ms) removes the ramp's
final error under the 20 % mismatch; K_i = 3 and 30 1/s do too, with a slightly lower and
higher RMS curvature error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector
from softmpc.controllers.analytic_mpc import (
    PAPER_HORIZON,
    PAPER_PSI_Q,
    PAPER_PSI_TAU,
    AnalyticMPC,
)
from softmpc.controllers.base import Reference
from softmpc.controllers.constrained_mpc import ConstrainedMPC
from softmpc.controllers.prediction import DynamicsModel
from softmpc.controllers.registry import CONTROLLERS
from softmpc.controllers.saturation import limited
from softmpc.errors import ControllerError, InvalidParameterError, NonFiniteError, ShapeError

__all__ = ["IntegralMPC"]


class _ShiftedReference:
    """t -> q_d(t) + w: the reference the inner MPC tracks."""

    def __init__(self, reference: Reference, shift: np.ndarray) -> None:
        self.reference = reference
        self.shift = shift

    def __call__(self, t: float) -> np.ndarray:
        result: np.ndarray = np.asarray(self.reference(t), dtype=float) + self.shift
        return result


class IntegralMPC:
    """The paper's MPC with integral action on its reference (offset-free tracking).

    Every argument after ``dyn`` is keyword-only; the MPC's defaults are AnalyticMPC's
    (the paper's settings), K_i = 10 1/s that of the module docstring.

    Args:
        dyn: the controller's model (see :class:`~softmpc.AnalyticMPC`).
        dt: control period Δt [s].
        horizon: prediction horizon p (≥ 1).
        control_horizon: control horizon m (1 ≤ m ≤ p).
        psi_q: tracking weights Ψ_q of eq. (16) [1/rad].
        psi_tau: input weights Ψ_τ of eq. (16) [1/(N·m)].
        ki: integral rate K_i [1/s], scalar or shape (n,), ≥ 0 (0: the plain MPC).
        tau_min: lower input limit [N·m] (scalar or (n,)), or None for none; with limits
            the inner MPC is a :class:`~softmpc.ConstrainedMPC`.
        tau_max: upper input limit [N·m], or None; give both or neither.

    Attributes:
        mpc: the inner MPC (AnalyticMPC, or ConstrainedMPC with limits).
        n, dt: number of segments, control period [s].
        ki: K_i per segment, shape (n,), [1/s].
        last_objective: the inner MPC's objective (16) at the last step, or None.

    Raises:
        InvalidParameterError: a negative K_i, only one of tau_min / tau_max, or any
            invalid MPC setting (as AnalyticMPC / ConstrainedMPC).
        ShapeError, NonFiniteError: K_i is malformed.
    """

    def __init__(
        self,
        dyn: DynamicsModel,
        *,
        dt: float = 1e-3,
        horizon: int = PAPER_HORIZON,
        control_horizon: int = PAPER_HORIZON,
        psi_q: npt.ArrayLike = PAPER_PSI_Q,
        psi_tau: npt.ArrayLike = PAPER_PSI_TAU,
        ki: npt.ArrayLike = 10.0,
        tau_min: npt.ArrayLike | None = None,
        tau_max: npt.ArrayLike | None = None,
    ) -> None:
        self.mpc: AnalyticMPC
        self._limits: tuple[np.ndarray, np.ndarray] | None = None
        mpc_settings: dict[str, Any] = {
            "dt": dt,
            "horizon": horizon,
            "control_horizon": control_horizon,
            "psi_q": psi_q,
            "psi_tau": psi_tau,
        }
        if limited(tau_min, tau_max) and tau_min is not None and tau_max is not None:
            constrained = ConstrainedMPC(dyn, tau_min=tau_min, tau_max=tau_max, **mpc_settings)
            self.mpc = constrained
            self._limits = (constrained.tau_min, constrained.tau_max)
        else:
            self.mpc = AnalyticMPC(dyn, **mpc_settings)
        self.n = self.mpc.n
        self.dt = self.mpc.dt
        gain = np.atleast_1d(np.asarray(ki, dtype=float))
        if gain.ndim != 1 or gain.shape[0] not in (1, self.n):
            raise ShapeError(f"ki must be a scalar or have shape ({self.n},), got {gain.shape}")
        self.ki = as_vector(np.broadcast_to(gain, (self.n,)), "ki", self.n)
        if np.any(self.ki < 0.0):
            raise InvalidParameterError(f"ki must be >= 0 [1/s], got {self.ki.tolist()}")
        self.reset()

    def reset(self) -> None:
        """Clear the integral and the inner MPC's state before a new run."""
        self._shift = np.zeros(self.n)
        self._last_tau: np.ndarray | None = None
        self.mpc.reset()
        self.last_objective: float | None = None

    def update_model(self, model: DynamicsModel) -> None:
        """Predict with ``model`` from the next step on (the inner MPC's
        :meth:`~softmpc.controllers.analytic_mpc.AnalyticMPC.update_model`); the integral is
        kept."""
        self.mpc.update_model(model)

    @property
    def reference_shift(self) -> np.ndarray:
        """The integral w = K_i Σ e Δt added to the reference [rad], shape (n,)."""
        return self._shift.copy()

    def __call__(
        self, t: float, q: npt.ArrayLike, dq: npt.ArrayLike, reference: Reference
    ) -> np.ndarray:
        """τ_k of the inner MPC for the reference shifted by the updated integral.

        Args:
            t: time of step k [s].
            q: bending angles q_k, shape (n,), [rad].
            dq: bending rates q̇_k, shape (n,), [rad/s].
            reference: t -> q_d(t), shape (n,), [rad].

        Returns:
            τ_k, shape (n,), [N·m] (within the limits, if any).

        Raises:
            ControllerError: the reference returned a wrong shape or a non-finite value.
            SolverError: the inner ConstrainedMPC's QP failed.
        """
        qv = as_vector(q, "q", self.n)
        try:
            error = as_vector(reference(t), "reference(t)", self.n) - qv
        except (ShapeError, NonFiniteError) as exc:
            raise ControllerError(f"IntegralMPC: {exc} at t = {t} s") from exc
        step = self.ki * self.dt * error
        if self._limits is not None and self._last_tau is not None:
            low, high = self._limits
            if np.any((self._last_tau <= low) | (self._last_tau >= high)):
                step = np.zeros(self.n)
        self._shift = self._shift + step
        tau = self.mpc(t, qv, dq, _ShiftedReference(reference, self._shift.copy()))
        self._last_tau = tau.copy()
        self.last_objective = self.mpc.last_objective
        return tau

    def __repr__(self) -> str:
        return f"IntegralMPC({self.mpc!r}, ki={self.ki.tolist()})"


CONTROLLERS.add(
    "integral-mpc",
    label="IntegralMPC",
    color="tab:purple",
    controller=IntegralMPC,
    limits="native",
    tags=("model-based",),
    description="the paper's MPC plus an integrator on its reference (offset-free)",
)
