"""Cost of one M(q), h(q, q̇) evaluation of the spatial prototype, against the planar model.

For n = 1, 2, 4 segments (and the spatial arm with every segment elongating), times
``mass_matrix_and_bias`` of SpatialDynamics (NumPy and Pinocchio's Python bindings) and of
CurvatureDynamics on its NumPy backend and on the compiled core, and Pinocchio's CRBA +
RNEA alone on each chain, interleaved in rounds so that the machine's load hits all alike;
prints the median per call, the ratios to the planar NumPy backend, and the load average
before and after. docs/model.md, section 11:

    OPENBLAS_NUM_THREADS=1 python scripts/tools/spatial_timing.py
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

import softmpc
from softmpc.model.backends import backend_status

CALLS = 300  # per round
ROUNDS = 7


def per_call(fn: Callable[[], object]) -> float:
    """Seconds per call of ``fn`` over one round."""
    start = time.perf_counter()
    for _ in range(CALLS):
        fn()
    return (time.perf_counter() - start) / CALLS


def models(n: int) -> dict[str, Callable[[], object]]:
    """One M, h evaluation of each model of n segments, as a function of no arguments."""
    rng = np.random.default_rng(n)
    seg = softmpc.Segment(length=0.07, mass=0.02, stiffness=0.07, damping=0.003)
    planar_arm = softmpc.SoftArm(segments=(seg,) * n)
    plain = softmpc.Segment(0.07, 0.02, 0.07, 0.003, spatial=True)
    stretch = softmpc.Segment(
        0.07, 0.02, 0.07, 0.003, spatial=True, elongation=True, axial_stiffness=1.0
    )
    planar = softmpc.CurvatureDynamics(planar_arm, backend="numpy")
    spatial = softmpc.CurvatureDynamics(softmpc.SoftArm((plain,) * n))
    elongating = softmpc.CurvatureDynamics(softmpc.SoftArm((stretch,) * n))
    q, dq = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    qs, dqs = rng.uniform(-1, 1, 2 * n), rng.uniform(-1, 1, 2 * n)
    qe, dqe = rng.uniform(-0.5, 0.5, 3 * n), rng.uniform(-1, 1, 3 * n)
    calls: dict[str, Callable[[], object]] = {
        "planar numpy": lambda: planar.mass_matrix_and_bias(q, dq),
        "spatial prototype": lambda: spatial.mass_matrix_and_bias(qs, dqs),
        "spatial, elongating": lambda: elongating.mass_matrix_and_bias(qe, dqe),
    }
    if backend_status()[0]:
        compiled = softmpc.CurvatureDynamics(planar_arm, backend="compiled")
        calls["planar compiled"] = lambda: compiled.mass_matrix_and_bias(q, dq)
    # The rigid part alone: Pinocchio's CRBA and RNEA on each chain (4 and 8 joints per
    # segment), what a compiled spatial path would spend most of its time in.
    for name, dyn, x in (("planar", planar, q), ("spatial", spatial, qs)):
        xi = dyn.joint_positions(x)
        v = np.ones(xi.shape[0])
        calls[f"CRBA + RNEA, {name} chain"] = lambda d=dyn, xi=xi, v=v: (
            pin.crba(d.model, d.data, xi),
            pin.rnea(d.model, d.data, xi, v, v),
        )
    return calls


def main() -> None:
    before = os.getloadavg()[0]
    print(f"load average before: {before:.2f} (cores: {os.cpu_count()})")
    print("| n | " + " | ".join(("model", "µs per call", "× planar numpy")) + " |")
    print("|---|---|---|---|")
    for n in (1, 2, 4):
        calls = models(n)
        times: dict[str, list[float]] = {name: [] for name in calls}
        for _ in range(ROUNDS):
            for name, fn in calls.items():
                times[name].append(per_call(fn))
        base = statistics.median(times["planar numpy"])
        for name, values in times.items():
            median = statistics.median(values)
            print(f"| {n} | {name} | {median * 1e6:.0f} | {median / base:.2f} |")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
