"""``softmpc bench``: how fast the model, the controllers and the simulator are, in one run.

Every figure is measured in the same process, after a warm-up, as the median of several
repeats (``time.perf_counter``); microsecond calls are timed in timeit-style loops (each
repeat times a loop of many calls and divides), controller steps one by one so that the
99th percentile can be reported. The machine is described in the result (``nproc``, CPU
model, Python / NumPy / Pinocchio versions, load average), because on a shared machine the
numbers move with the load: compare figures from the same run only.

What is measured (issue 7):

* ``pinocchio``: the bare calls one dynamics evaluation needs, ``crba`` + ``rnea`` at
  ξ = m(q) of the paper's arm at q = (0.35, 0.45) rad;
* ``dynamics``: :meth:`CurvatureDynamics.forward`, ``mass_matrix`` and ``bias`` for arms
  of 2, 4 and 8 segments (copies of the paper's first segment for 4 and 8);
* ``dp5_period``: one control period of the default plant integration in the compiled
  core (``advance_dp5``: 8 DP5 substeps of 0.125 ms, 48 evaluations), per period and per
  evaluation, the floor of the default simulation's cost;
* ``controllers``: one :class:`AnalyticMPC` step and one :class:`PID` step at the paper's
  settings (median and 99th percentile over individual calls along a ramp);
* ``scenario``: the paper's 3 s ramp (eq. 50) with the MPC at the default settings of
  :func:`simulate`, as a real-time factor (simulated s per wall s), with its default
  physics step, and the accuracy criterion of the simulation: the largest tip distance
  between that run and one at a 4x finer physics step;
* ``numpy_path``: ``forward`` (2 segments) and the 3 s ramp again with
  ``CurvatureDynamics(arm, backend="numpy")``, the NumPy implementation around Pinocchio's
  Python bindings, as the before-figure of the compiled core in the same run;
* ``baseline``: the same arm's forward dynamics as a lambdified SymPy closed form
  (:mod:`softmpc.bench.sympy_baseline`), and the ratio of its time per evaluation to softmpc's;
* ``sweep`` (optional): :func:`softmpc.studies.sweep.benchmark_throughput`, serial vs a 2-worker
  local Dask cluster.

:func:`run_benchmarks` returns a plain dict (JSON-ready); :func:`format_table` renders it;
:func:`write_json` writes it atomically. The CLI (``softmpc bench``) and
``scripts/bench.py`` are thin layers over these.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softmpc._atomic import staged_file
from softmpc._validation import positive, positive_int
from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.controllers.pid import PID
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.references import paper_ramp
from softmpc.sim.loop import simulate

__all__ = [
    "TARGETS",
    "BenchSettings",
    "format_table",
    "machine_info",
    "run_benchmarks",
    "settings_for",
    "time_call",
    "time_steps",
    "write_json",
]

BENCH_Q = (0.35, 0.45)
"""The configuration the per-call figures are measured at [rad] (the ramp's end, eq. 50)."""

BENCH_DQ = (0.3, -0.2)
"""The bending rates of the per-call figures [rad/s] (non-zero, so Coriolis terms count)."""

BENCH_TAU = (0.01, 0.02)
"""The torques of the per-call figures [N·m]."""

SEGMENT_COUNTS = (2, 4, 8)
"""Arm sizes of the dynamics figures (4 and 8: copies of the paper's first segment)."""


@dataclass(frozen=True)
class BenchSettings:
    """How long each measurement runs.

    Attributes:
        repeats: timed repeats of each per-call figure (the median is reported).
        min_loop_time: each repeat's loop runs at least this long [s].
        controller_steps: individual controller calls for median and p99.
        scenario_time: simulated time of the ramp scenario [s] (the paper's 3 s).
        scenario_repeats: timed runs of the scenario (median wall time).
        accuracy_time: simulated time of the 4x-finer accuracy check [s].
        sweep: also measure the sweep throughput (starts a 2-worker local cluster).
    """

    repeats: int = 7
    min_loop_time: float = 0.02
    controller_steps: int = 2000
    scenario_time: float = 3.0
    scenario_repeats: int = 3
    accuracy_time: float = 3.0
    sweep: bool = False

    @classmethod
    def quick(cls, repeats: int = 3) -> BenchSettings:
        """Short settings (a few seconds in all): for smoke tests and ``--quick``."""
        return cls(
            repeats=repeats,
            min_loop_time=0.005,
            controller_steps=300,
            scenario_time=0.3,
            scenario_repeats=1,
            accuracy_time=0.2,
        )


# ---- measuring ------------------------------------------------------------------------------


def time_call(
    fn: Callable[[], object], repeats: int = 7, min_loop_time: float = 0.02
) -> dict[str, Any]:
    """Seconds per call of ``fn``, timeit-style: median over ``repeats`` timed loops.

    One warm-up call, then the loop length is grown until a loop takes ``min_loop_time``;
    each repeat times that loop and divides by its length.

    Returns:
        ``{"median_s", "min_s", "repeats", "loop"}``.
    """
    repeats = positive_int(repeats, "repeats")
    min_loop = positive(min_loop_time, "min_loop_time", "s")
    fn()
    perf_counter = time.perf_counter
    loop = 1
    while True:
        start = perf_counter()
        for _ in range(loop):
            fn()
        if perf_counter() - start >= min_loop or loop >= 1 << 24:
            break
        loop *= 2
    samples = []
    for _ in range(repeats):
        start = perf_counter()
        for _ in range(loop):
            fn()
        samples.append((perf_counter() - start) / loop)
    return {
        "median_s": float(np.median(samples)),
        "min_s": float(np.min(samples)),
        "repeats": repeats,
        "loop": loop,
    }


def time_steps(step: Callable[[int], object], count: int) -> dict[str, Any]:
    """Median and 99th percentile of ``count`` individual calls ``step(k)`` [s].

    ``step(0)`` is called once first as a warm-up (not counted).
    """
    count = positive_int(count, "count")
    step(0)
    perf_counter = time.perf_counter
    samples = np.empty(count)
    for k in range(count):
        start = perf_counter()
        step(k)
        samples[k] = perf_counter() - start
    return {
        "median_s": float(np.median(samples)),
        "p99_s": float(np.percentile(samples, 99)),
        "count": count,
    }


def _arm_of(segments: int) -> SoftArm:
    if segments == PAPER_ARM.n_segments:
        return PAPER_ARM
    return SoftArm(segments=(PAPER_ARM.segments[0],) * segments, gravity=PAPER_ARM.gravity)


def _state(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bench's (q, q̇, τ) for an n-segment arm: the 2-segment values, cycled."""
    pick = np.arange(n) % 2
    return np.asarray(BENCH_Q)[pick], np.asarray(BENCH_DQ)[pick], np.asarray(BENCH_TAU)[pick]


def bench_pinocchio(settings: BenchSettings) -> dict[str, Any]:
    """The bare ``crba`` + ``rnea`` of one evaluation, at ξ = m(q) of the paper's arm."""
    import pinocchio as pin

    dyn = CurvatureDynamics(PAPER_ARM)
    q, dq, _ = _state(dyn.n)
    xi = dyn.mapping.joint_positions(q)
    dxi = dyn.mapping.jacobian(q) @ dq
    acc = dyn.mapping.velocity_product(q, dq)
    model, data = dyn.model, dyn.data

    def bare() -> None:
        pin.crba(model, data, xi)
        pin.rnea(model, data, xi, dxi, acc)

    return time_call(bare, settings.repeats, settings.min_loop_time)


def _dynamics_calls(dyn: CurvatureDynamics, settings: BenchSettings) -> dict[str, Any]:
    q, dq, tau = _state(dyn.n)
    calls: dict[str, Callable[[], object]] = {
        "forward": lambda: dyn.forward(q, dq, tau),
        "mass_matrix": lambda: dyn.mass_matrix(q),
        "bias": lambda: dyn.bias(q, dq),
    }
    return {
        name: time_call(fn, settings.repeats, settings.min_loop_time) for name, fn in calls.items()
    }


def bench_dynamics(settings: BenchSettings) -> dict[str, Any]:
    """forward, mass_matrix and bias for 2, 4 and 8 segments (seconds per call)."""
    return {
        str(segments): _dynamics_calls(CurvatureDynamics(_arm_of(segments)), settings)
        for segments in SEGMENT_COUNTS
    }


def bench_dp5_period(settings: BenchSettings) -> dict[str, Any]:
    """One control period of default DP5 substeps in the compiled core, paper's arm."""
    from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND
    from softmpc.sim.integrators.dp5 import default_physics_step

    dyn = CurvatureDynamics(PAPER_ARM, backend="compiled")
    core = dyn.backend.core  # type: ignore[attr-defined]  # the compiled backend's C++ object
    q, dq, tau = _state(dyn.n)
    x = np.concatenate((q, dq))
    control_dt = 1e-3
    h = default_physics_step(dyn, control_dt)
    substeps = round(control_dt / h)
    timing = time_call(
        lambda: core.advance_dp5(x, tau, h, substeps, Q_BOUND, DQ_BOUND),
        settings.repeats,
        settings.min_loop_time,
    )
    evaluations = 6 * substeps
    return {
        **timing,
        "substeps": substeps,
        "evaluations": evaluations,
        "per_evaluation_s": timing["median_s"] / evaluations,
    }


def bench_controllers(settings: BenchSettings) -> dict[str, Any]:
    """One AnalyticMPC and one PID step at the paper's settings, called along the ramp."""
    dyn = CurvatureDynamics(PAPER_ARM)
    q, dq, _ = _state(dyn.n)
    dt = 1e-3
    controllers: dict[str, Any] = {"mpc": AnalyticMPC(dyn, dt=dt), "pid": PID(dt=dt)}
    result: dict[str, Any] = {}
    for name, controller in controllers.items():
        controller.reset()

        def step(k: int, c: Any = controller) -> object:
            return c(k * dt, q, dq, paper_ramp)

        result[name] = time_steps(step, settings.controller_steps)
    return result


def _tip_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(a - b, axis=1)))


