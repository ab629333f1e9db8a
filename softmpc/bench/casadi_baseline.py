"""The baseline of NonlinearMPC: the same optimal-control problem in CasADi, solved by IPOPT.

This is what a do-mpc user would write: the point-mass PCC arm's Lagrangian in curvature
coordinates as CasADi symbolics (no RPPR chain, no Pinocchio), the multiple-shooting
transcription with one classical RK4 step of length h per interval, the cost and the
constraints of :class:`~softmpc.controllers.nonlinear_mpc.OcpData` (its discretisation
(N1) included: the step matrix Φ is a parameter), and IPOPT (exact Hessian by CasADi's
algorithmic differentiation, MUMPS) run to convergence.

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

from softmpc.errors import InvalidParameterError, MissingDependencyError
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
        fractions: where the points of :attr:`points` lie on each segment, as fractions of
            its arc length in (0, 1] (1: the segment's end).

    Attributes:
        n: number of segments.
        mass_matrix: CasADi function q -> M(q), (n, n) [kg·m²].
        bias: CasADi function (q, q̇) -> h(q, q̇), (n,) [N·m].
        forward: CasADi function (q, q̇, τ) -> q̈, each (n,) [rad, rad/s, N·m -> rad/s²].
        tip: CasADi function q -> the tip, (2,) [m].
        points: CasADi function q -> the points at ``fractions`` of every segment, segment
            by segment, shape (2, n·len(fractions)) [m].
    """

    def __init__(self, arm: SoftArm, fractions: tuple[float, ...] = (1.0,)) -> None:
        ca = import_casadi()
        self.n = n = arm.n_segments
        q, dq, tau = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("tau", n)
        phi = ca.SX(0.0)
        origin = ca.SX.zeros(2, 1)
        mass = ca.SX.zeros(n, n)
        potential = ca.SX(0.0)
        points = []
        gx, gy = arm.gravity[0], arm.gravity[1]
        for i, seg in enumerate(arm.segments):
            for f in fractions:  # the chord of the sub-arc f·L bent by f·q
                angle = phi + f * q[i] / 2.0
                points.append(
                    origin + 2.0 * f * seg.length * _half_sinc(ca, f * q[i]) * _unit(ca, angle)
                )
            angle = phi + q[i] / 2.0
            chord = seg.length * _half_sinc(ca, q[i])
            point = origin + chord * _unit(ca, angle)  # the point mass: the chord's middle
            jp = ca.jacobian(point, q)
            jw = ca.jacobian(angle, q)
            mass += seg.mass * (jp.T @ jp) + seg.inertia * (jw.T @ jw)
            potential -= seg.mass * (gx * point[0] + gy * point[1])
            origin = origin + 2.0 * chord * _unit(ca, angle)
            phi = phi + q[i]
        momentum = mass @ dq
        coriolis = ca.jacobian(momentum, q) @ dq - ca.gradient(0.5 * ca.dot(dq, momentum), q)
        bias = coriolis + ca.gradient(potential, q) + arm.damping * dq + arm.stiffness * q
        self.mass_matrix = ca.Function("mass_matrix", [q], [mass])
        self.bias = ca.Function("bias", [q, dq], [bias])
        self.forward = ca.Function("forward", [q, dq, tau], [ca.solve(mass, tau - bias)])
        self.tip = ca.Function("tip", [q], [origin])
        self.points = ca.Function("points", [q], [ca.horzcat(*points)])


