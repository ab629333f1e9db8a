"""One Gauss-Newton SQP iteration of the multiple-shooting problem, condensed, solved dense.

The iterate holds the shooting nodes X̄ = (x̄_0..x̄_N) and the commands Ū. Linearised at
it (docs/control.md, eqs. (N6)-(N9)), with the gaps d_k = F(x̄_k, ū_k) − x̄_{k+1}:

    Δx_0 = x0 − x̄_0,   Δx_{k+1} = A_k Δx_k + B_k Δu_k + d_k                          (N6)

so Δx_k = c_k + E_k ΔU (condensing: c_{k+1} = A_k c_k + d_k, E_{k+1} = A_k E_k + B_k in
block column k). The residuals r(X, U) of the least-squares cost (J = ‖r‖²) enter with
their Jacobians (Gauss-Newton: the Hessian JᵣᵀJᵣ, exact gradient Jᵣᵀr):

    min ½ ΔUᵀ H ΔU + gᵀ ΔU + ρ₁ Σ σ_k + ½ ρ₂ Σ σ_k²                                     (N7)
    u_min − Ū ≤ ΔU ≤ u_max − Ū,   σ ≥ 0                                               (N8)
    g(x̄_k) + ∇g(x̄_k) (c_k + E_k ΔU) + σ_k ≥ 0   for k = 1..N                        (N9)

one slack σ_k per node relaxes its state constraints (the exact L1 penalty ρ₁ keeps them
hard when they can be met; ρ₂ keeps the QP strictly convex). The full step is taken:
Ū ← Ū + ΔU, X̄ ← X̄ + Δx. The QP is dense: N·nu commands plus N slacks (40 + 20 for two
segments at N = 20); proxsuite's dense ProxQP solves it with the box (N8) natively. A QP
without any constraint is solved by a Cholesky factorisation instead (its exact solution).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.linalg.lapack import dposv

from softmpc.controllers.box_qp import proxqp_module
from softmpc.controllers.nonlinear_mpc.problem import (
    OcpData,
    clearances_and_gradients,
    shooting_sensitivities,
)
from softmpc.errors import SolverError
from softmpc.model.kinematics import point_kinematics

__all__ = ["IterationResult", "RtiSolver"]

_condense: Callable[..., Any] | None
try:  # the compiled core's condensing (the recursion of RtiSolver._condense is its reference)
    from softmpc.model._dynamics_core import condense as _condense
except ImportError:  # an install without the compiled core
    _condense = None


class IterationResult:
    """What one SQP iteration gives.

    Attributes:
        X: the new nodes, shape (N+1, nx).
        U: the new commands, shape (N, nu).
        step: ‖ΔU / scale‖∞, the size of the step in scaled commands.
        gap: the largest gap ‖d_k‖∞ at the linearisation point.
        slack: the largest σ_k of the QP (0 without state constraints).
    """

    __slots__ = ("U", "X", "gap", "slack", "step")

    def __init__(self, X: np.ndarray, U: np.ndarray, step: float, gap: float, slack: float):
        self.X, self.U, self.step, self.gap, self.slack = X, U, step, gap, slack


class RtiSolver:
    """The SQP iteration of a problem whose structure is that of ``template``.

    Everything but x0, the reference (or tip target) and u_prev is fixed at construction:
    the plant, N, h, the weights, the bounds, the obstacles.

    Args:
        template: an :class:`OcpData` with the problem's structure.
        slack_weight: ρ₁ of (N7) [cost per unit of constraint], > 0.
        slack_quadratic: ρ₂ of (N7), > 0.
        eps_abs: the QP solver's tolerance on the scaled problem's KKT residuals.
        qp_max_iter: the QP solver's iteration limit.
    """

    def __init__(
        self,
        template: OcpData,
        *,
        slack_weight: float,
        slack_quadratic: float,
        eps_abs: float,
        qp_max_iter: int,
    ) -> None:
        self.plant = template.plant
        self.N, self.h = template.N, template.h
        self.n = template.plant.n
        self.nx, self.nu = template.x0.shape[0], template.u_prev.shape[0]
        self.weights = template.weights
        self.tip_mode = template.tip_target is not None
        self.u_min, self.u_max = template.u_min, template.u_max
        self.q_min, self.q_max = template.q_min, template.q_max
        self.bounded = template.bounded_q
        self.obstacles = template.obstacles
        self.fractions = template.point_fractions
        # One evaluation of the points per iteration serves the tip and the obstacles: the
        # obstacles' fractions, with the segment ends (the tip among them) added if missing.
        ends = self.fractions if self.fractions[-1] == 1.0 else (*self.fractions, 1.0)
        per = len(ends)
        self._kinematic_fractions = ends
        segments = template.plant.arm.n_segments
        self._tip_row = segments * per - 1
        self._obstacle_points = np.array(
            [i * per + j for i in range(segments) for j in range(len(self.fractions))]
        )
        self._points: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))  # this iterate's
        self.n_constraints = template.n_constraints
        self.slack_weight, self.slack_quadratic = slack_weight, slack_quadratic
        self.eps_abs, self.qp_max_iter = eps_abs, qp_max_iter
        N, nu, n = self.N, self.nu, self.n
        span = self.u_max - self.u_min
        self.scale = np.tile(np.where(np.isfinite(span), span, 1.0), N)  # QP variable units
        self.boxed = bool(np.isfinite(self.u_min).any() or np.isfinite(self.u_max).any())
        size = N * nu
        difference = np.eye(size) - np.eye(size, k=-nu)  # D: u_k − u_{k−1}
        w = self.weights
        self._input_hessian = w.effort * np.eye(size) + w.rate * difference.T @ difference
        self._rate_first = w.rate * difference.T[:, :nu]  # w_Δ Dᵀ e₀: u_{−1}'s term
        self.scaled = bool(np.any(self.scale != 1.0))
        backend = getattr(template.plant.dynamics, "backend", None)
        self._compiled_condense = _condense if getattr(backend, "core", None) is not None else None
        self._condensed = np.zeros((N + 1, self.nx, 1 + size))
        self._drive = np.zeros((N, self.nx, 1 + size))
        self._block_rows = np.arange(N)[:, None, None]
        self._block_states = np.arange(self.nx)[None, :, None]
        self._block_columns = (1 + np.arange(N)[:, None] * nu + np.arange(nu)[None, :])[:, None, :]
        # The tip's d residual rows (d = 2 planar, 3 spatial) or the n coordinates'.
        track = template.tip_target.shape[0] if template.tip_target is not None else n
        self._track = track
        self.n_residuals = track + n
        roots = np.full(N, math.sqrt(w.tracking))
        roots[-1] = math.sqrt(w.terminal)
        self._track_roots = roots
        R = np.zeros((N, self.n_residuals, self.nx))
        if not self.tip_mode:
            R[:, :n, :n] = roots[:, None, None] * np.eye(n)
        R[:, track:, n : 2 * n] = math.sqrt(w.velocity) * np.eye(n)
        self._R = R
        self._proxqp = proxqp_module() if self.needs_qp_solver else None
        self.reset()

    @property
    def needs_qp_solver(self) -> bool:
        """Whether the QP has constraints (a command box or state constraints)."""
        return self.boxed or self.n_constraints > 0

    def reset(self) -> None:
        """Forget the QP solver's problem."""
        self.qp: Any = None
        self.last_qp_iterations = 0

    # ---- one iteration ------------------------------------------------------------------

    def iterate_ocp(self, ocp: OcpData, X: np.ndarray, U: np.ndarray) -> IterationResult:
        """:meth:`iterate` for the problem ``ocp`` (of this solver's structure)."""
        return self.iterate(
            X, U, ocp.x0, ocp.step_matrix, ocp.reference, ocp.tip_target, ocp.u_prev
        )

    def iterate(
        self,
        X: np.ndarray,
        U: np.ndarray,
        x0: np.ndarray,
        phi: np.ndarray,
        reference: np.ndarray | None,
        tip_target: np.ndarray | None,
        u_prev: np.ndarray,
    ) -> IterationResult:
        """One SQP iteration from (X, U) for the problem with x0, Φ, reference/target, u_prev.

        Raises:
            SolverError: the QP solver failed or a linearisation is not finite.
        """
        N, nu = self.N, self.nu
        try:
            F, Fx, Fu = shooting_sensitivities(self.plant, phi, X[:-1], U)
        except np.linalg.LinAlgError as exc:  # M(q) not positive definite at a node
            raise SolverError(f"NonlinearMPC: the model failed at a shooting node: {exc}") from exc
        gaps = F - X[1:]
        M = self._condense(Fx, Fu, gaps, x0 - X[0])
        if self.tip_mode or self.obstacles:
            self._points = point_kinematics(
                X[1:, : self.n], self.plant.arm, self._kinematic_fractions
            )
        r, R = self._state_residuals(X, reference, tip_target)
        W = (R @ M[1:]).reshape(N * self.n_residuals, 1 + N * nu)  # [r_c | G] of Δr
        W[:, 0] += r.ravel()
        normal = W[:, 1:].T @ W  # [Gᵀ r_c | GᵀG]
        u = U.ravel()
        gradient = normal[:, 0] + self._input_hessian @ u
        gradient[:] -= self._rate_first @ u_prev
        hessian = normal[:, 1:] + self._input_hessian
        s = self.scale
        if self.scaled:
            hessian *= s[:, None] * s[None, :]
            gradient *= s
        if self.needs_qp_solver:
            v, slack = self._solve_qp(hessian, gradient, X, M[:, :, 1:], M[:, :, 0], u)
        else:
            _, v, info = dposv(hessian, -gradient)
            if info != 0:
                raise SolverError(
                    f"NonlinearMPC: the QP's Hessian is not positive definite (LAPACK info {info})"
                )
            slack = 0.0
        if not np.isfinite(v).all():
            raise SolverError("NonlinearMPC: the QP's solution is not finite")
        du = v * s if self.scaled else v
        step = np.empty(1 + N * nu)
        step[0], step[1:] = 1.0, du
        X_new = X + M @ step
        U_new = U + du.reshape(N, nu)
        return IterationResult(
            X_new, U_new, float(np.abs(v).max()), float(np.abs(gaps).max()), slack
        )

    def _condense(
        self, Fx: np.ndarray, Fu: np.ndarray, gaps: np.ndarray, c0: np.ndarray
    ) -> np.ndarray:
        """M[k] = [c_k | E_k], the affine maps ΔU -> Δx_k of (N6), shape (N+1, nx, 1 + N nu):
        M[0] = [c0 | 0], M[k+1] = F_x,k M[k] + [d_k | F_u,k in block k]; the compiled
        core's ``condense`` for a plant on the compiled backend, else this recursion in place
        (its reference)."""
        if self._compiled_condense is not None:
            result: np.ndarray = self._compiled_condense(Fx, Fu, gaps, c0)
            return result
        M, drive = self._condensed, self._drive  # drive[k] = [d_k | B_k in block k]
        drive[:, :, 0] = gaps
        drive[self._block_rows, self._block_states, self._block_columns] = Fu
        M[0, :, 0] = c0
        for k in range(self.N):
            np.matmul(Fx[k], M[k], out=M[k + 1])
            M[k + 1] += drive[k]
        return M

    def _state_residuals(
        self, X: np.ndarray, reference: np.ndarray | None, tip_target: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """r_k and ∂r_k/∂x_k of the state terms for k = 1..N, shapes (N, nr), (N, nr, nx)."""
        n, track = self.n, self._track
        q = X[1:, :n]
        r = np.empty((self.N, self.n_residuals))
        roots = self._track_roots[:, None]
        if tip_target is None:
            assert reference is not None  # curvature mode
            r[:, :n] = roots * (q - reference[1:])
            R = self._R
        else:
            R = self._R.copy()
            points, jac = self._points
            r[:, :track] = roots * (points[:, self._tip_row] - tip_target)
            R[:, :track, :n] = roots[:, :, None] * jac[:, self._tip_row]
        r[:, track:] = math.sqrt(self.weights.velocity) * X[1:, n : 2 * n]
        return r, R

    # ---- the QP ---------------------------------------------------------------------------

    def _constraint_rows(
        self, X: np.ndarray, E: np.ndarray, c: np.ndarray, scale: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(C, l) of (N9) on the scaled commands: C v ≥ l (without the slacks)."""
        N, n, m = self.N, self.n, self.n_constraints
        rows = np.empty((N, m, self.nx))
        values = np.empty((N, m))
        nb = self.bounded.shape[0]
        if nb:
            grad_q = np.vstack((np.eye(n), -np.eye(n)))[self.bounded]
            rows[:, :nb] = 0.0
            rows[:, :nb, :n] = grad_q
            q = X[1:, :n]
            values[:, :nb] = np.hstack((q - self.q_min, self.q_max - q))[:, self.bounded]
        if self.obstacles:
            rows[:, nb:] = 0.0
            points, jac = self._points
            points, jac = points[:, self._obstacle_points], jac[:, self._obstacle_points]
            values[:, nb:], rows[:, nb:, :n] = clearances_and_gradients(points, jac, self.obstacles)
        C = (rows @ E[1:]).reshape(N * m, -1) * scale[None, :]
        lower = (-values - np.einsum("kij,kj->ki", rows, c[1:])).ravel()
        return C, lower

    def _qp_solve(self, *problem: Any) -> Any:
        """Set up (first time) or update proxsuite's QP and solve it; the QP object.

        Raises:
            SolverError: proxsuite refused the problem (sizes, non-finite values).
        """
        proxqp = self._proxqp
        assert proxqp is not None  # needs_qp_solver
        H, g, C, lower, upper, low, high = problem
        qp = self.qp
        try:
            if qp is None:
                qp = proxqp.dense.QP(H.shape[0], 0, 0 if C is None else C.shape[0], True)
                qp.settings.eps_abs = self.eps_abs
                qp.settings.eps_rel = 0.0
                qp.settings.max_iter = self.qp_max_iter
                # From the last QP's solution and multipliers (its active set is mostly
                # this one's).
                qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                qp.settings.verbose = False
                qp.init(H, g, None, None, C, lower, upper, low, high)
                self.qp = qp
            else:
                qp.update(
                    H=H,
                    g=g,
                    C=C,
                    l=lower,
                    u=upper,
                    l_box=low,
                    u_box=high,
                    update_preconditioner=False,
                )
            qp.solve()
        except ValueError as exc:  # proxsuite refuses its input (sizes, non-finite values)
            self.qp = None
            raise SolverError(f"NonlinearMPC: the QP solver refused the QP: {exc}") from exc
        return qp

    def _solve_qp(
        self,
        hessian: np.ndarray,
        gradient: np.ndarray,
        X: np.ndarray,
        E: np.ndarray,
        c: np.ndarray,
        u: np.ndarray,
    ) -> tuple[np.ndarray, float]:
        """The QP (N7)-(N9) on the scaled commands v (and slacks): (v, max σ)."""
        proxqp = self._proxqp
        assert proxqp is not None  # needs_qp_solver
        N, m = self.N, self.n_constraints
        size = hessian.shape[0]
        n_slack = N if m else 0
        total = size + n_slack
        H = np.zeros((total, total))
        H[:size, :size] = hessian
        g = np.zeros(total)
        g[:size] = gradient
        low = np.zeros(total)
        high = np.full(total, np.inf)
        s = self.scale
        low[:size] = (np.tile(self.u_min, N) - u) / s
        high[:size] = (np.tile(self.u_max, N) - u) / s
        scale = float(np.abs(hessian).max())
        if m:
            # The slacks in units of κ: their Hessian block ρ₂κ² equals the commands' scale.
            kappa = math.sqrt(scale / self.slack_quadratic)
            C_u, lower = self._constraint_rows(X, E, c, s)
            C = np.zeros((N * m, total))
            C[:, :size] = C_u
            C[np.arange(N * m), size + np.repeat(np.arange(N), m)] = kappa
            norms = np.linalg.norm(C, axis=1)
            C, lower = C / norms[:, None], lower / norms
            upper = np.full(N * m, 1e20)
            H[size:, size:] = scale * np.eye(N)
            g[size:] = self.slack_weight * kappa
        else:
            C, lower, upper, kappa = None, None, None, 1.0
        H, g = H / scale, g / scale
        low = np.maximum(low, -1e20)
        high = np.minimum(high, 1e20)
        warm = self.qp is not None
        qp = self._qp_solve(H, g, C, lower, upper, low, high)
        info = qp.results.info
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED and warm:
            # The previous result misled the warm start: once more from a cold start.
            self.qp = None
            qp = self._qp_solve(H, g, C, lower, upper, low, high)
            info = qp.results.info
        self.last_qp_iterations = int(info.iter)
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            self.qp = None  # the next QP starts afresh
            raise SolverError(
                f"NonlinearMPC: the QP solver (proxsuite ProxQP) returned status "
                f"{info.status.name} after {info.iter} iterations (primal residual "
                f"{info.pri_res:.3g}, dual residual {info.dua_res:.3g})"
            )
        x = np.clip(np.array(qp.results.x), low, high)
        slack = kappa * float(x[size:].max()) if n_slack else 0.0
        return x[:size], slack
