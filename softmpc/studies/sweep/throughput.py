"""Sweep throughput [simulations/s], serial and on a local Dask cluster, with a task per
point (the sweeps before batching) and with batched tasks (a chunk of points through
:func:`~softmpc.sim.batched_loop.simulate_batch`), side by side in one run (``softmpc bench
--sweep``, ``scripts/tools/bench_sweep.py``)."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from softmpc.errors import SoftMPCError
from softmpc.studies.sweep.dependencies import require
from softmpc.studies.sweep.point import STATUS_OK, run_point, run_points
from softmpc.studies.sweep.runner import chunk_size, iter_rows, local_cluster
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
    """Sweep throughput [simulations/s], serial and on a local cluster, per-point and
    batched tasks.

    The sweep is ``n_points`` runs of the paper's ramp with the plant's stiffness scale
    spread over 0.8-1.2, run through :func:`~softmpc.studies.sweep.runner.iter_rows`
    exactly as ``softmpc sweep`` runs them (the cluster through its scheduler address,
    rows streamed with ``as_completed``). Cluster start-up (and the workers' first import
    of softmpc) is measured separately and excluded: the cluster is started and warmed up
    with one task per worker first (one point per point and batched; the serial mode is
    warmed up so too). Each mode runs the points with a task per point (``batch=False``,
    the sweeps before batching) and in batched tasks (``batch=True``: chunks of
    :func:`~softmpc.studies.sweep.runner.chunk_size` points through
    :func:`~softmpc.studies.sweep.point.run_points`, serially on this process's cores, one
    thread per task on the cluster). The four runs alternate, so a machine whose load
    changes affects them alike; each throughput is the median over ``repeats``.
    ``cluster_efficiency`` is, per cluster run, the workers' compute time (from Dask's
    task stream) over workers × wall time: the share of the run the workers were busy
    simulating, which a machine shared with other jobs does not distort. The CPU seconds
    per simulation (this process serially, all workers on the cluster) show whether the
    cluster does more work per point; on an idle machine the speed-up is then about
    ``workers x efficiency x serial CPU / cluster CPU``.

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
        ``{"n_points", "t_final", "workers", "repeats", "serial_chunk", "cluster_chunk",
        "speedup" (cluster over serial, per-point tasks), "cluster_startup_s",
        "batched_over_per_point_serial", "batched_over_per_point_cluster"}`` and, for each
        mode of ``serial``, ``serial_batched``, ``cluster``, ``cluster_batched``:
        ``"<mode>_per_s"``, ``"<mode>_runs_s"``, ``"<mode>_cpu_per_simulation_s"`` and, on
        the cluster, ``"<mode>_efficiency"``.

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
    _warm_up(study, points)  # imports, as the cluster's warm-up tasks do
    runs: dict[str, list[tuple[float, float, float]]] = {mode: [] for mode in _MODES}
    t0 = time.perf_counter()
    with (
        local_cluster(workers) as cluster,
        distributed.Client(cluster) as client,
    ):
        warm_up = [client.submit(_warm_up, study, points, pure=False) for _ in range(workers)]
        distributed.wait(warm_up)
        startup = time.perf_counter() - t0
        address = cluster.scheduler_address
        for _ in range(repeats):  # the modes alternate: a change of load affects each alike
            for batch in (False, True):
                runs[_mode("serial", batch)].append(_serial_run(study, points, batch))
                runs[_mode("cluster", batch)].append(
                    _cluster_run(distributed, client, study, points, address, batch)
                )
    rate = {mode: n_points / float(np.median([r[0] for r in runs[mode]])) for mode in _MODES}
    figures: dict[str, Any] = {
        "n_points": n_points,
        "t_final": t_final,
        "workers": workers,
        "repeats": repeats,
        "serial_chunk": chunk_size(n_points, 1),
        "cluster_chunk": chunk_size(n_points, workers),
        "speedup": rate["cluster"] / rate["serial"],
        "cluster_startup_s": startup,
        "batched_over_per_point_serial": rate["serial_batched"] / rate["serial"],
        "batched_over_per_point_cluster": rate["cluster_batched"] / rate["cluster"],
    }
    for mode in _MODES:
        figures[f"{mode}_per_s"] = rate[mode]
        figures[f"{mode}_runs_s"] = [r[0] for r in runs[mode]]
        figures[f"{mode}_cpu_per_simulation_s"] = float(np.median([r[1] for r in runs[mode]]))
        figures[f"{mode}_cpu_per_simulation_s"] /= n_points
        if mode.startswith("cluster"):
            figures[f"{mode}_efficiency"] = [busy / (workers * w) for w, _, busy in runs[mode]]
    return figures


_MODES = ("serial", "serial_batched", "cluster", "cluster_batched")
"""The benchmark's modes: per-point tasks (today's) and batched tasks, serial and on the
cluster."""


def _warm_up(study: Study, points: list[Any]) -> None:
    """One point each way, per point and batched: the imports both kinds of task need."""
    run_point(study, points[0])
    run_points(study, points[:1], 1)


def _mode(where: str, batch: bool) -> str:
    return f"{where}_batched" if batch else where


def _serial_run(study: Study, points: list[Any], batch: bool) -> tuple[float, float, float]:
    """(wall time [s], CPU time of this process [s], 0) of one serial run of ``points``."""
    cpu0, t0 = time.process_time(), time.perf_counter()
    rows = list(iter_rows(study, points, workers=0, batch=batch))
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    _raise_on_failures(rows)
    return wall, cpu, 0.0


def _cluster_run(
    distributed: Any, client: Any, study: Study, points: list[Any], address: str, batch: bool
) -> tuple[float, float, float]:
    """(wall time [s], CPU time of all workers [s], the workers' compute time from Dask's
    task stream [s]) of one run of ``points`` on the cluster at ``address``."""
    cpu_before = client.run(time.process_time)
    with distributed.get_task_stream(client=client) as stream:
        t0 = time.perf_counter()
        rows = list(iter_rows(study, points, scheduler=address, batch=batch))
        wall = time.perf_counter() - t0
    cpu_after = client.run(time.process_time)
    _raise_on_failures(rows)
    busy = sum(
        ss["stop"] - ss["start"]
        for task in stream.data
        for ss in task["startstops"]
        if ss["action"] == "compute"
    )
    return wall, sum(cpu_after[w] - cpu_before[w] for w in cpu_after), busy


def _raise_on_failures(rows: Iterable[Mapping[str, Any]]) -> None:
    for r in rows:
        if r["status"] != STATUS_OK:
            raise SoftMPCError(f"benchmark point {r['index']} failed: {r['error']}")
