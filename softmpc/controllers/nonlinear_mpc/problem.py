"""The optimal-control problem of :class:`NonlinearMPC`: data, discretisation, cost, constraints.

Over N shooting intervals of length h, with x = (q, q̇[, z]) the plant's state and u_k held
over interval k (docs/control.md, "NonlinearMPC", eqs. (N1)-(N5)):

    x_{k+1} = F(x_k, u_k) = x_k + h φ₁(h J₀) f(x_k, u_k)                              (N1)
    J = Σ_{k=1..N} ℓ_k(x_k) + Σ_{k=0..N-1} [w_u ‖u_k‖² + w_Δ ‖u_k − u_{k−1}‖²]         (N2)
    ℓ_k = w_k ‖q_k − q_ref(t₀ + k h)‖² + w_q̇ ‖q̇_k‖²        (curvature mode)          (N3a)
    ℓ_k = w_k ‖p_tip(q_k) − p*‖² + w_q̇ ‖q̇_k‖²              (tip mode)                (N3b)
    w_k = w (tracking weight) for k < N, w_N (terminal weight) at k = N
    u_min ≤ u_k ≤ u_max,   g(x_k) ≥ 0 for k = 1..N                                    (N4)

with J₀ = ∂f/∂x at the problem's initial state and the command applied last, u_{−1}
(exponential Euler with the Jacobian frozen: exact for a linear plant and stable on the
arm's stiff mode, where classical RK4 at h = 5 ms is not; docs/control.md gives the
reasoning and the measured error). The state constraints g stack the curvature bounds
q − q_min ≥ 0, q_max − q ≥ 0 and, for every obstacle and every point on the arm (segment
ends, the tip included, and optional points inside the arcs), the clearance of a circle
‖p − c‖ − r ≥ 0 or of a half-plane nᵀp − b ≥ 0 (n a unit normal): the points stay in
nᵀp ≥ b and outside every circle. The points, the tip target and the obstacles live in the
arm's world: the plane (x, y) of a planar arm, the space (x, y, z) of a spatial one (segment
1's base frame, the backbone along +z), where the circles are spheres and the half-planes
half-spaces.

:class:`OcpData` is the problem at one instant, :func:`discrete_step` the discretisation,
:func:`ocp_cost` and :func:`ocp_constraints` the cost and the constraint values, so an
external solver (the CasADi baseline) can pose exactly the same problem.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
from scipy.linalg import expm

from softmpc._validation import as_real, as_vector, positive
from softmpc.errors import InvalidParameterError, ShapeError
from softmpc.model.kinematics import point_kinematics
from softmpc.model.plant import Plant

_phi_functions: Callable[..., Any] | None
try:  # the compiled core's φ functions (SciPy's expm takes ~1000x longer on these)
    from softmpc.model._dynamics_core import phi_functions as _phi_functions
except ImportError:  # an install without the compiled core
    _phi_functions = None

__all__ = [
    "Circle",
    "HalfPlane",
    "OcpData",
    "OcpSolution",
    "OcpWeights",
    "Sphere",
    "clearances_and_gradients",
    "discrete_step",
    "node_jacobians",
    "ocp_constraints",
    "ocp_cost",
    "ocp_residuals",
    "rk4_step",
    "rollout",
    "shooting_sensitivities",
    "step_matrix",
    "world_dimension",
    "world_vector",
]


WORLD_DIMENSIONS = (2, 3)
"""The dimensions of an arm's world: 2 (x, y) for a planar arm, 3 (x, y, z) for a spatial one."""


def world_vector(value: npt.ArrayLike, name: str, dimensions: tuple[int, ...]) -> np.ndarray:
    """``value`` as a finite vector of one of ``dimensions`` entries (a point or direction).

    Raises:
        ShapeError, NonFiniteError, SoftMPCTypeError: not a finite vector of such a size.
    """
    vector = as_vector(value, name)
    if vector.shape[0] not in dimensions:
        expected = " or ".join(f"({d},)" for d in dimensions)
        raise ShapeError(f"{name} must have shape {expected}, got {vector.shape}")
    return vector


