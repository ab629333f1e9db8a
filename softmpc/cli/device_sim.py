"""``softmpc device-sim``: serve a simulated device (the arm's plant) on 127.0.0.1:PORT."""

from __future__ import annotations

import argparse
import sys

from softmpc.cli.common import Subparsers, add_command_parser, load_arm_option, positive_float
from softmpc.errors import InvalidParameterError

__all__ = ["add_parser", "run"]


def _window(text: str) -> tuple[float, float]:
    start, _, length = text.partition(":")
    try:
        return float(start), float(length)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START:DURATION in seconds (e.g. 1.0:0.05), got {text!r}"
        ) from None


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc device-sim`` and its options."""
    parser = add_command_parser(
        subparsers,
        "device-sim",
        help="serve a simulated device (the arm's plant in wall-clock time) over UDP",
        description="The arm's plant behind the wire protocol of docs/hardware.md, on "
        "127.0.0.1:PORT; it starts moving with the first command. Stop it with Ctrl-C.",
    )
    parser.add_argument("--port", type=int, required=True, help="the UDP port to listen on")
    parser.add_argument(
        "--host", default="127.0.0.1", help="the address to bind (default: 127.0.0.1)"
    )
    parser.add_argument(
        "--allow-remote", action="store_true", help="allow --host other than a loopback address"
    )
    parser.add_argument("--rate", type=positive_float, default=1000.0, help="device rate [Hz]")
    parser.add_argument("--noise", type=float, default=0.0, help="σ of the noise on q [rad]")
    parser.add_argument("--latency", type=float, default=0.0, help="measurement latency [s]")
    parser.add_argument("--loss", type=float, default=0.0, help="packet loss probability")
    parser.add_argument("--reorder", type=float, default=0.0, help="reordering probability")
    parser.add_argument(
        "--blackout", type=_window, default=None, metavar="START:DURATION",
        help="send nothing in this window of plant time [s]",
    )  # fmt: skip
    parser.add_argument("--measure-dq", action="store_true", help="send q̇ too")
    parser.add_argument(
        "--measure-z", action="store_true", help="send the chamber pressures too (actuated arms)"
    )
    parser.add_argument("--seed", type=int, default=0, help="the noise and faults' seed")
    parser.add_argument(
        "--q0", type=float, nargs="+", default=None, metavar="RAD",
        help="the initial bending angles [rad] (default: straight)",
    )  # fmt: skip
    parser.add_argument(
        "--duration", type=positive_float, default=None, metavar="S",
        help="stop after S seconds of plant time (default: run until Ctrl-C)",
    )  # fmt: skip
    parser.add_argument(
        "--priority", type=int, default=None, metavar="P",
        help="run under the real-time FIFO scheduler at priority P (1-99; Linux, needs root "
        "or CAP_SYS_NICE): keeps the deadlines on a busy machine",
    )  # fmt: skip
    return parser


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C (or --duration); the socket is closed on the way out."""
    from softmpc._validation import is_loopback
    from softmpc.model.dynamics import CurvatureDynamics
    from softmpc.model.plant import Plant
    from softmpc.realtime.simulated import SimulatedDevice

    if not is_loopback(args.host) and not args.allow_remote:
        raise InvalidParameterError(
            f"--host must be a loopback address unless --allow-remote is given, got {args.host!r}"
        )
    if args.priority is not None:
        from softmpc.realtime.runner import realtime_priority

        realtime_priority(args.priority)
    arm = load_arm_option(args)
    device = SimulatedDevice(
        Plant(CurvatureDynamics(arm)),
        host=args.host,
        port=args.port,
        rate=args.rate,
        noise=args.noise,
        latency=args.latency,
        loss=args.loss,
        reorder=args.reorder,
        blackout=args.blackout,
        measure_dq=args.measure_dq,
        measure_z=args.measure_z,
        seed=args.seed,
        q0=args.q0,
    )
    print(f"serving a simulated device on udp://{args.host}:{device.port}", flush=True)
    try:
        device.serve(args.duration)
    finally:
        device.stop()
    print(f"device-sim: {device.counters}", file=sys.stderr)
    if device.error is not None:
        print(f"device-sim: the plant stopped: {device.error}", file=sys.stderr)
        return 1
    return 0
