"""Curvature-space dynamics of a PCC soft arm, pulled back from Pinocchio's rigid dynamics.

With ξ = m(q) the RPPR joint coordinates (eqs. (4)-(5)), ξ̇ = J q̇ and ξ̈ = J q̈ + J̇ q̇, the
rigid robot's equation B(ξ) ξ̈ + c(ξ, ξ̇) + g_ξ(ξ) = Jᵀ-dual forces pulls back to eq. (2):

    M(q) = Jᵀ B(ξ) J                                  (B from CRBA)
    h(q, q̇) = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q         (Coriolis, gravity, damping, elastic)
    M(q) q̈ + h(q, q̇) = τ + J_tipᵀ f_ext

RNEA at acceleration J̇ q̇ returns B J̇ q̇ + c + g_ξ, so Jᵀ of it is C(q, q̇) q̇ + g(q) in
curvature space. The rigid B is singular (massless links), hence CRBA + RNEA, never ABA.

Two implementations evaluate M and h. By default a compiled core
(``softmpc/_dynamics_core.cpp``) runs the mapping, Pinocchio's C++ crba and rnea, the
pull-back and the solve in one call, on a model rebuilt from this module's Pinocchio model;
``CurvatureDynamics(arm, compiled=False)`` evaluates the same formulas with NumPy around
Pinocchio's Python bindings (the readable reference the core is tested against).
"""

from __future__ import annotations

import functools
import math
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg.lapack import dposv

from softmpc._validation import as_vector
from softmpc.errors import SoftMPCTypeError
from softmpc.model import _dynamics_core
from softmpc.model.arm import SoftArm
from softmpc.model.kinematics import (
    _D2S_HORNER,
    _DS_HORNER,
    _S_HORNER,
    SERIES_THRESHOLD,
    _half_sinc_scalar,
    half_sinc,
    tip_jacobian,
)
from softmpc.model.mapping import JOINTS_PER_SEGMENT, CurvatureMapping
from softmpc.model.urdf import build_urdf

__all__ = ["CurvatureDynamics"]


