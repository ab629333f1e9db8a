"""The motion of a result as the viewer plays it: validated, and resampled to a frame rate.

Both the HTML replay (:mod:`softmpc.viz.replay`) and the live viewer
(:mod:`softmpc.viz.live`) read a result through :class:`ReplayTrajectory`, so a result is
checked once, the same way, whichever shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from softmpc._validation import as_matrix, as_vector
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.arm import SoftArm

__all__ = ["ReplayTrajectory"]


@dataclass(frozen=True)
class ReplayTrajectory:
    """The validated motion of a result: times, bending angles and (optionally) reference.

    Attributes:
        t: sample times, strictly increasing, shape (N+1,), [s].
        q: bending angles, shape (N+1, n), [rad].
        q_ref: reference bending angles, shape (N+1, n), [rad], or None.
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None

    @classmethod
    def from_result(cls, result: Any, arm: SoftArm) -> ReplayTrajectory:
        """Read ``result.t``, ``result.q`` and (if present) ``result.q_ref``.

        Args:
            result: a :class:`~softmpc.sim.result.SimulationResult` or any object with the
                attributes ``t`` (N+1,) and ``q`` (N+1, n), and optionally ``q_ref``.
            arm: the arm the result belongs to (fixes n).

        Raises:
            SoftMPCTypeError: ``result`` lacks ``t`` or ``q``.
            ShapeError: an array has the wrong shape for the arm.
            InvalidParameterError: fewer than two samples, or ``t`` not strictly increasing.
        """
        for name in ("t", "q"):
            if not hasattr(result, name):
                raise SoftMPCTypeError(
                    f"result must have attribute {name!r} (a SimulationResult), "
                    f"got {type(result).__name__}"
                )
        t = as_vector(result.t, "result.t")
        if t.shape[0] < 2:
            raise InvalidParameterError(
                f"result.t must hold at least 2 samples to replay, got {t.shape[0]}"
            )
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise InvalidParameterError(
                f"result.t must be strictly increasing, got t[{k}]={t[k]!r} and "
                f"t[{k + 1}]={t[k + 1]!r}"
            )
        shape = (t.shape[0], arm.n_segments)
        q = as_matrix(result.q, "result.q", shape)
        q_ref_raw = getattr(result, "q_ref", None)
        q_ref = None if q_ref_raw is None else as_matrix(q_ref_raw, "result.q_ref", shape)
        return cls(t=t, q=q, q_ref=q_ref)

    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0])

    def resampled(self, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Evenly spaced frames spanning the whole result, about ``fps`` per second.

        The frame spacing is duration / (m - 1) with m = ceil(duration·fps) + 1, so the
        first and last frames are the first and last samples and the spacing is at most
        1/fps (exactly 1/fps when duration·fps is an integer).

        Returns:
            (times (m,) [s], q (m, n) [rad], q_ref (m, n) [rad] or None), by linear
            interpolation of the samples.
        """
        m = math.ceil(self.duration * fps - 1e-9) + 1
        times = np.linspace(self.t[0], self.t[-1], max(m, 2))

        def interp(values: np.ndarray) -> np.ndarray:
            return np.column_stack(
                [np.interp(times, self.t, values[:, i]) for i in range(values.shape[1])]
            )

        q_ref = None if self.q_ref is None else interp(self.q_ref)
        return times, interp(self.q), q_ref