def bench_scenario(
    settings: BenchSettings, integrator: str = "dp5", compiled: bool = True
) -> dict[str, Any]:
    """The paper's ramp with the MPC at simulate()'s defaults: real-time factor and accuracy.

    The accuracy is the criterion of the simulation's convergence study: the largest tip
    distance between the default run and one at a 4x finer physics step, over
    ``accuracy_time`` seconds. ``integrator`` is simulate()'s option ("dp5", the default,
    or "exprb43", whose coarsest substep is the control period); ``compiled`` is
    CurvatureDynamics' (False: the NumPy path, timed only, without the accuracy check).
    """
    dyn = CurvatureDynamics(PAPER_ARM, backend="compiled" if compiled else "numpy")

    def run(t_final: float, physics_dt: float | None = None) -> Any:
        return simulate(
            dyn,
            AnalyticMPC(dyn),
            paper_ramp,
            t_final,
            physics_dt=physics_dt,
            integrator=integrator,
        )

    run(0.01)  # warm-up
    walls, cpus = [], []
    for _ in range(positive_int(settings.scenario_repeats, "scenario_repeats")):
        start, cpu = time.perf_counter(), time.process_time()
        result = run(settings.scenario_time)
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    wall = float(np.median(walls))
    physics_dt = result.physics_dt
    timing = {
        "t_final_s": settings.scenario_time,
        "wall_s": wall,
        "wall_runs_s": walls,
        "real_time_factor": settings.scenario_time / wall,
        "cpu_s": float(np.median(cpus)),
        "real_time_factor_cpu": settings.scenario_time / float(np.median(cpus)),
        "physics_dt_s": physics_dt,
        "integrator": result.integrator,
        "compiled": compiled,
        "controller_time_median_s": float(np.median(result.controller_time)),
    }
    if not compiled:
        return timing
    if settings.accuracy_time == settings.scenario_time:
        coarse_tip = result.tip
    else:
        coarse_tip = run(settings.accuracy_time).tip
    fine = run(settings.accuracy_time, None if physics_dt is None else physics_dt / 4)
    return {
        **timing,
        "accuracy_window_s": settings.accuracy_time,
        "tip_distance_to_4x_finer_m": _tip_distance(coarse_tip, fine.tip),
    }