@dataclass(frozen=True)
class Circle:
    """A round obstacle the arm's points keep out of: a circle in the plane of a planar arm,
    a sphere in the world of a spatial one (a centre of 3 entries; :class:`Sphere` names it).

    Attributes:
        centre: (x, y) or (x, y, z) [m], shape (2,) or (3,).
        radius: [m], > 0.
    """

    centre: np.ndarray
    radius: float

    _dimensions: ClassVar[tuple[int, ...]] = WORLD_DIMENSIONS

    def __post_init__(self) -> None:
        centre = world_vector(self.centre, "obstacle centre", self._dimensions)
        radius = positive(self.radius, "obstacle radius", "m")
        distance = float(np.linalg.norm(centre))
        if distance <= radius:
            shape = "circular" if centre.shape[0] == 2 else "spherical"
            raise InvalidParameterError(
                f"a {shape} obstacle must leave the arm's base (the origin) outside, got "
                f"centre = {centre.tolist()} m and radius = {radius!r} m (distance to the "
                f"base {distance:.6g} m)"
            )
        object.__setattr__(self, "centre", centre)
        object.__setattr__(self, "radius", radius)

    @property
    def dimension(self) -> int:
        """The dimension of the world it lies in: 2 (a circle) or 3 (a sphere)."""
        return int(self.centre.shape[0])


@dataclass(frozen=True)
class Sphere(Circle):
    """A spherical obstacle of a spatial arm's world: a :class:`Circle` whose centre must be
    (x, y, z).

    Attributes:
        centre: (x, y, z) [m], shape (3,).
        radius: [m], > 0.
    """

    _dimensions: ClassVar[tuple[int, ...]] = (3,)


@dataclass(frozen=True)
class HalfPlane:
    """A half-plane (planar arm) or half-space (spatial arm) keep-out region: the arm's
    points stay where nᵀp ≥ b.

    Attributes:
        normal: n, shape (2,) or (3,), non-zero; stored as a unit vector (b scaled with it).
        offset: b [m] (for the unit normal), < 0 when the base (the origin) is allowed.
    """

    normal: np.ndarray
    offset: float

    def __post_init__(self) -> None:
        normal = world_vector(self.normal, "half-plane normal", WORLD_DIMENSIONS)
        offset = as_real(self.offset, "half-plane offset")
        length = float(np.linalg.norm(normal))
        if length == 0.0:
            raise InvalidParameterError(
                f"half-plane normal must be non-zero, got {normal.tolist()}"
            )
        normal, offset = normal / length, offset / length
        if offset >= 0.0:
            kind = "half-plane" if normal.shape[0] == 2 else "half-space"
            raise InvalidParameterError(
                f"a {kind} obstacle must leave the arm's base (the origin) in the allowed "
                f"side nᵀp ≥ b, i.e. b < 0, got normal = {normal.tolist()} and b = "
                f"{offset!r} m (for the unit normal)"
            )
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "offset", offset)

    @property
    def dimension(self) -> int:
        """The dimension of the world it lies in: 2 (a half-plane) or 3 (a half-space)."""
        return int(self.normal.shape[0])


Obstacle = Circle | HalfPlane


@dataclass(frozen=True)
class OcpWeights:
    """The weights of the cost (N2)-(N3), all ≥ 0.

    Attributes:
        tracking: w, on the squared curvature error [1/rad²] or tip error [1/m²].
        velocity: w_q̇ [s²/rad²].
        effort: w_u [1/(command unit)²].
        rate: w_Δ [1/(command unit)²].
        terminal: w_N, the tracking weight at k = N (same unit as ``tracking``).
    """

    tracking: float
    velocity: float
    effort: float
    rate: float
    terminal: float