def solve_positive_definite(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x = matrix⁻¹ rhs for a small symmetric positive definite matrix (M(q)), shape (n,).

    Closed forms for n ≤ 2 (no LAPACK call overhead), Cholesky (LAPACK dposv) above.

    Raises:
        numpy.linalg.LinAlgError: the matrix is not positive definite (or not finite), as
            numpy.linalg.solve raises for a singular one.
    """
    n = rhs.shape[0]
    if n == 1:
        a = float(matrix[0, 0])
        if not a > 0.0:
            raise np.linalg.LinAlgError(f"M must be positive definite, got [[{a}]]")
        return rhs / a
    if n == 2:
        (a, b), (_, c) = matrix.tolist()
        det = a * c - b * b
        if not (a > 0.0 and det > 0.0 and math.isfinite(det)):
            raise np.linalg.LinAlgError(f"M must be positive definite, got {matrix.tolist()}")
        r0, r1 = rhs.tolist()
        return np.array(((c * r0 - b * r1) / det, (a * r1 - b * r0) / det))
    _, x, info = dposv(matrix, rhs)
    if info != 0:
        raise np.linalg.LinAlgError(
            f"M must be positive definite, Cholesky failed (LAPACK info {info})"
        )
    result: np.ndarray = x
    return result


def _compiled_core(model: Any, arm: SoftArm) -> _dynamics_core.DynamicsCore:
    """The compiled evaluation of ``model`` (the URDF's Pinocchio model) for ``arm``.

    The C++ side rebuilds the rigid robot joint by joint from this model's joint types,
    axes, placements and inertias, so both implementations evaluate the same robot.
    """
    joints = []
    for i in range(1, model.njoints):
        joint = model.joints[i].extract()
        placement, inertia = model.jointPlacements[i], model.inertias[i]
        joints.append(
            (
                model.joints[i].shortname(),
                np.asarray(getattr(joint, "axis", np.zeros(3)), dtype=float),
                int(model.parents[i]),
                placement.rotation,
                placement.translation,
                float(inertia.mass),
                inertia.lever,
                inertia.inertia,
            )
        )
    return _dynamics_core.DynamicsCore(
        joints,
        np.asarray(model.gravity.linear, dtype=float),
        arm.lengths,
        arm.stiffness,
        arm.damping,
        _S_HORNER,
        _DS_HORNER,
        _D2S_HORNER,
        SERIES_THRESHOLD,
    )


class CurvatureDynamics:
    """The arm's dynamics in curvature coordinates q (one bending angle per segment).

    Args:
        arm: the soft arm (any number of segments).
        compiled: evaluate M and h with the compiled core (default), or with NumPy around
            Pinocchio's Python bindings (False; same results to round-off, ~3x slower).

    Attributes:
        arm: the arm the dynamics were built from.
        n: number of segments (dimension of q).
        model: the Pinocchio model of the rigid RPPR equivalent (4n joints).
        data: Pinocchio data used by this object's evaluations.
        mapping: the curvature-to-joint mapping m(q).
        urdf: the URDF text the model was built from.
        compiled: whether the compiled core evaluates M and h.
    """

    def __init__(self, arm: SoftArm, *, compiled: bool = True) -> None:
        if not isinstance(arm, SoftArm):
            raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
        self.arm = arm
        self.n = arm.n_segments
        self.urdf = build_urdf(arm)
        self.model: Any = pin.buildModelFromXML(self.urdf)
        self.model.gravity.linear = np.asarray(arm.gravity, dtype=float)
        self.data: Any = self.model.createData()
        self.mapping = CurvatureMapping(arm.lengths)
        self._stiffness = arm.stiffness
        self._damping = arm.damping
        n, k = self.n, JOINTS_PER_SEGMENT
        nxi = k * n
        if self.model.nq != nxi or self.model.nv != nxi:
            raise RuntimeError(  # a generator bug, not a user error
                f"URDF model must have {nxi} joint coordinates, got nq={self.model.nq}"
            )
        # The evaluation fast path (see _rigid_terms). J is block diagonal with one entry
        # per rigid joint; it is kept dense, (4n, n), so that the pull-backs Jᵀ B J and
        # Jᵀ v are two and one small matmuls, and refreshed in place at its non-zeros.
        self._jacobian = np.zeros((nxi, n))
        self._jacobian_flat = self._jacobian.reshape(-1)
        self._jacobian_nonzeros = np.arange(nxi) * n + np.repeat(np.arange(n), k)
        self._segments = tuple(
            zip(arm.lengths.tolist(), arm.damping.tolist(), arm.stiffness.tolist(), strict=True)
        )
        # Vectorised path: columns [q/2, L s, L s', L s' q̇, q̇/2, L s'' q̇², 1/2, 0] (8n+2
        # entries) gathered into the rows ξ, J entries, ξ̇ = J q̇, J̇ q̇ (each (4n,)).
        seg = np.arange(n)
        half_q, chord, slope, rate, half_rate, curv = (c * n + seg for c in range(6))
        half, zero = np.full(n, 6 * n), np.full(n, 6 * n + 1)
        self._gather = np.stack(
            [
                np.stack(rows, axis=1).reshape(-1)
                for rows in (
                    (half_q, chord, chord, half_q),
                    (half, slope, slope, half),
                    (half_rate, rate, rate, half_rate),
                    (zero, curv, curv, zero),
                )
            ]
        )
        self._constants = np.array([0.5, 0.0])
        self._zero = np.zeros(n)
        self._packed_rows = 4 * nxi
        self.compiled = bool(compiled)
        self._core = _compiled_core(self.model, arm) if self.compiled else None

    def __reduce__(self) -> tuple[Any, tuple[SoftArm]]:
        # Rebuilt from the arm on unpickling (Dask ships plants to workers): the compiled
        # core holds C++ state that does not pickle.
        return functools.partial(CurvatureDynamics, compiled=self.compiled), (self.arm,)

    # ---- the evaluation fast path (no validation: q, dq are float arrays of shape (n,)) --

    SCALAR_SEGMENTS = 4
    """Up to this many segments the mapping is evaluated with ``math`` per segment (cheaper
    than NumPy's per-call overhead on tiny arrays); above, vectorised over the segments."""

    def _rigid_terms(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rows ξ, J entries, ξ̇ = J q̇, J̇ q̇ (shape (4, 4n)) and D q̇ + K q (shape (n,)).

        Also refreshes the dense J used by the pull-backs. Eqs. (4)-(5); q, q̇ unchecked.
        """
        if self.n <= self.SCALAR_SEGMENTS:
            xi: list[float] = []
            jac: list[float] = []
            dxi: list[float] = []
            acc: list[float] = []
            elastic: list[float] = []
            for qi, dqi, (length, damping, stiffness) in zip(
                q.tolist(), dq.tolist(), self._segments, strict=True
            ):
                s, ds, d2s = _half_sinc_scalar(qi)
                chord, slope = length * s, length * ds
                rate, curv = slope * dqi, length * d2s * dqi * dqi
                xi += (0.5 * qi, chord, chord, 0.5 * qi)
                jac += (0.5, slope, slope, 0.5)
                dxi += (0.5 * dqi, rate, rate, 0.5 * dqi)
                acc += (0.0, curv, curv, 0.0)
                elastic.append(damping * dqi + stiffness * qi)
            # One array for all (one NumPy call), viewed as the four rows and D q̇ + K q.
            packed = np.array(xi + jac + dxi + acc + elastic)
            rows = packed[: self._packed_rows].reshape(JOINTS_PER_SEGMENT, -1)
            extra = packed[self._packed_rows :]
        else:
            s_, ds_, d2s_ = half_sinc(q)
            lengths = self.mapping.lengths
            slope_ = lengths * ds_
            columns = np.concatenate(
                (
                    0.5 * q,
                    lengths * s_,
                    slope_,
                    slope_ * dq,
                    0.5 * dq,
                    lengths * d2s_ * dq * dq,
                    self._constants,
                )
            )
            rows = columns[self._gather]
            extra = self._damping * dq + self._stiffness * q
        self._jacobian_flat[self._jacobian_nonzeros] = rows[1]
        return rows, extra

    def _evaluate(
        self, q: np.ndarray, dq: np.ndarray, mass: bool = True, bias: bool = True
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """M(q) (if ``mass``) and h(q, q̇) (if ``bias``) for unchecked float q, q̇ of shape (n,).

        One CRBA for B(ξ) and one RNEA at ξ̈ = J̇ q̇ for Jᵀ RNEA = C q̇ + g (module docstring).
        """
        if self._core is not None:
            M_core, h_core = self._core.mass_matrix_and_bias(q, dq)
            return (M_core if mass else None), (h_core if bias else None)
        rows, extra = self._rigid_terms(q, dq)
        J = self._jacobian
        Jt = J.T
        # ndarray.dot: about half the call overhead of the @ operator on these tiny arrays.
        M = Jt.dot(pin.crba(self.model, self.data, rows[0])).dot(J) if mass else None
        if bias:
            h = Jt.dot(pin.rnea(self.model, self.data, rows[0], rows[2], rows[3])) + extra
        else:
            h = None
        return M, h

    def _forward_unchecked(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, f_ext: np.ndarray | None = None
    ) -> np.ndarray:
        """q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h) for unchecked float arrays (f_ext optional, (2,)):
        the integrators' right-hand side.

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite (as the NumPy path).
        """
        if self._core is not None:
            try:
                return self._core.forward(q, dq, tau, f_ext)
            except ValueError as exc:
                raise np.linalg.LinAlgError(f"{exc}, at q = {q.tolist()}") from exc
        M, h = self._evaluate(q, dq)
        generalized = tau - h
        if f_ext is not None:
            generalized = generalized + self.external_torque(q, f_ext)
        return solve_positive_definite(M, generalized)  # type: ignore[arg-type]

    # ---- helpers -------------------------------------------------------------------------

    def _q(self, q: npt.ArrayLike) -> np.ndarray:
        return as_vector(q, "q", self.n)

    def _dq(self, dq: npt.ArrayLike) -> np.ndarray:
        return as_vector(dq, "dq", self.n)

    def _vectors(self, values: tuple[npt.ArrayLike, ...], names: tuple[str, ...]) -> np.ndarray:
        """Several (n,) inputs validated as one (k, n) array: one NumPy call, one finiteness
        check. On any doubt, as_vector per input, for its exact message (or its scalar
        rule for n = 1)."""
        try:
            stacked = np.array(values, dtype=float)
        except (TypeError, ValueError):
            stacked = None
        if stacked is not None and stacked.shape == (len(values), self.n):
            if np.isfinite(stacked).all():
                return stacked
        return np.array([as_vector(v, name, self.n) for v, name in zip(values, names, strict=True)])

    # ---- public API ----------------------------------------------------------------------

    @cached_property
    def rigid_dof(self) -> int:
        """Number of joints of the rigid RPPR equivalent (4n)."""
        return int(self.model.nv)

    def joint_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """ξ = m(q), the rigid robot's configuration, shape (4n,)."""
        return self.mapping.joint_positions(self._q(q))

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """M(q) = Jᵀ B(m(q)) J, shape (n, n), [kg·m²] (symmetric positive definite)."""
        M, _ = self._evaluate(self._q(q), self._zero, bias=False)
        return M  # type: ignore[return-value]

    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """g(q) of eq. (2), shape (n,), [N·m]: the generalized gravity torque alone."""
        rows, _ = self._rigid_terms(self._q(q), self._zero)
        result: np.ndarray = self._jacobian.T @ pin.computeGeneralizedGravity(
            self.model, self.data, rows[0]
        )
        return result

    def coriolis(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """C(q, q̇) q̇ of eq. (2), shape (n,), [N·m]: velocity-product forces alone."""
        qv, dqv = self._q(q), self._dq(dq)
        rows, _ = self._rigid_terms(qv, dqv)
        rigid = pin.rnea(self.model, self.data, rows[0], rows[2], rows[3])
        rigid = rigid - pin.computeGeneralizedGravity(self.model, self.data, rows[0])
        result: np.ndarray = self._jacobian.T @ rigid
        return result

    def coriolis_matrix(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """C(q, q̇) as a matrix (Christoffel form), shape (n, n), so that Ṁ - 2C is skew.

        Built from the rigid robot's Coriolis matrix: C = Jᵀ C_ξ(ξ, ξ̇) J + Jᵀ B J̇, with J̇
        the time derivative of the block-diagonal J.
        """
        qv, dqv = self._q(q), self._dq(dq)
        xi, dxi, _, jac = self.mapping.all_terms(qv, dqv)
        C_xi = pin.computeCoriolisMatrix(self.model, self.data, xi, dxi)
        B = pin.crba(self.model, self.data, xi)
        # J̇ has entries d/dt(L s'(q)) = L s''(q) q̇ on the prismatic rows.
        _, _, d2s = half_sinc(qv)
        djac = np.zeros_like(jac).reshape(self.n, JOINTS_PER_SEGMENT)
        djac[:, 1] = djac[:, 2] = self.arm.lengths * d2s * dqv
        djac_flat = djac.reshape(-1)
        n, k = self.n, JOINTS_PER_SEGMENT
        first = (C_xi * jac[:, None] * jac[None, :]).reshape(n, k, n, k).sum(axis=(1, 3))
        second = (B * jac[:, None] * djac_flat[None, :]).reshape(n, k, n, k).sum(axis=(1, 3))
        result: np.ndarray = first + second
        return result

    def bias(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """h(q, q̇) = C(q, q̇) q̇ + D q̇ + g(q) + K q of eq. (2), shape (n,), [N·m]."""
        qv, dqv = self._vectors((q, dq), ("q", "dq"))
        _, h = self._evaluate(qv, dqv, mass=False)
        return h  # type: ignore[return-value]

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and h(q, q̇) in one pass (what the controllers and the integrator need)."""
        qv, dqv = self._vectors((q, dq), ("q", "dq"))
        return self._evaluate(qv, dqv)  # type: ignore[return-value]

    def external_torque(self, q: npt.ArrayLike, f_ext: npt.ArrayLike) -> np.ndarray:
        """J_tipᵀ f_ext: generalized torque of a planar force at the tip, shape (n,), [N·m].

        Args:
            q: bending angles, shape (n,), [rad].
            f_ext: force (f_x, f_y) at the tip in the world frame, shape (2,), [N].
        """
        f = as_vector(f_ext, "f_ext", 2)
        result: np.ndarray = tip_jacobian(self._q(q), self.arm).T @ f
        return result

    def forward(
        self,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        tau: npt.ArrayLike,
        f_ext: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """Forward dynamics q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h), eq. (3), shape (n,), [rad/s²].

        Args:
            q: bending angles, shape (n,), [rad].
            dq: bending rates, shape (n,), [rad/s].
            tau: generalized input torques, shape (n,), [N·m].
            f_ext: optional planar tip force (f_x, f_y), shape (2,), [N].
        """
        qv, dqv, tauv = self._vectors((q, dq, tau), ("q", "dq", "tau"))
        force = None if f_ext is None else as_vector(f_ext, "f_ext", 2)
        return self._forward_unchecked(qv, dqv, tauv, force)

    def inverse(self, q: npt.ArrayLike, dq: npt.ArrayLike, ddq: npt.ArrayLike) -> np.ndarray:
        """Inverse dynamics τ = M(q) q̈ + h(q, q̇), shape (n,), [N·m]."""
        ddqv = as_vector(ddq, "ddq", self.n)
        M, h = self.mass_matrix_and_bias(q, dq)
        result: np.ndarray = M @ ddqv + h
        return result

    def energy(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> dict[str, float]:
        """Mechanical energy [J]: kinetic ½ q̇ᵀ M q̇, gravity potential, elastic ½ qᵀ K q.

        The gravity potential is -Σ mᵢ g·pᵢ over the point masses (zero at the origin).
        """
        qv, dqv = self._q(q), self._dq(dq)
        M = self.mass_matrix(qv)
        xi = self.mapping.joint_positions(qv)
        kinetic = 0.5 * float(dqv @ M @ dqv)
        potential = float(pin.computePotentialEnergy(self.model, self.data, xi))
        elastic = 0.5 * float(qv @ (self._stiffness * qv))
        return {
            "kinetic": kinetic,
            "gravity": potential,
            "elastic": elastic,
            "total": kinetic + potential + elastic,
        }
