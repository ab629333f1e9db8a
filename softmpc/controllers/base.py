"""The interface every controller implements.

A controller is called once per control period as ``controller(t, q, dq, reference)`` and
returns the input τ, which the simulation holds for that period (zero-order hold).
``reference`` is a callable ``t -> q_d`` (shape (n,)), so predictive controllers can look
ahead. ``reset()`` clears internal state (integrators, warm starts) before a new run.

Controllers that minimise an objective expose its value at the last step as
``last_objective`` (None otherwise); :func:`softmpc.simulate` records it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector
from softmpc.errors import ControllerError, NonFiniteError, ShapeError, SoftMPCTypeError

__all__ = ["Controller", "Reference", "reference_samples", "update_inner_model"]

Reference = Callable[[float], npt.ArrayLike]
"""A reference trajectory: time [s] -> desired bending angles q_d, shape (n,), [rad]."""


@runtime_checkable
class Controller(Protocol):
    """A sampled-data controller: ``controller(t, q, dq, reference) -> tau``."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        """The input τ [N·m], shape (n,), for the state at time t [s]."""
        ...

    def reset(self) -> None:
        """Clear internal state before a new run."""
        ...


def reference_samples(reference: Reference, times: np.ndarray, n: int) -> np.ndarray:
    """q_d at ``times`` [s], shape (len(times), n) [rad]: a predictive controller's look-ahead.

    Raises:
        ControllerError: a sample is not a finite vector of n values (naming its time).
    """
    try:
        stacked = np.array([reference(tj) for tj in times.tolist()], dtype=float)
    except (TypeError, ValueError):
        stacked = np.empty(0)  # ragged or non-numeric: the per-sample check below names it
    if stacked.shape == (times.shape[0], n) and np.isfinite(stacked).all():
        return stacked
    rows = []
    for tj in times:
        try:
            rows.append(as_vector(reference(float(tj)), "reference(t)", n))
        except (ShapeError, NonFiniteError, SoftMPCTypeError, TypeError, ValueError) as exc:
            raise ControllerError(f"reference at t = {tj:.6g} s: {exc}") from exc
    return np.stack(rows)


def update_inner_model(controller: object, model: object) -> None:
    """``controller.update_model(model)`` for a wrapper's inner controller.

    Raises:
        SoftMPCTypeError: the controller holds no model to update (no ``update_model``).
    """
    update = getattr(controller, "update_model", None)
    if update is None:
        raise SoftMPCTypeError(
            f"{type(controller).__name__} has no update_model: it holds no model"
        )
    update(model)
