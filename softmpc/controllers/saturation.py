"""Input limits shared by the limited controllers: parsing, the anti-windup rule, clipping.

:func:`input_limits` turns scalar or per-segment limits into two checked (n,) arrays;
:func:`winding` is the conditional-integration test of anti-windup: an integrator must
hold where the input is at (or beyond) a limit and the error pushes it further out.
:func:`integrate_within` applies it to a law with an integral term and clips the law's
output. Used by :class:`~softmpc.ConstrainedMPC`, :class:`~softmpc.IntegralMPC`,
:class:`~softmpc.ComputedTorque` and :class:`~softmpc.PID`. :class:`Saturated` clips a
controller that knows no limits (the paper's :class:`~softmpc.AnalyticMPC`), as an
actuator would.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_real, as_vector
from softmpc.controllers.base import (
    Controller,
    Reference,
    controller_dt,
    objective_of,
    update_inner_model,
)
from softmpc.errors import InvalidParameterError, ShapeError

__all__ = ["Saturated", "input_limits", "integrate_within", "limited", "winding"]


def input_limits(
    tau_min: npt.ArrayLike, tau_max: npt.ArrayLike, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Box limits on τ as two (n,) arrays, from scalars or per-segment values.

    Args:
        tau_min: lower limit [N·m], a scalar or shape (n,), finite.
        tau_max: upper limit [N·m], a scalar or shape (n,), finite.
        n: number of segments.

    Returns:
        (low, high), each shape (n,), [N·m].

    Raises:
        ShapeError: a limit is neither a scalar nor of shape (n,).
        NonFiniteError, SoftMPCTypeError: a limit is not a finite number.
        InvalidParameterError: tau_min >= tau_max for some segment.
    """
    limits = []
    for name, value in (("tau_min", tau_min), ("tau_max", tau_max)):
        if np.ndim(value) == 0:
            limits.append(np.full(n, as_real(value, name)))
            continue
        shape = np.shape(value)
        if shape != (n,):
            raise ShapeError(
                f"{name} must be a scalar or have shape ({n},) (one limit per segment), "
                f"got shape {shape}"
            )
        limits.append(as_vector(value, name, n))
    low, high = limits
    if np.any(low >= high):
        raise InvalidParameterError(
            f"tau_min must be < tau_max for every segment, got tau_min = {low.tolist()} and "
            f"tau_max = {high.tolist()} [N·m]"
        )
    return low, high


def limited(tau_min: npt.ArrayLike | None, tau_max: npt.ArrayLike | None) -> bool:
    """True if both limits are given, False if neither.

    Raises:
        InvalidParameterError: only one of the two is given.
    """
    if tau_min is None and tau_max is None:
        return False
    if tau_min is None or tau_max is None:
        raise InvalidParameterError(
            f"give both tau_min and tau_max or neither, got tau_min = {tau_min!r} and "
            f"tau_max = {tau_max!r}"
        )
    return True


def winding(tau: np.ndarray, error: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Where an integrator of ``error`` would wind up: τ at a limit, error pushing past it.

    Args:
        tau: the input (before or after clipping), shape (n,), [N·m].
        error: the integrated error q_d − q, shape (n,), [rad].
        low: the lower limits, shape (n,), [N·m].
        high: the upper limits, shape (n,), [N·m].

    Returns:
        Boolean mask, shape (n,): True where the integral must hold its value.
    """
    result: np.ndarray = ((tau >= high) & (error > 0.0)) | ((tau <= low) & (error < 0.0))
    return result


def integrate_within(
    law: Callable[[np.ndarray], np.ndarray],
    before: np.ndarray,
    after: np.ndarray,
    error: np.ndarray,
    low: np.ndarray | float,
    high: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """A law with an integral term, clipped to [low, high] with conditional integration.

    The law's input τ = law(I) is computed with the integral ``after`` (this step's error
    added); where it :func:`winds <winding>`, the integral keeps ``before`` and τ is
    computed again; then τ is clipped.

    Args:
        law: I -> τ, the law at the integral I, shape (n,) -> (n,), [N·m].
        before: the integral before this step's error was added, shape (n,).
        after: the integral with it, shape (n,).
        error: the integrated error, shape (n,), [rad].
        low: the lower limits, shape (n,) or a scalar (−inf: none), [N·m].
        high: the upper limits, shape (n,) or a scalar (+inf: none), [N·m].

    Returns:
        (τ clipped to [low, high], the integral to keep), each shape (n,).
    """
    tau = law(after)
    hold = winding(tau, error, np.asarray(low), np.asarray(high))
    integral = after
    if np.any(hold):
        integral = np.where(hold, before, after)
        tau = law(integral)
    clipped: np.ndarray = np.clip(tau, low, high)
    return clipped, integral


class Saturated:
    """A controller whose output is clipped to [tau_min, tau_max] (no anti-windup).

    For a controller without native limits (the paper's AnalyticMPC): its law is
    computed unaware of the limits and then saturated, as by the actuator.

    Args:
        controller: the inner controller.
        tau_min: lower limit [N·m], a scalar or shape (n,).
        tau_max: upper limit [N·m], a scalar or shape (n,), > tau_min.

    Attributes:
        controller: the inner controller.
        n: number of segments (the inner controller's ``n``, else the limits' length).
        dt: the inner controller's control period [s], or None if it has none.
        tau_min, tau_max: the limits per segment, shape (n,), [N·m].

    Raises:
        ShapeError, NonFiniteError, InvalidParameterError: as :func:`input_limits`.
    """

    def __init__(
        self, controller: Controller, *, tau_min: npt.ArrayLike, tau_max: npt.ArrayLike
    ) -> None:
        self.controller = controller
        self.n = int(getattr(controller, "n", np.size(tau_min)))
        self.tau_min, self.tau_max = input_limits(tau_min, tau_max, self.n)
        self.dt = controller_dt(controller)

    @property
    def last_objective(self) -> float | None:
        """The inner controller's objective at the last step (of its unclipped optimum)."""
        value = objective_of(self.controller)
        return None if value is None else float(value)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        """The inner controller's τ clipped to the limits [N·m], shape (n,)."""
        result: np.ndarray = np.clip(
            self.controller(t, q, dq, reference), self.tau_min, self.tau_max
        )
        return result

    def reset(self) -> None:
        """Reset the inner controller."""
        self.controller.reset()

    def update_model(self, model: object) -> None:
        """Hand ``model`` to the inner controller's ``update_model``.

        Raises:
            SoftMPCTypeError: the inner controller holds no model to update.
        """
        update_inner_model(self.controller, model)

    def __repr__(self) -> str:
        return (
            f"Saturated({self.controller!r}, tau_min={self.tau_min.tolist()}, "
            f"tau_max={self.tau_max.tolist()})"
        )
