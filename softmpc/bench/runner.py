"""One bench run: every measurement in one process, then every target checked."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from softmpc.bench.env_steps import bench_env_steps
from softmpc.bench.hybrid import bench_hybrid
from softmpc.bench.machine import machine_info
from softmpc.bench.measurements import (
    bench_baseline,
    bench_controllers,
    bench_dynamics,
    bench_numpy_backend,
    bench_periods,
    bench_pinocchio,
    bench_sweep,
)
from softmpc.bench.nmpc import bench_nmpc
from softmpc.bench.scenarios import bench_pneumatic, bench_ramp, bench_reference
from softmpc.bench.settings import BenchSettings
from softmpc.bench.targets import TARGETS, forward_s

__all__ = ["run_benchmarks"]


def run_benchmarks(
    settings: BenchSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run every measurement and check every target of :data:`~softmpc.bench.TARGETS`.

    Args:
        settings: how long to measure (default :class:`BenchSettings`: the full bench).
        progress: called with the name of each part before it runs (the CLI prints it).

    Returns:
        A JSON-ready dict: ``machine``, ``settings``, ``pinocchio``, ``dynamics``, ``hybrid``,
        ``periods``, ``controllers``, ``scenario_reference``, ``scenario_default``,
        ``scenario_dp5``, ``env_steps``, ``pneumatic``, ``nmpc``, ``numpy_backend``, ``baseline``,
        optionally ``sweep``, then
        ``targets`` and ``total_wall_s`` [s].
    """
    settings = settings or BenchSettings()
    say = progress or (lambda name: None)
    start = time.perf_counter()
    results: dict[str, Any] = {"machine": machine_info(), "settings": settings.as_dict()}
    say("pinocchio")
    results["pinocchio"] = bench_pinocchio(settings)
    say("dynamics")
    results["dynamics"] = bench_dynamics(settings)
    say("hybrid robot (Panda + finger)")
    results["hybrid"] = bench_hybrid(settings)
    say("integrator periods (compiled core)")
    results["periods"] = bench_periods(settings)
    say("controllers")
    results["controllers"] = bench_controllers(settings)
    say("reference run (DP5, 4x finer step)")
    reference, reference_tip = bench_reference(settings)
    results["scenario_reference"] = reference
    say("scenario (default integrator)")
    results["scenario_default"] = bench_ramp(settings, reference_tip)
    say("scenario (integrator='dp5')")
    results["scenario_dp5"] = bench_ramp(settings, reference_tip, integrator="dp5")
    say("Gymnasium env steps vs simulate()")
    results["env_steps"] = bench_env_steps(settings)
    say("pneumatic ramp (compiled core, then the NumPy path)")
    results["pneumatic"] = bench_pneumatic(settings)
    say("NonlinearMPC steps (2, 4, 8 segments) and the CasADi + IPOPT baseline")
    results["nmpc"] = bench_nmpc(settings)
    say("NumPy backend (backend='numpy')")
    results["numpy_backend"] = bench_numpy_backend(
        settings, forward_s(results, 2), results["scenario_default"]["wall_s"]
    )
    say("baseline (SymPy)")
    results["baseline"] = bench_baseline(settings, forward_s(results, 2))
    if settings.sweep:
        say("sweep")
        results["sweep"] = bench_sweep()
    if settings.identification:
        from softmpc.bench.identification import bench_identification

        say("identification (softmpc.fit vs finite differences over NumPy)")
        quick = settings.scenario_time < BenchSettings.scenario_time
        results["identification"] = bench_identification(1.0 if quick else 10.0)
    results["targets"] = [target.check(results) for target in TARGETS]
    results["total_wall_s"] = time.perf_counter() - start
    return results