@dataclass(frozen=True)
class OcpData:
    """The optimal-control problem at one instant (module docstring, (N1)-(N4)).

    Attributes:
        plant: the controller's model; its state x = (q, q̇, z) and command u.
        x0: the state at t0, shape (nx,).
        N: the number of shooting intervals.
        h: their length [s].
        step_matrix: Φ = h φ₁(h J₀) of (N1), shape (nx, nx), [s].
        t0: the time of node 0 [s].
        weights: the cost's weights.
        reference: q_ref at t0 + k h for k = 0..N, shape (N+1, n), [rad] (curvature
            mode), or None (tip mode).
        tip_target: p*, shape (d,), [m] (tip mode), or None; d = :func:`world_dimension`.
        u_min, u_max: the command box, shape (nu,) each (entries may be ±inf).
        q_min, q_max: the curvature bounds, shape (n,) each, [rad] (entries may be ±inf).
        obstacles: the circles (spheres) and half-planes (half-spaces), of dimension d.
        point_fractions: where on each segment the constrained points lie, as fractions
            of its arc length in (0, 1]; 1 is the segment's end (the tip for the last).
        u_prev: u_{−1}, the command applied last, shape (nu,).
    """

    plant: Plant
    x0: np.ndarray
    N: int
    h: float
    step_matrix: np.ndarray
    t0: float
    weights: OcpWeights
    reference: np.ndarray | None
    tip_target: np.ndarray | None
    u_min: np.ndarray
    u_max: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    obstacles: tuple[Obstacle, ...]
    point_fractions: tuple[float, ...]
    u_prev: np.ndarray

    @property
    def mode(self) -> str:
        """``"curvature"`` or ``"tip"``."""
        return "curvature" if self.tip_target is None else "tip"

    @property
    def n_points(self) -> int:
        """The number of constrained points: len(point_fractions) per segment."""
        return len(self.point_fractions) * self.plant.arm.n_segments

    @property
    def bounded_q(self) -> np.ndarray:
        """Indices into (q − q_min, q_max − q) of the finite bounds, shape (m_q,)."""
        return np.flatnonzero(np.isfinite(np.concatenate((self.q_min, self.q_max))))

    @property
    def n_constraints(self) -> int:
        """Rows of g per node: the finite curvature bounds, then points × obstacles."""
        return int(self.bounded_q.shape[0]) + self.n_points * len(self.obstacles)


@dataclass(frozen=True)
class OcpSolution:
    """A solution of an :class:`OcpData`.

    Attributes:
        U: the commands u_0..u_{N−1}, shape (N, nu).
        X: the states x_0..x_N, shape (N+1, nx) (the shooting nodes; at convergence the
            RK4 rollout of U from x0).
        cost: J of (N2) at (X, U).
        iterations: SQP iterations made.
        status: ``"converged"``, ``"max_iter"``, ``"slack"`` (converged, but with a state
            constraint relaxed: infeasible as posed) or ``"qp_failed"``.
        slack: the largest relaxation of a state constraint at the solution (≥ 0) [the
            constraint's unit].
    """

    U: np.ndarray
    X: np.ndarray
    cost: float
    iterations: int
    status: str
    slack: float = field(default=0.0)


def world_dimension(plant: Plant) -> int:
    """The dimension of the arm's world: 2 for a planar arm, 3 for a spatial one."""
    return WORLD_DIMENSIONS[1] if plant.arm.is_spatial else WORLD_DIMENSIONS[0]


# ---- the discretisation -----------------------------------------------------------------


def rk4_step(plant: Plant, x: npt.ArrayLike, u: npt.ArrayLike, h: float) -> np.ndarray:
    """One classical RK4 step of length h of ẋ = f(x, u), u held.

    Not the problem's discretisation (:func:`discrete_step`): on the arm's stiff mode
    (λ ≈ −8000 1/s for the paper's arm) RK4 is unstable beyond h ≈ 0.35 ms. Kept for the
    comparison in docs/control.md.

    Args:
        plant: the plant (its :meth:`~softmpc.Plant.derivative`).
        x: the state, shape (nx,).
        u: the command, shape (nu,).
        h: the step [s].

    Returns:
        The state after h, shape (nx,).
    """
    xv, uv = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    f = plant.derivative
    k1 = f(xv, uv)
    k2 = f(xv + 0.5 * h * k1, uv)
    k3 = f(xv + 0.5 * h * k2, uv)
    k4 = f(xv + h * k3, uv)
    result: np.ndarray = xv + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return result


