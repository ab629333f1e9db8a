"""Hand-derived reference dynamics, built with sympy and evaluated with mpmath (not a test file).

Two references live here, both independent of softmpc's own code:

* :func:`pcc_reference`: the point-mass PCC arm derived directly from the arc geometry in
  curvature coordinates (no RPPR chain, no Pinocchio, no softmpc function). Segment i's base
  frame has angle φ_{i-1} = Σ_{j<i} q_j (clockwise from +y) and position o_{i-1}; in that
  frame the segment's tip is L·((1-cos q)/q, sin q/q) and its point mass sits at the chord
  midpoint L·sin(q/2)/q·(sin(q/2), cos(q/2)); an optional rotational inertia there turns
  with angle φ_{i-1} + q_i/2. T = Σ ½ mᵢ|ṙᵢ|² + ½ Iᵢ(φ̇_{i-1} + q̇ᵢ/2)², V = -Σ mᵢ g·rᵢ;
  M = ∂²T/∂q̇², C q̇ from the Christoffel symbols of M, g = ∂V/∂q.
* :func:`revolute_chain_reference`: a serial chain of revolute joints with full rigid-body
  inertias (the example-robot-data double pendulum), from its URDF parameters.

The factors (1-cos q)/q, sin q/q and sin(q/2)/q are 0/0 at q = 0. Here they are sympy
functions of their own whose derivatives of any order are evaluated from their power
series (they are entire functions) at :data:`DIGITS` significant digits, so the reference
is exact to far below float64 round-off at q = 0, at ±1e-12 and everywhere in |q| <= 6.5;
there is no threshold and no cancellation, unlike the closed forms.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mpmath
import numpy as np
import sympy as sp

DIGITS = 50
"""Working precision of the reference evaluation [significant decimal digits]."""

_SERIES_ORDER = 120  # highest power kept; at |q| = 6.5 the first omitted term is < 1e-98
Q_MAX = 6.5
"""The series are used for |q| <= Q_MAX [rad] only (their accuracy is proven there).

