"""The baseline of ``softmpc bench``: the arm's dynamics as a SymPy closed form, lambdified.

This is what a user without softmpc would write: the point-mass PCC arm's Lagrangian in
curvature coordinates, derived symbolically from the arc geometry (no RPPR chain, no
Pinocchio), M = ∂²T/∂q̇², C q̇ from the Christoffel symbols of M, g = ∂V/∂q, and the whole
lambdified to NumPy with common-subexpression elimination (``lambdify(..., cse=True)``).
The forward dynamics is then q̈ = M⁻¹ (τ − C q̇ − g − D q̇ − K q) with ``numpy.linalg.solve``.

Segment i's base frame has angle φ_{i−1} = Σ_{j<i} q_j (clockwise from +y); its tip in
that frame is L (1 − cos q, sin q)/q and its point mass sits at the chord midpoint
L sin(q/2)/q (sin(q/2), cos(q/2)) (docs/paper-notes.md, items 1-3;
tests/support/lagrangian.py is the extended-precision version of the same derivation).
Like any closed form written with sin(q/2)/q, it divides by zero at q_i = 0: the baseline
is for timing at a bent configuration, not a replacement of :class:`~softmpc.CurvatureDynamics`.

SymPy is needed only here (the ``bench`` extra): ``pip install sympy``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector
from softmpc.errors import MissingDependencyError
from softmpc.model.arm import SoftArm

__all__ = ["SympyDynamics"]


def _import_sympy() -> Any:
    try:
        import sympy
    except ImportError as exc:
        raise MissingDependencyError(
            "the SymPy baseline of softmpc bench needs sympy: pip install sympy "
            "(or pip install 'softmpc[bench]')"
        ) from exc
    return sympy


def _derive(n: int) -> Callable[..., Any]:
    """M, C q̇ and g of the n-segment point-mass PCC arm as one lambdified function.

    Arguments of the result: q_1..q_n, q̇_1..q̇_n, L_1..L_n, m_1..m_n, g_x, g_y; it
    returns [M entries (row-major, n²), C q̇ (n), g (n)].
    """
    sp = _import_sympy()
    q = sp.symbols(f"q0:{n}", real=True)
    dq = sp.symbols(f"dq0:{n}", real=True)
    lengths = sp.symbols(f"L0:{n}", positive=True)
    masses = sp.symbols(f"m0:{n}", positive=True)
    gx, gy = sp.symbols("gx gy", real=True)
    qv, dqv = sp.Matrix(q), sp.Matrix(dq)

    phi = sp.Integer(0)
    origin = sp.zeros(2, 1)
    kinetic = sp.Integer(0)
    potential = sp.Integer(0)
    for i in range(n):
        rot = sp.Matrix([[sp.cos(phi), sp.sin(phi)], [-sp.sin(phi), sp.cos(phi)]])  # R(-φ)
        half = q[i] / 2
        mass_point = origin + rot * (lengths[i] * sp.sin(half) / q[i]) * sp.Matrix(
            [sp.sin(half), sp.cos(half)]
        )
        velocity = mass_point.jacobian(qv) * dqv
        kinetic += masses[i] * (velocity.T * velocity)[0, 0] / 2
        potential += -masses[i] * (gx * mass_point[0] + gy * mass_point[1])
        tip = lengths[i] * sp.Matrix([(1 - sp.cos(q[i])) / q[i], sp.sin(q[i]) / q[i]])
        origin = origin + rot * tip
        phi = phi + q[i]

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
    args = [*q, *dq, *lengths, *masses, gx, gy]
    fn: Callable[..., Any] = sp.lambdify(args, [*M, *coriolis, *gravity], modules="numpy", cse=True)
    return fn


class SympyDynamics:
    """The arm's M(q), h(q, q̇) and forward dynamics from a lambdified SymPy closed form.

    Args:
        arm: the arm (point masses; rotational inertias are not modelled here).

    Attributes:
        n: number of segments.
    """

    def __init__(self, arm: SoftArm) -> None:
        self.n = arm.n_segments
        self._fn = _derive(self.n)
        self._params = (*arm.lengths.tolist(), *arm.masses.tolist(), *arm.gravity[:2])
        self._damping = arm.damping
        self._stiffness = arm.stiffness

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q), shape (n, n), [kg·m²], and h = C q̇ + g + D q̇ + K q, shape (n,), [N·m]."""
        qv, dqv = as_vector(q, "q", self.n), as_vector(dq, "dq", self.n)
        n = self.n
        values = self._fn(*qv, *dqv, *self._params)
        M = np.array(values[: n * n], dtype=float).reshape(n, n)
        coriolis = np.array(values[n * n : n * n + n], dtype=float)
        gravity = np.array(values[n * n + n :], dtype=float)
        return M, coriolis + gravity + self._damping * dqv + self._stiffness * qv

    def forward(self, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike) -> np.ndarray:
        """q̈ = M⁻¹ (τ − C q̇ − g − D q̇ − K q), shape (n,), [rad/s²]."""
        M, h = self.mass_matrix_and_bias(q, dq)
        result: np.ndarray = np.linalg.solve(M, as_vector(tau, "tau", self.n) - h)
        return result
