"""A controller that holds one command, for the actuator tests."""

from __future__ import annotations

import numpy as np


class Hold:
    """A controller that holds one command."""

    def __init__(self, u: list[float]) -> None:
        self.u = np.array(u, dtype=float)

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return self.u.copy()
