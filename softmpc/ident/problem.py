"""The least-squares problem of a fit: residuals r(θ) and their Jacobian ∂r/∂θ.

r(θ) stacks q_model(t_k; θ) − q_measured(t_k) [rad] over every sample and segment of
every training stretch (each simulated from its own measured initial state: with multiple
shooting a record is cut into stretches of a few seconds). The Jacobian is by forward
differences in θ (log space for positive parameters, so the step is a relative change of
the value), one simulation per parameter; its columns may run in worker processes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from softmpc.ident.data import Record
from softmpc.ident.parameters import Parametrisation
from softmpc.ident.replay import DIVERGED_RESIDUAL, simulate_record

__all__ = ["DIFFERENCE_STEP", "Problem", "shooting_stretches"]

DIFFERENCE_STEP = 1e-4
"""The forward-difference step in θ (a relative change of 1e-4 of a positive value;
1e-4 s of delay). The integrator's error control keeps the simulated curvature to 1e-8 rad,
so the step is far above the simulation's own noise and far below the curvature scale."""


def shooting_stretches(records: Sequence[Record], every: float | None) -> list[Record]:
    """The records cut into stretches of about ``every`` seconds (None: not cut)."""
    if every is None:
        return list(records)
    stretches = []
    for record in records:
        size = max(round(every / record.period), 3)
        starts = list(range(0, record.t.shape[0] - 1, size))
        for a in starts:
            b = min(a + size + 1, record.t.shape[0])
            if b - a >= 3:
                stretches.append(record.part(a, b))
    return stretches


@dataclass
class Problem:
    """r(θ) for a parametrisation and the training stretches.

    Attributes:
        parametrisation: θ ↔ arm.
        stretches: the training data, each simulated from its first measured state.
        backend: the dynamics backend of the simulations.
    """

    parametrisation: Parametrisation
    stretches: list[Record]
    backend: str = "auto"

    @property
    def size(self) -> int:
        """The number of residuals m."""
        return sum(s.q.size for s in self.stretches)

    def simulations(self, theta: np.ndarray) -> list[np.ndarray | None]:
        """The model's curvature on every stretch (None where it diverged)."""
        arm, offset, delay = self.parametrisation.build(theta)
        return [simulate_record(arm, s, offset, delay, self.backend) for s in self.stretches]

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """r(θ), shape (m,), [rad]."""
        parts = []
        for record, q in zip(self.stretches, self.simulations(theta), strict=True):
            if q is None:
                parts.append(np.full(record.q.size, DIVERGED_RESIDUAL))
            else:
                parts.append((q - record.q).ravel())
        return np.concatenate(parts)

    def jacobian(
        self,
        theta: np.ndarray,
        r0: np.ndarray,
        upper: np.ndarray,
        executor: Executor | None = None,
    ) -> np.ndarray:
        """∂r/∂θ at θ by forward differences (a backward step at an upper bound), (m, p)."""
        steps = np.where(theta + DIFFERENCE_STEP > upper, -DIFFERENCE_STEP, DIFFERENCE_STEP)
        shifted = []
        for j, h in enumerate(steps):
            trial = theta.copy()
            trial[j] += h
            shifted.append(trial)
        run: Callable[[np.ndarray], np.ndarray] = self.residuals
        columns = (
            list(executor.map(_residuals_in_worker, shifted)) if executor else map(run, shifted)
        )
        return np.column_stack([(r - r0) / h for r, h in zip(columns, steps, strict=True)])


_WORKER_PROBLEM: Problem | None = None


def set_worker_problem(problem: Problem) -> None:
    """Process-pool initializer: the problem the worker's tasks evaluate."""
    global _WORKER_PROBLEM
    _WORKER_PROBLEM = problem


def _residuals_in_worker(theta: np.ndarray) -> np.ndarray:
    assert _WORKER_PROBLEM is not None  # set by the pool's initializer
    return _WORKER_PROBLEM.residuals(theta)
