"""Real-time runs of docs/hardware.md: `softmpc device-sim` and `softmpc control` as two
processes on 127.0.0.1, the figures printed (and the latency histogram drawn).

    python scripts/tools/realtime_bench.py repeat [--runs 20] [--t-final 2]  # issue 23's runs
    python scripts/tools/realtime_bench.py stall [--stall 0.03@0.5]           # a device freeze
    python scripts/tools/realtime_bench.py cost                 # a device period's integration
    python scripts/tools/realtime_bench.py load [--t-final 60] [--rate 1000] [--figure F]
    python scripts/tools/realtime_bench.py ramp [--t-final 3]     # from straight, vs simulate
    python scripts/tools/realtime_bench.py fit  [--t-final 8]     # the log into softmpc.fit

``repeat``: ``--runs`` runs in a row of the paper's MPC on the ramp from the straight pose
at ``--rate`` for ``--t-final`` seconds against a fresh noise-free device each, as issue
23's command; per run and in total: the runs that completed, the watchdog stops, the
divergences (the device's plant stopped, or |q - q_ref| beyond 0.5 rad anywhere in the
log), the supervisor's switches, the device's worst period and steady median, the
first-periods factor, the final curvature error. ``stall``: the same run with the device
frozen (``--stall DURATION@TIME``), once with the default watchdog (20 periods) and once
with ``--watchdog 50``. ``cost``: in one process, no link: the CPU time of each period's
integration on the paper's MPC ramp from the straight pose (the loop without delay, 1 kHz),
by the simulation's error-controlled exprb43 (the device before it held its rate) and by
the device's fixed step, first 16 periods against the rest. ``load``: the paper's MPC on
the ramp (held after its 3 s) for ``--t-final`` seconds at ``--rate``, device σ = 1e-3
rad, Kalman estimator, the predictor: overrun rate, p50/p99/max read → write latency,
jitter, missed, late, the measured delay, and the load average before and after (other
jobs on the machine change every figure). ``ramp``: the same from the straight pose for
3 s, with the final tip error against the simulation's. ``fit``: the device serves the
paper's arm with stiffness ×1.2, damping ×0.8, mass ×1.1; the MPC (on the nominal arm)
tracks the ``steps`` excitation; ``softmpc.fit`` from the log, from the nominal arm,
against the truth.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import softmpc

ROOT = Path(__file__).resolve().parents[2]
TRUTH = {"stiffness": 1.2, "damping": 0.8, "mass": 1.1}
DIVERGED = 0.5
"""A run whose |q - q_ref| exceeds this anywhere [rad] diverged (the ramp's step is 0.1)."""


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@dataclass
class Pair:
    """What one device-sim + control pair gave."""

    summary: dict[str, Any]
    code: int
    control_err: str
    device_err: str
    device: dict[str, Any] = field(default_factory=dict)


def run_pair(device_args: list[str], control_args: list[str], log: Path) -> Pair:
    """Start the device, run the controller to its end, stop the device (SIGTERM: it prints
    its counters and period times); the log's summary and the device's."""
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
    finally:
        device.send_signal(signal.SIGTERM)
        try:
            out, err = device.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            device.kill()
            out, err = device.communicate()
    summary: dict[str, Any] = {}
    if log.exists():
        for line in log.read_text(encoding="utf-8").splitlines():
            if line.startswith("# summary: "):
                summary = json.loads(line[len("# summary: ") :])
    final = [line for line in out.splitlines() if line.startswith("{")]
    return Pair(
        summary, control.returncode, control.stderr, err, json.loads(final[-1]) if final else {}
    )


def rows(log: Path) -> dict[str, np.ndarray]:
    with log.open(encoding="utf-8", newline="") as fh:
        table = list(csv.reader(line for line in fh if not line.startswith("#")))
    header, body = table[0], np.array(table[1:], dtype=float).reshape(-1, len(table[0]))
    return {name: body[:, i] for i, name in enumerate(header)}


def report(summary: dict, load: tuple[float, ...], after: tuple[float, ...]) -> None:
    keys = ("periods", "overruns", "overrun_rate", "missed", "late", "lost", "superseded",
            "unlogged", "supervisor_switches", "fallback_periods", "delay_periods_mean",
            "delay_periods_max", "latency_ms_p50", "latency_ms_p99", "latency_ms_max",
            "jitter_ms_p50", "jitter_ms_p99", "jitter_ms_max", "controller_ms_p50",
            "controller_ms_p99")  # fmt: skip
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


@dataclass
class Outcome:
    """One run of the issue's command, judged."""

    completed: bool
    watchdog: bool
    diverged: bool
    switches: int
    fallback_periods: int
    final_error_mrad: float
    excursion_mrad: float
    device_worst_ms: float
    device_steady_ms: float
    first_factor: float
    cpu_first_factor: float
    late_samples: int


def judge(pair: Pair, log: Path) -> Outcome:
    """Completed, stopped by the watchdog, diverged (module docstring), and the figures."""
    data = rows(log) if log.exists() else {}
    error = excursion = np.inf
    worst = 0.0
    if data and len(data.get("t", ())):
        q = np.stack([data["q1"], data["q2"]], axis=1)
        q_ref = np.stack([data["q_ref1"], data["q_ref2"]], axis=1)
        worst = float(np.abs(q - q_ref).max())
        error = float(np.abs(q[-1] - q_ref[-1]).max() * 1e3)
        after = data["t"] > 0.1  # past the ramp's first step (0.1 rad from straight)
        excursion = float(np.abs(q - q_ref)[after].max() * 1e3) if after.any() else np.nan
    times = pair.device.get("period_times", {})
    stopped = "the plant stopped" in pair.device_err or "plant stopped" in pair.control_err
    return Outcome(
        completed=pair.code == 0,
        watchdog="watchdog" in pair.control_err,
        diverged=stopped or worst > DIVERGED,
        switches=int(pair.summary.get("supervisor_switches", 0)),
        fallback_periods=int(pair.summary.get("fallback_periods", 0)),
        final_error_mrad=error,
        excursion_mrad=excursion,
        device_worst_ms=float(times.get("worst_ms", np.nan)),
        device_steady_ms=float(times.get("steady_ms_median", np.nan)),
        first_factor=float(times.get("first_factor", np.nan)),
        cpu_first_factor=float(times.get("cpu_first_factor", np.nan)),
        late_samples=int(pair.device.get("device", {}).get("late", 0)),
    )


def print_outcome(label: str, o: Outcome) -> None:
    print(
        f"{label}: {'completed' if o.completed else 'STOPPED'}"
        f"{', watchdog' if o.watchdog else ''}{', DIVERGED' if o.diverged else ''}; "
        f"switches {o.switches} ({o.fallback_periods} fallback periods); final error "
        f"{o.final_error_mrad:.3g} mrad, largest after 0.1 s {o.excursion_mrad:.3g} mrad; "
        f"device worst {o.device_worst_ms:.3g} ms, steady median "
        f"{o.device_steady_ms:.3g} ms, first-periods factor {o.first_factor:.3g} (CPU "
        f"{o.cpu_first_factor:.3g}), {o.late_samples} late samples",
        flush=True,
    )


def repeat(args: argparse.Namespace, work: Path, device: list[str], control: list[str]) -> None:
    load = os.getloadavg()
    outcomes = []
    for i in range(args.runs):
        log = work / f"run{i + 1}.csv"
        outcome = judge(run_pair(device, control, log), log)
        outcomes.append(outcome)
        print_outcome(f"run {i + 1:>2} (load {os.getloadavg()[0]:.2f})", outcome)
    after = os.getloadavg()
    print(f"{'runs':>26}: {len(outcomes)}")
    print(f"{'completed':>26}: {sum(o.completed for o in outcomes)}")
    print(f"{'watchdog stops':>26}: {sum(o.watchdog for o in outcomes)}")
    print(f"{'divergences':>26}: {sum(o.diverged for o in outcomes)}")
    print(f"{'supervisor switches':>26}: {sum(o.switches for o in outcomes)} in "
          f"{sum(o.switches > 0 for o in outcomes)} runs, "
          f"{sum(o.fallback_periods for o in outcomes)} fallback periods")  # fmt: skip
    print(f"{'device worst period':>26}: {max(o.device_worst_ms for o in outcomes):.3g} ms (max)")
    steady = np.median([o.device_steady_ms for o in outcomes])
    print(f"{'device steady median':>26}: {steady:.3g} ms (median of runs)")
    print(f"{'first-periods factor':>26}: {max(o.first_factor for o in outcomes):.3g} (max; CPU "
          f"time {max(o.cpu_first_factor for o in outcomes):.3g})")  # fmt: skip
    print(f"{'device late samples':>26}: {sum(o.late_samples for o in outcomes)}")
    errors = [o.final_error_mrad for o in outcomes if o.completed]
    if errors:
        print(f"{'final curvature error':>26}: median {np.median(errors):.3g} mrad, max "
              f"{max(errors):.3g} mrad (completed runs)")  # fmt: skip
    print(f"{'load before / after':>26}: {load[0]:.2f} / {after[0]:.2f}")


def stall(args: argparse.Namespace, work: Path, device: list[str], control: list[str]) -> None:
    for watchdog in (20, 50):
        load = os.getloadavg()[0]
        log = work / f"stall_{watchdog}.csv"
        pair = run_pair(
            [*device, "--stall", args.stall], [*control, "--watchdog", str(watchdog)], log
        )
        outcome = judge(pair, log)
        print_outcome(f"stall {args.stall}, --watchdog {watchdog} (load {load:.2f})", outcome)
        for line in pair.control_err.splitlines():
            if "supervisor at" in line or "watchdog" in line or "safe command" in line:
                print("   ", line)
        for line in pair.device_err.splitlines():
            if "stalled" in line or "fell behind" in line:
                print("   ", line)


def cost(args: argparse.Namespace) -> None:
    from softmpc.controllers import plant_controller
    from softmpc.realtime.fixed_step import FixedStep
    from softmpc.sim.integrators import integrator_class

    plant = softmpc.Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
    dt = 1.0 / args.rate
    x0 = plant.initial_state(np.zeros(2), np.zeros(2))
    controlled = integrator_class("exprb43")(plant, dt, None, x0)
    fixed = FixedStep.choose(plant, dt, np.zeros(2), np.zeros(2))
    steppers = {
        "error-controlled exprb43 (the device before)": (
            lambda x, u, t: controlled.advance(x, u, t, None),
            lambda: controlled.substeps,
        ),
        f"fixed step ({fixed.describe()})": (fixed.advance, lambda: fixed.substeps),
    }
    for name, (advance, substeps) in steppers.items():
        controller = plant_controller("mpc", plant, dt=dt)
        x, times, counts = x0, [], []
        for k in range(round(2.0 / dt)):
            u = controller(k * dt, x[:2], x[2:], softmpc.paper_ramp)
            started = time.thread_time()
            x = advance(x, u, k * dt)
            times.append(time.thread_time() - started)
            counts.append(substeps())
        cpu = np.array(times) * 1e3
        first, steady = cpu[:16], cpu[16:]
        print(f"{name}:\n    first 16 periods: CPU median {np.median(first):.3f} ms, max "
              f"{first.max():.3f} ms, substeps up to {max(counts[:16])}; steady median "
              f"{np.median(steady):.3f} ms, p99 {np.percentile(steady, 99):.3f} ms; first-periods "
              f"factor {np.median(first) / np.median(steady):.2g}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("repeat", "stall", "cost", "load", "ramp", "fit"))
    parser.add_argument("--t-final", type=float, default=None)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--noise", type=float, default=None)
    parser.add_argument("--runs", type=int, default=20, help="repeat: the runs")
    parser.add_argument("--stall", default="0.03@0.5", help="stall: DURATION@TIME [s]")
    parser.add_argument("--controller", default="mpc")
    parser.add_argument("--extra", nargs=argparse.REMAINDER, default=[],
                        help="more options for softmpc control")  # fmt: skip
    parser.add_argument("--figure", type=Path, default=None, help="latency histogram (load)")
    parser.add_argument("--log", type=Path, default=None)
    parser.add_argument("--priority", type=int, default=None,
                        help="both processes at this real-time priority (--priority)")  # fmt: skip
    args = parser.parse_args()
    t_final = args.t_final or {"load": 60.0, "ramp": 3.0, "fit": 8.0}.get(args.mode, 2.0)
    noise = (
        args.noise
        if args.noise is not None
        else (0.0 if args.mode in ("repeat", "stall") else 1e-3)
    )
    work = Path(tempfile.mkdtemp(prefix="softmpc-rt-"))
    log = args.log or work / f"{args.mode}.csv"
    device = ["--noise", str(noise), "--rate", str(args.rate)]
    control = ["--controller", args.controller, "--scenario", "ramp", "--t-final", str(t_final),
               "--rate", str(args.rate), *args.extra]  # fmt: skip
    if args.mode not in ("repeat", "stall"):
        control += ["--sensor-noise", str(max(noise, 1e-4))]
    if args.priority is not None:
        device += ["--priority", str(args.priority)]
        control += ["--priority", str(args.priority)]
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}, {os.cpu_count()} cores")
    if args.mode == "repeat":
        repeat(args, work, device, control)
        return
    if args.mode == "stall":
        stall(args, work, device, control)
        return
    if args.mode == "cost":
        cost(args)
        return
    if args.mode == "fit":
        truth = softmpc.PAPER_ARM.scaled(**TRUTH)
        arm_file = work / "truth.toml"
        from softmpc.io.arm_file import save_arm

        save_arm(truth, arm_file)
        device += ["--arm", str(arm_file)]
        control += ["--excite", "steps"]
    load = os.getloadavg()
    started = time.perf_counter()
    pair = run_pair(device, control, log)
    print(f"softmpc control exit code {pair.code}", pair.control_err.strip()[-400:])
    print("device-sim:", pair.device_err.strip()[-600:])
    print(f"wall time {time.perf_counter() - started:.1f} s, log {log}")
    report(pair.summary, load, os.getloadavg())
    data = rows(log)
    if args.mode in ("load", "ramp"):
        q = np.stack([data["q1"], data["q2"]], axis=1)
        q_est = np.stack([data["q_est1"], data["q_est2"]], axis=1)
        q_ref = np.stack([data["q_ref1"], data["q_ref2"]], axis=1)
        print(f"{'final tip error':>20}: {tip_error(q[-1], q_ref[-1]):.3g} m (measured q), "
              f"{tip_error(q_est[-1], q_ref[-1]):.3g} m (estimate)")  # fmt: skip
        plant = softmpc.Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
        from softmpc.controllers import plant_controller

        dt = 1.0 / args.rate
        sim = softmpc.simulate(plant, plant_controller(args.controller, plant, dt=dt),
                               softmpc.paper_ramp, min(t_final, 3.0), control_dt=dt)  # fmt: skip
        print(f"{'simulation tip error':>20}: {tip_error(sim.q[-1], sim.q_ref[-1]):.3g} m "
              f"(at {sim.t[-1]:g} s, same controller and rate)")  # fmt: skip
    if args.mode == "load" and args.figure is not None:
        priority = "" if args.priority is None else f", --priority {args.priority}"
        histogram(log, pair.summary, args.figure,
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
