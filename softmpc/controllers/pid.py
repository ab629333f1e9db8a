"""The paper's PID baseline (Table II), in discrete time at the control period.

With the error e_k = q_d(t_k) − q_k at control step k (per segment):

    I_k = I_{k−1} + e_k Δt            (I_{−1} = 0: rectangle rule, current error included)
    d_k = (e_k − e_{k−1}) / Δt        (d_0 = 0: no derivative on the first call)
    τ_k = K_p e_k + K_i I_k + K_d d_k

Table II uses K_p = 4, K_i = 1, K_d = 0 on each segment. Optional output limits clip τ to
[τ_min, τ_max]; then anti-windup by conditional integration
(:func:`~softmpc.controllers.saturation.integrate_within`): where the unclipped τ_k is at
or beyond a limit and e_k pushes it further out, the integral keeps I_{k−1}. Limits are off
by default, so the default PID is exactly Table II.

Compiled law: :func:`softmpc.simulate` runs the PID inside its compiled loop when the core
is installed (``PidLaw`` of ``softmpc/model/_core/controllers.hpp``, the same arithmetic;
``compiled=False`` keeps the loop in Python). A call of the controller itself is this
module's NumPy step, the law's reference.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_array, as_vector, positive
from softmpc.controllers.base import Reference
from softmpc.controllers.compiled import LoopLaw, grid_samples
from softmpc.controllers.registry import CONTROLLERS
from softmpc.controllers.saturation import integrate_within
from softmpc.errors import ControllerError, InvalidParameterError, NonFiniteError, ShapeError

__all__ = ["PID", "TABLE_II_KD", "TABLE_II_KI", "TABLE_II_KP"]

TABLE_II_KP = 4.0
"""The paper's proportional gain K_p (Table II) [N·m/rad]."""

TABLE_II_KI = 1.0
"""The paper's integral gain K_i (Table II) [N·m/(rad·s)]."""

TABLE_II_KD = 0.0
"""The paper's derivative gain K_d (Table II) [N·m·s/rad]."""


def _gains(value: npt.ArrayLike, name: str) -> np.ndarray:
    """A gain (or limit) as a 1-D float array: a scalar becomes shape (1,)."""
    arr = as_vector(np.atleast_1d(as_array(value, name)), name)
    if arr.shape[0] == 0:
        raise ShapeError(f"{name} must be a scalar or have shape (n,), got shape (0,)")
    return arr


