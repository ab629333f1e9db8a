"""The baseline of NonlinearMPC: the same optimal-control problem in CasADi, solved by IPOPT.

This is what a do-mpc user would write: the point-mass PCC arm's Lagrangian in curvature
coordinates as CasADi symbolics (no RPPR chain, no Pinocchio), the multiple-shooting
transcription with one classical RK4 step of length h per interval, the cost and the
constraints of :class:`~softmpc.controllers.nonlinear_mpc.OcpData`, and IPOPT (exact
Hessian by CasADi's algorithmic differentiation, MUMPS) run to convergence.

The arm (docs/paper-notes.md, items 1-3): segment i's base frame has angle
φ_{i−1} = Σ_{j<i} q_j (clockwise from +y), its point mass sits at the chord midpoint
L s(q) (sin(q/2), cos(q/2)) of that frame and its end at twice that, s(q) = sin(q/2)/q;
the mass turns at φ_{i−1} + q_i/2. Then M = Σ m Jₚᵀ Jₚ + I J_ωᵀ J_ω, C q̇ = (∂(M q̇)/∂q) q̇
− ½ ∂(q̇ᵀ M q̇)/∂q, g = −∂(Σ m gᵀ p)/∂q, and q̈ = M⁻¹ (τ − C q̇ − g − D q̇ − K q) (eq. (3)).
Below :data:`~softmpc.model.half_sinc.SERIES_THRESHOLD`, s comes from its Taylor series
(:func:`~softmpc.model.half_sinc.series_coefficients`), so the baseline, unlike the SymPy
one, is exact at q = 0.

CasADi is needed only here (the ``bench`` extra): ``pip install casadi``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from softmpc.errors import MissingDependencyError
from softmpc.model.arm import SoftArm
from softmpc.model.half_sinc import SERIES_THRESHOLD, series_coefficients

__all__ = ["BaselineSolution", "CasadiArm", "CasadiOcp", "import_casadi"]


def import_casadi() -> Any:
    """The ``casadi`` module.

    Raises:
        MissingDependencyError: casadi is not installed.
    """
    try:
        import casadi
    except ImportError as exc:
        raise MissingDependencyError(
            "the CasADi + IPOPT baseline of softmpc bench needs casadi: pip install casadi "
            "(or pip install 'softmpc[bench]')"
        ) from exc
    return casadi


def _half_sinc(ca: Any, q: Any) -> Any:
    """s(q) = sin(q/2)/q as a CasADi expression, by its series near 0 (as half_sinc does)."""
    small = ca.fabs(q) < SERIES_THRESHOLD
    u = q * q
    coefficients, _, _ = series_coefficients()
    series = coefficients[0]
    for c in coefficients[1:]:
        series = series * u + c
    safe = ca.if_else(small, 1.0, q)  # the closed form never sees 0/0, nor its derivative
    return ca.if_else(small, series, ca.sin(safe / 2.0) / safe)


class CasadiArm:
    """The arm's kinematics and forward dynamics as CasADi functions (SX).

    Args:
        arm: the arm.

    Attributes:
        n: number of segments.
        forward: CasADi function (q, q̇, τ) -> q̈, each (n,) [rad, rad/s, N·m -> rad/s²].
        points: CasADi function q -> the segment ends, base segment's first, the tip last,
            shape (2, n) [m].
    """

    def __init__(self, arm: SoftArm) -> None:
        ca = import_casadi()
        self.n = n = arm.n_segments
        q, dq, tau = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("tau", n)
        self._q, self._dq = q, dq
        phi = ca.SX(0.0)
        origin = ca.SX.zeros(2, 1)
        mass = ca.SX.zeros(n, n)
        potential = ca.SX(0.0)
        ends = []
        gx, gy = arm.gravity[0], arm.gravity[1]
        for i, seg in enumerate(arm.segments):
            angle = phi + q[i] / 2.0
            chord = seg.length * _half_sinc(ca, q[i])
            direction = ca.vertcat(ca.sin(angle), ca.cos(angle))
            point = origin + chord * direction
            jp = ca.jacobian(point, q)
            jw = ca.jacobian(angle, q)
            mass += seg.mass * (jp.T @ jp) + seg.inertia * (jw.T @ jw)
            potential -= seg.mass * (gx * point[0] + gy * point[1])
            origin = origin + 2.0 * chord * direction
            ends.append(origin)
            phi = phi + q[i]
        momentum = mass @ dq
        coriolis = ca.jacobian(momentum, q) @ dq - ca.gradient(0.5 * ca.dot(dq, momentum), q)
        bias = coriolis + ca.gradient(potential, q) + arm.damping * dq + arm.stiffness * q
        self.mass_matrix = ca.Function("mass_matrix", [q], [mass])
        self.bias = ca.Function("bias", [q, dq], [bias])
        self.forward = ca.Function("forward", [q, dq, tau], [ca.solve(mass, tau - bias)])
        self.points = ca.Function("points", [q], [ca.horzcat(*ends)])


@dataclass(frozen=True)
class BaselineSolution:
    """IPOPT's solution of one optimal-control problem.

    Attributes:
        U: the inputs, shape (N, n_u).
        X: the states, shape (N+1, n_x).
        cost: the optimal cost J.
        status: IPOPT's return status (``"Solve_Succeeded"`` when converged).
        success: whether IPOPT reports success.
        iterations: IPOPT's iterations.
        solve_s: wall time of the solver call [s] (the NLP built beforehand).
        ipopt_s: IPOPT's own wall time of that call [s] (without CasADi's call overhead).
    """

    U: np.ndarray
    X: np.ndarray
    cost: float
    status: str
    success: bool
    iterations: int
    solve_s: float
    ipopt_s: float


class CasadiOcp:
    """An OcpData's problem transcribed for IPOPT: built once, solved for any x0 and reference.

    The decision vector is (x_0, u_0, x_1, u_1, …, x_N); the parameters are x̂_0, the
    reference samples (N+1, n) or the tip target, and u_{−1}; so one NLP serves every
    frozen state of the same structure (weights, bounds, obstacles, N, h).

    Args:
        arm: the arm (the torque-input plant x = (q, q̇), u = τ).
        ocp: the problem (an :class:`~softmpc.controllers.nonlinear_mpc.OcpData`).
        tol: IPOPT's tolerance (``tol``; ``acceptable_tol`` is set to it too).
        max_iter: IPOPT's iteration limit.
    """

    def __init__(self, arm: SoftArm, ocp: Any, tol: float = 1e-10, max_iter: int = 500) -> None:
        ca = import_casadi()
        self.model = CasadiArm(arm)
        self.n = n = self.model.n
        self.N, self.h = N, h = int(ocp.N), float(ocp.h)
        self.tip_mode = ocp.tip_target is not None
        self._ocp = ocp
        nx = 2 * n
        x, u = ca.SX.sym("x", nx), ca.SX.sym("u", n)
        self.substeps = int(getattr(ocp, "substeps", 1))
        step = x
        for _ in range(self.substeps):
            step = self._rk4(ca, step, u, h / self.substeps)
        self.step = ca.Function("rk4", [x, u], [step])
        w = ocp.weights
        # Stage terms as SX functions, mapped over the horizon (a small MX graph).
        target = ca.SX.sym("target", 2 if self.tip_mode else n)
        q, dq = x[:n], x[n:]
        if self.tip_mode:
            position_term = w.tip * ca.sumsqr(self.model.points(q)[:, -1] - target)
        else:
            position_term = w.q * ca.sumsqr(q - target)
        stage = ca.Function("stage", [x, target], [position_term + w.dq * ca.sumsqr(dq)])
        last = ca.SX.sym("last", n)
        effort = ca.Function(
            "effort", [u, last], [w.u * ca.sumsqr(u) + w.du * ca.sumsqr(u - last)]
        )
        rows = self._obstacle_rows(ca, q)
        X, U = ca.MX.sym("X", nx, N + 1), ca.MX.sym("U", n, N)
        x_hat, u_prev = ca.MX.sym("x_hat", nx), ca.MX.sym("u_prev", n)
        targets = ca.MX.sym("targets", target.shape[0], 1 if self.tip_mode else N + 1)
        stage_targets = ca.repmat(targets, 1, N) if self.tip_mode else targets[:, 1:]
        stages = stage.map(N)(X[:, 1:], stage_targets)
        cost = ca.sum2(stages) + (w.terminal - 1.0) * stages[-1]
        cost += ca.sum2(effort.map(N)(U, ca.horzcat(u_prev, U[:, :-1])))
        shooting = X[:, 1:] - self.step.map(N)(X[:, :-1], U)
        g = [X[:, 0] - x_hat, ca.vec(shooting)]
        self._lbg = np.zeros(nx * (N + 1))
        self._ubg = np.zeros(nx * (N + 1))
        if rows:
            keep_out = ca.Function("keep_out", [x], [ca.vertcat(*rows)])
            g.append(ca.vec(keep_out.map(N)(X[:, 1:])))
            count = len(rows) * N
            self._lbg = np.concatenate((self._lbg, np.zeros(count)))
            self._ubg = np.concatenate((self._ubg, np.full(count, np.inf)))
        q_lo = np.full(n, -np.inf) if ocp.q_min is None else np.asarray(ocp.q_min, dtype=float)
        q_hi = np.full(n, np.inf) if ocp.q_max is None else np.asarray(ocp.q_max, dtype=float)
        x_lo = np.tile(np.concatenate((q_lo, np.full(n, -np.inf)))[:, None], (1, N + 1))
        x_hi = np.tile(np.concatenate((q_hi, np.full(n, np.inf)))[:, None], (1, N + 1))
        x_lo[:n, 0], x_hi[:n, 0] = -np.inf, np.inf  # x_0 is fixed by its equality
        u_lo = np.tile((np.asarray(ocp.u_min, dtype=float) * np.ones(n))[:, None], (1, N))
        u_hi = np.tile((np.asarray(ocp.u_max, dtype=float) * np.ones(n))[:, None], (1, N))
        # Column-major, as ca.vec stacks X and U.
        self._lbz = np.concatenate((x_lo.T.reshape(-1), u_lo.T.reshape(-1)))
        self._ubz = np.concatenate((x_hi.T.reshape(-1), u_hi.T.reshape(-1)))
        nlp = {
            "x": ca.vertcat(ca.vec(X), ca.vec(U)),
            "p": ca.vertcat(x_hat, ca.vec(targets), u_prev),
            "f": cost,
            "g": ca.vertcat(*g),
        }
        options = {
            "print_time": False,
            "expand": True,
            "ipopt": {
                "tol": tol,
                "acceptable_tol": tol,
                "max_iter": max_iter,
                "print_level": int(__import__("os").environ.get("IPOPT_PRINT", "0")),
                "sb": "yes",
            },
        }
        self.solver = ca.nlpsol("baseline", "ipopt", nlp, options)

    def _rk4(self, ca: Any, x: Any, u: Any, h: float) -> Any:
        """One classical RK4 step of ẋ = (q̇, q̈(q, q̇, u)) of length h."""
        n = self.n

        def f(state: Any) -> Any:
            return ca.vertcat(state[n:], self.model.forward(state[:n], state[n:], u))

        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _obstacle_rows(self, ca: Any, q: Any) -> list[Any]:
        """Every keep-out constraint on q as expressions that must be >= 0."""
        points = self.model.points(q)
        rows = []
        for circle in self._ocp.circles:
            centre = np.asarray(circle.centre, dtype=float)
            for j in range(self.n):
                rows.append(ca.sumsqr(points[:, j] - centre) - float(circle.radius) ** 2)
        for plane in self._ocp.half_planes:
            normal = np.asarray(plane.normal, dtype=float)
            for j in range(self.n):
                rows.append(ca.dot(normal, points[:, j]) - float(plane.offset))
        return rows

    def solve(
        self,
        ocp: Any,
        initial_U: np.ndarray | None = None,
        initial_X: np.ndarray | None = None,
    ) -> BaselineSolution:
        """Solve ``ocp`` (the structure this NLP was built for) to IPOPT's convergence.

        Args:
            ocp: the problem: its x0, reference samples or tip target and u_prev are used.
            initial_U: IPOPT's initial inputs, shape (N, n) (None: u_prev held).
            initial_X: IPOPT's initial states, shape (N+1, 2n) (None: x0 held).
        """
        n, N = self.n, self.N
        x0 = np.asarray(ocp.x0, dtype=float)
        u_prev = np.asarray(ocp.u_prev, dtype=float)
        target = (
            np.asarray(ocp.tip_target, dtype=float)
            if self.tip_mode
            else np.asarray(ocp.reference, dtype=float).reshape(-1)  # (N+1, n) row-major
        )
        X0 = np.tile(x0, (N + 1, 1)) if initial_X is None else np.asarray(initial_X, dtype=float)
        U0 = np.tile(u_prev, (N, 1)) if initial_U is None else np.asarray(initial_U, dtype=float)
        guess = np.concatenate((X0.reshape(-1), U0.reshape(-1)))
        start = time.perf_counter()
        out = self.solver(
            x0=guess,
            p=np.concatenate((x0, target, u_prev)),
            lbx=self._lbz,
            ubx=self._ubz,
            lbg=self._lbg,
            ubg=self._ubg,
        )
        solve_s = time.perf_counter() - start
        stats = self.solver.stats()
        z = np.asarray(out["x"], dtype=float).reshape(-1)
        nx = 2 * n
        X = z[: nx * (N + 1)].reshape(N + 1, nx)
        U = z[nx * (N + 1) :].reshape(N, n)
        return BaselineSolution(
            U=U,
            X=X,
            cost=float(out["f"]),
            status=str(stats["return_status"]),
            success=bool(stats["success"]),
            iterations=int(stats["iter_count"]),
            solve_s=solve_s,
            ipopt_s=float(stats.get("t_wall_total", solve_s)),
        )
