"""The interface every controller implements.

A controller is called once per control period as ``controller(t, q, dq, reference)`` and
returns the input τ, which the simulation holds for that period (zero-order hold).
``reference`` is a callable ``t -> q_d`` (shape (n,)), so predictive controllers can look
ahead. ``reset()`` clears internal state (integrators, warm starts) before a new run.

Three members are optional; a controller without one has its default, and every loop and
wrapper reads them through the functions of this module, which state the defaults:

- ``dt``: the control period [s] it was built for, which the loop must run at
  (:func:`controller_dt`; default None: any period);
- ``last_objective``: the value of the objective it minimised at its last step, which
  :func:`softmpc.simulate` records (:func:`objective_of`; default None: it minimises
  nothing, or has not stepped yet);
- ``uses_actuator_state``: True when it is called as ``controller(t, q, dq, reference,
  z=z)`` with the actuator's state z too, the chamber pressures a sensor gives
  (:func:`uses_actuator_state`; default False).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector
from softmpc.errors import ControllerError, NonFiniteError, ShapeError, SoftMPCTypeError

__all__ = [
    "Controller",
    "Reference",
    "controller_dt",
    "objective_of",
    "reference_samples",
    "update_inner_model",
    "uses_actuator_state",
]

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


def controller_dt(controller: object) -> float | None:
    """The control period [s] ``controller`` was built for (its optional ``dt``), or None
    when it has none (it runs at any period)."""
    value: float | None = getattr(controller, "dt", None)
    return value


def objective_of(controller: object) -> float | None:
    """The objective ``controller`` minimised at its last step (its optional
    ``last_objective``), or None when it has none (it minimises nothing)."""
    value: float | None = getattr(controller, "last_objective", None)
    return value


def uses_actuator_state(controller: object) -> bool:
    """Whether ``controller`` is called with ``z=`` the actuator's state too (its optional
    ``uses_actuator_state``; False when it has none)."""
    return bool(getattr(controller, "uses_actuator_state", False))


def reference_samples(reference: Reference, times: np.ndarray, n: int) -> np.ndarray:
    """q_d at ``times`` [s], shape (len(times), n) [rad]: a predictive controller's look-ahead.

    A reference with ``samples(times)`` (:mod:`softmpc.references`) gives them at once,
    any other is called at each time.

    Raises:
        ControllerError: a sample is not a finite vector of n values (naming its time).
    """
    sampler = getattr(reference, "samples", None)
    try:
        if sampler is not None:
            stacked = np.asarray(sampler(times), dtype=float)
        else:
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
