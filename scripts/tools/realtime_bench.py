"""Real-time runs of docs/hardware.md: `softmpc device-sim` and `softmpc control` as two
processes on 127.0.0.1, the figures printed (and the latency histogram drawn).

    python scripts/tools/realtime_bench.py load [--t-final 60] [--rate 1000] [--figure F]
    python scripts/tools/realtime_bench.py ramp [--t-final 3]     # from straight, vs simulate
    python scripts/tools/realtime_bench.py fit  [--t-final 8]     # the log into softmpc.fit

``load``: the paper's MPC on the ramp (held after its 3 s) for ``--t-final`` seconds at
``--rate``, device σ = 1e-3 rad, Kalman estimator, the predictor: overrun rate, p50/p99/max
read → write latency, jitter, missed, late, the measured delay, and the load average before
and after (other jobs on the machine change every figure). ``ramp``: the same from the
straight pose for 3 s, with the final tip error against the simulation's. ``fit``: the
device serves the paper's arm with stiffness ×1.2, damping ×0.8, mass ×1.1; the MPC (on the
nominal arm) tracks the ``steps`` excitation; ``softmpc.fit`` from the log, from the nominal
arm, against the truth.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import softmpc

ROOT = Path(__file__).resolve().parents[2]
TRUTH = {"stiffness": 1.2, "damping": 0.8, "mass": 1.1}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def run_pair(device_args: list[str], control_args: list[str], log: Path) -> dict:
    """Start the device, run the controller to its end, stop the device; the log's summary."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    port = free_port()
    device = subprocess.Popen(
        [sys.executable, "-m", "softmpc", "device-sim", "--port", str(port), *device_args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        assert device.stdout is not None
        device.stdout.readline()  # "serving a simulated device on ..."
        control = subprocess.run(
            [sys.executable, "-m", "softmpc", "control", "--device", f"udp://127.0.0.1:{port}",
             "--log", str(log), "--force", *control_args],
            capture_output=True, text=True, env=env, timeout=600,
        )  # fmt: skip
        print(f"softmpc control exit code {control.returncode}", control.stderr.strip()[-400:])
    finally:
        device.terminate()
        try:
            _, err = device.communicate(timeout=10)
            print("device-sim:", err.strip()[-600:])
        except subprocess.TimeoutExpired:
            device.kill()
            device.communicate()
    summary: dict = {}
    for line in log.read_text(encoding="utf-8").splitlines():
        if line.startswith("# summary: "):
            summary = json.loads(line[len("# summary: ") :])
    return summary


def rows(log: Path) -> dict[str, np.ndarray]:
    with log.open(encoding="utf-8", newline="") as fh:
        table = list(csv.reader(line for line in fh if not line.startswith("#")))
    header, body = table[0], np.array(table[1:], dtype=float)
    return {name: body[:, i] for i, name in enumerate(header)}


def report(summary: dict, load: tuple[float, ...], after: tuple[float, ...]) -> None:
    keys = ("periods", "overruns", "overrun_rate", "missed", "late", "lost", "superseded",
            "unlogged", "delay_periods_mean", "delay_periods_max", "latency_ms_p50",
            "latency_ms_p99", "latency_ms_max", "jitter_ms_p50", "jitter_ms_p99",
            "jitter_ms_max", "controller_ms_p50", "controller_ms_p99")  # fmt: skip
    for key in keys:
        value = summary.get(key)
        print(f"{key:>20}: {value:.4g}" if isinstance(value, float) else f"{key:>20}: {value}")
    print(f"{'overrun %':>20}: {100 * summary.get('overrun_rate', float('nan')):.3f}")
    print(f"{'load before':>20}: {' '.join(f'{v:.2f}' for v in load)}")
    print(f"{'load after':>20}: {' '.join(f'{v:.2f}' for v in after)}")


def tip_error(q: np.ndarray, q_ref: np.ndarray) -> float:
    arm = softmpc.PAPER_ARM
    return float(np.linalg.norm(softmpc.tip_position(q, arm) - softmpc.tip_position(q_ref, arm)))


def histogram(log: Path, summary: dict, figure: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = rows(log)
    _, first = np.unique(data["t_period"], return_index=True)  # one value per period
    latency = data["latency"][first] * 1e3
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.hist(latency, bins=np.linspace(0, max(1.0, np.percentile(latency, 99.9)), 80))
    ax.set_yscale("log")
    for key, style in (("latency_ms_p50", "--"), ("latency_ms_p99", ":")):
        ax.axvline(
            summary[key], color="k", linestyle=style, label=f"{key[11:]} {summary[key]:.3f} ms"
        )
    ax.set_xlabel("read → write latency per period [ms]")
    ax.set_ylabel("periods")
    ax.set_title(title, fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(figure, dpi=110)
    print(f"wrote {figure}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("load", "ramp", "fit"))
    parser.add_argument("--t-final", type=float, default=None)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--noise", type=float, default=1e-3)
    parser.add_argument("--controller", default="mpc")
    parser.add_argument("--extra", nargs=argparse.REMAINDER, default=[],
                        help="more options for softmpc control")  # fmt: skip
    parser.add_argument("--figure", type=Path, default=None, help="latency histogram (load)")
    parser.add_argument("--log", type=Path, default=None)
    parser.add_argument("--priority", type=int, default=None,
                        help="both processes at this real-time priority (--priority)")  # fmt: skip
    args = parser.parse_args()
    t_final = args.t_final or {"load": 60.0, "ramp": 3.0, "fit": 8.0}[args.mode]
    work = Path(tempfile.mkdtemp(prefix="softmpc-rt-"))
    log = args.log or work / f"{args.mode}.csv"
    device = ["--noise", str(args.noise), "--rate", str(args.rate)]
    sensor = str(max(args.noise, 1e-4))
    control = ["--controller", args.controller, "--t-final", str(t_final),
               "--rate", str(args.rate), "--sensor-noise", sensor, *args.extra]  # fmt: skip
    if args.priority is not None:
        device += ["--priority", str(args.priority)]
        control += ["--priority", str(args.priority)]
    if args.mode == "fit":
        truth = softmpc.PAPER_ARM.scaled(**TRUTH)
        arm_file = work / "truth.toml"
        from softmpc.io.arm_file import save_arm

        save_arm(truth, arm_file)
        device += ["--arm", str(arm_file)]
        control += ["--excite", "steps"]
    load = os.getloadavg()
    started = time.perf_counter()
    summary = run_pair(device, control, log)
    print(f"wall time {time.perf_counter() - started:.1f} s, log {log}")
    report(summary, load, os.getloadavg())
    data = rows(log)
    if args.mode in ("load", "ramp"):
        q = np.stack([data["q1"], data["q2"]], axis=1)
        q_est = np.stack([data["q_est1"], data["q_est2"]], axis=1)
        q_ref = np.stack([data["q_ref1"], data["q_ref2"]], axis=1)
        print(f"{'final tip error':>20}: {tip_error(q[-1], q_ref[-1]):.3g} m (measured q), "
              f"{tip_error(q_est[-1], q_ref[-1]):.3g} m (estimate)")  # fmt: skip
        plant = softmpc.Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
        from softmpc.studies.run import plant_controller

        dt = 1.0 / args.rate
        sim = softmpc.simulate(plant, plant_controller(args.controller, plant, dt=dt),
                               softmpc.paper_ramp, min(t_final, 3.0), control_dt=dt)  # fmt: skip
        print(f"{'simulation tip error':>20}: {tip_error(sim.q[-1], sim.q_ref[-1]):.3g} m "
              f"(at {sim.t[-1]:g} s, same controller and rate)")  # fmt: skip
    if args.mode == "load" and args.figure is not None:
        priority = "" if args.priority is None else f", --priority {args.priority}"
        histogram(log, summary, args.figure,
                  f"{t_final:g} s at {args.rate:g} Hz, paper's MPC{priority}, load average "
                  f"{load[0]:.2f} → {os.getloadavg()[0]:.2f}")  # fmt: skip
    if args.mode == "fit":
        started = time.perf_counter()
        fitted = softmpc.fit(log, softmpc.PAPER_ARM, ("stiffness", "damping", "mass"))
        print(f"fit {time.perf_counter() - started:.1f} s")
        truth = softmpc.PAPER_ARM.scaled(**TRUTH)
        print("| parameter | truth | fitted | error |")
        for name in ("stiffness", "damping", "mass"):
            for i, segment in enumerate(truth.segments):
                true, got = getattr(segment, name), fitted.values[f"{name}{i + 1}"]
                print(
                    f"| {name}{i + 1} | {true:.5g} | {got:.5g} | {100 * (got / true - 1):+.2f} % |"
                )


if __name__ == "__main__":
    main()
