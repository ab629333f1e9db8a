"""The bench's NonlinearMPC rows: its real-time-iteration step, and CasADi + IPOPT beside it.

The step is timed inside closed-loop runs (:func:`softmpc.simulate` records each call of the
controller): NonlinearMPC at its defaults (N = 20 intervals of 5 ms, curvature mode)
tracking the paper's ramp (eq. (50)) from rest, on the paper's arm and on 4 and 8 copies
of its first segment (the ramp's two curvatures repeated), and the 8-segment arm once more
with the velocity weight :data:`STIFF_VELOCITY_WEIGHT` (its defaults' plans excite the
chain's fast modes, where the linearisation does not hold: docs/control.md, "Long, stiff
arms"). The first call of a run makes
:attr:`~softmpc.controllers.nonlinear_mpc.NonlinearMPC.initial_iterations` SQP iterations
and is left out; every other call is one QP.

The baseline (:mod:`softmpc.bench.casadi_baseline`) poses the problem NonlinearMPC poses at
a frozen state, the default ramp run's at :data:`FROZEN_TIME`, and IPOPT solves it to its
tolerance 1e-10; NonlinearMPC's own SQP iterated to convergence
(:meth:`~softmpc.controllers.nonlinear_mpc.NonlinearMPC.solve_converged`) solves the same
problem, and the two optimal costs are compared. The speed ratio is IPOPT's solve (the NLP
built beforehand, median of :data:`BASELINE_SOLVES` solves from the same cold start)
over the RTI step's median: what each does per control period.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from softmpc.bench.measurements import SEGMENT_COUNTS, arm_of
from softmpc.bench.scenarios import CONTROL_DT, ramp_state
from softmpc.bench.settings import BenchSettings
from softmpc.controllers.nonlinear_mpc import NonlinearMPC
from softmpc.controllers.nonlinear_mpc.settings import VELOCITY_WEIGHT
from softmpc.errors import MissingDependencyError
from softmpc.model.arm import PAPER_ARM
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.references import paper_ramp
from softmpc.sim.loop import simulate

__all__ = [
    "BASELINE_SOLVES",
    "FROZEN_TIME",
    "STIFF_CASE",
    "STIFF_VELOCITY_WEIGHT",
    "bench_nmpc",
    "nmpc_rows",
]

FROZEN_TIME = 0.5
"""The baseline's frozen state: the default ramp run's at this time [s] (the ramp rising)."""

BASELINE_SOLVES = 5
"""IPOPT solves of the frozen problem; the median is reported."""

STIFF_VELOCITY_WEIGHT = 1e-3
"""w_q̇ [s²/rad²] of the 8-segment arm's second run (the default: VELOCITY_WEIGHT)."""

STIFF_CASE = "8, velocity_weight 1e-3"
"""The key of that run in :func:`bench_nmpc`'s ``steps``."""

_CASES: dict[str, tuple[int, dict[str, Any]]] = {
    **{str(n): (n, {}) for n in SEGMENT_COUNTS},
    STIFF_CASE: (8, {"velocity_weight": STIFF_VELOCITY_WEIGHT}),
}
"""The timed runs: key -> (segments, NonlinearMPC settings beyond its defaults)."""


class _Repeated:
    """The paper's ramp for an n-segment arm: its two curvatures repeated; sampled at once
    over a look-ahead (``samples``) as :func:`~softmpc.paper_ramp` is."""

    def __init__(self, n: int) -> None:
        self._pick = np.arange(n) % 2

    def __call__(self, t: float) -> np.ndarray:
        result: np.ndarray = paper_ramp(t)[self._pick]
        return result

    def samples(self, times: np.ndarray) -> np.ndarray:
        result: np.ndarray = paper_ramp.samples(times)[:, self._pick]  # type: ignore[attr-defined]
        return result


def _steps(segments: int, settings: BenchSettings) -> int:
    """Control periods of the timed run: the bench's count, a quarter of it beyond 2 segments."""
    count = settings.controller_steps if segments == 2 else settings.controller_steps // 4
    return max(count, 20)


def _closed_loop(
    segments: int, settings: BenchSettings, controller_settings: dict[str, Any]
) -> dict[str, Any]:
    dyn = CurvatureDynamics(arm_of(segments))
    controller = NonlinearMPC(dyn, dt=CONTROL_DT, **controller_settings)
    steps = _steps(segments, settings)
    log = logging.getLogger("softmpc.controllers.nonlinear_mpc.controller")
    level = log.level
    log.setLevel(logging.ERROR)  # a fallback is counted below, not logged step by step
    try:
        result = simulate(dyn, controller, _Repeated(segments), steps * CONTROL_DT)
    finally:
        log.setLevel(level)
    times = result.controller_time[1:]  # the first call iterates initial_iterations times
    error = result.q - result.q_ref
    return {
        "segments": segments,
        "velocity_weight": controller.weights.velocity,
        "rms_error_rad": float(np.sqrt(np.mean(error**2))),
        "median_s": float(np.median(times)),
        "p99_s": float(np.percentile(times, 99)),
        "count": int(times.shape[0]),
        "fallbacks": int(controller.fallback_count),
        "horizon": controller.N,
        "interval_s": controller.h,
    }