def bench_numpy_path(settings: BenchSettings) -> dict[str, Any]:
    """The before-figures: forward and the 3 s ramp with ``backend="numpy"`` (NumPy path)."""
    dyn = CurvatureDynamics(PAPER_ARM, backend="numpy")
    q, dq, tau = _state(dyn.n)
    forward = time_call(lambda: dyn.forward(q, dq, tau), settings.repeats, settings.min_loop_time)
    one_run = BenchSettings(**{**settings.__dict__, "scenario_repeats": 1})
    return {"forward": forward, "scenario": bench_scenario(one_run, compiled=False)}


def bench_baseline(settings: BenchSettings, softmpc_forward_s: float) -> dict[str, Any]:
    """The SymPy closed form of the paper's arm: derivation time and forward per evaluation."""
    from softmpc.bench.sympy_baseline import SympyDynamics

    start = time.perf_counter()
    sym = SympyDynamics(PAPER_ARM)
    derive = time.perf_counter() - start
    q, dq, tau = _state(sym.n)
    timing = time_call(lambda: sym.forward(q, dq, tau), settings.repeats, settings.min_loop_time)
    dyn = CurvatureDynamics(PAPER_ARM)
    difference = float(np.max(np.abs(sym.forward(q, dq, tau) - dyn.forward(q, dq, tau))))
    return {
        "derive_and_lambdify_s": derive,
        "forward": timing,
        "sympy_over_softmpc": timing["median_s"] / softmpc_forward_s,
        "max_abs_difference_ddq": difference,
    }


