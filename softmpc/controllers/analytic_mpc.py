"""The paper's unconstrained, analytic model predictive controller, eqs. (6)-(29).

At each control step k the controller predicts the bending angles over p periods with the
Taylor model of eq. (7) (see :mod:`softmpc.controllers.prediction`), the accelerations from
eq. (13) Q̈ = 𝐌 (T − H) with 𝐌 = blockdiag(M⁻¹(q(k)), …) and H = [h(q(k), q̇(k)), …]
frozen at the current state (docs/paper-notes.md, item 5), and minimises objective (16)

    J(T) = ‖Ψ_q (Q(k+1|k) − Q_d(k+1|k))‖² + ‖Ψ_τ T‖²

over the m future inputs T. With E = Q_d − I_a q − I_b q̇ + Δt² A𝐌H (eq. 24) the minimiser
is T* = P⁻¹ (Ψ_q Δt² A𝐌)ᵀ Ψ_q E with P = (Ψ_q Δt² A𝐌)ᵀ(Ψ_q Δt² A𝐌) + Ψ_τᵀΨ_τ (eqs. 21,
25-26), and the applied input is its first block τ(k) = k_mpc E (eqs. 27-29).

Computation. Since 𝐌 = 𝕄⁻¹ with 𝕄 = blockdiag(M, …, M), P = 𝐌 P' 𝐌 with
P' = Δt⁴ AᵀWA + 𝕄 Ψ_τᵀΨ_τ 𝕄 and W = Ψ_qᵀΨ_q. The controller therefore solves for the
predicted accelerations a = 𝐌(T − H) with one mn × mn solve of P' and never inverts M:
τ(k) = M a₀ + h, which is algebraically the paper's k_mpc E. The constant matrices are
built once at construction; a step costs one ``mass_matrix_and_bias`` and one small solve.

Compiled step: when the model is evaluated by the compiled core (a
:class:`~softmpc.CurvatureDynamics` on the compiled backend), a step is one call of the
core's ``AnalyticMpcLaw`` (``softmpc/model/_core/controllers.hpp``): the same algebra on
the core's own M(q), h(q, q̇) and an Eigen Cholesky solve, this module's NumPy step being
its reference (:attr:`AnalyticMPC.fast_path` says which runs; ``compiled=False`` keeps the
NumPy step). :func:`softmpc.simulate` runs the compiled law inside the compiled loop.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.linalg.lapack import dposv

from softmpc._validation import as_matrix, as_real, as_vector, as_vectors
from softmpc.controllers.base import Reference
from softmpc.controllers.compiled import CompiledStep, LoopLaw, grid_samples, model_law
from softmpc.controllers.prediction import (
    DynamicsModel,
    TaylorPrediction,
    dynamics_model,
    reference_samples,
)
from softmpc.controllers.registry import CONTROLLERS
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError, SolverError

__all__ = ["PAPER_HORIZON", "PAPER_PSI_Q", "PAPER_PSI_TAU", "AnalyticMPC"]

# The paper's settings (Sec. IV, eq. 51): the defaults of AnalyticMPC and of the MPCs built
# on it (ConstrainedMPC, IntegralMPC), written here once.

PAPER_HORIZON = 2
"""The prediction and control horizon of the paper's study, p = m = 2."""

PAPER_PSI_Q = (800.0, 100.0)
"""Ψ_q of eq. (51): one tracking weight per prediction step [1/rad]."""

PAPER_PSI_TAU = (5.0, 0.1)
"""Ψ_τ of eq. (51): one input weight per control step [1/(N·m)]."""


