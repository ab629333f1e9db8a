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
and dense with box constraints only, which is what proxsuite's dense ProxQP solves natively
(proxsuite comes from Pinocchio's own ecosystem). Each step is warm-started from the
previous step's solution shifted by one block (the last block repeated); proxsuite's
dense warm start takes the primal point (its box multipliers restart at zero).

Exactness. The solver's answer fixes the active set; the controller then *polishes* it:
with the active inputs at their bounds it solves the equality-constrained KKT system for
the free ones exactly and keeps that answer if it is feasible and its multipliers have the
right signs (the exact QP solution for that active set). So with inactive limits the
controller returns the analytic law to rounding (tested to 1e-8 against AnalyticMPC).
Otherwise the solver's own answer is used, clipped to the limits only if it lies within
the solver's tolerance of them; anything further out, or any status other than solved,
raises :class:`~softmpc.errors.SolverError`. The returned τ never leaves the limits.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive, positive_int
from softmpc.controllers.analytic_mpc import (
    PAPER_HORIZON,
    PAPER_PSI_Q,
    PAPER_PSI_TAU,
    AnalyticMPC,
)
from softmpc.controllers.base import Controller, Reference
from softmpc.controllers.prediction import DynamicsModel
from softmpc.controllers.registry import CONTROLLERS
from softmpc.controllers.saturation import input_limits, limited
from softmpc.errors import InvalidParameterError, MissingDependencyError, SolverError

__all__ = ["ConstrainedMPC"]


def _proxqp() -> Any:
    """The ``proxsuite.proxqp`` module, or MissingDependencyError."""
    try:
        from proxsuite import proxqp
    except ImportError as exc:
        raise MissingDependencyError(
            "ConstrainedMPC needs proxsuite (the QP solver): pip install proxsuite"
        ) from exc
    return proxqp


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
        MissingDependencyError: proxsuite is not installed.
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
        self.eps_abs = positive(eps_abs, "eps_abs")
        self.max_iter = positive_int(max_iter, "max_iter")
        self._proxqp = _proxqp()
        self.reset()

    def reset(self) -> None:
        """Forget the last step and the warm start."""
        super().reset()
        self._warm: np.ndarray | None = None
        self._qp: Any = None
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
        proxqp = self._proxqp
        size = linear.shape[0]
        x0 = (
            np.clip(np.linalg.solve(hessian, linear), self._low, self._high)
            if self._warm is None
            else self._warm
        )
        # ½TᵀPT − cᵀT scaled by P's largest entry: the same minimiser, and eps_abs becomes
        # a tolerance relative to the problem's scale (P's entries reach ~1e6-1e8).
        scale = float(np.abs(hessian).max())
        hessian, linear = hessian / scale, linear / scale
        qp = self._qp
        if qp is None:
            qp = proxqp.dense.QP(size, 0, 0, True)
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
            qp.settings.verbose = False
            qp.init(hessian, -linear, None, None, None, None, None, self._low, self._high)
            self._qp = qp
        else:
            qp.update(H=hessian, g=-linear, update_preconditioner=True)
        qp.solve(x0, None, None)  # proxsuite warm-starts from x; box multipliers start at 0
        info = qp.results.info
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            raise SolverError(
                f"ConstrainedMPC: the QP solver (proxsuite ProxQP) returned status "
                f"{info.status.name} after {info.iter} iterations (primal residual "
                f"{info.pri_res:.3g}, dual residual {info.dua_res:.3g}, eps_abs "
                f"{self.eps_abs:g})"
            )
        x, z = np.array(qp.results.x), np.array(qp.results.z)
        inputs = self._polish(hessian, linear, x, z)
        if inputs is None:
            inputs = self._within_limits(x)
        self.last_iterations = int(info.iter)
        self.last_active = (inputs <= self._low) | (inputs >= self._high)
        self.last_inputs = inputs.reshape(-1, self.n).copy()
        n = self.n
        self._warm = np.concatenate((inputs[n:], inputs[-n:]))  # shifted, last block held
        return inputs

    def _polish(
        self, hessian: np.ndarray, linear: np.ndarray, x: np.ndarray, z: np.ndarray
    ) -> np.ndarray | None:
        """The exact KKT solution for the active set that (x, z) suggests, or None.

        Inputs within tolerance of a bound, or with a multiplier pushing them onto it, are
        fixed at the bound; the rest solve P_ff T_f = c_f − P_fa T_a. The result counts only
        if every free input is within the limits and every fixed one's multiplier
        λ = c − P T (the negative gradient of ½TᵀPT − cᵀT) points out of the box.
        """
        tol = 10.0 * self.eps_abs
        at_low = (x <= self._low + tol) | (z < -tol)
        at_high = ~at_low & ((x >= self._high - tol) | (z > tol))
        fixed = at_low | at_high
        inputs = np.where(at_low, self._low, np.where(at_high, self._high, 0.0))
        free = ~fixed
        if free.any():
            rhs = linear[free] - hessian[np.ix_(free, fixed)] @ inputs[fixed]
            inputs[free] = np.linalg.solve(hessian[np.ix_(free, free)], rhs)
        if np.any(inputs[free] < self._low[free]) or np.any(inputs[free] > self._high[free]):
            return None
        multipliers = linear - hessian @ inputs  # KKT: P T − c + λ = 0, λ = c − P T
        if np.any(multipliers[at_low] > 0.0) or np.any(multipliers[at_high] < 0.0):
            return None
        return inputs

    def _within_limits(self, x: np.ndarray) -> np.ndarray:
        """Clip the solver's x to the limits if it is within its tolerance of them."""
        tol = 10.0 * self.eps_abs * max(1.0, float(np.abs(x).max()))
        beyond = np.maximum(self._low - x, x - self._high)
        if np.any(beyond > tol):
            worst = int(np.argmax(beyond))
            raise SolverError(
                f"ConstrainedMPC: the QP solver's input {worst} = {x[worst]:.12g} N·m is "
                f"{beyond[worst]:.3g} N·m outside the limits [{self._low[worst]:g}, "
                f"{self._high[worst]:g}] N·m, beyond its tolerance {tol:.3g}"
            )
        return np.clip(x, self._low, self._high)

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


@CONTROLLERS.add(
    "constrained-mpc",
    label="ConstrainedMPC",
    controller=ConstrainedMPC,
    tags=("model-based", "needs-limits"),
    description="the paper's MPC as a QP within box limits on τ (needs the limits)",
)
def _build(
    model: Any, *, dt: float, tau_min: Any = None, tau_max: Any = None, **settings: Any
) -> Controller:
    """ConstrainedMPC on ``model`` within [tau_min, tau_max].

    Raises:
        InvalidParameterError: the limits are not given (the box is the controller's point;
            there is no default box).
    """
    if not limited(tau_min, tau_max):
        raise InvalidParameterError(
            "constrained-mpc needs input limits: give tau_min and tau_max [N·m] (its QP keeps "
            f"τ within them), got tau_min = {tau_min!r} and tau_max = {tau_max!r}"
        )
    return ConstrainedMPC(model, dt=dt, tau_min=tau_min, tau_max=tau_max, **settings)
