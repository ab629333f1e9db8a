"""Open-loop test controllers shared by the simulation tests."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


class ConstantTorque:
    """τ = tau for every call."""

    def __init__(self, tau: npt.ArrayLike) -> None:
        self.tau = np.asarray(tau, dtype=float)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return self.tau.copy()

    def reset(self) -> None:
        pass
