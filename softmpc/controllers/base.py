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

__all__ = ["Controller", "Reference"]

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