def step_matrix(plant: Plant, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
    """Φ = h φ₁(h J₀) of (N1), J₀ = ∂f/∂x at (x, u), shape (nx, nx), [s].

    φ₁(z) = (e^z − 1)/z: from the compiled core's φ functions (the ones exprb43 uses)
    when it is built, else from the exponential of [[h J₀, h I], [0, 0]] (its top right
    block).
    """
    A = node_jacobians(plant, x[None, :], u[None, :])[1][0]
    if _phi_functions is not None:
        return h * _phi_functions(A, h)[1]
    nx = x.shape[0]
    augmented = np.zeros((2 * nx, 2 * nx))
    augmented[:nx, :nx] = h * A
    augmented[:nx, nx:] = h * np.eye(nx)
    result: np.ndarray = expm(augmented)[:nx, nx:]
    return result


def discrete_step(ocp: OcpData, x: npt.ArrayLike, u: npt.ArrayLike) -> np.ndarray:
    """F(x, u) = x + Φ f(x, u) of (N1), with the problem's Φ (:attr:`OcpData.step_matrix`).

    Args:
        ocp: the problem.
        x: the state, shape (nx,).
        u: the command, shape (nu,).

    Returns:
        The state one interval h later, shape (nx,).
    """
    xv, uv = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    result: np.ndarray = xv + ocp.step_matrix @ ocp.plant.derivative(xv, uv)
    return result


def rollout(ocp: OcpData, U: npt.ArrayLike) -> np.ndarray:
    """The states x_0 = x0, x_{k+1} = F(x_k, u_k) of (N1) for the commands U (N, nu).

    Returns:
        Shape (N+1, nx).
    """
    Ua = np.asarray(U, dtype=float)
    X = np.empty((Ua.shape[0] + 1, ocp.x0.shape[0]))
    X[0] = ocp.x0
    for k in range(Ua.shape[0]):
        X[k + 1] = discrete_step(ocp, X[k], Ua[k])
    return X


def node_jacobians(
    plant: Plant, X: np.ndarray, U: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f, ∂f/∂x and ∂f/∂u of the plant at every (x_k, u_k), stacked.

    :meth:`~softmpc.Plant.derivative_jacobians` per node; for the ideal torque without
    branch states (u = τ, x = (q, q̇)) the same matrices assembled from the backend's
    ``forward_derivatives``, or the compiled core's ``node_jacobians`` for all nodes in one
    call (the control loop's fast path).

    Args:
        plant: the plant.
        X: states, shape (N, nx).
        U: commands, shape (N, nu).

    Returns:
        (f, A, B), shapes (N, nx), (N, nx, nx), (N, nx, nu).
    """
    N, nx = X.shape
    n = plant.n
    f = np.empty((N, nx))
    A = np.zeros((N, nx, nx))
    B = np.zeros((N, nx, U.shape[1]))
    if plant.ideal_torque and plant.n_z == 0 and plant.environment is None:
        backend = plant.dynamics.backend
        core = getattr(backend, "core", None)  # the compiled core's own call: no wrapper
        if core is not None and hasattr(core, "node_jacobians"):
            try:
                result: tuple[np.ndarray, np.ndarray, np.ndarray] = core.node_jacobians(X, U)
            except ValueError as exc:  # the core's Cholesky failed
                raise np.linalg.LinAlgError(str(exc)) from exc
            return result
        try:
            rows = map(backend.forward_derivatives, list(X[:, :n]), list(X[:, n:]), list(U))
            ddq, d_q, d_dq, m_inv = zip(*rows, strict=True)
        except ValueError as exc:  # M(q) not positive definite
            raise np.linalg.LinAlgError(str(exc)) from exc
        f[:, :n], f[:, n:] = X[:, n:], ddq
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n], A[:, n:, n:], B[:, n:] = d_q, d_dq, m_inv
    else:
        for k in range(N):
            f[k], A[k], B[k] = plant.derivative_jacobians(X[k], U[k])
    return f, A, B


def shooting_sensitivities(
    plant: Plant, phi: np.ndarray, X: np.ndarray, U: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F(x_k, u_k) of (N1) for every interval and its exact Jacobians.

    F_x = I + Φ A(x_k, u_k) and F_u = Φ B(x_k, u_k) (Φ is a constant of the problem).

    Args:
        plant: the plant.
        phi: Φ, shape (nx, nx).
        X: the nodes x_0..x_{N−1}, shape (N, nx).
        U: the commands, shape (N, nu).

    Returns:
        (F, F_x, F_u), shapes (N, nx), (N, nx, nx), (N, nx, nu).
    """
    f, A, B = node_jacobians(plant, X, U)
    F = X + f @ phi.T
    Fx = np.eye(X.shape[1]) + phi @ A
    Fu = phi @ B
    return F, Fx, Fu


# ---- cost and constraints -----------------------------------------------------------------


def ocp_residuals(ocp: OcpData, X: npt.ArrayLike, U: npt.ArrayLike) -> np.ndarray:
    """The residuals r with J = ‖r‖² (eqs. (N2)-(N3)), state terms first, then inputs.

    Args:
        ocp: the problem.
        X: the states x_0..x_N, shape (N+1, nx) (x_0 is not weighted).
        U: the commands, shape (N, nu).

    Returns:
        Shape (N·(n_track + n) + 2·N·nu,) with n_track = n (curvature) or d (tip: 2 planar,
        3 spatial).
    """
    Xa, Ua = _trajectory(ocp, X, U)
    n, N = ocp.plant.n, ocp.N
    w = ocp.weights
    root = np.full(N, math.sqrt(w.tracking))
    root[-1] = math.sqrt(w.terminal)
    q = Xa[1:, :n]
    if ocp.tip_target is None:
        assert ocp.reference is not None  # the dataclass holds one or the other
        track = root[:, None] * (q - ocp.reference[1:])
    else:
        tips = point_kinematics(q, ocp.plant.arm)[0][:, -1]
        track = root[:, None] * (tips - ocp.tip_target)
    velocity = math.sqrt(w.velocity) * Xa[1:, n : 2 * n]
    previous = np.vstack((ocp.u_prev[None, :], Ua[:-1]))
    return np.concatenate(
        (
            np.hstack((track, velocity)).ravel(),
            math.sqrt(w.effort) * Ua.ravel(),
            math.sqrt(w.rate) * (Ua - previous).ravel(),
        )
    )


def ocp_cost(ocp: OcpData, X: npt.ArrayLike, U: npt.ArrayLike) -> float:
    """J of (N2) at the states X (N+1, nx) and commands U (N, nu)."""
    r = ocp_residuals(ocp, X, U)
    return float(r @ r)


def ocp_constraints(ocp: OcpData, X: npt.ArrayLike) -> np.ndarray:
    """The state constraints g(x_k) of (N4) for k = 1..N, shape (N, n_constraints).

    Row k−1 holds the finite curvature bounds (q − q_min, then q_max − q) and then, for
    every constrained point (segment by segment, fractions in order), its clearance of
    every obstacle ([m]); the problem asks every entry to be ≥ 0.
    """
    Xa = np.asarray(X, dtype=float)
    if Xa.shape != (ocp.N + 1, ocp.x0.shape[0]):
        raise ShapeError(f"X must have shape {(ocp.N + 1, ocp.x0.shape[0])}, got {Xa.shape}")
    n = ocp.plant.n
    rows = np.empty((ocp.N, ocp.n_constraints))
    bounded = ocp.bounded_q
    q = Xa[1:, :n]
    rows[:, : bounded.shape[0]] = np.hstack((q - ocp.q_min, ocp.q_max - q))[:, bounded]
    if ocp.obstacles:
        points, jac = point_kinematics(q, ocp.plant.arm, ocp.point_fractions)
        rows[:, bounded.shape[0] :] = clearances_and_gradients(points, jac, ocp.obstacles)[0]
    return rows


def clearances_and_gradients(
    points: np.ndarray, jac: np.ndarray, obstacles: tuple[Obstacle, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Each point's clearance of each obstacle and its gradient by q.

    Args:
        points: positions, shape (N, m, d), [m] (d = 2 planar, 3 spatial).
        jac: their Jacobians, shape (N, m, d, n), [m/rad].
        obstacles: the obstacles.

    Returns:
        (g, ∂g/∂q): shapes (N, m·n_obstacles) [m] and (N, m·n_obstacles, n) [m/rad],
        point by point, the obstacles in order for each.
    """
    N, m, _, n = jac.shape
    values = np.empty((N, m, len(obstacles)))
    grads = np.empty((N, m, len(obstacles), n))
    for j, obstacle in enumerate(obstacles):
        if isinstance(obstacle, Circle):
            offset = points - obstacle.centre
            distance = np.linalg.norm(offset, axis=-1)
            values[:, :, j] = distance - obstacle.radius
            direction = offset / np.maximum(distance, 1e-12)[..., None]
            grads[:, :, j] = np.einsum("kpa,kpan->kpn", direction, jac)
        else:
            values[:, :, j] = points @ obstacle.normal - obstacle.offset
            grads[:, :, j] = np.einsum("a,kpan->kpn", obstacle.normal, jac)
    return values.reshape(N, -1), grads.reshape(N, -1, n)


def _trajectory(ocp: OcpData, X: npt.ArrayLike, U: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    Xa, Ua = np.asarray(X, dtype=float), np.asarray(U, dtype=float)
    nx, nu = ocp.x0.shape[0], ocp.u_prev.shape[0]
    if Xa.shape != (ocp.N + 1, nx):
        raise ShapeError(f"X must have shape {(ocp.N + 1, nx)}, got {Xa.shape}")
    if Ua.shape != (ocp.N, nu):
        raise ShapeError(f"U must have shape {(ocp.N, nu)}, got {Ua.shape}")
    return Xa, Ua
