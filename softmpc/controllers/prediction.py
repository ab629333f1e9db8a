"""The Taylor prediction model of the paper's MPC, eqs. (7)-(12), shared by predictive controllers.

Over a prediction horizon of p control periods Δt, with inputs decided for the first m of
them (the control horizon, m ≤ p), the predicted bending angles stack as eq. (7):

    Q(k+1|k) = I_a q(k) + I_b q̇(k) + Δt² A Q̈(k)

with I_a = [I, …, I]ᵀ (pn × n, eq. 10), I_b = [I, 2I, …, pI]ᵀ Δt (pn × n, eq. 11) and
Q̈(k) = [q̈(k), …, q̈(k+m-1)] (mn). With the acceleration constant over each period,
q(k+i) = q + iΔt q̇ + Δt² Σ_j (2(i-j)-1)/2 q̈(k+j) exactly, which is eq. (12) with the Δt²
factor the printed equation lacks (docs/paper-notes.md, item 4). Beyond the control horizon the last
input block is held, so q̈(k+j) = q̈(k+m-1) for j ≥ m and the last block column of A
collects Σ_{j≥m-1} (2(i-j)-1)/2 = (i-m+1)²/2. For p = m this is the printed eq. (12); for
p > m the printed matrix instead drops the accelerations after the control horizon (its last
column reads (2(i-m)+1)/2 below row m), i.e. it assumes q̈ = 0 there.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_matrix, as_vector, positive, positive_int
from softmpc.controllers.base import Reference
from softmpc.errors import (
    ControllerError,
    InvalidParameterError,
    NonFiniteError,
    ShapeError,
    SoftMPCTypeError,
)

__all__ = [
    "DynamicsModel",
    "TaylorPrediction",
    "acceleration_coefficients",
    "dynamics_model",
    "reference_samples",
]


@runtime_checkable
class DynamicsModel(Protocol):
    """What a predictive controller needs of its model (:class:`~softmpc.CurvatureDynamics`).

    ``mass_matrix_and_bias`` is also where q and q̇ are validated (shape (n,), finite): the
    controllers pass the state to it first and do not check it a second time.
    """

    n: int

    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """M(q), shape (n, n), [kg·m²], and h(q, q̇), shape (n,), [N·m], of eq. (2)."""
        ...


def dynamics_model(model: object, n: int | None = None, name: str = "dyn") -> DynamicsModel:
    """``model`` checked as a controller's model: a :class:`DynamicsModel` (with ``n``
    coordinates when ``n`` is given, as a controller's :meth:`update_model` needs).

    Raises:
        SoftMPCTypeError: not a dynamics model.
        ShapeError: a model of another size than ``n``.
    """
    # The protocol's check, without isinstance's cost on a runtime protocol (~10 µs: an
    # update_model may run every control period).
    if not (hasattr(model, "n") and callable(getattr(model, "mass_matrix_and_bias", None))):
        raise SoftMPCTypeError(
            f"{name} must be a CurvatureDynamics (with n and mass_matrix_and_bias), "
            f"got {type(model).__name__}"
        )
    if n is not None and int(model.n) != n:
        raise ShapeError(
            f"{name} must have the controller's {n} coordinates, got a model with {model.n}"
        )
    return model  # type: ignore[return-value]  # it has the protocol's members


def acceleration_coefficients(horizon: int, control_horizon: int) -> np.ndarray:
    """The scalar coefficients of A in eq. (12), with the last input held beyond m.

    Args:
        horizon: prediction horizon p (≥ 1).
        control_horizon: control horizon m (1 ≤ m ≤ p).

    Returns:
        a, shape (p, m): q(k+i|k) gets Δt² a[i-1, j] q̈(k+j). a[i-1, j] = (2(i-j)-1)/2 for
        j < min(i, m-1) and a[i-1, m-1] = max(i-m+1, 0)²/2 (the held last input).
    """
    p, m = _horizons(horizon, control_horizon)
    i = np.arange(1, p + 1)[:, None]
    j = np.arange(m)[None, :]
    coeff = np.where(j < i, (2 * (i - j) - 1) / 2.0, 0.0)
    coeff[:, m - 1] = np.maximum(i[:, 0] - m + 1, 0) ** 2 / 2.0
    return coeff


class TaylorPrediction:
    """The stacked prediction matrices of eqs. (7)-(12) for n bending angles.

    Args:
        n: number of segments (dimension of q).
        dt: control period Δt [s].
        horizon: prediction horizon p (≥ 1).
        control_horizon: control horizon m (1 ≤ m ≤ p).

    Attributes:
        n, dt, horizon, control_horizon: as given.
        coefficients: the scalar A of eq. (12) with the held last input, shape (p, m).
        position: I_a of eq. (10), shape (pn, n).
        velocity: I_b of eq. (11) including Δt, shape (pn, n), [s].
        acceleration: Δt² A ⊗ I_n (eq. 12 with erratum 4), shape (pn, mn), [s²].
    """

    def __init__(self, n: int, dt: float, horizon: int, control_horizon: int) -> None:
        self.n = positive_int(n, "n")
        self.dt = positive(dt, "dt", "s")
        self.horizon, self.control_horizon = _horizons(horizon, control_horizon)
        p, eye = self.horizon, np.eye(self.n)
        self.steps = np.arange(1, p + 1, dtype=float)
        self._step_times = self.steps * self.dt  # i Δt, i = 1..p [s]
        self.coefficients = acceleration_coefficients(p, self.control_horizon)
        self.position = np.kron(np.ones((p, 1)), eye)
        self.velocity = np.kron(self.steps[:, None] * self.dt, eye)
        self.acceleration = np.kron(self.coefficients * self.dt**2, eye)

    def free_response(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """I_a q + I_b q̇: the prediction at zero acceleration, shape (p, n), [rad]."""
        result: np.ndarray = q + np.multiply.outer(self._step_times, dq)
        return result

    def predict(self, q: npt.ArrayLike, dq: npt.ArrayLike, ddq: npt.ArrayLike) -> np.ndarray:
        """Q(k+1|k) of eq. (7) for given accelerations.

        Args:
            q: bending angles q(k), shape (n,), [rad].
            dq: bending rates q̇(k), shape (n,), [rad/s].
            ddq: accelerations q̈(k+j), j = 0..m-1, shape (m, n), [rad/s²].

        Returns:
            q(k+i|k), i = 1..p, shape (p, n), [rad].
        """
        qv = as_vector(q, "q", self.n)
        dqv = as_vector(dq, "dq", self.n)
        acc = as_matrix(ddq, "ddq", (self.control_horizon, self.n))
        forced = (self.acceleration @ acc.reshape(-1)).reshape(self.horizon, self.n)
        return self.free_response(qv, dqv) + forced


def reference_samples(
    reference: Reference, t: float, dt: float, horizon: int, n: int
) -> np.ndarray:
    """The future references q_d(t + jΔt), j = 1..p (eq. 19 with erratum 6), shape (p, n).

    Raises:
        ControllerError: the reference returned a value of the wrong shape or non-finite.
    """
    times = [t + dt * j for j in range(1, horizon + 1)]  # floats: no NumPy scalar per call
    try:
        rows = np.array([reference(tj) for tj in times], dtype=float)
    except (TypeError, ValueError):
        rows = np.empty(0)  # ragged or non-numeric: the per-sample check below names it
    if rows.shape == (horizon, n) and np.isfinite(rows).all():
        return rows
    for tj in times:
        try:
            as_vector(reference(float(tj)), "reference(t)", n)
        except (ShapeError, NonFiniteError, SoftMPCTypeError) as exc:
            raise ControllerError(f"reference at t = {tj:.6g} s: {exc}") from exc
    raise ControllerError(f"reference returned inconsistent values over t = {times} s")


def _horizons(horizon: int, control_horizon: int) -> tuple[int, int]:
    p = positive_int(horizon, "horizon")
    m = positive_int(control_horizon, "control_horizon")
    if m > p:
        raise InvalidParameterError(
            f"control_horizon must be <= horizon (m <= p), got m = {m} and p = {p}"
        )
    return p, m
