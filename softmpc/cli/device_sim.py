"""``softmpc device-sim``: serve a simulated device (the arm's plant) on 127.0.0.1:PORT."""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys

from softmpc.cli.common import (
    Subparsers,
    add_command_parser,
    load_arm_option,
    non_negative_float,
    positive_float,
)
from softmpc.cli.device_options import add_device_options, apply_priority
from softmpc.cli.options import non_negative_int, port_number
from softmpc.errors import InvalidParameterError, SimulationDiverged

__all__ = ["add_parser", "run"]


def _pair(text: str, form: str, example: str, separator: str) -> tuple[float, float]:
    first, found, second = text.partition(separator)
    try:
        pair = float(first), float(second)
    except ValueError:
        pair = (float("nan"), float("nan"))
    if not found or not all(0.0 <= v < float("inf") for v in pair):
        raise argparse.ArgumentTypeError(
            f"expected {form} in seconds, two numbers >= 0 (e.g. {example}), got {text!r}"
        )
    return pair


def _window(text: str) -> tuple[float, float]:
    return _pair(text, "START:DURATION", "1.0:0.05", ":")


def _stall(text: str) -> tuple[float, float]:
    return _pair(text, "DURATION@TIME", "0.03@0.5", "@")


def _drift(text: str) -> object:
    from softmpc.sim.drift import Drift

    try:
        return Drift.parse(text)
    except InvalidParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc device-sim`` and its options."""
    parser = add_command_parser(
        subparsers,
        "device-sim",
        help="serve a simulated device (the arm's plant in wall-clock time) over UDP",
        description="The arm's plant behind the wire protocol of docs/hardware.md, on "
        "127.0.0.1:PORT; it starts moving with the first command, holds its rate (a fixed "
        "number of integration substeps a period, chosen at start-up) and prints its period "
        "times at the end. Stop it with Ctrl-C (or SIGTERM).",
    )
    parser.add_argument(
        "--port", type=port_number, required=True, help="the UDP port to listen on (0: any free)"
    )
    parser.add_argument(
        "--host", default="127.0.0.1", help="the address to bind (default: 127.0.0.1)"
    )
    add_device_options(
        parser,
        rate_help="the device's rate",
        remote_help="allow --host other than a loopback address",
    )
    parser.add_argument(
        "--noise", type=non_negative_float, default=0.0, help="σ of the noise on q [rad]"
    )
    parser.add_argument(
        "--latency", type=non_negative_float, default=0.0, help="measurement latency [s]"
    )
    parser.add_argument(
        "--jitter", type=non_negative_float, default=0.0, metavar="S",
        help="a further random delay of each measurement, uniform between 0 and S seconds",
    )  # fmt: skip
    parser.add_argument("--loss", type=float, default=0.0, help="packet loss probability")
    parser.add_argument("--reorder", type=float, default=0.0, help="reordering probability")
    parser.add_argument(
        "--blackout", type=_window, default=None, metavar="START:DURATION",
        help="send nothing in this window of plant time [s]",
    )  # fmt: skip
    parser.add_argument(
        "--stall", type=_stall, default=None, metavar="DURATION@TIME",
        help="freeze the device for DURATION seconds at plant time TIME (it neither reads, "
        "integrates nor sends), then resume on its clock: the missed periods' samples go "
        "out late, flagged",
    )  # fmt: skip
    parser.add_argument("--measure-dq", action="store_true", help="send q̇ too")
    parser.add_argument(
        "--measure-z", action="store_true", help="send the chamber pressures too (actuated arms)"
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="the noise and faults' seed (>= 0)"
    )
    parser.add_argument(
        "--q0", type=float, nargs="+", default=None, metavar="RAD",
        help="the initial bending angles [rad] (default: straight)",
    )  # fmt: skip
    parser.add_argument(
        "--drift", type=_drift, action="append", default=[], metavar="NAME=FACTOR@T0:T1",
        help="a parameter of every segment (stiffness, damping, mass, or gain of the "
        "chambers) moving linearly to FACTOR times its value between plant times T0 and T1 "
        "[s], e.g. stiffness=1.2@1.0:2.0 (repeatable; docs/estimation.md)",
    )  # fmt: skip
    parser.add_argument(
        "--duration", type=positive_float, default=None, metavar="S",
        help="stop after S seconds of plant time (default: run until Ctrl-C)",
    )  # fmt: skip
    return parser


def _say(text: str) -> None:
    print(f"device-sim: {text}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C (or --duration); the socket is closed on the way out."""
    from softmpc._validation import is_loopback
    from softmpc.model.dynamics import CurvatureDynamics
    from softmpc.model.plant import Plant
    from softmpc.realtime.faults import Faults
    from softmpc.realtime.simulated import SimulatedDevice

    if not is_loopback(args.host) and not args.allow_remote:
        raise InvalidParameterError(
            f"--host must be a loopback address unless --allow-remote is given, got {args.host!r}"
        )
    apply_priority(args)
    arm = load_arm_option(args)
    faults = Faults(
        latency=args.latency, jitter=args.jitter, loss=args.loss, reorder=args.reorder,
        blackout=args.blackout, stall=None if args.stall is None else args.stall,
    )  # fmt: skip
    device = SimulatedDevice(
        Plant(CurvatureDynamics(arm)), host=args.host, port=args.port, rate=args.rate,
        noise=args.noise, faults=faults, measure_dq=args.measure_dq,
        measure_z=args.measure_z, seed=args.seed, q0=args.q0, on_event=_say,
        drifts=args.drift,
    )  # fmt: skip
    print(f"serving a simulated device on udp://{args.host}:{device.port}", flush=True)
    _say(device.stepper.describe())
    previous = signal.signal(signal.SIGTERM, lambda *_: device.request_stop())
    try:
        device.serve(args.duration, collect_garbage=False)
    finally:
        signal.signal(signal.SIGTERM, previous)
        device.stop()
        _say(str(device.counters))
        times = device.times.summary()
        _say(_timing(times))
        counters = dataclasses.asdict(device.counters)
        counters["refused"] = device.counters.refused.as_dict()
        print(json.dumps({"device": counters, "period_times": times}), flush=True)
    if device.error is not None:
        raise SimulationDiverged(f"the device's plant stopped: {device.error}")
    return 0


def _timing(summary: dict[str, float]) -> str:
    """The period times of :meth:`~softmpc.realtime.period_times.PeriodTimes.summary` in words."""
    if not summary.get("periods"):
        return "no period served"
    text = (
        f"period work: worst {summary['worst_ms']:.3g} ms at t = {summary['worst_at_s']:.6g} s; "
        f"first {min(summary['periods'], 16)} periods median {summary['first_ms_median']:.3g} "
        f"ms, max {summary['first_ms_max']:.3g} ms"
    )
    if "steady_ms_median" in summary:
        text += (
            f"; steady median {summary['steady_ms_median']:.3g} ms, p99 "
            f"{summary['steady_ms_p99']:.3g} ms; first-periods factor "
            f"{summary['first_factor']:.3g} (CPU time {summary['cpu_first_factor']:.3g})"
        )
    return text + f"; latest start {summary['worst_lateness_ms']:.3g} ms after its boundary"