def bench_sweep() -> dict[str, Any]:
    """Sweep throughput, serial vs a 2-worker LocalCluster (small settings)."""
    from softmpc.studies.sweep import benchmark_throughput

    return benchmark_throughput(n_points=8, t_final=0.1, workers=2, repeats=1)


# ---- the machine and the targets ------------------------------------------------------------


def machine_info() -> dict[str, Any]:
    """nproc, CPU model, load average, Python / NumPy / Pinocchio versions."""
    import pinocchio as pin

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "load_average_1min": load,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "platform": sys.platform,
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
    }


@dataclass(frozen=True)
class Target:
    """One target of issue 7: a measured figure, its limit and which side is good."""

    name: str
    unit: str
    limit: float
    at_most: bool  # True: the measured value must be <= limit; False: >= limit
    measure: Callable[[dict[str, Any]], float]

    def check(self, results: dict[str, Any]) -> dict[str, Any]:
        value = self.measure(results)
        met = value <= self.limit if self.at_most else value >= self.limit
        return {
            "name": self.name,
            "value": value,
            "limit": self.limit,
            "relation": "<=" if self.at_most else ">=",
            "unit": self.unit,
            "met": bool(met and math.isfinite(value)),
        }


def _forward_s(results: dict[str, Any], segments: int) -> float:
    return float(results["dynamics"][str(segments)]["forward"]["median_s"])


