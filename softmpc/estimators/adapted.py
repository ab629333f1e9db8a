"""The plant with adapted parameter values: ẋ = f(x, u; v), its Jacobians, and the model
a controller holds.

With the adapted values v (:mod:`softmpc.estimators.parameters`) the plant's right-hand
side is the model's own evaluated at the effective torque

    τ(q, q̇, z, u; v) = τ_act(q, z, u + o) + Δg ∘ p − ΔK ∘ q − ΔD ∘ q̇,
    q̈ = M(q)⁻¹ (τ − h₀(q, q̇)),   ż = f_z(q, q̇, z, u + o),

which is exact, not an approximation: K and D enter h linearly (eq. (2)) and the gain
enters τ = (g + g_q q) p linearly. So no rigid model is rebuilt when v changes: one call
of the backend's ``forward_derivatives`` gives q̈ and ∂q̈/∂q, ∂q̈/∂q̇ at this τ, and

    A = ∂f/∂x = [[0, I, 0], [∂q̈/∂q + M⁻¹(∂τ/∂q), ∂q̈/∂q̇ − M⁻¹ diag ΔD, M⁻¹ ∂τ/∂z], [∂ż/∂·]]
    B = ∂f/∂u = [[0], [M⁻¹ ∂τ/∂u], [∂ż/∂u]],
    F = ∂f/∂v = [[0], [M⁻¹ (−diag(q) W_K − diag(q̇) W_D + diag(p) W_g) + M⁻¹ ∂τ/∂u W_o], [∂ż/∂u W_o]]

(∂τ/∂q includes −diag ΔK; ∂τ/∂z and ∂τ/∂u the adapted gain), all analytical: the
actuator's own ``jacobians`` (or the seam's central differences,
:func:`~softmpc.model.actuators.base.actuator_jacobians`) and the derivatives of the
linear terms above. At v = v₀ these are :meth:`Plant.derivative_jacobians` itself.

:class:`AdaptedModel` is also the model a torque controller holds (``n`` and
``mass_matrix_and_bias``, the :class:`~softmpc.controllers.prediction.DynamicsModel`
protocol: h = h₀ + ΔK ∘ q + ΔD ∘ q̇), so ``controller.update_model(estimator.model)``
hands the controller the estimated arm without rebuilding anything.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc.errors import InvalidParameterError
from softmpc.estimators.parameters import Adaptation
from softmpc.model.actuators import IdealTorque, PressureLag
from softmpc.model.actuators.base import actuator_jacobians
from softmpc.model.arm import SoftArm
from softmpc.model.plant import Plant

__all__ = ["AdaptedModel"]


class AdaptedModel:
    """The plant with the adapted values ``values`` (module docstring); immutable.

    Args:
        plant: the model's plant (its parameters are v₀).
        adaptation: the adapted parameters (None: none, the plant itself).
        values: v, shape (p,) (default v₀).

    Attributes:
        plant: the model's plant.
        adaptation: the adapted parameters, or None.
        values: v, shape (p,) (read-only).
        n: number of generalized coordinates (size of q).
        n_z: size of the actuator state z.
        n_u: size of the command u.

    Raises:
        InvalidParameterError: a plant with viscoelastic segments (the estimators model
            an elastic arm; docs/viscoelasticity.md) or with an environment (they model it
            in free space).
    """

    def __init__(
        self,
        plant: Plant,
        adaptation: Adaptation | None = None,
        values: npt.ArrayLike | None = None,
    ) -> None:
        if plant.viscoelastic is not None:
            raise InvalidParameterError(
                "the estimators model an elastic arm, but this arm's segments have "
                f"viscoelastic branches ({plant.viscoelastic.n_states} states that no sensor "
                "measures); give the estimator the arm without [[segments.viscoelastic]]"
            )
        if plant.environment is not None:
            raise InvalidParameterError(
                "the estimators model an arm in free space, but this plant has an "
                f"environment ({plant.environment.summary}): estimation among obstacles and free "
                "objects is not supported yet; give the estimator the plant without it"
            )
        self.plant = plant
        self.adaptation = adaptation
        self.n, self.n_z, self.n_u = plant.n, plant.n_z, plant.n_u
        self._backend: Any = plant.dynamics.backend
        self._dynamics = plant.dynamics
        self._actuator = plant.actuator
        self._ideal = isinstance(self._actuator, IdealTorque)
        self._gain = adaptation is not None and adaptation.uses("gain")
        self._antagonistic = isinstance(self._actuator, PressureLag) and self._actuator.antagonistic
        # Which terms of F are there (each costs a product per evaluation).
        self._terms = (
            ()
            if adaptation is None
            else tuple(
                name
                for name in ("stiffness", "damping", "gain", "offset")
                if np.any(getattr(adaptation, name))
            )
        )
        p = 0 if adaptation is None else adaptation.size
        self._stiffness, self._damping = "stiffness" in self._terms, "damping" in self._terms
        self._offsets = "offset" in self._terms
        self._zero_n, self._zero_u = np.zeros(self.n), np.zeros(self.n_u)
        # [A | F | f | B] of jacobians with its constant entries: q̇'s rows [0, I, 0 | 0 | · | 0]
        nx = 2 * self.n + self.n_z
        self._layout = np.zeros((nx, nx + p + 1 + self.n_u))
        self._layout[: self.n, self.n : 2 * self.n] = np.eye(self.n)
        if values is None:
            v = np.zeros(0) if adaptation is None else adaptation.initial.copy()
        else:
            v = np.array(values, dtype=float).reshape(-1)
        if v.shape != (p,):
            raise ValueError(f"values must have shape ({p},), got {v.shape}")  # a caller's bug
        self._set(v)

    def _set(self, v: np.ndarray) -> None:
        """Take the values v (a fresh array this object owns)."""
        v.setflags(write=False)
        self.values = v
        a = self.adaptation
        if a is None:
            self._dK = self._dD = self._dg = self._zero_n
            self._offset = self._zero_u
            self._adapted = False
            return
        d = v - a.initial
        zero_n = self._zero_n
        self._dK = np.dot(a.stiffness, d) if self._stiffness else zero_n
        self._dD = np.dot(a.damping, d) if self._damping else zero_n
        self._dg = np.dot(a.gain, d) if self._gain else zero_n
        self._offset = np.dot(a.offset, v) if self._offsets else self._zero_u
        self._adapted = True

    def with_values(self, values: npt.ArrayLike) -> AdaptedModel:
        """The same plant and parameters at other values v (nothing is rebuilt)."""
        v = np.array(values, dtype=float).reshape(-1)
        if v.shape != self.values.shape:
            raise ValueError(f"values must have shape {self.values.shape}, got {v.shape}")
        other = AdaptedModel.__new__(AdaptedModel)
        other.__dict__.update(self.__dict__)  # a shallow copy (copy.copy costs 5x this)
        other.__dict__.pop("arm", None)  # the cached arm is of these values
        other._set(v)
        return other

    # ---- what a torque controller holds -------------------------------------------------

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and h(q, q̇) = h₀ + ΔK ∘ q + ΔD ∘ q̇ (eq. (2) at the adapted K and D).

        Raises:
            ShapeError, NonFiniteError: q or q̇ malformed (the model's own checks).
        """
        M, h = self._dynamics.mass_matrix_and_bias(q, dq)
        if self._adapted:
            h = h + self._dK * np.asarray(q, dtype=float) + self._dD * np.asarray(dq, dtype=float)
        return M, h

    @cached_property
    def arm(self) -> SoftArm:
        """The arm with the adapted values (the model's arm when nothing is adapted)."""
        if self.adaptation is None:
            return self.plant.arm
        return self.adaptation.arm(self.values)

    @property
    def offset(self) -> np.ndarray:
        """The adapted command offset o, shape (n_u,) (zeros when not adapted)."""
        return self._offset.copy()

    # ---- the right-hand side and its Jacobians -----------------------------------------

    def _torque(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(τ of the module docstring, the chambers' pressure difference per segment)."""
        tau = self._actuator.torque(q, z, u)
        pressure = self._zero_n
        if self._gain:
            lag = self._actuator
            assert isinstance(lag, PressureLag)  # adaptation() allows gain only then
            p = lag.pressure(z, u)
            pressure = p[: self.n] - p[self.n :] if self._antagonistic else p
            tau = tau + self._dg * pressure
        if self._stiffness:
            tau = tau - self._dK * q
        if self._damping:
            tau = tau - self._dD * dq
        return tau, pressure

    def _actuated_blocks(
        self,
        A: np.ndarray,
        B: np.ndarray,
        m_inv: np.ndarray,
        ddq_q: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        z: np.ndarray,
        u: np.ndarray,
    ) -> None:
        """Fill A's and B's actuator blocks from the actuator's Jacobians (adapted gain)."""
        n, nz = self.n, self.n_z
        jac = actuator_jacobians(self._actuator, q, dq, z, u)
        dtau_dz, dtau_du = jac.dtau_dz, jac.dtau_du
        if self._gain:  # the adapted gain's share of ∂τ/∂p
            share = np.diag(self._dg)
            per_chamber = np.hstack((share, -share)) if self._antagonistic else share
            if nz:
                dtau_dz = dtau_dz + per_chamber
            else:  # no lag: p = clip(u, p_min, p_max), of slope 1 inside its range
                lag = self._actuator
                assert isinstance(lag, PressureLag)
                _, _, p_min, p_max = lag.static_map_parameters()
                inside = ((u >= p_min) & (u <= p_max)).astype(float)
                dtau_du = dtau_du + per_chamber * inside
        A[n : 2 * n, :n] = ddq_q + m_inv @ (jac.dtau_dq - np.diag(self._dK))
        B[n : 2 * n] = m_inv @ dtau_du
        if nz:
            A[n : 2 * n, 2 * n :] = m_inv @ dtau_dz
            A[2 * n :, :n] = jac.dzdot_dq
            A[2 * n :, n : 2 * n] = jac.dzdot_ddq
            A[2 * n :, 2 * n :] = jac.dzdot_dz
            B[2 * n :] = jac.dzdot_du

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ = f(x, u; v), shape (2n + n_z,), for an unchecked state and command.

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        n = self.n
        q, dq, z = x[:n], x[n : 2 * n], x[2 * n :]
        u = u + self._offset if self._offsets else u
        tau, _ = self._torque(q, dq, z, u)
        ddq = self._backend.forward(q, dq, tau)
        if self.n_z == 0:
            return np.concatenate((dq, ddq))
        return np.concatenate((dq, ddq, self._actuator.state_derivative(q, dq, z, u)))

    def jacobians(
        self, x: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """f(x, u; v) and its Jacobians A = ∂f/∂x, B = ∂f/∂u, F = ∂f/∂v (module docstring).

        Args:
            x: state (q, q̇, z), shape (nx,), nx = 2n + n_z (unchecked).
            u: command, shape (n_u,) (unchecked; the offset is added here).

        Returns:
            (f (nx,), A (nx, nx), B (nx, n_u), F (nx, p)): views of one new array, the
            :meth:`linearisation`.

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        J = self.linearisation(x, u)
        nx = J.shape[0]
        m = J.shape[1] - 1 - self.n_u  # the column of f
        return J[:, m], J[:, :nx], J[:, m + 1 :], J[:, nx:m]

    def linearisation(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """[A | F | f | B] of :meth:`jacobians` as one new array, shape (nx, nx + p + 1 + n_u):
        its first nx + p + 1 columns are the rows of x of the transition's matrix
        (:mod:`~softmpc.estimators.transition`).

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        n, nz = self.n, self.n_z
        q, dq, z = x[:n], x[n : 2 * n], x[2 * n :]
        u = u + self._offset if self._offsets else u
        tau, pressure = self._torque(q, dq, z, u)
        ddq, ddq_q, ddq_dq, m_inv = self._backend.forward_derivatives(q, dq, tau)
        J = self._layout.copy()
        nx = J.shape[0]
        m = J.shape[1] - 1 - self.n_u  # the column of f
        A, F, f, B = J[:, :nx], J[:, nx:m], J[:, m], J[:, m + 1 :]
        f[:n], f[n : 2 * n] = dq, ddq
        if self._ideal:  # ∂τ/∂q = −diag ΔK, ∂τ/∂u = I: no actuator Jacobians to evaluate
            A[n : 2 * n, :n] = ddq_q - m_inv * self._dK if self._stiffness else ddq_q
            B[n : 2 * n] = m_inv
        else:
            self._actuated_blocks(A, B, m_inv, ddq_q, q, dq, z, u)
        A[n : 2 * n, n : 2 * n] = ddq_dq - m_inv * self._dD if self._damping else ddq_dq
        if nz:
            f[2 * n :] = self._actuator.state_derivative(q, dq, z, u)
        a = self.adaptation
        if a is None:
            return J
        if self._terms != ("offset",):
            torque: float | np.ndarray = 0.0  # ∂τ/∂v of the linear terms, shape (n, p)
            if self._stiffness:
                torque = torque - q[:, None] * a.stiffness
            if self._damping:
                torque = torque - dq[:, None] * a.damping
            if self._gain:
                torque = torque + pressure[:, None] * a.gain
            F[n : 2 * n] = np.dot(m_inv, torque)
        if self._offsets:
            F += np.dot(B, a.offset)
        return J
