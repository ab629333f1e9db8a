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
from typing import Any

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from softmpc.controllers.box_qp import proxqp_module
from softmpc.controllers.nonlinear_mpc.problem import (
    Circle,
    OcpData,
    PointSet,
    shooting_sensitivities,
    tip_and_jacobian,
)
from softmpc.errors import SolverError

__all__ = ["IterationResult", "RtiSolver"]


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
        self.points = PointSet(self.plant.arm, self.fractions)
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
        self._difference = difference
        track = 2 if self.tip_mode else n
        self.n_residuals = track + n
        roots = np.full(N, math.sqrt(w.tracking))
        roots[-1] = math.sqrt(w.terminal)
        self._track_roots = roots
        R = np.zeros((N, self.n_residuals, self.nx))
        if not self.tip_mode:
            R[:, :n, :n] = roots[:, None, None] * np.eye(n)
        R[:, track:, n : 2 * n] = math.sqrt(w.velocity) * np.eye(n)
        self._R = R
        self._proxqp = proxqp_module("NonlinearMPC") if self.needs_qp_solver else None
        self.reset()

    @property
    def needs_qp_solver(self) -> bool:
        """Whether the QP has constraints (a command box or state constraints)."""
        return self.boxed or self.n_constraints > 0

    def reset(self) -> None:
        """Forget the QP solver's problem and its multipliers."""
        self.qp: Any = None
        self._z: np.ndarray | None = None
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
        N, nx, nu = self.N, self.nx, self.nu
        F, Fx, Fu = shooting_sensitivities(self.plant, phi, X[:-1], U)
        gaps = F - X[1:]
        c = np.empty((N + 1, nx))
        E = np.zeros((N + 1, nx, N * nu))
        c[0] = x0 - X[0]
        for k in range(N):
            c[k + 1] = Fx[k] @ c[k] + gaps[k]
            E[k + 1] = Fx[k] @ E[k]
            E[k + 1, :, k * nu : (k + 1) * nu] += Fu[k]
        r, R = self._state_residuals(X, reference, tip_target)
        G = (R @ E[1:]).reshape(N * self.n_residuals, N * nu)
        rc = (r + np.einsum("kij,kj->ki", R, c[1:])).ravel()
        u = U.ravel()
        previous = np.zeros(N * nu)
        previous[:nu] = u_prev
        w = self.weights
        hessian = G.T @ G + self._input_hessian
        gradient = (
            G.T @ rc
            + w.effort * u
            + w.rate * self._difference.T @ (self._difference @ u - previous)
        )
        if not (np.isfinite(hessian).all() and np.isfinite(gradient).all()):
            raise SolverError("NonlinearMPC: the linearised problem is not finite")
        s = self.scale
        hessian = hessian * s[:, None] * s[None, :]
        gradient = gradient * s
        if self.needs_qp_solver:
            v, slack = self._solve_qp(hessian, gradient, X, E, c, u)
        else:
            v, slack = cho_solve(cho_factor(hessian), -gradient), 0.0
        du = v * s
        X_new = X + c + (E @ du)
        U_new = U + du.reshape(N, nu)
        return IterationResult(
            X_new, U_new, float(np.abs(v).max()), float(np.abs(gaps).max()), slack
        )

    def _state_residuals(
        self, X: np.ndarray, reference: np.ndarray | None, tip_target: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """r_k and ∂r_k/∂x_k of the state terms for k = 1..N, shapes (N, nr), (N, nr, nx)."""
        n = self.n
        q = X[1:, :n]
        r = np.empty((self.N, self.n_residuals))
        roots = self._track_roots[:, None]
        if tip_target is None:
            assert reference is not None  # curvature mode
            r[:, :n] = roots * (q - reference[1:])
            R = self._R
        else:
            R = self._R.copy()
            for k in range(self.N):
                tip, jac = tip_and_jacobian(q[k], self.plant.arm)
                r[k, :2] = roots[k] * (tip - tip_target)
                R[k, :2, :n] = roots[k] * jac
        track = r.shape[1] - n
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
            for k in range(N):
                points, jac = self.points.kinematics(X[k + 1, :n])
                j = nb
                for p, J in zip(points, jac, strict=True):
                    for obstacle in self.obstacles:
                        if isinstance(obstacle, Circle):
                            offset = p - obstacle.centre
                            distance = float(math.hypot(offset[0], offset[1]))
                            values[k, j] = distance - obstacle.radius
                            rows[k, j, :n] = (offset / max(distance, 1e-12)) @ J
                        else:
                            values[k, j] = float(p @ obstacle.normal) - obstacle.offset
                            rows[k, j, :n] = obstacle.normal @ J
                        j += 1
        C = (rows @ E[1:]).reshape(N * m, -1) * scale[None, :]
        lower = (-values - np.einsum("kij,kj->ki", rows, c[1:])).ravel()
        return C, lower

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
        if m:
            C_u, lower = self._constraint_rows(X, E, c, s)
            C = np.zeros((N * m, total))
            C[:, :size] = C_u
            C[np.arange(N * m), size + np.repeat(np.arange(N), m)] = 1.0
            norms = np.linalg.norm(C, axis=1)
            C, lower = C / norms[:, None], lower / norms
            upper = np.full(N * m, np.inf)
            H[size:, size:] = self.slack_quadratic * np.eye(N)
            g[size:] = self.slack_weight
        else:
            C, lower, upper = None, None, None
        scale = float(np.abs(H).max())
        H, g = H / scale, g / scale
        low = np.maximum(low, -1e20)
        high = np.minimum(high, 1e20)
        if lower is not None:
            upper = np.full(lower.shape[0], 1e20)
        qp = self.qp
        if qp is None:
            qp = proxqp.dense.QP(total, 0, N * m, True)
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.qp_max_iter
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
            qp.settings.verbose = False
            qp.init(H, g, None, None, C, lower, upper, low, high)
            self.qp = qp
        else:
            qp.update(
                H=H, g=g, C=C, l=lower, u=upper, l_box=low, u_box=high, update_preconditioner=True
            )
        qp.solve(np.zeros(total), None, self._z)
        info = qp.results.info
        self.last_qp_iterations = int(info.iter)
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            self._z = None
            raise SolverError(
                f"NonlinearMPC: the QP solver (proxsuite ProxQP) returned status "
                f"{info.status.name} after {info.iter} iterations (primal residual "
                f"{info.pri_res:.3g}, dual residual {info.dua_res:.3g})"
            )
        self._z = np.array(qp.results.z)
        x = np.clip(np.array(qp.results.x), low, high)
        slack = float(x[size:].max()) if n_slack else 0.0
        return x[:size], slack