TARGETS: tuple[Target, ...] = (
    Target(
        "forward / bare Pinocchio calls",
        "x",
        3.0,
        True,
        lambda r: _forward_s(r, 2) / r["pinocchio"]["median_s"],
    ),
    Target(
        "3 s MPC ramp, real-time factor",
        "x",
        10.0,
        False,
        lambda r: r["scenario"]["real_time_factor"],
    ),
    Target(
        "3 s MPC ramp, tip distance to 4x finer step",
        "µm",
        1.0,
        True,
        lambda r: 1e6 * r["scenario"]["tip_distance_to_4x_finer_m"],
    ),
    Target(
        "3 s MPC ramp, real-time factor (integrator='exprb43', not the default)",
        "x",
        10.0,
        False,
        lambda r: r["scenario_exprb43"]["real_time_factor"],
    ),
    Target(
        "3 s MPC ramp, tip distance to 4x finer step (integrator='exprb43')",
        "µm",
        1.0,
        True,
        lambda r: 1e6 * r["scenario_exprb43"]["tip_distance_to_4x_finer_m"],
    ),
    Target(
        "MPC step, median",
        "µs",
        50.0,
        True,
        lambda r: 1e6 * r["controllers"]["mpc"]["median_s"],
    ),
    Target(
        "forward, 8 segments / 2 segments",
        "x",
        3.0,
        True,
        lambda r: _forward_s(r, 8) / _forward_s(r, 2),
    ),
    Target(
        "SymPy closed form / softmpc, forward",
        "x",
        3.0,
        False,
        lambda r: r["baseline"]["sympy_over_softmpc"],
    ),
)
"""The targets of issue 7, in the order of the issue."""