class PID:
    """Independent discrete PID per segment: τ = K_p e + K_i Σ e Δt + K_d Δe/Δt.

    Every argument is keyword-only; the default gains are the paper's Table II.

    Args:
        kp: proportional gain [N·m/rad], scalar or shape (n,), >= 0.
        ki: integral gain [N·m/(rad·s)], scalar or shape (n,), >= 0.
        kd: derivative gain [N·m·s/rad], scalar or shape (n,), >= 0.
        dt: control period Δt [s], > 0; must equal the simulation's control period.
        tau_min: lower output limit [N·m], scalar or shape (n,), or None for none.
        tau_max: upper output limit [N·m], scalar or shape (n,), or None for none.
        compiled: whether :func:`softmpc.simulate` may run the PID in its compiled loop
            (module docstring).

    Attributes:
        dt: the control period [s].
        last_objective: always None (PID minimises nothing).

    Raises:
        InvalidParameterError: a gain is negative, dt <= 0, or tau_min >= tau_max.
        NonFiniteError: a gain or limit is not finite.
        SoftMPCTypeError: a gain or limit is not numeric.
    """

    last_objective: float | None = None

    def __init__(
        self,
        *,
        kp: npt.ArrayLike = TABLE_II_KP,
        ki: npt.ArrayLike = TABLE_II_KI,
        kd: npt.ArrayLike = TABLE_II_KD,
        dt: float = 1e-3,
        tau_min: npt.ArrayLike | None = None,
        tau_max: npt.ArrayLike | None = None,
        compiled: bool = True,
    ) -> None:
        self._compiled = bool(compiled)
        self.kp = _gains(kp, "kp")
        self.ki = _gains(ki, "ki")
        self.kd = _gains(kd, "kd")
        for name, gain in (("kp", self.kp), ("ki", self.ki), ("kd", self.kd)):
            if np.any(gain < 0.0):
                raise InvalidParameterError(f"{name} must be >= 0, got {gain.tolist()}")
        self.dt = positive(dt, "dt", "s")
        self.tau_min = None if tau_min is None else _gains(tau_min, "tau_min")
        self.tau_max = None if tau_max is None else _gains(tau_max, "tau_max")
        if self.tau_min is not None and self.tau_max is not None:
            try:
                ok = bool(np.all(self.tau_min < self.tau_max))
            except ValueError as exc:  # lengths that do not broadcast
                raise ShapeError(
                    f"tau_min and tau_max must have matching shapes, got "
                    f"{self.tau_min.shape} and {self.tau_max.shape}"
                ) from exc
            if not ok:
                raise InvalidParameterError(
                    f"tau_min must be < tau_max, got tau_min = {self.tau_min.tolist()} "
                    f"and tau_max = {self.tau_max.tolist()} [N·m]"
                )
        self.last_objective = None
        self.reset()

    def reset(self) -> None:
        """Clear the integral and the previous error before a new run."""
        self._integral: np.ndarray | None = None
        self._previous_error: np.ndarray | None = None

    @property
    def integral(self) -> np.ndarray | None:
        """The running integral I_k of the error [rad·s], or None before the first call."""
        return None if self._integral is None else self._integral.copy()

    def _check_size(self, n: int) -> None:
        arrays = [("kp", self.kp), ("ki", self.ki), ("kd", self.kd)]
        arrays += [
            (name, v)
            for name, v in (("tau_min", self.tau_min), ("tau_max", self.tau_max))
            if v is not None
        ]
        for name, value in arrays:
            if value.shape[0] not in (1, n):
                raise ShapeError(
                    f"{name} must be a scalar or have shape ({n},) for a {n}-segment arm, "
                    f"got {value.shape}"
                )

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        """The PID input τ_k [N·m], shape (n,), for the state (q, dq) at time t [s].

        Raises:
            ShapeError: the gains, dq or the reference do not match q's length.
            NonFiniteError: q or dq is not finite.
            ControllerError: the reference returned a non-finite value.
        """
        qv = as_vector(q, "q")
        n = qv.shape[0]
        as_vector(dq, "dq", n)  # unused by the law, but a NaN rate is a caller's bug
        try:
            q_d = as_vector(reference(t), "reference(t)", n)
        except NonFiniteError as exc:
            raise ControllerError(f"PID: {exc} at t = {t} s") from exc
        error = q_d - qv
        if self._integral is None or self._previous_error is None:
            self._check_size(n)
            integral_before = np.zeros(n)
            derivative = np.zeros(n)
        else:
            integral_before = self._integral
            derivative = (error - self._previous_error) / self.dt
        integral = integral_before + error * self.dt
        if self.tau_min is None and self.tau_max is None:  # Table II as it stands
            tau: np.ndarray = self.kp * error + self.ki * integral + self.kd * derivative
        else:

            def law(integral_value: np.ndarray) -> np.ndarray:
                result: np.ndarray = (
                    self.kp * error + self.ki * integral_value + self.kd * derivative
                )
                return result

            low = -np.inf if self.tau_min is None else self.tau_min
            high = np.inf if self.tau_max is None else self.tau_max
            tau, integral = integrate_within(law, integral_before, integral, error, low, high)
        self._integral = integral
        self._previous_error = error
        return tau

    def loop_law(self, reference: Reference, times: np.ndarray, n: int) -> LoopLaw | None:
        """The compiled law and its reference rows q_d(t_k) for :func:`softmpc.simulate`'s
        compiled loop at the step times ``times`` [s] of an n-segment arm, or None (no core,
        ``compiled=False``, gains of another size, or a reference sample that is not a
        finite (n,) vector)."""
        from softmpc.model.backends import backend_status

        if not self._compiled or not backend_status()[0]:
            return None
        try:
            self._check_size(n)
        except ShapeError:
            return None
        rows = grid_samples(reference, times, n)
        if rows is None:
            return None
        from softmpc.model.backends.compiled import core_law

        limited = self.tau_min is not None or self.tau_max is not None
        low = np.full(n, -np.inf) if self.tau_min is None else self.tau_min
        high = np.full(n, np.inf) if self.tau_max is None else self.tau_max
        law = core_law(
            "pid",
            None,
            **{
                name: np.broadcast_to(value, (n,)).astype(float)
                for name, value in (("kp", self.kp), ("ki", self.ki), ("kd", self.kd))
            },
            dt=self.dt,
            limited=limited,
            low=np.broadcast_to(low, (n,)).astype(float),
            high=np.broadcast_to(high, (n,)).astype(float),
        )

        def finished(q: np.ndarray, dq: np.ndarray, objective: float) -> None:
            del q, dq, objective  # the PID keeps its integral and its last error only
            self._integral = law.integral
            self._previous_error = law.previous_error

        return LoopLaw(law, rows, finished)

    def __repr__(self) -> str:
        def show(v: np.ndarray | None) -> object:
            return None if v is None else (float(v[0]) if v.shape[0] == 1 else v.tolist())

        return (
            f"PID(kp={show(self.kp)}, ki={show(self.ki)}, kd={show(self.kd)}, dt={self.dt}, "
            f"tau_min={show(self.tau_min)}, tau_max={show(self.tau_max)})"
        )


CONTROLLERS.add(
    "pid",
    label="PID",
    color="tab:red",
    controller=PID,
    limits="native",
    takes_model=False,
    tags=("paper",),
    description="the paper's PID baseline (Table II)",
)
