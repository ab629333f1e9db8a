"""The bench's hybrid robot: forward dynamics of a Panda carrying the paper's finger.

One evaluation of :meth:`~softmpc.model.hybrid.HybridRobot.forward` (validated input,
the compiled core when installed) against its floor, Pinocchio's bare ``crba`` + ``rnea``
on the combined rigid model (7 + 2 Panda joints and the finger's 8 RPPR joints) at the
same ξ, and the NumPy path for scale.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc.bench.settings import BenchSettings
from softmpc.bench.timing import time_call

__all__ = ["HYBRID_PLACEMENT", "bench_hybrid", "hybrid_rows"]

HYBRID_PLACEMENT = ([0.0, 0.0, 0.01], [np.pi / 2, 0.0, 0.0])
"""The finger's base in the Panda's hand frame (xyz [m], rpy [rad]): pointing along the
hand's +z, out of the flange."""


def _state(n_rigid: int, neutral: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A moving state: every joint off its neutral value, every rate non-zero."""
    k = np.arange(neutral.shape[0])
    q = neutral + 0.3 * np.cos(k)
    dq = 0.5 * np.sin(k + 1.0)
    tau = np.zeros_like(q)
    tau[n_rigid:] = 0.01
    return q, dq, tau


def bench_hybrid(settings: BenchSettings) -> dict[str, Any]:
    """Per-call figures of the Panda + finger model.

    Returns:
        ``{"forward", "forward_numpy", "bare", "n", "joints", "backend",
        "forward_over_bare"}``: the :func:`~softmpc.bench.timing.time_call` figures of
        ``forward`` (default backend), ``forward`` on NumPy and the bare ``crba`` +
        ``rnea``; the dimension of q; the combined model's joints; the default backend's
        name; and the ratio of the first to the last.
    """
    import pinocchio as pin

    from softmpc.model.arm import PAPER_ARM
    from softmpc.model.hybrid import HybridRobot

    robot = HybridRobot("panda", "panda_hand", PAPER_ARM, HYBRID_PLACEMENT)
    reference = HybridRobot("panda", "panda_hand", PAPER_ARM, HYBRID_PLACEMENT, backend="numpy")
    q, dq, tau = _state(robot.n_rigid, robot.neutral())
    xi, dxi, acc, _ = robot.layout.all_terms(q, dq)
    model, data = robot.model, robot.model.createData()

    def bare() -> None:
        pin.crba(model, data, xi)
        pin.rnea(model, data, xi, dxi, acc)

    def timed(fn: Any) -> dict[str, Any]:
        return time_call(fn, settings.repeats, settings.min_loop_time)

    forward = timed(lambda: robot.forward(q, dq, tau))
    floor = timed(bare)
    return {
        "forward": forward,
        "forward_numpy": timed(lambda: reference.forward(q, dq, tau)),
        "bare": floor,
        "n": robot.n,
        "joints": int(model.njoints - 1),
        "backend": robot.backend.name,
        "forward_over_bare": forward["median_s"] / floor["median_s"],
    }


def hybrid_rows(results: dict[str, Any]) -> list[str]:
    """The bench table's rows of :func:`bench_hybrid`."""
    h = results["hybrid"]
    us = 1e6
    return [
        f"| Panda + finger, Pinocchio crba + rnea | {us * h['bare']['median_s']:.2f} µs | "
        f"bare calls on the combined model ({h['n']} coordinates, {h['joints']} joints) |",
        f"| Panda + finger, HybridRobot.forward | {us * h['forward']['median_s']:.2f} µs | "
        f"{h['backend']} backend; {h['forward_over_bare']:.2f}x the bare calls |",
        f"| Panda + finger, HybridRobot.forward, backend='numpy' | "
        f"{us * h['forward_numpy']['median_s']:.2f} µs | the NumPy reference |",
    ]
