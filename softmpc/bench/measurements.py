"""The bench's per-call figures: Pinocchio, the dynamics, integrator periods, controllers.

Each ``bench_*`` function measures one part with :mod:`softmpc.bench.timing` and returns
a JSON-ready dict; per-call figures are seconds per call [s]. The dynamics are measured
at a bent, moving configuration of the paper's arm (:data:`BENCH_Q`, :data:`BENCH_DQ`,
:data:`BENCH_TAU`); the integrator periods at a state of the paper's ramp.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from softmpc.bench.scenarios import CONTROL_DT, bench_ramp, ramp_state
from softmpc.bench.settings import BenchSettings
from softmpc.bench.timing import time_call, time_steps
from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.controllers.pid import PID
from softmpc.errors import SoftMPCError
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.backends import PeriodStatus
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.references import paper_ramp
from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND
from softmpc.sim.integrators.dp5 import default_physics_step
from softmpc.sim.integrators.exprb43 import MAX_SUBSTEPS, TOLERANCE

__all__ = [
    "BENCH_DQ",
    "BENCH_Q",
    "BENCH_TAU",
    "PERIOD_STATE_TIME",
    "SEGMENT_COUNTS",
    "arm_of",
    "bench_baseline",
    "bench_controllers",
    "bench_dynamics",
    "bench_numpy_backend",
    "bench_periods",
    "bench_pinocchio",
    "bench_sweep",
]

BENCH_Q = (0.35, 0.45)
"""The configuration of the per-call figures [rad] (the ramp's end, eq. (50))."""

BENCH_DQ = (0.3, -0.2)
"""The bending rates of the per-call figures [rad/s] (non-zero, so Coriolis terms count)."""

BENCH_TAU = (0.01, 0.02)
"""The torques of the per-call figures [N·m]."""

SEGMENT_COUNTS = (2, 4, 8)
"""Arm sizes of the dynamics figures (4 and 8: copies of the paper's first segment)."""

PERIOD_STATE_TIME = 1.0
"""The integrator periods start from the default ramp run's state at this time [s] (the
middle of the ramp's rising part, eq. (50)), with the MPC's torque of that period."""


def arm_of(segments: int) -> SoftArm:
    """The bench's arm of ``segments`` segments (:data:`SEGMENT_COUNTS`)."""
    if segments == PAPER_ARM.n_segments:
        return PAPER_ARM
    return SoftArm(segments=(PAPER_ARM.segments[0],) * segments, gravity=PAPER_ARM.gravity)


def _state(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bench's (q, q̇, τ) for an n-segment arm: the 2-segment values, cycled."""
    pick = np.arange(n) % 2
    return np.asarray(BENCH_Q)[pick], np.asarray(BENCH_DQ)[pick], np.asarray(BENCH_TAU)[pick]


def _time(fn: Callable[[], object], settings: BenchSettings) -> dict[str, Any]:
    return time_call(fn, settings.repeats, settings.min_loop_time)


def bench_pinocchio(settings: BenchSettings) -> dict[str, Any]:
    """The bare ``crba`` + ``rnea`` of one evaluation, at ξ = m(q) of the paper's arm.

    These two calls are the floor of one evaluation of the dynamics (eqs. (2)-(5)).
    """
    import pinocchio as pin

    dyn = CurvatureDynamics(PAPER_ARM)
    q, dq, _ = _state(dyn.n)
    xi, dxi, acc, _ = dyn.layout.all_terms(q, dq)
    model, data = dyn.model, dyn.data

    def bare() -> None:
        pin.crba(model, data, xi)
        pin.rnea(model, data, xi, dxi, acc)

    return _time(bare, settings)


def _dynamics_calls(dyn: CurvatureDynamics, settings: BenchSettings) -> dict[str, Any]:
    q, dq, tau = _state(dyn.n)
    calls: dict[str, Callable[[], object]] = {
        "forward": lambda: dyn.forward(q, dq, tau),
        "mass_matrix": lambda: dyn.mass_matrix(q),
        "bias": lambda: dyn.bias(q, dq),
        "forward_derivatives": lambda: dyn.forward_derivatives(q, dq, tau),
    }
    return {name: _time(fn, settings) for name, fn in calls.items()}


def bench_dynamics(settings: BenchSettings) -> dict[str, Any]:
    """``forward``, ``mass_matrix``, ``bias`` and ``forward_derivatives`` (q̈ and its three
    Jacobians) through the public API (validated input).

    Returns:
        Segment count (``"2"``, ``"4"``, ``"8"``) -> call name -> :func:`time_call` figures.
    """
    return {
        str(segments): _dynamics_calls(CurvatureDynamics(arm_of(segments)), settings)
        for segments in SEGMENT_COUNTS
    }


def bench_periods(settings: BenchSettings) -> dict[str, Any]:
    """One control period of each compiled period integrator, from a state of the ramp.

    ``dp5``: ``advance_dp5`` at DP5's default step (six evaluations per substep).
    ``exprb43``: ``advance_exprb43`` started, as the integrator starts a period after a
    smooth one, with one substep and doubling while the error estimate is above its
    tolerance (3 + 2n evaluations per substep: three stages and a forward-difference
    Jacobian).

    Returns:
        ``state`` (``t_s`` [s], ``q`` [rad], ``dq`` [rad/s], ``tau`` [N·m]) and, per
        integrator, :func:`time_call` figures with ``substeps`` (of the accepted pass),
        ``evaluations`` (of that pass) and ``per_evaluation_s`` [s].

    Raises:
        InvalidParameterError: the compiled core is not installed.
        SoftMPCError: exprb43 did not accept the period.
    """
    from softmpc.model.backends.compiled import CompiledBackend

    dyn = CurvatureDynamics(PAPER_ARM, backend="compiled")
    backend = dyn.backend
    assert isinstance(backend, CompiledBackend)  # backend="compiled" made it
    core = backend.core
    q, dq, tau = ramp_state(dyn, PERIOD_STATE_TIME)
    x = np.concatenate((q, dq))
    h = default_physics_step(dyn, CONTROL_DT)
    substeps = round(CONTROL_DT / h)

    def exprb43() -> tuple[Any, ...]:
        return core.advance_exprb43(
            x, tau, CONTROL_DT, 1, TOLERANCE, MAX_SUBSTEPS, Q_BOUND, DQ_BOUND
        )

    _, status, used, _, _ = exprb43()
    if status != PeriodStatus.OK:
        raise SoftMPCError(
            f"advance_exprb43 must accept the bench's period, got status {status} at "
            f"q = {q.tolist()} rad, dq = {dq.tolist()} rad/s"
        )
    timings = {
        "dp5": (
            _time(lambda: core.advance_dp5(x, tau, h, substeps, Q_BOUND, DQ_BOUND), settings),
            substeps,
            6 * substeps,
        ),
        "exprb43": (_time(exprb43, settings), used, (3 + 2 * dyn.n) * used),
    }
    result: dict[str, Any] = {
        "state": {
            "t_s": PERIOD_STATE_TIME,
            "q": q.tolist(),
            "dq": dq.tolist(),
            "tau": tau.tolist(),
        }
    }
    for name, (timing, count, evaluations) in timings.items():
        result[name] = {
            **timing,
            "substeps": count,
            "evaluations": evaluations,
            "per_evaluation_s": timing["median_s"] / evaluations,
        }
    return result


def bench_controllers(settings: BenchSettings) -> dict[str, Any]:
    """One AnalyticMPC step (compiled, then NumPy) and one PID step at the paper's settings,
    called along the ramp.

    Returns:
        ``mpc`` (the compiled step, the default on the compiled backend), ``mpc_numpy``
        (``compiled=False``) and ``pid``: :func:`time_steps` figures (median and p99 of
        single calls).
    """
    dyn = CurvatureDynamics(PAPER_ARM)
    q, dq, _ = _state(dyn.n)
    controllers: dict[str, Any] = {
        "mpc": AnalyticMPC(dyn, dt=CONTROL_DT),
        "mpc_numpy": AnalyticMPC(dyn, dt=CONTROL_DT, compiled=False),
        "pid": PID(dt=CONTROL_DT),
    }
    result: dict[str, Any] = {}
    for name, controller in controllers.items():
        controller.reset()

        def step(k: int, c: Any = controller) -> object:
            return c(k * CONTROL_DT, q, dq, paper_ramp)

        result[name] = time_steps(step, settings.controller_steps)
    return result


def bench_numpy_backend(
    settings: BenchSettings, compiled_forward_s: float, compiled_ramp_wall_s: float
) -> dict[str, Any]:
    """``forward`` (2 segments) and the default ramp with ``backend="numpy"``.

    The NumPy backend is what an install without a C++ compiler runs; the ratios compare it
    with the compiled figures of the same bench.

    Args:
        settings: the bench settings (the ramp runs once).
        compiled_forward_s: the compiled ``forward``, 2 segments [s per call].
        compiled_ramp_wall_s: the compiled default ramp's wall time [s].

    Returns:
        ``forward`` (:func:`time_call` figures), ``scenario`` (:func:`bench_ramp` figures,
        without the accuracy), ``forward_numpy_over_compiled`` and
        ``scenario_numpy_over_compiled`` (ratios of times).
    """
    dyn = CurvatureDynamics(PAPER_ARM, backend="numpy")
    q, dq, tau = _state(dyn.n)
    forward = _time(lambda: dyn.forward(q, dq, tau), settings)
    scenario = bench_ramp(settings, None, backend="numpy")
    return {
        "forward": forward,
        "scenario": scenario,
        "forward_numpy_over_compiled": forward["median_s"] / compiled_forward_s,
        "scenario_numpy_over_compiled": scenario["wall_s"] / compiled_ramp_wall_s,
    }


def bench_baseline(settings: BenchSettings, softmpc_forward_s: float) -> dict[str, Any]:
    """The paper's arm as a lambdified SymPy closed form, against softmpc's ``forward``.

    Args:
        settings: the bench settings.
        softmpc_forward_s: softmpc's ``forward``, 2 segments [s per call].

    Returns:
        ``derive_and_lambdify_s`` [s], ``forward`` (:func:`time_call` figures),
        ``sympy_over_softmpc`` (ratio of times per evaluation) and
        ``max_abs_difference_ddq`` (the two q̈ at the bench's state [rad/s²]).
    """
    from softmpc.bench.sympy_baseline import SympyDynamics

    start = time.perf_counter()
    sym = SympyDynamics(PAPER_ARM)
    derive = time.perf_counter() - start
    q, dq, tau = _state(sym.n)
    timing = _time(lambda: sym.forward(q, dq, tau), settings)
    dyn = CurvatureDynamics(PAPER_ARM)
    difference = float(np.max(np.abs(sym.forward(q, dq, tau) - dyn.forward(q, dq, tau))))
    return {
        "derive_and_lambdify_s": derive,
        "forward": timing,
        "sympy_over_softmpc": timing["median_s"] / softmpc_forward_s,
        "max_abs_difference_ddq": difference,
    }


def bench_sweep() -> dict[str, Any]:
    """Sweep throughput, serial vs a 2-worker LocalCluster (8 points of 0.1 s, one run).

    Returns:
        :func:`softmpc.studies.sweep.benchmark_throughput`'s figures.
    """
    from softmpc.studies.sweep import benchmark_throughput

    return benchmark_throughput(n_points=8, t_final=0.1, workers=2, repeats=1)
