"""The paper's MPC with box limits on the input: objective (16) as a QP, solved by proxsuite.

The prediction model (eqs. 7-13, frozen M and h, errata 4-6) and the objective (16) are
those of :class:`~softmpc.controllers.analytic_mpc.AnalyticMPC`, which this class extends;
only the minimisation changes. In the inputs T = [τ(k), …, τ(k+m-1)] (mn), with
G = Δt² A𝐌 (pn × mn), W = Ψ_qᵀΨ_q, R = Ψ_τᵀΨ_τ and E = d + G H (eq. 24),

    J(T) = ‖Ψ_q (G T − E)‖² + ‖Ψ_τ T‖² = Tᵀ P T − 2 Tᵀ Gᵀ W E + const,
    P = Gᵀ W G + R                                      (eq. 21),

and the controller solves, every control period,

    minimise ½ Tᵀ P T − (Gᵀ W E)ᵀ T   subject to   τ_min ≤ τ(k+j) ≤ τ_max, j = 0..m-1,

whose unconstrained minimiser is the paper's T* = P⁻¹ Gᵀ W E (eq. 25). The QP is small
and dense with box constraints only (:class:`~softmpc.controllers.box_qp.BoxQP`, proxsuite's
dense ProxQP). Each step is warm-started from the previous step's solution shifted by one
block (the last block repeated); proxsuite's dense warm start takes the primal point (its
box multipliers restart at zero).

Exactness. :class:`~softmpc.controllers.box_qp.BoxQP` polishes the solver's answer to the
exact solution of its active set, so with inactive limits the controller returns the
analytic law to rounding (tested to 1e-8 against AnalyticMPC). The returned τ never leaves
the limits; a solver failure raises :class:`~softmpc.errors.SolverError`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from softmpc.controllers.analytic_mpc import (
    PAPER_HORIZON,
    PAPER_PSI_Q,
    PAPER_PSI_TAU,
    AnalyticMPC,
)
from softmpc.controllers.base import Reference
from softmpc.controllers.box_qp import BoxQP
from softmpc.controllers.prediction import DynamicsModel
from softmpc.controllers.registry import CONTROLLERS
from softmpc.controllers.saturation import input_limits

__all__ = ["ConstrainedMPC"]


class ConstrainedMPC(AnalyticMPC):
    """The paper's MPC (eqs. 7-16) with box limits on τ over the control horizon, as a QP.

    Every argument after ``dyn`` is keyword-only; the MPC's defaults are AnalyticMPC's
    (the paper's settings). The limits have no default: the box is this controller's
    point, so ``tau_min`` and ``tau_max`` are required (the registry's
    ``constrained-mpc`` refuses to build without them, too).

    Args:
        dyn: the controller's model (see :class:`~softmpc.AnalyticMPC`).
        dt: control period Δt [s].
        horizon: prediction horizon p (≥ 1).
        control_horizon: control horizon m (1 ≤ m ≤ p).
        psi_q: tracking weights Ψ_q of eq. (16) (as for AnalyticMPC) [1/rad].
        psi_tau: input weights Ψ_τ of eq. (16) (as for AnalyticMPC) [1/(N·m)].
        tau_min: lower limit on every τ(k+j|k), a scalar or one per segment (n,) [N·m].
        tau_max: upper limit, a scalar or (n,), > tau_min [N·m].
        eps_abs: the solver's tolerance on the KKT residuals of the QP scaled so that P's
            largest entry is 1 (> 0); the answer is then polished (see the module docstring).
        max_iter: the solver's iteration limit (≥ 1).

    The analysis methods inherited from AnalyticMPC (``gain``, ``last_gain``,
    ``stability_eigenvalues``) describe the unconstrained law, i.e. this controller
    wherever the limits are inactive; ``predict`` is the shared prediction model.

    Attributes:
        tau_min, tau_max: the limits per segment, shape (n,), [N·m].
        last_objective: objective (16) at the returned inputs of the last step, or None.
        last_active: which inputs T (mn,) sat at a limit at the last step, or None.
        last_inputs: the planned inputs T of the last step, shape (m, n), [N·m], or None.
        last_iterations: the solver's iterations at the last step, or None.

    Raises:
        InvalidParameterError, ShapeError, NonFiniteError, SoftMPCTypeError: as
            AnalyticMPC, or a limit is malformed, or tau_min >= tau_max.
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
        tau_min: npt.ArrayLike,
        tau_max: npt.ArrayLike,
        eps_abs: float = 1e-9,
        max_iter: int = 1000,
    ) -> None:
        super().__init__(
            dyn,
            dt=dt,
            horizon=horizon,
            control_horizon=control_horizon,
            psi_q=psi_q,
            psi_tau=psi_tau,
        )
        self.tau_min, self.tau_max = input_limits(tau_min, tau_max, self.n)
        m = self.prediction.control_horizon
        self._low = np.tile(self.tau_min, m)
        self._high = np.tile(self.tau_max, m)
        self._box = BoxQP(
            self._low,
            self._high,
            owner="ConstrainedMPC",
            unit="N·m",
            eps_abs=eps_abs,
            max_iter=max_iter,
        )
        self.eps_abs, self.max_iter = self._box.eps_abs, self._box.max_iter
        self.reset()

    def reset(self) -> None:
        """Forget the last step and the warm start."""
        super().reset()
        self._warm: np.ndarray | None = None
        self._box.reset()
        self.last_active: np.ndarray | None = None
        self.last_inputs: np.ndarray | None = None
        self.last_iterations: int | None = None

    # ---- the QP --------------------------------------------------------------------------

    def qp_terms(
        self, M: np.ndarray, h: np.ndarray, d: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """P and the linear term of the QP in T, from the state's M, h and d.

        Args:
            M: the model's mass matrix at q(k), shape (n, n), [kg·m²].
            h: the model's h(q(k), q̇(k)), shape (n,), [N·m].
            d: Q_d − I_a q − I_b q̇, shape (pn,), [rad].

        Returns:
            (P, c, block_inverse): P = GᵀWG + R (eq. 21), shape (mn, mn); c = GᵀWE
            (so J = TᵀPT − 2cᵀT + const and T* = P⁻¹c, eq. 25), shape (mn,);
            𝐌 = blockdiag(M⁻¹, …), shape (mn, mn).
        """
        m = self.prediction.control_horizon
        block_inverse = self._block_mass(np.linalg.inv(M))  # 𝐌; M is n × n and SPD
        H = np.tile(h, m)
        # Gᵀ W = 𝐌 Δt² AᵀW and Gᵀ W G = 𝐌 (Δt⁴ AᵀWA) 𝐌: AnalyticMPC's constant pieces.
        hessian = block_inverse @ self._tracking_hessian @ block_inverse + self._input_hessian
        error = d + self.prediction.acceleration @ (block_inverse @ H)  # E, eq. (24)
        linear = block_inverse @ (self._tracking_gain @ error)
        return 0.5 * (hessian + hessian.T), linear, block_inverse

    def _solve(self, hessian: np.ndarray, linear: np.ndarray) -> np.ndarray:
        """The QP's minimiser T (mn,) within the limits; updates the warm start."""
        x0 = (
            np.clip(np.linalg.solve(hessian, linear), self._low, self._high)
            if self._warm is None
            else self._warm
        )
        inputs = self._box.solve(hessian, linear, x0)
        self.last_iterations = self._box.last_iterations
        self.last_active = (inputs <= self._low) | (inputs >= self._high)
        self.last_inputs = inputs.reshape(-1, self.n).copy()
        n = self.n
        self._warm = np.concatenate((inputs[n:], inputs[-n:]))  # shifted, last block held
        return inputs

    # ---- the controller interface --------------------------------------------------------

    def __call__(
        self, t: float, q: npt.ArrayLike, dq: npt.ArrayLike, reference: Reference
    ) -> np.ndarray:
        """τ(k), the first block of the QP's minimiser, for the state at time t.

        Args:
            t: time of step k [s].
            q: bending angles q(k), shape (n,), [rad].
            dq: bending rates q̇(k), shape (n,), [rad/s].
            reference: t -> q_d(t), shape (n,), [rad]; sampled at t + jΔt, j = 1..p.

        Returns:
            τ(k), shape (n,), [N·m], within [tau_min, tau_max].

        Raises:
            ControllerError: the reference returned a wrong shape or a non-finite value.
            SolverError: the QP solver did not solve the problem, or returned inputs
                outside the limits by more than its tolerance.
        """
        M, h, qv, dqv, d = self._step_terms(t, q, dq, reference)
        hessian, linear, block_inverse = self.qp_terms(M, h, d)
        inputs = self._solve(hessian, linear)
        acc = block_inverse @ (inputs - np.tile(h, self.prediction.control_horizon))
        self._record(acc, inputs, d, qv, dqv)
        return inputs[: self.n].copy()

    def __repr__(self) -> str:
        pred = self.prediction
        return (
            f"ConstrainedMPC(n={self.n}, dt={self.dt}, horizon={pred.horizon}, "
            f"control_horizon={pred.control_horizon}, tau_min={self.tau_min.tolist()}, "
            f"tau_max={self.tau_max.tolist()})"
        )


CONTROLLERS.add(
    "constrained-mpc",
    label="ConstrainedMPC",
    color="tab:cyan",
    controller=ConstrainedMPC,
    limits="required",
    tags=("model-based",),
    description="the paper's MPC as a QP within box limits on τ (needs the limits)",
)
