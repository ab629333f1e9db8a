"""Sweep throughput [simulations/s], serial and on a local Dask cluster (``softmpc bench
--sweep``, ``scripts/tools/bench_sweep.py``)."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from softmpc.errors import SoftMPCError
from softmpc.studies.sweep.dependencies import require
from softmpc.studies.sweep.point import STATUS_OK, run_point
from softmpc.studies.sweep.runner import iter_rows, local_cluster
from softmpc.studies.sweep.study import Study

__all__ = ["benchmark_throughput"]


def benchmark_throughput(
    n_points: int = 40,
    t_final: float = 0.1,
    workers: int = 2,
    repeats: int = 3,
    controller: str = "mpc",
    integrator: str | None = None,
) -> dict[str, Any]:
    """Sweep throughput [simulations/s], serial and on a local cluster.

    The sweep is ``n_points`` runs of the paper's ramp with the plant's stiffness scale
    spread over 0.8-1.2, run through :func:`~softmpc.studies.sweep.runner.iter_rows`
    exactly as ``softmpc sweep`` runs them (the cluster through its scheduler address,
    rows streamed with ``as_completed``). Cluster start-up (and the workers' first import
    of softmpc) is measured separately and excluded: the cluster is started and warmed up
    with one task per worker first (the serial mode is warmed up with one point too). The
    serial and cluster runs alternate, so a machine whose load changes affects both alike;
    each throughput is the median over ``repeats``. ``cluster_efficiency`` is, per cluster
    run, the workers' compute time (from Dask's task stream) over workers × wall time: the
    share of the run the workers were busy simulating, which a machine shared with other
    jobs does not distort. The CPU seconds per simulation (this process serially, all
    workers on the cluster) show whether the cluster does more work per point; on an idle
    machine the speed-up is then about ``workers x efficiency x serial CPU / cluster CPU``.

    Args:
        n_points: points of the sweep.
        t_final: simulated time per point [s].
        workers: worker processes of the LocalCluster.
        repeats: timed runs of each mode.
        controller: the controller of every point (a name of
            :data:`softmpc.controllers.CONTROLLERS`).
        integrator: the plant's integrator (a name of
            :data:`softmpc.sim.integrators.INTEGRATORS`; None: simulate's default).

    Returns:
        ``{"n_points", "t_final", "workers", "repeats", "serial_per_s", "cluster_per_s",
        "speedup", "cluster_startup_s", "serial_runs_s", "cluster_runs_s",
        "cluster_efficiency", "serial_cpu_per_simulation_s", "cluster_cpu_per_simulation_s"}``.

    Raises:
        SoftMPCError: a benchmark point failed.
        MissingDependencyError: dask.distributed is not installed.
    """
    distributed = require("distributed", "the sweep throughput benchmark")
    study = Study(
        name="throughput",
        controllers=(controller,),
        t_final=t_final,
        integrator=integrator,
        grid=(("plant.stiffness_scale", tuple(np.linspace(0.8, 1.2, n_points).tolist())),),
    )
    points = study.points()
    run_point(study, points[0])  # warm-up: imports, as the cluster's warm-up tasks do
    serial: list[float] = []
    cluster_runs: list[float] = []
    busy: list[float] = []  # seconds the workers spent computing, per cluster run
    serial_cpu: list[float] = []  # CPU seconds of this process, per serial run
    cluster_cpu: list[float] = []  # CPU seconds of all workers, per cluster run
    t0 = time.perf_counter()
    with (
        local_cluster(workers) as cluster,
        distributed.Client(cluster) as client,
    ):
        warm_up = [client.submit(run_point, study, points[0], pure=False) for _ in range(workers)]
        distributed.wait(warm_up)
        startup = time.perf_counter() - t0
        for _ in range(repeats):
            cpu0, t0 = time.process_time(), time.perf_counter()
            rows = list(iter_rows(study, points, workers=0))
            serial.append(time.perf_counter() - t0)
            serial_cpu.append(time.process_time() - cpu0)
            _raise_on_failures(rows)
            cpu_before = client.run(time.process_time)
            with distributed.get_task_stream(client=client) as stream:
                t0 = time.perf_counter()
                rows = list(iter_rows(study, points, scheduler=cluster.scheduler_address))
                cluster_runs.append(time.perf_counter() - t0)
            cpu_after = client.run(time.process_time)
            cluster_cpu.append(sum(cpu_after[w] - cpu_before[w] for w in cpu_after))
            _raise_on_failures(rows)
            busy.append(
                sum(
                    ss["stop"] - ss["start"]
                    for task in stream.data
                    for ss in task["startstops"]
                    if ss["action"] == "compute"
                )
            )
    serial_rate = n_points / float(np.median(serial))
    cluster_rate = n_points / float(np.median(cluster_runs))
    return {
        "n_points": n_points,
        "t_final": t_final,
        "workers": workers,
        "repeats": repeats,
        "serial_per_s": serial_rate,
        "cluster_per_s": cluster_rate,
        "speedup": cluster_rate / serial_rate,
        "cluster_startup_s": startup,
        "serial_runs_s": serial,
        "cluster_runs_s": cluster_runs,
        "cluster_efficiency": [b / (workers * w) for b, w in zip(busy, cluster_runs, strict=True)],
        "serial_cpu_per_simulation_s": float(np.median(serial_cpu)) / n_points,
        "cluster_cpu_per_simulation_s": float(np.median(cluster_cpu)) / n_points,
    }


def _raise_on_failures(rows: Iterable[Mapping[str, Any]]) -> None:
    for r in rows:
        if r["status"] != STATUS_OK:
            raise SoftMPCError(f"benchmark point {r['index']} failed: {r['error']}")