It covers a full turn (2π) per segment. At 6.5 the first omitted term of the third
derivative is below 6.5^118 · 121³ / 121! < 1e-98, and the largest term is below 10², so
at DIGITS digits the series agree with the closed forms to ~1e-50 (checked against mpmath's
derivatives of the closed forms at 80 digits: worst 2.4e-50 relative at |q| = 6.5 and 2π).
"""


def _series_coefficients(coefficient: Callable[[int], mpmath.mpf]) -> list[list[mpmath.mpf]]:
    """Coefficients of f^(k)(q) = Σ_p a_p p!/(p-k)! q^(p-k), for k = 0..3."""
    with mpmath.workdps(DIGITS + 20):
        base = [coefficient(p) for p in range(_SERIES_ORDER + 1)]
        return [[base[p] * mpmath.ff(p, k) for p in range(k, _SERIES_ORDER + 1)] for k in range(4)]


def _sin_half_over_q(p: int) -> mpmath.mpf:
    # sin(q/2)/q = Σ_j (-1)^j q^(2j) / (2^(2j+1) (2j+1)!)
    if p % 2:
        return mpmath.mpf(0)
    j = p // 2
    return mpmath.mpf(-1) ** j / (mpmath.mpf(2) ** (2 * j + 1) * mpmath.factorial(2 * j + 1))


def _one_minus_cos_over_q(p: int) -> mpmath.mpf:
    # (1 - cos q)/q = Σ_j (-1)^j q^(2j+1) / (2j+2)!
    if p % 2 == 0:
        return mpmath.mpf(0)
    j = (p - 1) // 2
    return mpmath.mpf(-1) ** j / mpmath.factorial(2 * j + 2)


def _sin_over_q(p: int) -> mpmath.mpf:
    # sin q / q = Σ_j (-1)^j q^(2j) / (2j+1)!
    if p % 2:
        return mpmath.mpf(0)
    j = p // 2
    return mpmath.mpf(-1) ** j / mpmath.factorial(2 * j + 1)


def _series_evaluator(coefficient: Callable[[int], mpmath.mpf]) -> Callable[..., mpmath.mpf]:
    table = _series_coefficients(coefficient)

    @functools.lru_cache(maxsize=4096)
    def cached(k: int, x: mpmath.mpf, dps: int) -> mpmath.mpf:
        if abs(x) > Q_MAX:
            raise ValueError(f"series reference is only valid for |q| <= {Q_MAX}, got {x}")
        return mpmath.polyval(table[k][::-1], x)

    def evaluate(order: object, q: object) -> mpmath.mpf:
        # The lambdified expressions call each (k, q) many times: evaluate it once.
        return cached(int(order), mpmath.mpf(q), mpmath.mp.dps)

    return evaluate


class _SeriesFunction(sp.Function):
    """f^(k)(q) of an entire function f: arguments (k, q); d/dq raises k by one."""

    nargs = 2

    def fdiff(self, argindex: int = 2) -> sp.Expr:
        if argindex != 2:
            raise sp.ArgumentIndexError(self, argindex)
        k, q = self.args
        return type(self)(k + 1, q)


class SinHalfOverQ(_SeriesFunction):
    """sin(q/2)/q and its derivatives."""


class OneMinusCosOverQ(_SeriesFunction):
    """(1 - cos q)/q and its derivatives."""


class SinOverQ(_SeriesFunction):
    """sin q / q and its derivatives."""


SERIES_FUNCTIONS: dict[str, Callable[..., mpmath.mpf]] = {
    "SinHalfOverQ": _series_evaluator(_sin_half_over_q),
    "OneMinusCosOverQ": _series_evaluator(_one_minus_cos_over_q),
    "SinOverQ": _series_evaluator(_sin_over_q),
}
"""mpmath evaluators of the series functions, by class name (the lambdify namespace)."""


def _rotation_clockwise(angle: sp.Expr) -> sp.Matrix:
    """R(-angle): turns a vector clockwise by ``angle``."""
    return sp.Matrix([[sp.cos(angle), sp.sin(angle)], [-sp.sin(angle), sp.cos(angle)]])


def _euler_lagrange(
    kinetic: sp.Expr, potential: sp.Expr, q: Sequence[sp.Symbol], dq: Sequence[sp.Symbol]
) -> tuple[sp.Matrix, list[sp.Expr], list[sp.Expr]]:
    """M = ∂²T/∂q̇², C q̇ = Σ_jk Γ_ijk q̇_j q̇_k (Christoffel symbols of M), g = ∂V/∂q."""
    n = len(q)
    M = sp.hessian(kinetic, dq)
    dM = [[[sp.diff(M[i, j], q[k]) for k in range(n)] for j in range(n)] for i in range(n)]
    coriolis = [
        sum(
            (
                (dM[i][j][k] + dM[i][k][j] - dM[j][k][i]) / 2 * dq[j] * dq[k]
                for j in range(n)
                for k in range(n)
            ),
            sp.Integer(0),
        )
        for i in range(n)
    ]
    gravity = [sp.diff(potential, qi) for qi in q]
    return M, coriolis, gravity


@dataclass(frozen=True)
class ReferenceDynamics:
    """Reference quantities at one state, as float64 arrays (rounded from DIGITS digits)."""

    mass_matrix: np.ndarray
    coriolis: np.ndarray
    gravity: np.ndarray
    kinetic: float
    potential: float


@functools.cache
def _pcc_model(n: int) -> Callable[..., list[object]]:
    """Derive the n-segment point-mass PCC arm once and lambdify it with mpmath."""
    q = sp.symbols(f"q0:{n}", real=True)
    dq = sp.symbols(f"dq0:{n}", real=True)
    lengths = sp.symbols(f"L0:{n}", positive=True)
    masses = sp.symbols(f"m0:{n}", positive=True)
    inertias = sp.symbols(f"I0:{n}", nonnegative=True)
    gx, gy = sp.symbols("gx gy", real=True)
    qv, dqv = sp.Matrix(q), sp.Matrix(dq)

    phi: sp.Expr = sp.Integer(0)
    origin = sp.zeros(2, 1)
    kinetic: sp.Expr = sp.Integer(0)
    potential: sp.Expr = sp.Integer(0)
    for i in range(n):
        rot = _rotation_clockwise(phi)
        half = q[i] / 2
        chord_mid = lengths[i] * SinHalfOverQ(0, q[i]) * sp.Matrix([sp.sin(half), sp.cos(half)])
        r = origin + rot * chord_mid
        r_dot = r.jacobian(qv) * dqv
        angle_rate = sum(dq[:i], sp.Integer(0)) + dq[i] / 2
        kinetic += masses[i] * (r_dot.T * r_dot)[0, 0] / 2 + inertias[i] * angle_rate**2 / 2
        potential += -masses[i] * (gx * r[0] + gy * r[1])
        tip = lengths[i] * sp.Matrix([OneMinusCosOverQ(0, q[i]), SinOverQ(0, q[i])])
        origin = origin + rot * tip
        phi = phi + q[i]

    M, coriolis, gravity = _euler_lagrange(kinetic, potential, q, dq)
    args = [*q, *dq, *lengths, *masses, *inertias, gx, gy]
    exprs = [list(M), coriolis, gravity, kinetic, potential]
    return sp.lambdify(args, exprs, modules=[SERIES_FUNCTIONS, "mpmath"], cse=True)


def pcc_reference(
    q: Sequence[float],
    dq: Sequence[float],
    lengths: Sequence[float],
    masses: Sequence[float],
    inertias: Sequence[float],
    gravity: Sequence[float],
) -> ReferenceDynamics:
    """M(q), C(q, q̇)q̇, g(q), T and V of the point-mass PCC arm, from the Lagrangian.

    Args:
        q, dq: bending angles [rad] and rates [rad/s], length n, |q| <= Q_MAX.
        lengths, masses, inertias: per segment [m], [kg], [kg·m²].
        gravity: gravity vector; its x and y components are used [m/s²].

    Returns:
        The reference quantities, evaluated at DIGITS digits from the exact float inputs.
    """
    n = len(q)
    model = _pcc_model(n)
    with mpmath.workdps(DIGITS):
        values = [mpmath.mpf(float(v)) for v in (*q, *dq, *lengths, *masses, *inertias)]
        values += [mpmath.mpf(float(gravity[0])), mpmath.mpf(float(gravity[1]))]
        M, coriolis, grav, kinetic, potential = model(*values)
        return ReferenceDynamics(
            mass_matrix=np.array([float(v) for v in M]).reshape(n, n),
            coriolis=np.array([float(v) for v in coriolis]),
            gravity=np.array([float(v) for v in grav]),
            kinetic=float(kinetic),
            potential=float(potential),
        )


def pcc_forward_jacobians(
    q: Sequence[float],
    dq: Sequence[float],
    tau: Sequence[float],
    lengths: Sequence[float],
    masses: Sequence[float],
    inertias: Sequence[float],
    gravity: Sequence[float],
    stiffness: Sequence[float],
    damping: Sequence[float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """q̈ = M⁻¹ (τ − C q̇ − g − D q̇ − K q) of the point-mass PCC arm and its Jacobians.

    Everything at DIGITS digits from the Lagrangian of :func:`pcc_reference`: ∂q̈/∂τ = M⁻¹;
    ∂q̈/∂q̇ from central differences of step 1 in q̇ (exact: C q̇ is quadratic in q̇);
    ∂q̈/∂q from central differences of step 1e-15 [rad] (truncation ~1e-30, round-off
    ~1e-35 relative at 50 digits).

    Returns:
        (q̈ (n,), ∂q̈/∂q (n, n), ∂q̈/∂q̇ (n, n), ∂q̈/∂τ (n, n)), rounded to float64.
    """
    n = len(q)
    model = _pcc_model(n)
    with mpmath.workdps(DIGITS):
        mp = [[mpmath.mpf(float(v)) for v in values] for values in (q, dq, tau)]
        params = [mpmath.mpf(float(v)) for v in (*lengths, *masses, *inertias)]
        params += [mpmath.mpf(float(gravity[0])), mpmath.mpf(float(gravity[1]))]
        k_mp = [mpmath.mpf(float(v)) for v in stiffness]
        d_mp = [mpmath.mpf(float(v)) for v in damping]

        def terms(qv: list[mpmath.mpf], dqv: list[mpmath.mpf]) -> tuple[object, object]:
            M, coriolis, grav, _, _ = model(*qv, *dqv, *params)
            mass = mpmath.matrix(n, n)
            for i in range(n):
                for j in range(n):
                    mass[i, j] = M[i * n + j]
            bias = mpmath.matrix(
                [coriolis[i] + grav[i] + d_mp[i] * dqv[i] + k_mp[i] * qv[i] for i in range(n)]
            )
            return mass, bias

        def accel(qv: list[mpmath.mpf], dqv: list[mpmath.mpf]) -> object:
            mass, bias = terms(qv, dqv)
            return mpmath.lu_solve(mass, mpmath.matrix(mp[2]) - bias)

        mass, _ = terms(mp[0], mp[1])
        ddq = accel(mp[0], mp[1])
        jac_q, jac_dq = np.zeros((n, n)), np.zeros((n, n))
        for vector, step, out in ((0, mpmath.mpf("1e-15"), jac_q), (1, mpmath.mpf(1), jac_dq)):
            for j in range(n):
                up = [list(mp[0]), list(mp[1])]
                down = [list(mp[0]), list(mp[1])]
                up[vector][j] += step
                down[vector][j] -= step
                column = (accel(*up) - accel(*down)) / (2 * step)
                out[:, j] = [float(column[i]) for i in range(n)]
        inverse = mass**-1
        return (
            np.array([float(ddq[i]) for i in range(n)]),
            jac_q,
            jac_dq,
            np.array([[float(inverse[i, j]) for j in range(n)] for i in range(n)]),
        )


# ---- serial revolute chain with full rigid-body inertias (URDF parameters) --------------


@dataclass(frozen=True)
class RevoluteJoint:
    """One revolute joint and the rigid body it moves, all in URDF conventions.

    Attributes:
        origin_xyz, origin_rpy: joint origin in the parent link frame [m], [rad].
        axis: joint axis in the joint frame (unit vector).
        mass: child link mass [kg].
        com_xyz, com_rpy: inertial origin in the child link frame [m], [rad].
        inertia: 3x3 inertia tensor about the COM in the inertial frame [kg·m²].
    """

    origin_xyz: tuple[float, float, float]
    origin_rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    mass: float
    com_xyz: tuple[float, float, float]
    com_rpy: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]


def _rpy_matrix(rpy: Sequence[float]) -> sp.Matrix:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (sp.Float(v, 30) for v in rpy)
    rx = sp.Matrix([[1, 0, 0], [0, sp.cos(r), -sp.sin(r)], [0, sp.sin(r), sp.cos(r)]])
    ry = sp.Matrix([[sp.cos(p), 0, sp.sin(p)], [0, 1, 0], [-sp.sin(p), 0, sp.cos(p)]])
    rz = sp.Matrix([[sp.cos(y), -sp.sin(y), 0], [sp.sin(y), sp.cos(y), 0], [0, 0, 1]])
    return rz * ry * rx


def _axis_angle(axis: Sequence[float], angle: sp.Expr) -> sp.Matrix:
    """Rodrigues' rotation about a unit axis."""
    norm = math.sqrt(sum(a * a for a in axis))
    u = sp.Matrix([sp.Float(a / norm, 30) for a in axis])
    ux = sp.Matrix([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return sp.eye(3) + sp.sin(angle) * ux + (1 - sp.cos(angle)) * ux * ux


def revolute_chain_reference(
    joints: Sequence[RevoluteJoint], gravity: Sequence[float]
) -> Callable[[np.ndarray, np.ndarray], ReferenceDynamics]:
    """Lagrangian M, C q̇, g of a fixed-base serial chain of revolute joints.

    T = Σ ½ mᵢ |v_cᵢ|² + ½ ωᵢᵀ Rᵢ Iᵢ Rᵢᵀ ωᵢ (ω from Ṙ Rᵀ), V = -Σ mᵢ g·cᵢ.

    Returns:
        A function (q, dq) -> ReferenceDynamics evaluated in float64 (plain trigonometry,
        no 0/0, so no extended precision is needed).
    """
    n = len(joints)
    q = sp.symbols(f"q0:{n}", real=True)
    dq = sp.symbols(f"dq0:{n}", real=True)
    g = sp.Matrix([sp.Float(v, 30) for v in gravity])
    rot, pos = sp.eye(3), sp.zeros(3, 1)
    kinetic: sp.Expr = sp.Integer(0)
    potential: sp.Expr = sp.Integer(0)
    for i, jt in enumerate(joints):
        pos = pos + rot * sp.Matrix([sp.Float(v, 30) for v in jt.origin_xyz])
        rot = rot * _rpy_matrix(jt.origin_rpy) * _axis_angle(jt.axis, q[i])
        com = pos + rot * sp.Matrix([sp.Float(v, 30) for v in jt.com_xyz])
        r_inertial = rot * _rpy_matrix(jt.com_rpy)
        inertia_world = r_inertial * sp.Matrix(jt.inertia) * r_inertial.T
        v = com.jacobian(sp.Matrix(q)) * sp.Matrix(dq)
        rot_dot = sum(
            (sp.diff(rot, qk) * dqk for qk, dqk in zip(q, dq, strict=True)), sp.zeros(3, 3)
        )
        omega_hat = rot_dot * rot.T
        omega = sp.Matrix([omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0]])
        kinetic += jt.mass * (v.T * v)[0, 0] / 2 + (omega.T * inertia_world * omega)[0, 0] / 2
        potential += -jt.mass * (g.T * com)[0, 0]
    M, coriolis, grav = _euler_lagrange(kinetic, potential, q, dq)
    fn = sp.lambdify([*q, *dq], [list(M), coriolis, grav, kinetic, potential], "numpy", cse=True)

    def evaluate(qv: np.ndarray, dqv: np.ndarray) -> ReferenceDynamics:
        M_, c_, g_, t_, v_ = fn(*map(float, qv), *map(float, dqv))
        return ReferenceDynamics(
            mass_matrix=np.array(M_, dtype=float).reshape(n, n),
            coriolis=np.array(c_, dtype=float),
            gravity=np.array(g_, dtype=float),
            kinetic=float(t_),
            potential=float(v_),
        )

    return evaluate