def run_benchmarks(
    settings: BenchSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run every measurement and check the targets.

    Args:
        settings: how long to measure (default :class:`BenchSettings`: the full bench).
        progress: called with the name of each part before it runs (the CLI prints it).

    Returns:
        A JSON-ready dict: ``machine``, ``settings``, ``pinocchio``, ``dynamics``,
        ``dp5_period``, ``controllers``, ``scenario``, ``scenario_exprb43``, ``numpy_path``,
        ``baseline``,
        optionally ``sweep``, ``targets``
        and ``total_wall_s``.
    """
    settings = settings or BenchSettings()
    say = progress or (lambda name: None)
    start = time.perf_counter()
    results: dict[str, Any] = {"machine": machine_info(), "settings": settings.__dict__.copy()}
    say("pinocchio")
    results["pinocchio"] = bench_pinocchio(settings)
    say("dynamics")
    results["dynamics"] = bench_dynamics(settings)
    say("DP5 period (compiled core)")
    results["dp5_period"] = bench_dp5_period(settings)
    say("controllers")
    results["controllers"] = bench_controllers(settings)
    say("scenario")
    results["scenario"] = bench_scenario(settings)
    say("scenario (integrator='exprb43')")
    results["scenario_exprb43"] = bench_scenario(settings, "exprb43")
    say("NumPy path (backend='numpy')")
    results["numpy_path"] = bench_numpy_path(settings)
    say("baseline")
    results["baseline"] = bench_baseline(settings, _forward_s(results, 2))
    if settings.sweep:
        say("sweep")
        results["sweep"] = bench_sweep()
    results["targets"] = [target.check(results) for target in TARGETS]
    results["total_wall_s"] = time.perf_counter() - start
    return results


# ---- output ---------------------------------------------------------------------------------


def _us(seconds: float) -> str:
    return f"{1e6 * seconds:.2f}"


def format_table(results: dict[str, Any]) -> str:
    """The results as Markdown tables (figures, then targets with met / missed)."""
    m = results["machine"]
    lines = [
        f"machine: {m['nproc']} cores, {m['cpu']}, load average {m['load_average_1min']:.2f}; "
        f"Python {m['python']}, NumPy {m['numpy']}, Pinocchio {m['pinocchio']}",
        "",
        "| measurement | median | note |",
        "|---|---:|---|",
        f"| Pinocchio crba + rnea (paper's arm) | {_us(results['pinocchio']['median_s'])} µs | "
        "bare calls of one evaluation |",
    ]
    for segments, calls in results["dynamics"].items():
        for name in ("forward", "mass_matrix", "bias"):
            lines.append(
                f"| {name}, {segments} segments | {_us(calls[name]['median_s'])} µs | "
                "public API (validated input) |"
            )
    period = results["dp5_period"]
    lines.append(
        f"| DP5 control period in the compiled core | {_us(period['median_s'])} µs | "
        f"{period['substeps']} substeps, {period['evaluations']} evaluations: "
        f"{_us(period['per_evaluation_s'])} µs each |"
    )
    for name, label in (("mpc", "AnalyticMPC step"), ("pid", "PID step")):
        c = results["controllers"][name]
        lines.append(
            f"| {label} | {_us(c['median_s'])} µs | p99 {_us(c['p99_s'])} µs over "
            f"{c['count']} calls |"
        )
    for key, label in (("scenario", "default"), ("scenario_exprb43", "integrator='exprb43'")):
        s = results[key]
        step = "Radau" if s["physics_dt_s"] is None else f"{1e3 * s['physics_dt_s']:g} ms"
        lines += [
            f"| {s['t_final_s']:g} s MPC ramp ({label}), wall time | {s['wall_s']:.3f} s | "
            f"real-time factor {s['real_time_factor']:.3g}x (CPU time: "
            f"{s['real_time_factor_cpu']:.3g}x); {s['integrator']}, physics step {step} |",
            f"| tip distance to 4x finer step ({label}) | "
            f"{1e6 * s['tip_distance_to_4x_finer_m']:.3g} µm | over the first "
            f"{s['accuracy_window_s']:g} s |",
        ]
    before = results["numpy_path"]
    lines += [
        f"| forward, 2 segments, backend='numpy' | {_us(before['forward']['median_s'])} µs | "
        "the NumPy path: before the compiled core |",
        f"| {before['scenario']['t_final_s']:g} s MPC ramp (default), backend='numpy' | "
        f"{before['scenario']['wall_s']:.3f} s | real-time factor "
        f"{before['scenario']['real_time_factor']:.3g}x: before the compiled core |",
    ]
    b = results["baseline"]
    lines += [
        f"| SymPy closed form, forward | {_us(b['forward']['median_s'])} µs | lambdified with "
        f"cse; derived in {b['derive_and_lambdify_s']:.2f} s; "
        f"{b['sympy_over_softmpc']:.2f}x softmpc's time |",
    ]
    if "sweep" in results:
        w = results["sweep"]
        lines.append(
            f"| sweep throughput | {w['serial_per_s']:.2f} / {w['cluster_per_s']:.2f} sim/s | "
            f"serial / {w['workers']}-worker LocalCluster ({w['speedup']:.2f}x) |"
        )
    lines += ["", "| target | measured | limit | |", "|---|---:|---:|---|"]
    for t in results["targets"]:
        lines.append(
            f"| {t['name']} | {t['value']:.3g} {t['unit']} | {t['relation']} {t['limit']:g} "
            f"{t['unit']} | {'met' if t['met'] else 'MISSED'} |"
        )
    lines.append("")
    scenario_time = results["settings"]["scenario_time"]
    if scenario_time != BenchSettings.scenario_time:
        lines.append(
            f"note: short settings (the ramp over {scenario_time:g} s, not the paper's "
            f"{BenchSettings.scenario_time:g} s): the targets are checked on these figures, "
            "but only the full `softmpc bench` measures them as issue 7 states them"
        )
    lines.append(f"total bench time: {results['total_wall_s']:.1f} s")
    return "\n".join(lines)


def write_json(results: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write the results as JSON (atomically: a temporary file renamed); returns the path."""
    target = Path(path)
    with staged_file(target) as tmp:
        tmp.write_text(json.dumps(results, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return target


def settings_for(
    quick: bool = False, repeats: int | None = None, sweep: bool = False
) -> BenchSettings:
    """The settings of ``softmpc bench [--quick] [--repeats N] [--sweep]``."""
    base = BenchSettings.quick() if quick else BenchSettings()
    fields = dict(base.__dict__)
    if repeats is not None:
        fields["repeats"] = positive_int(repeats, "repeats")
    fields["sweep"] = sweep
    return BenchSettings(**fields)
