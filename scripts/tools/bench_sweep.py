"""Sweep throughput [simulations/s]: serial vs a local Dask cluster, per-point vs batched tasks.

    python scripts/tools/bench_sweep.py    # 40 points, the paper's 3 s ramp, 2 workers
    python scripts/tools/bench_sweep.py --t-final 0.1 --repeats 1 --json bench.json

Each point is one closed-loop run of the paper's ramp (eq. 50) with the MPC, on a plant
whose stiffness is spread over 0.8-1.2 of nominal. The cluster's start-up (including the
workers' first import of softmpc) is reported separately and excluded from its
throughput; each throughput is the median over the repeats. Each mode runs with a task
per point (the sweeps before batching) and with batched tasks (a chunk of points through
simulate_batch), alternating, in the same run. The measuring function is
:func:`softmpc.studies.sweep.benchmark_throughput`.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from softmpc.studies.sweep import benchmark_throughput


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=40, help="points in the sweep")
    # The paper's 3 s: with the compiled core a 0.1 s point costs ~17 ms, which Dask's
    # per-task cost (a few ms) no longer hides (docs/sweeps.md, Throughput).
    parser.add_argument("--t-final", type=float, default=3.0, help="simulated time per point [s]")
    parser.add_argument("--workers", type=int, default=2, help="worker processes of the cluster")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each mode")
    parser.add_argument("--controller", default="mpc", help="controller of every point")
    parser.add_argument(
        "--integrator", help="the plant's integrator (default: simulate's default; dp5, exprb43)"
    )
    parser.add_argument("--json", type=Path, help="also write the numbers to this file")
    args = parser.parse_args()
    r = benchmark_throughput(
        n_points=args.points,
        t_final=args.t_final,
        workers=args.workers,
        repeats=args.repeats,
        controller=args.controller,
        integrator=args.integrator,
    )
    print(
        f"{r['n_points']} points x {r['t_final']:g} s of the paper's ramp ({args.controller}), "
        f"median of {r['repeats']} runs, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    sc, cc = r["serial_chunk"], r["cluster_chunk"]
    print("                      per-point tasks   batched tasks    batched / per-point")
    for mode, label in (("serial", "serial:"), ("cluster", f"{r['workers']}-worker cluster:")):
        ratio = r[f"batched_over_per_point_{mode}"]
        print(
            f"{label:22s}{r[f'{mode}_per_s']:8.2f} sim/s     {r[f'{mode}_batched_per_s']:8.2f} "
            f"sim/s     {ratio:6.2f} x"
        )
    print(f"chunk:                {sc} points serially, {cc} per task on the cluster")
    print(
        f"speed-up:             {r['speedup']:7.2f} x per-point tasks, cluster over serial "
        "(target >= 1.7 x on 2 workers)"
    )
    print(f"cluster start-up:     {r['cluster_startup_s']:7.2f} s (excluded from the above)")
    for mode in ("cluster", "cluster_batched"):
        busy = ", ".join(f"{e:.0%}" for e in r[f"{mode}_efficiency"])
        print(f"workers busy ({mode}): {busy} of each run's wall time x workers")
    for mode in ("serial", "serial_batched", "cluster", "cluster_batched"):
        runs = ", ".join(f"{t:.2f}" for t in r[f"{mode}_runs_s"])
        cpu = r[f"{mode}_cpu_per_simulation_s"]
        print(f"{mode + ':':22s}runs [s] {runs}; CPU per simulation {cpu:.3f} s")
    if args.json is not None:
        args.json.write_text(json.dumps(r, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