class AnalyticMPC(CompiledStep):
    """The paper's receding-horizon law, eqs. (7)-(29), with errata 4-6 applied.

    Every argument after ``dyn`` is keyword-only; the defaults are the paper's settings
    (Sec. IV: Δt = 1 ms, p = m = 2, the weights of eq. (51)).

    Args:
        dyn: the controller's model, a :class:`~softmpc.CurvatureDynamics` (or any object
            with ``n`` and ``mass_matrix_and_bias(q, dq)``). It may differ from the
            simulated plant (model-mismatch studies).
        dt: control period Δt [s].
        horizon: prediction horizon p (≥ 1).
        control_horizon: control horizon m (1 ≤ m ≤ p); beyond it the last input is held.
        psi_q: tracking weights Ψ_q of eq. (16): either one positive weight per prediction
            step (length p, each multiplying I_n, so the paper's eq. (51) is (800, 100)) or
            a symmetric positive definite (pn, pn) matrix [1/rad].
        psi_tau: input weights Ψ_τ: one positive weight per control step (length m) or a
            symmetric positive definite (mn, mn) matrix [1/(N·m)].
        compiled: whether a step may run in the compiled core when the model has one
            (module docstring); False: always the NumPy step.

    Attributes:
        model: the dynamics the controller predicts with.
        n: number of segments.
        dt: control period [s].
        prediction: the Taylor prediction matrices (I_a, I_b, Δt² A).
        psi_q: Ψ_q as a (pn, pn) matrix.
        psi_tau: Ψ_τ as a (mn, mn) matrix.
        last_objective: objective (16) at the optimum of the last step, or None before
            the first step.
        fast_path: whether a step runs in the compiled core (read-only).

    Raises:
        SoftMPCTypeError: ``dyn`` lacks the dynamics interface, or a weight is not numeric.
        InvalidParameterError, ShapeError, NonFiniteError: a horizon, Δt or weight is
            invalid; the message names it, the expected and the actual value.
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
        compiled: bool = True,
    ) -> None:
        self.model = dynamics_model(dyn)
        self.n = int(dyn.n)
        self.prediction = TaylorPrediction(self.n, dt, horizon, control_horizon)
        self.dt = self.prediction.dt
        p, m, n = self.prediction.horizon, self.prediction.control_horizon, self.n
        self.psi_q = _weight_matrix(psi_q, "psi_q", p, n, "prediction step (p)")
        self.psi_tau = _weight_matrix(psi_tau, "psi_tau", m, n, "control step (m)")

        acc = self.prediction.acceleration  # Δt² A ⊗ I_n, (pn, mn)
        weight = self.psi_q.T @ self.psi_q  # W = Ψ_qᵀΨ_q
        self._psi_q_acc = self.psi_q @ acc
        self._tracking_hessian = acc.T @ weight @ acc  # Δt⁴ AᵀWA, (mn, mn)
        self._tracking_gain = acc.T @ weight  # Δt² AᵀW, (mn, pn)
        self._input_hessian = self.psi_tau.T @ self.psi_tau  # R = Ψ_τᵀΨ_τ, (mn, mn)
        # R H = R (1_m ⊗ I_n) h: the column sums of R's block columns.
        self._input_bias = self._input_hessian @ np.kron(np.ones((m, 1)), np.eye(n))
        self.last_objective: float | None = None
        self._last_state: tuple[np.ndarray, np.ndarray] | None = None
        self._compiled = bool(compiled) and type(self) is AnalyticMPC  # not a subclass's law
        self._law = self._compiled_law()

    def _compiled_law(self) -> object | None:
        """The core's law of this controller on its model's core, or None (module docstring)."""
        if not self._compiled:
            return None
        return model_law(
            "mpc",
            self.model,
            step_times=self.prediction.steps * self.dt,
            tracking_hessian=self._tracking_hessian,
            tracking_gain=self._tracking_gain,
            input_hessian=self._input_hessian,
            input_bias=self._input_bias,
            psi_q_acc=self._psi_q_acc,
            psi_q=self.psi_q,
            psi_tau=self.psi_tau,
        )

    # ---- per-step pieces -----------------------------------------------------------------

    def _block_mass(self, M: np.ndarray) -> np.ndarray:
        """𝕄 = blockdiag(M, …, M), shape (mn, mn)."""
        m, n = self.prediction.control_horizon, self.n
        block = np.zeros((m * n, m * n))
        for i in range(0, m * n, n):  # m slice assignments: cheaper than one fancy index
            block[i : i + n, i : i + n] = M
        return block

    def _reduced_hessian(self, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """P' = Δt⁴ AᵀWA + 𝕄 R 𝕄 (so that P = 𝐌 P' 𝐌, eq. 21) and 𝕄."""
        block = self._block_mass(M)
        return self._tracking_hessian + block @ self._input_hessian @ block, block

    def _state(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        return as_vector(q, "q", self.n), as_vector(dq, "dq", self.n)

    # ---- the controller interface --------------------------------------------------------

    def __call__(
        self, t: float, q: npt.ArrayLike, dq: npt.ArrayLike, reference: Reference
    ) -> np.ndarray:
        """τ(k) of eq. (27) for the state at time t.

        Args:
            t: time of step k [s].
            q: bending angles q(k), shape (n,), [rad].
            dq: bending rates q̇(k), shape (n,), [rad/s].
            reference: t -> q_d(t), shape (n,), [rad]; sampled at t + jΔt, j = 1..p.

        Returns:
            The input τ(k), shape (n,), [N·m].

        Raises:
            ControllerError: the reference returned a wrong shape or a non-finite value.
            SolverError: P' is not positive definite (the model's M(q) is not).
        """
        if self._law is not None:
            qv, dqv = as_vectors((q, dq), ("q", "dq"), self.n)
            desired = reference_samples(
                reference, as_real(t, "t"), self.dt, self.prediction.horizon, self.n
            )
            status, tau, objective = self._law.step(qv, dqv, desired)
            if status == 0:
                self.last_objective = objective
                self._last_state = (qv, dqv)
                result: np.ndarray = tau
                return result
            # a failed compiled step: the NumPy step raises its error (or has none)
        return self._numpy_step(t, q, dq, reference)

    def _numpy_step(
        self, t: float, q: npt.ArrayLike, dq: npt.ArrayLike, reference: Reference
    ) -> np.ndarray:
        """τ(k) by NumPy and LAPACK (the reference of the compiled step)."""
        M, h, qv, dqv, d = self._step_terms(t, q, dq, reference)
        hessian, block = self._reduced_hessian(M)
        rhs = self._tracking_gain @ d - block @ (self._input_bias @ h)
        acc = _solve_positive_definite(hessian, rhs)  # predicted accelerations 𝐌(T* − H)
        inputs = (acc.reshape(self.prediction.control_horizon, self.n) @ M + h).reshape(-1)
        self._record(acc, inputs, d, qv, dqv)  # inputs is T*, eq. (25)
        return inputs[: self.n].copy()

    def _step_terms(
        self, t: float, q: npt.ArrayLike, dq: npt.ArrayLike, reference: Reference
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """M(q), h(q, q̇), q, q̇ and d = Q_d − I_a q − I_b q̇ (shape (pn,)) of step k.

        In acceleration form E = d + Δt² A𝐌H (eq. 24) is implicit. Shared with
        :class:`~softmpc.controllers.constrained_mpc.ConstrainedMPC`.
        """
        pred = self.prediction
        M, h = self.model.mass_matrix_and_bias(q, dq)  # validates q and dq
        qv, dqv = np.array(q, dtype=float), np.array(dq, dtype=float)
        desired = reference_samples(reference, as_real(t, "t"), self.dt, pred.horizon, self.n)
        d = (desired - pred.free_response(qv, dqv)).reshape(-1)
        return M, h, qv, dqv, d

    def _record(
        self, acc: np.ndarray, inputs: np.ndarray, d: np.ndarray, qv: np.ndarray, dqv: np.ndarray
    ) -> None:
        """Store objective (16) of the inputs T (mn,) with accelerations 𝐌(T − H) (mn,)."""
        tracking = self._psi_q_acc @ acc - self.psi_q @ d
        effort = self.psi_tau @ inputs
        self.last_objective = float(tracking @ tracking + effort @ effort)
        self._last_state = (qv, dqv)

    def reset(self) -> None:
        """Forget the last step (the law itself has no internal state)."""
        self.last_objective = None
        self._last_state = None

    def update_model(self, model: DynamicsModel) -> None:
        """Predict with ``model`` from the next step on (e.g. the estimator's adapted arm).

        Nothing the controller precomputes depends on its model (the Taylor matrices and
        the weights do not), so the updated controller is the one built on ``model``.

        Raises:
            SoftMPCTypeError: not a dynamics model.
            ShapeError: a model with another number of coordinates.
        """
        self.model = dynamics_model(model, self.n, "model")
        self._law = self._compiled_law()

    # ---- the compiled loop ---------------------------------------------------------------

    def loop_law(self, reference: Reference, times: np.ndarray, n: int) -> LoopLaw | None:
        """The compiled law and its reference rows for :func:`softmpc.simulate`'s compiled
        loop at the step times ``times`` [s] (q_d(t_k + jΔt), j = 1..p, row k), or None when
        it cannot take it (no core, or a reference sample that is not a finite (n,) vector)."""
        if self._law is None or n != self.n:
            return None
        pred = self.prediction
        offsets = np.array([self.dt * j for j in range(1, pred.horizon + 1)])
        rows = grid_samples(reference, times[:, None] + offsets, self.n)
        if rows is None:
            return None
        return LoopLaw(
            self._law, rows.reshape(times.shape[0], -1), self._loop_finished, objective=True
        )

    def _loop_finished(self, q: np.ndarray, dq: np.ndarray, objective: float) -> None:
        """The state the compiled loop's last step left: its (q, q̇) and objective."""
        self.last_objective = objective
        self._last_state = (q, dq)

    # ---- analysis ------------------------------------------------------------------------

    def gain(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """k_mpc of eq. (28) at a state, shape (n, pn), so that τ(k) = k_mpc E (eq. 27).

        k_mpc = I_e P⁻¹ (Ψ_q Δt² A𝐌)ᵀ Ψ_q, computed as M [P'⁻¹ Δt² AᵀW]₀ (first block row).
        It depends on q only (through M), but dq is taken for the model's interface.
        """
        qv, dqv = self._state(q, dq)
        M, _ = self.model.mass_matrix_and_bias(qv, dqv)
        hessian, _ = self._reduced_hessian(M)
        first = _solve_positive_definite(hessian, self._tracking_gain)[: self.n]
        result: np.ndarray = M @ first
        return result

    @property
    def last_gain(self) -> np.ndarray | None:
        """k_mpc (eq. 28) at the state of the last step, shape (n, pn), or None."""
        if self._last_state is None:
            return None
        return self.gain(*self._last_state)

    def stability_eigenvalues(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """Eigenvalues of the symmetric part of M⁻¹ k_mpc I_b (eq. 48, erratum 7), ascending.

        M⁻¹ k_mpc I_b (n × n, [1/s]) is not symmetric; its symmetric part S = (X + Xᵀ)/2
        gives the quadratic form x₂ᵀ X x₂ = x₂ᵀ S x₂ that eq. (46) needs, so λ_min(S) > 0 is
        the meaningful reading of eq. (48). See docs/control.md for what it does not prove.

        Returns:
            Real eigenvalues of S, shape (n,), ascending, [1/s].
        """
        qv, dqv = self._state(q, dq)
        M, _ = self.model.mass_matrix_and_bias(qv, dqv)
        hessian, _ = self._reduced_hessian(M)
        # M⁻¹ k_mpc = [P'⁻¹ Δt² AᵀW]₀, so no inverse of M is needed.
        x = (
            _solve_positive_definite(hessian, self._tracking_gain)[: self.n]
            @ self.prediction.velocity
        )
        return np.linalg.eigvalsh(0.5 * (x + x.T))

    def predict(self, q: npt.ArrayLike, dq: npt.ArrayLike, inputs: npt.ArrayLike) -> np.ndarray:
        """The controller's prediction Q(k+1|k), eqs. (7) and (13), for given inputs.

        Args:
            q: bending angles q(k), shape (n,), [rad].
            dq: bending rates q̇(k), shape (n,), [rad/s].
            inputs: T = τ(k+j|k), j = 0..m-1, shape (m, n), [N·m].

        Returns:
            q(k+i|k), i = 1..p, shape (p, n), [rad], with M and h frozen at (q, dq).
        """
        qv, dqv = self._state(q, dq)
        torques = as_matrix(inputs, "inputs", (self.prediction.control_horizon, self.n))
        M, h = self.model.mass_matrix_and_bias(qv, dqv)
        ddq = np.linalg.solve(M, (torques - h).T).T
        return self.prediction.predict(qv, dqv, ddq)

    def __repr__(self) -> str:
        pred = self.prediction
        return (
            f"AnalyticMPC(n={self.n}, dt={self.dt}, horizon={pred.horizon}, "
            f"control_horizon={pred.control_horizon})"
        )


CONTROLLERS.add(
    "mpc",
    label="MPC",
    color="tab:blue",
    controller=AnalyticMPC,
    limits="clip",
    tags=("paper", "model-based"),
    description="the paper's analytic MPC, eqs. (6)-(29), weights of eq. (51), clipped to limits",
)


def _solve_positive_definite(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x = matrix⁻¹ rhs by Cholesky (LAPACK dposv: no wrapper overhead for tiny systems).

    Raises:
        SolverError: the matrix is not positive definite (M(q) of the model is not).
    """
    _, x, info = dposv(matrix, rhs)
    if info != 0:
        raise SolverError(
            f"the MPC Hessian P' must be positive definite, Cholesky failed (LAPACK info {info})"
        )
    result: np.ndarray = x
    return result


def _weight_matrix(value: npt.ArrayLike, name: str, blocks: int, n: int, per: str) -> np.ndarray:
    """A weight of eq. (16) as a (blocks·n)² matrix, from per-block weights or a full matrix.

    Raises:
        SoftMPCTypeError, ShapeError, NonFiniteError, InvalidParameterError.
    """
    size = blocks * n
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SoftMPCTypeError(
            f"{name} must be numeric, got {type(value).__name__} {value!r}"
        ) from exc
    if arr.ndim == 1 and arr.shape[0] == blocks:
        weights = as_vector(arr, name, blocks)
        if np.any(weights <= 0.0):
            raise InvalidParameterError(f"{name} entries must be > 0, got {weights.tolist()}")
        return np.kron(np.diag(weights), np.eye(n))
    if arr.ndim == 2 and arr.shape == (size, size):
        matrix = as_matrix(arr, name, (size, size))
        if not np.allclose(matrix, matrix.T, rtol=1e-12, atol=1e-12 * np.abs(matrix).max()):
            raise InvalidParameterError(f"{name} must be a symmetric matrix, got {matrix.tolist()}")
        smallest = np.linalg.eigvalsh(matrix)[0]
        if smallest <= 0.0:
            raise InvalidParameterError(
                f"{name} must be positive definite, got smallest eigenvalue {smallest:.6g}"
            )
        return matrix
    raise ShapeError(
        f"{name} must have one weight per {per}, shape ({blocks},), or be a ({size}, {size}) "
        f"matrix, got shape {arr.shape}"
    )