def _baseline(rti_median_s: float) -> dict[str, Any]:
    try:
        from softmpc.bench.casadi_baseline import CasadiOcp, import_casadi

        casadi = import_casadi()
    except MissingDependencyError as exc:
        return {"skipped": f"{exc}"}
    dyn = CurvatureDynamics(PAPER_ARM)
    q, dq, _ = ramp_state(dyn, FROZEN_TIME)
    controller = NonlinearMPC(dyn, dt=CONTROL_DT)
    ocp = controller.ocp(FROZEN_TIME, q, dq, paper_ramp)
    start = time.perf_counter()
    ours = controller.solve_converged(ocp, max_iter=100, tol=1e-10)
    converged_s = time.perf_counter() - start
    start = time.perf_counter()
    problem = CasadiOcp(ocp)
    build_s = time.perf_counter() - start
    solves = [problem.solve(ocp) for _ in range(BASELINE_SOLVES)]
    solve_s = float(np.median([s.solve_s for s in solves]))
    last = solves[-1]
    return {
        "casadi": casadi.__version__,
        "frozen_time_s": FROZEN_TIME,
        "build_s": build_s,
        "solve_s": solve_s,
        "solves": BASELINE_SOLVES,
        "ipopt_status": last.status,
        "ipopt_iterations": last.iterations,
        "ipopt_cost": last.cost,
        "nmpc_status": ours.status,
        "nmpc_iterations": ours.iterations,
        "nmpc_converged_s": converged_s,
        "nmpc_cost": ours.cost,
        "cost_relative_difference": abs(ours.cost - last.cost) / abs(last.cost),
        "ipopt_over_rti_step": solve_s / rti_median_s,
    }


def bench_nmpc(settings: BenchSettings) -> dict[str, Any]:
    """NonlinearMPC's step for 2, 4 and 8 segments (and 8 with the stiff arm's velocity
    weight), and the CasADi + IPOPT baseline.

    Returns:
        ``{"steps": {"2", "4", "8", "8, velocity_weight 1e-3": {"segments",
        "velocity_weight", "rms_error_rad", "median_s", "p99_s", "count", "fallbacks",
        "horizon", "interval_s"}}, "baseline": {...}}`` (``rms_error_rad``: the run's RMS
        curvature error over all segments and samples); the baseline holds ``build_s``,
        ``solve_s`` (median [s]), IPOPT's and NonlinearMPC's status, iterations and cost,
        ``cost_relative_difference`` and ``ipopt_over_rti_step``, or ``{"skipped":
        reason}`` without casadi.
    """
    steps = {key: _closed_loop(n, settings, extra) for key, (n, extra) in _CASES.items()}
    return {"steps": steps, "baseline": _baseline(steps["2"]["median_s"])}


def nmpc_rows(results: dict[str, Any]) -> list[str]:
    """The bench table's rows of :func:`bench_nmpc`."""
    part = results.get("nmpc")
    if not part:
        return ["| NonlinearMPC step | skipped | not measured |"]
    rows = []
    for s in part["steps"].values():
        weight = s.get("velocity_weight")
        extra = "" if weight is None or weight == VELOCITY_WEIGHT else f", w_q̇ = {weight:g} s²/rad²"
        rms = f"; RMS error {s['rms_error_rad']:.3g} rad" if "rms_error_rad" in s else ""
        rows.append(
            f"| NonlinearMPC step (RTI: one QP), {s.get('segments', '?')} segments{extra} | "
            f"{1e6 * s['median_s']:.1f} µs | p99 {1e6 * s['p99_s']:.1f} µs over {s['count']} "
            f"steps of the closed-loop ramp; N = {s['horizon']}, h = {1e3 * s['interval_s']:g} "
            f"ms; {s['fallbacks']} fallbacks{rms} |"
        )
    b = part["baseline"]
    if "skipped" in b:
        rows.append(f"| CasADi + IPOPT, the same problem | skipped | {b['skipped']} |")
        return rows
    rows += [
        f"| CasADi + IPOPT, the same problem (2 segments), solve | {1e3 * b['solve_s']:.1f} ms | "
        f"{b['ipopt_status']}, {b['ipopt_iterations']} iterations, tol 1e-10; median of "
        f"{b['solves']} cold solves; NLP built in {b['build_s']:.2f} s; CasADi "
        f"{b['casadi']}; {b['ipopt_over_rti_step']:.1f}x the RTI step |",
        f"| optimal cost, NonlinearMPC converged vs IPOPT | {b['cost_relative_difference']:.1e} "
        f"relative | {b['nmpc_cost']:.10g} ({b['nmpc_status']}, {b['nmpc_iterations']} SQP "
        f"iterations, {1e3 * b['nmpc_converged_s']:.1f} ms) vs {b['ipopt_cost']:.10g}; the "
        f"ramp's state at t = {b['frozen_time_s']:g} s |",
    ]
    return rows
