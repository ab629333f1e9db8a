"""One bench run: every measurement in one process, then every target checked.

The measurements are the table :data:`PARTS`, run in order: a part is its key in the results,
the name the CLI prints before it runs, the function that measures it from the settings and
the results so far, and the settings under which it runs.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from softmpc.bench.batch import bench_batch
from softmpc.bench.contact import bench_contact
from softmpc.bench.env_steps import bench_env_steps
from softmpc.bench.estimation import bench_estimation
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
from softmpc.bench.scenarios import (
    TENDON_ARM,
    bench_compiled_loop,
    bench_pneumatic,
    bench_ramp,
    bench_reference,
)
from softmpc.bench.settings import BenchSettings
from softmpc.bench.soromox import bench_soromox
from softmpc.bench.spatial import bench_spatial
from softmpc.bench.targets import TARGETS, forward_s

__all__ = ["PARTS", "BenchPart", "run_benchmarks"]

Measure = Callable[[BenchSettings, dict[str, Any]], Any]
"""``measure(settings, so_far) -> JSON-ready figures``; ``so_far`` holds the earlier parts'
figures (and ``"_reference_tip"``, the reference run's tip path, for the scenarios)."""


@dataclass(frozen=True)
class BenchPart:
    """One measurement of the bench.

    Attributes:
        key: its key in the results.
        name: what the CLI prints before it runs.
        measure: the measurement (:data:`Measure`).
        when: whether it runs under the given settings (default: always).
    """

    key: str
    name: str
    measure: Measure
    when: Callable[[BenchSettings], bool] = lambda settings: True


def _reference(settings: BenchSettings, so_far: dict[str, Any]) -> Any:
    figures, so_far["_reference_tip"] = bench_reference(settings)
    return figures


def _identification(settings: BenchSettings, so_far: dict[str, Any]) -> Any:
    from softmpc.bench.identification import bench_identification

    quick = settings.scenario_time < BenchSettings.scenario_time
    return bench_identification(1.0 if quick else 10.0)


def _fit_jacobian(settings: BenchSettings, so_far: dict[str, Any]) -> Any:
    from softmpc.bench.identification import bench_fit_jacobian

    quick = settings.scenario_time < BenchSettings.scenario_time
    return bench_fit_jacobian(1.0 if quick else 10.0 if settings.identification else 3.0)


PARTS: tuple[BenchPart, ...] = (
    BenchPart("pinocchio", "pinocchio", lambda s, r: bench_pinocchio(s)),
    BenchPart("dynamics", "dynamics", lambda s, r: bench_dynamics(s)),
    BenchPart("hybrid", "hybrid robot (Panda + finger)", lambda s, r: bench_hybrid(s)),
    BenchPart("periods", "integrator periods (compiled core)", lambda s, r: bench_periods(s)),
    BenchPart("controllers", "controllers", lambda s, r: bench_controllers(s)),
    BenchPart(
        "estimation",
        "EKF update per sample (adapting the stiffness)",
        lambda s, r: bench_estimation(s),
    ),
    BenchPart("scenario_reference", "reference run (DP5, 4x finer step)", _reference),
    BenchPart(
        "scenario_default",
        "scenario (default integrator)",
        lambda s, r: bench_ramp(s, r["_reference_tip"]),
    ),
    BenchPart(
        "scenario_dp5",
        "scenario (integrator='dp5')",
        lambda s, r: bench_ramp(s, r["_reference_tip"], integrator="dp5"),
    ),
    BenchPart(
        "compiled_loop",
        "ramps: compiled loop vs the controller in Python (MPC, PID)",
        lambda s, r: bench_compiled_loop(s),
    ),
    BenchPart("env_steps", "Gymnasium env steps vs simulate()", lambda s, r: bench_env_steps(s)),
    BenchPart(
        "batch",
        "vector env (64 envs, compiled batch) vs SyncVectorEnv",
        lambda s, r: bench_batch(s),
    ),
    BenchPart(
        "pneumatic",
        "pneumatic ramp (compiled core, then the NumPy path)",
        lambda s, r: bench_pneumatic(s),
    ),
    BenchPart(
        "tendon",
        "tendon ramp (compiled core, then the NumPy path)",
        lambda s, r: bench_pneumatic(s, TENDON_ARM),
    ),
    BenchPart(
        "spatial",
        "spatial arms: forward vs bare Pinocchio calls; the MPC along a 3-D ramp",
        lambda s, r: bench_spatial(s),
    ),
    BenchPart(
        "contact",
        "press scenario among its table vs free space; contact evaluation cost",
        lambda s, r: bench_contact(s),
    ),
    BenchPart(
        "nmpc",
        "NonlinearMPC steps (2, 4, 8 segments) and the CasADi + IPOPT baseline",
        lambda s, r: bench_nmpc(s),
    ),
    BenchPart(
        "soromox",
        "spatial free motion: softmpc vs SoRoMoX's spatial PCS (JAX compiles, then rolls out)",
        lambda s, r: bench_soromox(s),
        # SoRoMoX's JAX compilation and rollouts outlast a quick run: the full bench only.
        when=lambda s: s.scenario_time >= BenchSettings.scenario_time,
    ),
    BenchPart(
        "numpy_backend",
        "NumPy backend (backend='numpy')",
        lambda s, r: bench_numpy_backend(s, forward_s(r, 2), r["scenario_default"]["wall_s"]),
    ),
    BenchPart("baseline", "baseline (SymPy)", lambda s, r: bench_baseline(s, forward_s(r, 2))),
    BenchPart(
        "fit_jacobian",
        "softmpc.fit, sensitivity vs finite-difference Jacobian (the same data)",
        _fit_jacobian,
    ),
    BenchPart("sweep", "sweep", lambda s, r: bench_sweep(), when=lambda s: s.sweep),
    BenchPart(
        "identification",
        "identification (softmpc.fit vs finite differences over NumPy)",
        _identification,
        when=lambda s: s.identification,
    ),
)
"""The bench's measurements, in the order they run."""


def run_benchmarks(
    settings: BenchSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run every part of :data:`PARTS` and check every target of :data:`~softmpc.bench.TARGETS`.

    Args:
        settings: how long to measure (default :class:`BenchSettings`: the full bench).
        progress: called with the name of each part before it runs (the CLI prints it).

    Returns:
        A JSON-ready dict: ``machine``, ``settings``, one key per part that ran (its
        :attr:`BenchPart.key`), then ``targets`` and ``total_wall_s`` [s].
    """
    settings = settings or BenchSettings()
    say = progress or (lambda name: None)
    start = time.perf_counter()
    results: dict[str, Any] = {"machine": machine_info(), "settings": settings.as_dict()}
    for part in PARTS:
        if part.when(settings):
            say(part.name)
            results[part.key] = part.measure(settings, results)
    results.pop("_reference_tip", None)
    results["targets"] = [target.check(results) for target in TARGETS]
    results["total_wall_s"] = time.perf_counter() - start
    return results