def _unit(ca: Any, angle: Any) -> Any:
    """The unit vector at ``angle`` clockwise from +y: (sin, cos)."""
    return ca.vertcat(ca.sin(angle), ca.cos(angle))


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
    """An OcpData's problem transcribed for IPOPT: built once, solved for any frozen state.

    The decision variables are the nodes X (n_x, N+1) and the commands U (n_u, N); the
    parameters are x̂_0, the step matrix Φ of (N1), the reference samples (N+1, n) or the
    tip target, and u_{−1}; so one NLP serves every problem of the same structure
    (weights, bounds, obstacles, constrained points, N, h). The transcription is the
    problem of :mod:`softmpc.controllers.nonlinear_mpc.problem`, term by term:

        x_0 = x̂_0,   x_{k+1} = x_k + Φ f(x_k, u_k)                                (N1)
        J = Σ_{k=1..N} w_k ‖e_k‖² + w_q̇ ‖q̇_k‖² + Σ_{k=0..N−1} w_u ‖u_k‖² + w_Δ ‖u_k − u_{k−1}‖²
        u_min ≤ u_k ≤ u_max, q_min ≤ q_k ≤ q_max, ‖p_j − c‖ − r ≥ 0, nᵀp_j − b ≥ 0  (N4)

    with the state constraints hard (NonlinearMPC's slack is zero on a feasible problem).

    Args:
        ocp: the problem (an :class:`~softmpc.controllers.nonlinear_mpc.OcpData` of a
            torque-input plant: x = (q, q̇), u = τ).
        tol: IPOPT's tolerance (``tol``; ``acceptable_tol`` is set to it too).
        max_iter: IPOPT's iteration limit.

    Raises:
        InvalidParameterError: the plant has an actuator (the baseline poses the torque
            input only).
        MissingDependencyError: casadi is not installed.
    """

    def __init__(self, ocp: Any, tol: float = 1e-10, max_iter: int = 500) -> None:
        ca = import_casadi()
        plant = ocp.plant
        if not plant.ideal_torque:
            raise InvalidParameterError(
                "the CasADi baseline poses the torque-input plant (x = (q, q̇), u = τ), got "
                f"a plant with the actuator {type(plant.actuator).__name__}"
            )
        self.model = CasadiArm(plant.arm, tuple(ocp.point_fractions))
        self.n = n = self.model.n
        self.N = N = int(ocp.N)
        self.tip_mode = ocp.tip_target is not None
        nx = 2 * n
        x, u = ca.SX.sym("x", nx), ca.SX.sym("u", n)
        q, dq = x[:n], x[n:]
        phi = ca.SX.sym("phi", nx, nx)
        f = ca.vertcat(dq, self.model.forward(q, dq, u))
        step = ca.Function("step", [x, u, phi], [x + phi @ f])
        w = ocp.weights
        target = ca.SX.sym("target", 2 if self.tip_mode else n)
        weight = ca.SX.sym("weight")
        error = self.model.tip(q) - target if self.tip_mode else q - target
        stage = ca.Function(
            "stage", [x, target, weight], [weight * ca.sumsqr(error) + w.velocity * ca.sumsqr(dq)]
        )
        last = ca.SX.sym("last", n)
        effort = ca.Function(
            "effort", [u, last], [w.effort * ca.sumsqr(u) + w.rate * ca.sumsqr(u - last)]
        )
        X, U = ca.MX.sym("X", nx, N + 1), ca.MX.sym("U", n, N)
        x_hat, u_prev = ca.MX.sym("x_hat", nx), ca.MX.sym("u_prev", n)
        phi_p = ca.MX.sym("phi", nx, nx)
        targets = ca.MX.sym("targets", target.shape[0], 1 if self.tip_mode else N + 1)
        weights = np.full((1, N), float(w.tracking))
        weights[0, -1] = float(w.terminal)
        stage_targets = targets if self.tip_mode else targets[:, 1:]
        cost = ca.sum2(stage.map(N)(X[:, 1:], stage_targets, weights))
        cost += ca.sum2(effort.map(N)(U, ca.horzcat(u_prev, U[:, :-1])))
        shooting = X[:, 1:] - step.map(N)(X[:, :-1], U, phi_p)
        g = [X[:, 0] - x_hat, ca.vec(shooting)]
        count = 0
        rows = self._obstacle_rows(ca, q, ocp.obstacles)
        if rows:
            keep_out = ca.Function("keep_out", [x], [ca.vertcat(*rows)])
            g.append(ca.vec(keep_out.map(N)(X[:, 1:])))
            count = len(rows) * N
        self._lbg = np.zeros(nx * (N + 1) + count)
        self._ubg = np.concatenate((np.zeros(nx * (N + 1)), np.full(count, np.inf)))
        free = np.full(n, np.inf)
        x_lo = np.tile(np.concatenate((ocp.q_min, -free)), (N + 1, 1))
        x_hi = np.tile(np.concatenate((ocp.q_max, free)), (N + 1, 1))
        x_lo[0, :n], x_hi[0, :n] = -free, free  # x_0 is fixed by its equality
        # Node by node (column-major X), then command by command (column-major U).
        self._lbz = np.concatenate((x_lo.reshape(-1), np.tile(ocp.u_min, N)))
        self._ubz = np.concatenate((x_hi.reshape(-1), np.tile(ocp.u_max, N)))
        nlp = {
            "x": ca.vertcat(ca.vec(X), ca.vec(U)),
            "p": ca.vertcat(x_hat, ca.vec(phi_p), ca.vec(targets), u_prev),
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
                "print_level": 0,
                "sb": "yes",
            },
        }
        self.solver = ca.nlpsol("baseline", "ipopt", nlp, options)

    def _obstacle_rows(self, ca: Any, q: Any, obstacles: tuple[Any, ...]) -> list[Any]:
        """Every keep-out constraint on q as expressions that must be >= 0 [m]."""
        points = self.model.points(q)
        rows = []
        for j in range(points.shape[1]):  # point by point, then obstacle by obstacle
            for obstacle in obstacles:
                if hasattr(obstacle, "radius"):
                    centre = np.asarray(obstacle.centre, dtype=float)
                    rows.append(ca.norm_2(points[:, j] - centre) - float(obstacle.radius))
                else:
                    normal = np.asarray(obstacle.normal, dtype=float)
                    rows.append(ca.dot(normal, points[:, j]) - float(obstacle.offset))
        return rows

    def solve(
        self,
        ocp: Any,
        initial_U: np.ndarray | None = None,
        initial_X: np.ndarray | None = None,
    ) -> BaselineSolution:
        """Solve ``ocp`` (of the structure this NLP was built for) to IPOPT's convergence.

        Args:
            ocp: the problem: its x0, step matrix, reference or tip target and u_prev.
            initial_U: IPOPT's initial commands, shape (N, n) (None: u_prev held).
            initial_X: IPOPT's initial nodes, shape (N+1, 2n) (None: x0 held).
        """
        n, N = self.n, self.N
        x0 = np.asarray(ocp.x0, dtype=float)
        u_prev = np.asarray(ocp.u_prev, dtype=float)
        target = (
            np.asarray(ocp.tip_target, dtype=float)
            if self.tip_mode
            else np.asarray(ocp.reference, dtype=float).reshape(-1)  # (N+1, n) row-major
        )
        phi = np.asarray(ocp.step_matrix, dtype=float).T.reshape(-1)  # column-major
        X0 = np.tile(x0, (N + 1, 1)) if initial_X is None else np.asarray(initial_X, dtype=float)
        U0 = np.tile(u_prev, (N, 1)) if initial_U is None else np.asarray(initial_U, dtype=float)
        start = time.perf_counter()
        out = self.solver(
            x0=np.concatenate((X0.reshape(-1), U0.reshape(-1))),
            p=np.concatenate((x0, phi, target, u_prev)),
            lbx=self._lbz,
            ubx=self._ubz,
            lbg=self._lbg,
            ubg=self._ubg,
        )
        solve_s = time.perf_counter() - start
        stats = self.solver.stats()
        z = np.asarray(out["x"], dtype=float).reshape(-1)
        nx = 2 * n
        return BaselineSolution(
            U=z[nx * (N + 1) :].reshape(N, n),
            X=z[: nx * (N + 1)].reshape(N + 1, nx),
            cost=float(out["f"]),
            status=str(stats["return_status"]),
            success=bool(stats["success"]),
            iterations=int(stats["iter_count"]),
            solve_s=solve_s,
            ipopt_s=float(stats.get("t_wall_total", solve_s)),
        )
